#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/scan.h"
#include "sim/lms_model.h"
#include "sim/metrics.h"
#include "sim/world.h"

/* A 4 x 4 room with a sealed 1 x 1 closet in a corner (unreachable, its walls unseen). */
static const char room[] = "wall 0 0 4 0\nwall 4 0 4 4\nwall 4 4 0 4\nwall 0 4 0 0\n"
			   "wall 3 3 4 3\nwall 3 3 3 4\n";

static struct sim_world *load(const char *t)
{
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_parse_text(t, strlen(t), "t", &w, &d), NBV_OK);
	return w;
}

static void scan_at(struct sim_coverage *c, const struct sim_world *w, struct pose2 p)
{
	struct sim_lms_params lp;
	sim_lms_params_default(&lp);
	lp.noise_free = true;
	uint16_t codes[SCAN_MAX_BEAMS];
	double tr[SCAN_MAX_BEAMS];
	int n = sim_lms_codes(w, p, &lp, NULL, codes, tr);
	assert_int_equal(n, 181);
	sim_cov_add_rays(c, p, -GEOM_PI / 2.0, geom_deg2rad(1.0), tr, 181, lp.r_max_m);
}

static void test_coverage(void **state)
{
	(void)state;
	struct sim_world *w = load(room);
	struct sim_coverage c;
	assert_int_equal(sim_cov_init(&c, w, pose_make(1.5, 1.5, 0)), NBV_OK);
	/* reachable: the room minus the closet, less the wall cells (0.05 m raster) */
	double area = sim_cov_area_m2(&c);
	assert_true(area > 15.0 - 0.9 && area < 15.0);
	assert_true(sim_cov_fraction(&c) == 0.0);
	/* one scan facing +x from the middle of the free area sees about half the room */
	scan_at(&c, w, pose_make(1.5, 1.5, 0.0));
	double half = sim_cov_fraction(&c);
	assert_true(half > 0.35 && half < 0.65);
	/* the opposite direction completes it (both 180-degree fans from one point) */
	scan_at(&c, w, pose_make(1.5, 1.5, GEOM_PI));
	double full = sim_cov_fraction(&c);
	assert_true(full > 0.97 && full <= 1.0);
	/* repeating a scan adds nothing */
	scan_at(&c, w, pose_make(1.5, 1.5, GEOM_PI));
	assert_true(sim_cov_fraction(&c) == full);
	/* a short range cap limits the footprint to a disc */
	sim_cov_reset(&c);
	double len[181];
	for (int i = 0; i < 181; i++)
		len[i] = INFINITY;
	sim_cov_add_rays(&c, pose_make(1.5, 1.5, 0.0), -GEOM_PI / 2.0, geom_deg2rad(1.0), len, 181,
			 0.5);
	sim_cov_add_rays(&c, pose_make(1.5, 1.5, GEOM_PI), -GEOM_PI / 2.0, geom_deg2rad(1.0), len,
			 181, 0.5);
	double disc = sim_cov_fraction(&c) * area;
	assert_true(fabs(disc - GEOM_PI * 0.25) < 0.12);
	sim_cov_free(&c);
	/* starting inside a wall is degenerate */
	assert_int_equal(sim_cov_init(&c, w, pose_make(0.0, 2.0, 0)), NBV_EDEGEN);
	assert_true(sim_cov_fraction(&c) == 0.0);
	sim_cov_free(&c);
	sim_world_free(w);
}

static void test_map_error(void **state)
{
	(void)state;
	struct sim_world *w = load(room);
	struct sim_map_error e;
	/* points on walls: zero error */
	struct vec2 on[] = {{0.0, 1.0}, {2.0, 4.0}, {3.5, 3.0}, {4.0, 0.5}};
	assert_int_equal(sim_map_error(w, on, 4, &e), NBV_OK);
	assert_int_equal(e.n, 4);
	assert_true(e.mean_m < 1e-12 && e.max_m < 1e-12);
	/* distances 0.1, 0.2, 0.3, 0.4: mean 0.25, rms sqrt(0.075), max 0.4 */
	struct vec2 off[] = {{0.1, 1.0}, {2.0, 3.8}, {1.0, 0.3}, {2.0, 0.4}};
	assert_int_equal(sim_map_error(w, off, 4, &e), NBV_OK);
	assert_true(fabs(e.mean_m - 0.25) < 1e-12);
	assert_true(fabs(e.rms_m - sqrt(0.075)) < 1e-12);
	assert_true(fabs(e.max_m - 0.4) < 1e-12);
	/* a point far outside */
	struct vec2 far[] = {{10.0, 2.0}};
	assert_int_equal(sim_map_error(w, far, 1, &e), NBV_OK);
	assert_true(fabs(e.max_m - 6.0) < 1e-12);
	assert_int_equal(sim_map_error(w, NULL, 0, &e), NBV_OK);
	assert_true(e.n == 0 && e.mean_m == 0.0);
	/* the same through a point map */
	static struct pmap m;
	pmap_init(&m, 0.0);
	for (int k = 0; k < 4; k++)
		pmap_add(&m, off[k].x, off[k].y, 0.01);
	assert_int_equal(sim_map_error_pmap(w, &m, &e), NBV_OK);
	assert_true(fabs(e.mean_m - 0.25) < 1e-12);
	sim_world_free(w);
}

/* Points every 2 cm along the given walls of the 4 x 4 room (not the closet). */
static size_t wall_points(struct vec2 *p, int sides, double offset)
{
	size_t n = 0;
	for (int k = 0; k <= 200; k++) {
		double t = 0.02 * k;
		if (sides > 0)
			p[n++] = (struct vec2){t, offset}; /* south */
		if (sides > 1)
			p[n++] = (struct vec2){offset, t}; /* west */
		if (sides > 2 && t <= 3.0)
			p[n++] = (struct vec2){4.0 - offset, t}; /* east, open part */
		if (sides > 3 && t <= 3.0)
			p[n++] = (struct vec2){t, 4.0 - offset}; /* north, open part */
	}
	return n;
}

static void test_completeness(void **state)
{
	(void)state;
	struct sim_world *w = load(room);
	struct sim_coverage c;
	assert_int_equal(sim_cov_init(&c, w, pose_make(1.5, 1.5, 0)), NBV_OK);
	static struct vec2 p[1000];
	struct sim_completeness r;
	/* nothing mapped */
	assert_int_equal(sim_completeness(w, &c, NULL, 0, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(r.fraction == 0.0);
	/* visible boundary: 4 + 4 + 3 + 3 + the closet's outer faces 1 + 1 = 16 m */
	/* (+ up to 2 raster cells of slop where the closet's walls meet reachable cells) */
	assert_true(r.total_m > 15.95 && r.total_m < 16.3);
	/* all walls the robot can see: complete */
	size_t n = wall_points(p, 4, 0.0);
	p[n++] = (struct vec2){3.5, 3.0};
	for (int k = 0; k <= 50; k++) {
		p[n++] = (struct vec2){3.0 + 0.02 * k, 3.0};
		p[n++] = (struct vec2){3.0, 3.0 + 0.02 * k};
	}
	assert_int_equal(sim_completeness(w, &c, p, n, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(r.fraction > 0.98);
	/* two of the walls (south + west = 8 m of 16 m) */
	n = wall_points(p, 2, 0.03);
	assert_int_equal(sim_completeness(w, &c, p, n, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(fabs(r.fraction - 0.5) < 0.01);
	/* points 10 cm off the walls do not count at 5 cm */
	n = 0;
	for (int k = 0; k <= 130; k++) { /* 10 cm inside, kept clear of the corners */
		double t = 0.2 + 0.02 * k;
		p[n++] = (struct vec2){t, 0.1};
		p[n++] = (struct vec2){0.1, t};
		p[n++] = (struct vec2){3.9, t};
		p[n++] = (struct vec2){t, 3.9};
	}
	assert_int_equal(sim_completeness(w, &c, p, n, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(r.fraction == 0.0);
	/* ... but do at 15 cm */
	assert_int_equal(sim_completeness(w, &c, p, n, 0.15, &r), NBV_OK);
	assert_true(r.fraction > 0.7);
	/* without a coverage every segment counts, the closet's inner faces too: 4+4+4+4+1+1 */
	assert_int_equal(sim_completeness(w, NULL, p, 0, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(fabs(r.total_m - 18.0) < 1e-9);
	/* point map variant */
	static struct pmap m;
	pmap_init(&m, 0.0);
	n = wall_points(p, 2, 0.0);
	for (size_t k = 0; k < n; k++)
		pmap_add(&m, p[k].x, p[k].y, 0.01);
	assert_int_equal(sim_completeness_pmap(w, &c, &m, SIM_COMPLETENESS_TOL_M, &r), NBV_OK);
	assert_true(fabs(r.fraction - 0.5) < 0.01);
	assert_int_equal(sim_completeness(w, &c, p, n, 0.0, &r), NBV_EINVAL);
	sim_cov_free(&c);
	sim_world_free(w);
}

static void test_pose_error(void **state)
{
	(void)state;
	struct sim_pose_error e = sim_pose_error(pose_make(1, 2, 3.1), pose_make(4, 6, -3.1));
	assert_true(fabs(e.dist_m - 5.0) < 1e-12);
	assert_true(fabs(e.dtheta_rad - (2.0 * GEOM_PI - 6.2)) < 1e-12);
	e = sim_pose_error(pose_make(0, 0, 0.2), pose_make(0, 0, 0.2));
	assert_true(e.dist_m == 0.0 && e.dtheta_rad == 0.0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_coverage),
		cmocka_unit_test(test_map_error),
		cmocka_unit_test(test_completeness),
		cmocka_unit_test(test_pose_error),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
