#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/raster.h"
#include "core/scan.h"

static struct raster ras;
#define MID ((int32_t)(RASTER_DIM / 2u))

static void test_init_geometry(void **state)
{
	(void)state;
	raster_init(&ras, 0.1, 1.0, 2.0);
	int32_t cx, cy;
	assert_true(raster_cell_of(&ras, 1.0, 2.0, &cx, &cy));
	assert_int_equal(cx, MID);
	assert_int_equal(cy, MID);
	/* the start pose sits in the middle of its cell */
	struct vec2 c = raster_cell_centre(&ras, MID, MID);
	assert_true(fabs(c.x - 1.0) < 1e-9 && fabs(c.y - 2.0) < 1e-9);
	assert_true(raster_cell_of(&ras, 1.06, 2.0, &cx, &cy));
	assert_int_equal(cx, MID + 1);
	assert_int_equal(raster_at(&ras, 1.0, 2.0), RASTER_UNKNOWN);
	/* +-102 m fit (a 100 m floor from any start inside it), 103 m does not */
	assert_true(raster_cell_of(&ras, 1.0 + 102.0, 2.0 - 102.0, &cx, &cy));
	assert_false(raster_cell_of(&ras, 1.0 + 103.0, 2.0, &cx, &cy));
	raster_set(&ras, -5, 3, RASTER_FREE); /* outside: not stored, but counted */
	assert_int_equal(ras.n_free, 0);
	assert_int_equal(ras.n_dropped, 1);
	assert_int_equal(raster_get(&ras, -5, 3), RASTER_UNKNOWN);
	assert_true(raster_free_area_m2(&ras) == 0.0);
}

/*
 * The extent is a capacity: a beam that leaves the raster keeps the cells inside, the
 * cells beyond are counted (never silently lost), a free cell on the edge is no frontier
 * (nothing beyond can be explored) and a view ray stops at the edge (no gain there).
 */
static void test_extent_capacity(void **state)
{
	(void)state;
	raster_init(&ras, 0.1, 0.0, 0.0);
	double edge = ((double)(RASTER_DIM / 2u) - 0.5) * 0.1; /* x of the right edge */
	/* a beam from 1 m inside the right edge to 1 m beyond it, without echo */
	size_t n = raster_trace(&ras, (struct vec2){edge - 1.0, 0.0},
				(struct vec2){edge + 1.0, 0.0}, false);
	assert_true(n >= 9 && n <= 11); /* the cells inside: about 1 m */
	assert_int_equal(ras.n_free, n);
	assert_true(ras.n_dropped >= 9 && ras.n_dropped <= 11); /* the metre beyond */
	int32_t cx, cy;
	assert_true(raster_cell_of(&ras, edge - 0.05, 0.0, &cx, &cy));
	assert_int_equal(cx, (int32_t)RASTER_DIM - 1);
	assert_int_equal(raster_get(&ras, cx, cy), RASTER_FREE);
	/* the edge cell: its only unknown neighbour beyond the edge does not make it one */
	raster_set(&ras, cx, cy + 1, RASTER_OCCUPIED);
	raster_set(&ras, cx, cy - 1, RASTER_OCCUPIED);
	assert_false(raster_is_frontier(&ras, cx, cy));
	/* its inner neighbour has unknown cells above and below: a frontier */
	assert_true(raster_is_frontier(&ras, cx - 1, cy));
	/* the same along the other three edges (cells in the corners) */
	raster_set(&ras, 0, 0, RASTER_FREE);
	raster_set(&ras, 1, 0, RASTER_OCCUPIED);
	raster_set(&ras, 0, 1, RASTER_OCCUPIED);
	assert_false(raster_is_frontier(&ras, 0, 0));
	/* a view from the edge cell looking out sees no unknown space beyond the edge */
	struct raster_view v;
	raster_view(&ras, raster_cell_centre(&ras, cx, cy), 5.0, 1, 0.0, &v); /* ray at angle 0 */
	assert_int_equal(v.rays, 1);
	assert_int_equal(v.rays_unknown, 0);
	assert_true(v.unknown_m2 == 0.0);
	/* the count saturates instead of wrapping */
	ras.n_dropped = UINT32_MAX;
	raster_set(&ras, -1, 0, RASTER_FREE);
	assert_int_equal(ras.n_dropped, UINT32_MAX);
	/* writing unknown beyond the edge loses nothing */
	raster_init(&ras, 0.1, 0.0, 0.0);
	raster_set(&ras, (int32_t)RASTER_DIM, 0, RASTER_UNKNOWN);
	assert_int_equal(ras.n_dropped, 0);
}

static void test_trace_horizontal(void **state)
{
	(void)state;
	raster_init(&ras, 0.1, 0.0, 0.0);
	/* 0 .. 1.0 m along x: cells MID..MID+10, the last one holds the echo */
	size_t ch = raster_trace(&ras, (struct vec2){0.0, 0.0}, (struct vec2){1.0, 0.0}, true);
	assert_int_equal(ch, 11);
	for (int32_t i = 0; i < 10; i++)
		assert_int_equal(raster_get(&ras, MID + i, MID), RASTER_FREE);
	assert_int_equal(raster_get(&ras, MID + 10, MID), RASTER_OCCUPIED);
	assert_int_equal(raster_get(&ras, MID + 11, MID), RASTER_UNKNOWN);
	assert_int_equal(raster_get(&ras, MID, MID + 1), RASTER_UNKNOWN);
	assert_int_equal(ras.n_free, 10);
	assert_int_equal(ras.n_occ, 1);
	assert_true(fabs(raster_free_area_m2(&ras) - 0.10) < 1e-9);
	assert_int_equal(ras.bb_x0, MID);
	assert_int_equal(ras.bb_x1, MID + 10);
	assert_int_equal(ras.bb_y0, MID);
	assert_int_equal(ras.bb_y1, MID);

	/* occupied is sticky: a longer free beam through it leaves it occupied */
	ch = raster_trace(&ras, (struct vec2){0.0, 0.0}, (struct vec2){2.0, 0.0}, false);
	assert_int_equal(ch, 10); /* MID+11 .. MID+20 */
	assert_int_equal(raster_get(&ras, MID + 10, MID), RASTER_OCCUPIED);
	assert_int_equal(raster_get(&ras, MID + 20, MID), RASTER_FREE);
	assert_int_equal(ras.n_free, 20);
	/* every free cell of a one-cell-wide strip is a frontier */
	assert_int_equal(raster_frontiers(&ras, NULL, NULL, 0), 20);
	/* retracing changes nothing */
	assert_int_equal(raster_trace(&ras, (struct vec2){0.0, 0.0}, (struct vec2){1.0, 0.0}, true),
			 0);
}

struct chain {
	int32_t px, py;
	int n, gaps;
};

static int chain_cb(void *ctx, int32_t cx, int32_t cy)
{
	struct chain *c = ctx;
	if (c->n > 0 && abs(cx - c->px) + abs(cy - c->py) != 1)
		c->gaps++;
	c->px = cx;
	c->py = cy;
	c->n++;
	return 0;
}

static void test_walk_connected(void **state)
{
	(void)state;
	raster_init(&ras, 0.1, 0.0, 0.0);
	for (int k = 0; k < 64; k++) {
		double a = k * 0.0981747704, len = 0.37 + 0.13 * k;
		struct vec2 o = {0.013 * k - 0.4, 0.021 * k - 0.6};
		struct vec2 e = {o.x + len * cos(a), o.y + len * sin(a)};
		struct chain c = {0, 0, 0, 0};
		size_t n = raster_walk(&ras, o, e, chain_cb, &c);
		assert_int_equal(c.gaps, 0); /* 4-connected: no diagonal jumps */
		int32_t ox, oy, ex, ey;
		raster_cell_of(&ras, o.x, o.y, &ox, &oy);
		raster_cell_of(&ras, e.x, e.y, &ex, &ey);
		assert_int_equal(c.px, ex); /* ends in the end point's cell */
		assert_int_equal(c.py, ey);
		assert_int_equal((int)n, abs(ex - ox) + abs(ey - oy) + 1);
	}
	/* an end point exactly on a cell border still ends in its own cell */
	struct chain c = {0, 0, 0, 0};
	struct vec2 b = raster_cell_centre(&ras, MID + 3, MID);
	b.x -= 0.05;
	raster_walk(&ras, (struct vec2){0, 0}, b, chain_cb, &c);
	int32_t bx, by;
	raster_cell_of(&ras, b.x, b.y, &bx, &by);
	assert_int_equal(c.px, bx);
	/* leaving the raster is safe and bounded */
	assert_true(raster_trace(&ras, (struct vec2){0, 0}, (struct vec2){500.0, 0.01}, true) > 0);
	assert_int_equal(raster_get(&ras, (int32_t)RASTER_DIM - 1, MID), RASTER_FREE);
}

/* A square room: free interior (2 m x 2 m, cells -10..9), occupied walls around it. */
static void make_room(bool with_door)
{
	raster_init(&ras, 0.1, 0.0, 0.0);
	for (int32_t y = -11; y <= 10; y++)
		for (int32_t x = -11; x <= 10; x++) {
			bool wall = x == -11 || x == 10 || y == -11 || y == 10;
			raster_set(&ras, MID + x, MID + y, wall ? RASTER_OCCUPIED : RASTER_FREE);
		}
	if (with_door) /* a 0.4 m opening in the east wall, free cells beyond it unknown */
		for (int32_t y = -2; y <= 1; y++)
			raster_set(&ras, MID + 10, MID + y, RASTER_FREE);
}

static void test_frontier_room(void **state)
{
	(void)state;
	make_room(false);
	assert_int_equal(ras.n_free, 400);
	assert_int_equal(ras.n_occ, 84);
	assert_int_equal(raster_frontiers(&ras, NULL, NULL, 0), 0);
	make_room(true);
	int32_t fx[8], fy[8];
	size_t n = raster_frontiers(&ras, fx, fy, 8);
	/* the four door cells touch the unknown outside */
	assert_int_equal(n, 4);
	for (size_t i = 0; i < n; i++) {
		assert_int_equal(fx[i], MID + 10);
		assert_true(fy[i] >= MID - 2 && fy[i] <= MID + 1);
		assert_true(raster_is_frontier(&ras, fx[i], fy[i]));
	}
	assert_false(raster_is_frontier(&ras, MID, MID));
	/* truncated output still counts all */
	assert_int_equal(raster_frontiers(&ras, fx, fy, 2), 4);
}

static void test_view(void **state)
{
	(void)state;
	/* all unknown: a disc of radius 2 m, pi r^2 = 12.566 m^2 */
	raster_init(&ras, 0.1, 0.0, 0.0);
	struct raster_view v;
	raster_view(&ras, (struct vec2){0, 0}, 2.0, 360, 0.0, &v);
	assert_true(fabs(v.unknown_m2 - 12.566) < 0.05);
	assert_int_equal(v.rays, 360);
	assert_int_equal(v.rays_unknown, 360);
	assert_int_equal(v.rays_frontier, 0); /* never crosses free -> unknown */

	/* closed room: nothing unknown is visible */
	make_room(false);
	raster_view(&ras, (struct vec2){0, 0}, 4.0, 360, 0.0, &v);
	assert_true(v.unknown_m2 == 0.0);
	assert_int_equal(v.rays_frontier, 0);
	/* with a door: some rays pass through it into the unknown */
	make_room(true);
	raster_view(&ras, (struct vec2){0, 0}, 4.0, 360, 0.0, &v);
	assert_true(v.rays_frontier > 0);
	assert_true(v.rays_frontier < 30); /* 0.4 m at 1 m: ~23 degrees */
	assert_true(v.unknown_m2 > 0.5 && v.unknown_m2 < 4.0);
	/* seen from the far corner the door is at a grazing angle: fewer rays */
	struct raster_view w;
	raster_view(&ras, (struct vec2){-0.9, 0.9}, 4.0, 360, 0.0, &w);
	assert_true(w.rays_frontier < v.rays_frontier);
}

static void test_add_scan(void **state)
{
	(void)state;
	raster_init(&ras, 0.1, 0.0, 0.0);
	struct scan s;
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		s.range_m[i] = 2.0;
		s.status[i] = SCAN_BEAM_OK;
	}
	/* facing +y: a half disc of radius 2 m above the x axis */
	size_t ch = raster_add_scan(&ras, &s, pose_make(0, 0, GEOM_PI / 2), 0.0);
	assert_true(ch > 0);
	double area = raster_free_area_m2(&ras);
	assert_true(area > 0.8 * 0.5 * GEOM_PI * 4.0 && area < 1.1 * 0.5 * GEOM_PI * 4.0);
	assert_int_equal(raster_at(&ras, 0.0, 1.0), RASTER_FREE);
	assert_int_equal(raster_at(&ras, 0.0, 2.0), RASTER_OCCUPIED);
	assert_int_equal(raster_at(&ras, 0.0, -1.0), RASTER_UNKNOWN);
	/* no-echo beams: traced free to noecho_m, or not at all */
	raster_init(&ras, 0.1, 0.0, 0.0);
	for (unsigned i = 0; i < s.n_beams; i++)
		s.status[i] = SCAN_BEAM_NO_ECHO;
	assert_int_equal(raster_add_scan(&ras, &s, pose_make(0, 0, 0), 0.0), 0);
	raster_add_scan(&ras, &s, pose_make(0, 0, 0), 3.0);
	assert_int_equal(raster_at(&ras, 2.9, 0.0), RASTER_FREE);
	assert_int_equal(ras.n_occ, 0);
	/* dazzle tells nothing */
	raster_init(&ras, 0.1, 0.0, 0.0);
	for (unsigned i = 0; i < s.n_beams; i++)
		s.status[i] = SCAN_BEAM_DAZZLE;
	assert_int_equal(raster_add_scan(&ras, &s, pose_make(0, 0, 0), 3.0), 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_init_geometry),
		cmocka_unit_test(test_trace_horizontal),
		cmocka_unit_test(test_walk_connected),
		cmocka_unit_test(test_frontier_room),
		cmocka_unit_test(test_view),
		cmocka_unit_test(test_add_scan),
		cmocka_unit_test(test_extent_capacity),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
