#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "core/corr.h"
#include "core/icp.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "tests/support/synth.h"

#define SIGMA_M   0.01
#define R_MAX_M   8.0
#define TRIALS    16
#define R_SHORT_M 4.0 /* the large-error test: the short range of a mission at r_max 4 */

static struct synth_world world;
static struct scan sa, sb;
static struct corr_workspace cws;
static struct icp_scan_workspace sws;
static struct vec2 ra[SCAN_MAX_BEAMS], rb[SCAN_MAX_BEAMS];

static double err_m(struct pose2 e, struct pose2 t)
{
	return hypot(e.x - t.x, e.y - t.y);
}
static double err_deg(struct pose2 e, struct pose2 t)
{
	return geom_rad2deg(fabs(geom_angle_diff(e.theta, t.theta)));
}

/* ICP alone succeeds when its result is valid and within 5 cm / 1 deg of the truth. */
static bool icp_ok(struct pose2 guess, struct pose2 truth, struct pose2 *out)
{
	struct icp_params ip;
	icp_params_default(&ip, R_SHORT_M, SIGMA_M);
	struct icp_result res;
	icp_match_scans(&sa, &sb, guess, &ip, &sws, &res);
	*out = res.t;
	return res.valid && err_m(res.t, truth) < 0.05 && err_deg(res.t, truth) < 1.0;
}

/* A 16 x 10 m hall with 60 small pillars scattered at random (fixed seed): many nearby
 * look-alike structures, so a large initial error leads ICP's pairing astray. */
static void world_pillars(struct synth_world *w)
{
	struct rng g;
	rng_seed(&g, 99);
	synth_clear(w);
	synth_box(w, -8.0, -5.0, 8.0, 5.0);
	for (int i = 0; i < 60; i++) {
		/* one draw a statement: the order of evaluation of arguments and initializers
		 * is unspecified in C (gcc and clang differ) */
		double x = rng_range(&g, -7.5, 7.5);
		double y = rng_range(&g, -4.5, 4.5);
		double rad = rng_range(&g, 0.05, 0.2);
		double phase = rng_range(&g, 0.0, 1.0);
		if (fabs(x) < 2.5 && fabs(y) < 1.5)
			continue; /* keep the robot's spot free */
		synth_ngon(w, x, y, rad, 4 + (unsigned)(i % 3), phase);
	}
}

/*
 * A 0.4 m / 12 degree error in every direction, in the pillar hall: ICP alone from the
 * identity guess falls into wrong minima in 11 of them (shown here: at least 4), the correlative
 * search followed by ICP recovers every one.
 */
static void test_recovers_large_error(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 7);
	world_pillars(&world);
	assert_int_equal(scan_init_lms(&sa, 180, 1.0, R_SHORT_M), NBV_OK);
	assert_int_equal(scan_init_lms(&sb, 180, 1.0, R_SHORT_M), NBV_OK);
	struct corr_params cp;
	corr_params_default(&cp);
	unsigned icp_fail = 0;
	for (int k = 0; k < TRIALS; k++) {
		struct pose2 a;
		a.x = rng_range(&r, -2.0, 2.0);
		a.y = rng_range(&r, -0.8, 0.8);
		a.theta = rng_range(&r, -GEOM_PI, GEOM_PI);
		double ang = 2.0 * GEOM_PI * (double)k / TRIALS;
		double sgn = (k % 2) ? 1.0 : -1.0;
		struct pose2 d = {0.4 * cos(ang), 0.4 * sin(ang), sgn * geom_deg2rad(12.0)};
		struct pose2 b = pose_compose(a, d);
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, b, SIGMA_M, &r, &sb);
		size_t na = scan_to_points(&sa, NULL, ra, SCAN_MAX_BEAMS, NULL);
		size_t nb = scan_to_points(&sb, NULL, rb, SCAN_MAX_BEAMS, NULL);
		struct pose2 t_icp;
		bool alone = icp_ok(pose_identity(), d, &t_icp);
		icp_fail += !alone;
		assert_int_equal(corr_set_reference(&cws, ra, na, &cp), NBV_OK);
		struct corr_result cr;
		assert_int_equal(corr_match(&cws, rb, nb, pose_identity(), &cp, &cr), NBV_OK);
		struct pose2 t_ref;
		bool refined = icp_ok(cr.t, d, &t_ref);
		if (getenv("NBV_VERBOSE"))
			printf("   k %2d icp %d (%.3f m %.2f deg)  corr %.3f m %.2f deg score %.3f "
			       "second %.3f exp %u  +icp %.4f m %.3f deg\n",
			       k, alone, err_m(t_icp, d), err_deg(t_icp, d), err_m(cr.t, d),
			       err_deg(cr.t, d), cr.score, cr.second, cr.expanded, err_m(t_ref, d),
			       err_deg(t_ref, d));
		assert_true(cr.valid);
		assert_false(cr.ambiguous);
		/* the search lands within a few cells and rotation steps of the truth */
		assert_true(err_m(cr.t, d) < 0.05);
		assert_true(err_deg(cr.t, d) < 1.0);
		assert_true(refined);
	}
	if (getenv("NBV_VERBOSE"))
		printf("   ICP alone failed %u of %d\n", icp_fail, TRIALS);
	assert_true(icp_fail >= 4);
}

/*
 * corr_score_at(): at the search's best pose it gives the search's own score (the same
 * points, the same cells); at the truth about as much; 15 cm off on the pillars, far
 * less (the consistency check of the mapper's localization reads this ratio).
 */
static void test_score_at(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 11);
	world_pillars(&world);
	assert_int_equal(scan_init_lms(&sa, 180, 1.0, R_SHORT_M), NBV_OK);
	assert_int_equal(scan_init_lms(&sb, 180, 1.0, R_SHORT_M), NBV_OK);
	struct pose2 a = pose_make(3.0, 0.5, 0.3), d = pose_make(0.2, -0.1, 0.05);
	synth_scan(&world, a, SIGMA_M, &r, &sa);
	synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
	size_t na = scan_to_points(&sa, NULL, ra, SCAN_MAX_BEAMS, NULL);
	size_t nb = scan_to_points(&sb, NULL, rb, SCAN_MAX_BEAMS, NULL);
	struct corr_params cp;
	corr_params_default(&cp);
	assert_int_equal(corr_set_reference(&cws, ra, na, &cp), NBV_OK);
	struct corr_result cr;
	assert_int_equal(corr_match(&cws, rb, nb, pose_identity(), &cp, &cr), NBV_OK);
	double at_best = corr_score_at(&cws, rb, nb, cr.t, &cp);
	double at_truth = corr_score_at(&cws, rb, nb, d, &cp);
	double off = corr_score_at(&cws, rb, nb, pose_make(d.x + 0.15, d.y, d.theta), &cp);
	if (getenv("NBV_VERBOSE"))
		printf("   score %.3f, at best %.3f, at truth %.3f, 15 cm off %.3f\n", cr.score,
		       at_best, at_truth, off);
	assert_true(fabs(at_best - cr.score) < 1e-12);
	assert_true(at_truth > 0.85 * cr.score); /* (off the lattice: may be above it) */
	assert_true(off < 0.6 * cr.score);
	/* bad arguments */
	assert_true(corr_score_at(NULL, rb, nb, d, &cp) < 0.0);
	assert_true(corr_score_at(&cws, NULL, nb, d, &cp) < 0.0);
	assert_true(corr_score_at(&cws, rb, 0, d, &cp) < 0.0);
	struct corr_params bad = cp;
	bad.res_m = 0.05;
	assert_true(corr_score_at(&cws, rb, nb, d, &bad) < 0.0);
}

/* Two parallel walls with no end in sight: every shift along them scores the same. */
static void test_corridor_ambiguous(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 3);
	synth_world_corridor(&world);
	assert_int_equal(scan_init_lms(&sa, 180, 1.0, R_MAX_M), NBV_OK);
	assert_int_equal(scan_init_lms(&sb, 180, 1.0, R_MAX_M), NBV_OK);
	struct pose2 a = {0.0, 0.1, 0.05};
	struct pose2 d = {0.3, -0.1, geom_deg2rad(4.0)};
	synth_scan(&world, a, SIGMA_M, &r, &sa);
	synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
	size_t na = scan_to_points(&sa, NULL, ra, SCAN_MAX_BEAMS, NULL);
	size_t nb = scan_to_points(&sb, NULL, rb, SCAN_MAX_BEAMS, NULL);
	struct corr_params cp;
	corr_params_default(&cp);
	assert_int_equal(corr_set_reference(&cws, ra, na, &cp), NBV_OK);
	struct corr_result cr;
	assert_int_equal(corr_match(&cws, rb, nb, pose_identity(), &cp, &cr), NBV_OK);
	if (getenv("NBV_VERBOSE"))
		printf("   corridor: score %.3f second %.3f at (%.2f %.2f %.1f) cov xx %.2e yy "
		       "%.2e tt %.2e\n",
		       cr.score, cr.second, cr.t_second.x, cr.t_second.y,
		       geom_rad2deg(cr.t_second.theta), cr.cov[0][0], cr.cov[1][1], cr.cov[2][2]);
	assert_true(cr.valid);
	assert_true(cr.ambiguous);
	assert_true(cr.second >= cp.ambiguous_ratio * cr.score);
	/* the constrained directions are found ... */
	double ca = cos(a.theta), sn = sin(a.theta);
	/* the lateral (world y) offset of the estimate, in a's frame's world direction */
	double lat_e = sn * cr.t.x + ca * cr.t.y, lat_t = sn * d.x + ca * d.y;
	assert_true(fabs(lat_e - lat_t) < 0.05);
	assert_true(err_deg(cr.t, d) < 1.5);
	/* ... and the surface says the along-axis one is not: variance along the walls (the
	 * world x axis in a's frame) far above the variance across */
	double ux = ca, uy = -sn; /* world x in a's frame */
	double v_along =
		ux * ux * cr.cov[0][0] + 2 * ux * uy * cr.cov[0][1] + uy * uy * cr.cov[1][1];
	double v_across =
		uy * uy * cr.cov[0][0] - 2 * ux * uy * cr.cov[0][1] + ux * ux * cr.cov[1][1];
	assert_true(v_along > 10.0 * v_across);
}

/* The same room scan: not ambiguous, peaked covariance. */
static void test_room_unambiguous(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 5);
	synth_world_room(&world);
	assert_int_equal(scan_init_lms(&sa, 180, 0.5, R_MAX_M), NBV_OK);
	assert_int_equal(scan_init_lms(&sb, 180, 0.5, R_MAX_M), NBV_OK);
	struct pose2 a = {0.2, -0.3, 0.7};
	struct pose2 d = {-0.25, 0.2, geom_deg2rad(-9.0)};
	synth_scan(&world, a, SIGMA_M, &r, &sa);
	synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
	size_t na = scan_to_points(&sa, NULL, ra, SCAN_MAX_BEAMS, NULL);
	size_t nb = scan_to_points(&sb, NULL, rb, SCAN_MAX_BEAMS, NULL);
	struct corr_params cp;
	corr_params_default(&cp);
	assert_int_equal(corr_set_reference(&cws, ra, na, &cp), NBV_OK);
	struct corr_result cr;
	assert_int_equal(corr_match(&cws, rb, nb, pose_identity(), &cp, &cr), NBV_OK);
	assert_true(cr.valid);
	assert_false(cr.ambiguous);
	assert_true(cr.second < cr.score);
	assert_true(err_m(cr.t, d) < 0.05);
	assert_true(cr.cov[0][0] < 0.02 * 0.02 && cr.cov[1][1] < 0.02 * 0.02);
	assert_true(cr.points <= cp.max_points);
	/* determinism: the same call gives the same answer */
	struct corr_result c2;
	assert_int_equal(corr_match(&cws, rb, nb, pose_identity(), &cp, &c2), NBV_OK);
	assert_memory_equal(&cr.t, &c2.t, sizeof(cr.t));
	assert_true(cr.score == c2.score && cr.expanded == c2.expanded);
}

static void test_bad_args(void **state)
{
	(void)state;
	struct corr_params cp;
	corr_params_default(&cp);
	struct corr_result cr;
	struct vec2 one = {1.0, 0.0};
	assert_int_equal(corr_set_reference(&cws, &one, 0, &cp), NBV_EDEGEN);
	/* no reference set after a failed call */
	assert_int_equal(corr_match(&cws, &one, 1, pose_identity(), &cp, &cr), NBV_EINVAL);
	assert_false(cr.valid);
	struct corr_params bad = cp;
	bad.res_m = 0.0;
	assert_int_equal(corr_set_reference(&cws, &one, 1, &bad), NBV_EINVAL);
	bad = cp;
	bad.kernel_sigma_m = 10.0; /* kernel wider than CORR_MAX_KERNEL cells */
	assert_int_equal(corr_set_reference(&cws, &one, 1, &bad), NBV_EINVAL);
	assert_int_equal(corr_set_reference(&cws, &one, 1, &cp), NBV_OK);
	bad = cp;
	bad.res_m = 0.05; /* not the grid's resolution */
	assert_int_equal(corr_match(&cws, &one, 1, pose_identity(), &bad, &cr), NBV_EINVAL);
	assert_int_equal(corr_match(&cws, &one, 0, pose_identity(), &cp, &cr), NBV_EDEGEN);
	/* a data point far from the reference finds nothing */
	struct vec2 far = {50.0, 50.0};
	assert_int_equal(corr_match(&cws, &far, 1, pose_identity(), &cp, &cr), NBV_EDEGEN);
	assert_false(cr.valid);
	/* the single point is found again from a shifted guess (on its cell: score ~1) */
	assert_int_equal(corr_match(&cws, &one, 1, pose_make(0.2, -0.1, 0.0), &cp, &cr), NBV_OK);
	assert_true(cr.valid);
	assert_true(cr.score > 0.8);
	struct vec2 q = pose_apply(cr.t, one);
	assert_true(hypot(q.x - 1.0, q.y) < 0.04);
}

/* A reference wider than the grid is clipped, and says so. */
static void test_clipped(void **state)
{
	(void)state;
	static struct vec2 ref[400];
	for (unsigned i = 0; i < 400; i++)
		ref[i] = (struct vec2){-50.0 + 0.25 * (double)i, (i % 2) ? 1.0 : -1.0};
	struct corr_params cp;
	corr_params_default(&cp);
	assert_int_equal(corr_set_reference(&cws, ref, 400, &cp), NBV_OK);
	assert_true(cws.clipped);
	assert_true(cws.w <= CORR_GRID_DIM && cws.h <= CORR_GRID_DIM);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_recovers_large_error),
		cmocka_unit_test(test_corridor_ambiguous),
		cmocka_unit_test(test_room_unambiguous),
		cmocka_unit_test(test_bad_args),
		cmocka_unit_test(test_clipped),
		cmocka_unit_test(test_score_at),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
