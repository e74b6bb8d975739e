#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"

static struct pmap map;
static struct raster ras;

/* Known free square [-5, 5]^2 (everything else unknown), no map points. */
static void setup_free(void)
{
	pmap_init(&map, 0.25);
	raster_init(&ras, 0.1, 0.0, 0.0);
	int32_t x0, y0, x1, y1;
	raster_cell_of(&ras, -5.0, -5.0, &x0, &y0);
	raster_cell_of(&ras, 5.0, 5.0, &x1, &y1);
	for (int32_t y = y0; y < y1; y++)
		for (int32_t x = x0; x < x1; x++)
			raster_set(&ras, x, y, RASTER_FREE);
}

/* Map points every 5 cm along x = wx for y in [y0, y1], their raster cells occupied (as
 * the mapper's beams leave them: the planner's distance transform relies on it). */
static void wall_x(double wx, double y0, double y1)
{
	for (double y = y0; y <= y1 + 1e-9; y += 0.05) {
		assert_true(pmap_add(&map, wx, y, 0.01) >= 0);
		int32_t cx, cy;
		if (raster_cell_of(&ras, wx, y, &cx, &cy) &&
		    raster_get(&ras, cx, cy) == RASTER_FREE)
			raster_set(&ras, cx, cy, RASTER_OCCUPIED);
	}
}

static struct reach_params params(void)
{
	struct reach_params p;
	reach_params_default(&p);
	return p;
}

static const struct vec2 P0 = {0.0, 0.0}, Q = {3.0, 0.0};

static void test_clear_kept(void **state)
{
	(void)state;
	struct reach_params p = params();
	setup_free();
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_OK);
	/* a wall beside the path, farther than radius + margin (0.45 m): still clear */
	for (double x = -1.0; x <= 4.0; x += 0.05)
		pmap_add(&map, x, 0.5, 0.01);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_OK);
	assert_true(reach_disc_clear(&map, P0, 0.45));
	assert_false(reach_disc_clear(&map, P0, 0.55));
	/* 0.4 m from the path: inside the margin */
	pmap_add(&map, 1.5, -0.4, 0.01);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_BLOCKED);
}

static void test_start_near_wall(void **state)
{
	(void)state;
	struct reach_params p = params();
	setup_free();
	for (double x = -4.0; x <= 4.0; x += 0.05)
		pmap_add(&map, x, -0.4, 0.01); /* 0.4 m below the robot: inside the margin */
	assert_true(reach_disc_clear(&map, P0, 0.35));
	/* moving away from the wall is allowed, along or towards it is not */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){0.0, 3.0}), REACH_OK);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){1.0, 3.0}), REACH_OK);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){3.0, 0.1}),
			 REACH_PATH_BLOCKED);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){3.0, -0.2}),
			 REACH_TARGET_BLOCKED);
}

static void test_behind_wall(void **state)
{
	(void)state;
	struct reach_params p = params();
	setup_free();
	wall_x(1.5, -2.0, 2.0);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_BLOCKED);
	/* the wall itself is the target's neighbour */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){1.2, 0.0}),
			 REACH_TARGET_BLOCKED);
}

static void test_gaps(void **state)
{
	(void)state;
	struct reach_params p = params();
	/* a 0.6 m gap: narrower than the 0.7 m robot */
	setup_free();
	wall_x(1.5, -3.0, -0.3);
	wall_x(1.5, 0.3, 3.0);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_BLOCKED);
	/* a 0.8 m gap: the robot fits but the margin does not (needs 0.9 m) */
	setup_free();
	wall_x(1.5, -3.0, -0.4);
	wall_x(1.5, 0.4, 3.0);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_BLOCKED);
	/* a 1.2 m gap: passes */
	setup_free();
	wall_x(1.5, -3.0, -0.6);
	wall_x(1.5, 0.6, 3.0);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_OK);
	/* ... but not at an angle that brings the disc within 0.45 m of the jamb */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){3.0, 1.2}),
			 REACH_PATH_BLOCKED);
}

static void test_unknown_space(void **state)
{
	(void)state;
	struct reach_params p = params();
	setup_free();
	/* a candidate outside the known free square */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){6.0, 0.0}),
			 REACH_TARGET_UNKNOWN);
	/* beyond the raster (+-102 m around the start) */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, (struct vec2){150.0, 0.0}),
			 REACH_TARGET_OUTSIDE);
	/* an unknown band across the path (a region the beams never reached) */
	int32_t cx, cy;
	raster_cell_of(&ras, 2.0, 0.0, &cx, &cy);
	for (int32_t y = cy - 30; y <= cy + 30; y++)
		raster_set(&ras, cx, y, RASTER_UNKNOWN);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_UNKNOWN);
	/* an unknown cell 0.1 m beside the path: inside the 0.2 m corridor */
	setup_free();
	raster_cell_of(&ras, 2.0, 0.12, &cx, &cy);
	raster_set(&ras, cx, cy, RASTER_UNKNOWN);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_UNKNOWN);
	p.free_halfwidth_m = 0.0; /* centre line only */
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_OK);
	/* the target's cell is occupied */
	setup_free();
	raster_cell_of(&ras, Q.x, Q.y, &cx, &cy);
	raster_set(&ras, cx, cy, RASTER_OCCUPIED);
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_TARGET_UNKNOWN);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_clear_kept),      cmocka_unit_test(test_behind_wall),
		cmocka_unit_test(test_start_near_wall), cmocka_unit_test(test_gaps),
		cmocka_unit_test(test_unknown_space),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
