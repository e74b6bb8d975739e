#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include <cmocka.h>

#include "core/icp.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/rng.h"
#include "core/scan.h"
#include "tests/support/synth.h"

#define SIGMA_M 0.01
#define R_MAX_M 8.0
/* Recovery bounds (worst of TRIALS) for sigma 1 cm, 181 beams, displacements up to
 * 0.5 m / 20 deg from the identity guess; point-to-point is the less accurate metric. */
#define TRIALS       12
#define MAX_ERR_PL_M 0.015
#define MAX_ERR_PL_D 0.4
#define MAX_ERR_PP_M 0.03
#define MAX_ERR_PP_D 0.8

static struct synth_world world;
static struct scan sa, sb;
static struct icp_scan_workspace sws;
static struct icp_workspace mws;
static struct pmap map;
static struct vec2 pts[4 * SCAN_MAX_BEAMS];

static int setup(void **state)
{
	(void)state;
	icp_workspace_init(&mws);
	return 0;
}

enum path { PATH_SCAN, PATH_MAP };

static void scan_into_map(const struct scan *s, const struct pose2 *frame)
{
	size_t n = scan_to_points(s, frame, pts, SCAN_MAX_BEAMS, NULL);
	for (size_t i = 0; i < n; i++)
		assert_true(pmap_add(&map, pts[i].x, pts[i].y, SIGMA_M) >= 0);
}

/* Align scan b to scan a by the chosen path; returns the call's return code. */
static int align(enum path path, enum icp_metric metric, struct pose2 guess, struct icp_result *res)
{
	struct icp_params p;
	icp_params_default(&p, R_MAX_M, SIGMA_M);
	p.metric = metric;
	if (path == PATH_SCAN)
		return icp_match_scans(&sa, &sb, guess, &p, &sws, res);
	pmap_init(&map, 0.0);
	scan_into_map(&sa, NULL);
	size_t n = scan_to_points(&sb, NULL, pts, SCAN_MAX_BEAMS, NULL);
	return icp_align(&map, pts, n, guess, &p, &mws, res);
}

/* Random sensor poses in the room's free middle, displaced by up to 0.5 m / 20 deg. */
static void recover_geo(void (*make_world)(struct synth_world *), enum path path,
			enum icp_metric metric, uint64_t seed, unsigned fov_deg, double res_deg)
{
	struct rng r;
	rng_seed(&r, seed);
	make_world(&world);
	assert_int_equal(scan_init_lms(&sa, fov_deg, res_deg, R_MAX_M), NBV_OK);
	assert_int_equal(scan_init_lms(&sb, fov_deg, res_deg, R_MAX_M), NBV_OK);
	double worst_t = 0, worst_r = 0;
	for (int k = 0; k < TRIALS; k++) {
		struct pose2 a = {rng_range(&r, -1.0, 1.0), rng_range(&r, -1.0, 1.0),
				  rng_range(&r, -GEOM_PI, GEOM_PI)};
		double ang = rng_range(&r, 0, 2 * GEOM_PI), len = rng_range(&r, 0.1, 0.5);
		struct pose2 d = {len * cos(ang), len * sin(ang),
				  geom_deg2rad(rng_range(&r, -20.0, 20.0))};
		struct pose2 b = pose_compose(a, d);
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, b, SIGMA_M, &r, &sb);
		struct icp_result res;
		int rc = align(path, metric, pose_identity(), &res);
		assert_int_equal(rc, NBV_OK);
		assert_true(res.valid);
		assert_int_equal(res.reason, NBV_OK);
		assert_true(res.pairs >= 100);
		double et = hypot(res.t.x - d.x, res.t.y - d.y);
		double er = geom_rad2deg(fabs(geom_angle_diff(res.t.theta, d.theta)));
		worst_t = et > worst_t ? et : worst_t;
		worst_r = er > worst_r ? er : worst_r;
		/* residual near the noise: a wrong local minimum would be far above it */
		if (getenv("NBV_VERBOSE"))
			printf("   k %d et %.4f er %.3f res %.4f it %u pairs %u info %.4f\n", k, et,
			       er, res.residual_m, res.iterations, res.pairs, res.info_min);
		assert_true(res.residual_m < (metric == ICP_POINT_TO_LINE ? 2.0 : 5.0) * SIGMA_M);
	}
	if (getenv("NBV_VERBOSE"))
		printf("   worst %.4f m %.3f deg\n", worst_t, worst_r);
	bool pl = metric == ICP_POINT_TO_LINE;
	assert_true(worst_t < (pl ? MAX_ERR_PL_M : MAX_ERR_PP_M));
	assert_true(worst_r < (pl ? MAX_ERR_PL_D : MAX_ERR_PP_D));
}

static void recover(void (*make_world)(struct synth_world *), enum path path,
		    enum icp_metric metric, uint64_t seed)
{
	recover_geo(make_world, path, metric, seed, 180, 1.0);
}

static void test_room_scan_pl(void **s)
{
	(void)s;
	recover(synth_world_room, PATH_SCAN, ICP_POINT_TO_LINE, 11);
}
static void test_room_scan_pp(void **s)
{
	(void)s;
	recover(synth_world_room, PATH_SCAN, ICP_POINT_TO_POINT, 12);
}
static void test_room_map_pl(void **s)
{
	(void)s;
	recover(synth_world_room, PATH_MAP, ICP_POINT_TO_LINE, 13);
}
static void test_room_map_pp(void **s)
{
	(void)s;
	recover(synth_world_room, PATH_MAP, ICP_POINT_TO_POINT, 14);
}
static void test_clutter_scan_pl(void **s)
{
	(void)s;
	recover(synth_world_clutter, PATH_SCAN, ICP_POINT_TO_LINE, 21);
}
static void test_clutter_scan_pp(void **s)
{
	(void)s;
	recover(synth_world_clutter, PATH_SCAN, ICP_POINT_TO_POINT, 22);
}
static void test_clutter_map_pl(void **s)
{
	(void)s;
	recover(synth_world_clutter, PATH_MAP, ICP_POINT_TO_LINE, 23);
}
static void test_clutter_map_pp(void **s)
{
	(void)s;
	recover(synth_world_clutter, PATH_MAP, ICP_POINT_TO_POINT, 24);
}
static void test_cave_scan_pl(void **s)
{
	(void)s;
	recover(synth_world_cave, PATH_SCAN, ICP_POINT_TO_LINE, 31);
}
static void test_cave_map_pp(void **s)
{
	(void)s;
	recover(synth_world_cave, PATH_MAP, ICP_POINT_TO_POINT, 32);
}

/* The other LMS geometries: 361 beams over 180 deg, 401 over 100 deg. */
static void test_room_361_401(void **s)
{
	(void)s;
	recover_geo(synth_world_clutter, PATH_SCAN, ICP_POINT_TO_LINE, 41, 180, 0.5);
	recover_geo(synth_world_clutter, PATH_SCAN, ICP_POINT_TO_POINT, 42, 180, 0.5);
	recover_geo(synth_world_clutter, PATH_SCAN, ICP_POINT_TO_LINE, 43, 100, 0.25);
	recover_geo(synth_world_clutter, PATH_MAP, ICP_POINT_TO_LINE, 44, 100, 0.25);
}

/* Reference and data of different geometries (the direction cache keeps two). */
static void test_mixed_geometries(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 61);
	synth_world_clutter(&world);
	static const unsigned fov[3] = {180, 180, 100};
	static const double res_deg[3] = {1.0, 0.5, 0.25};
	icp_scan_workspace_init(&sws);
	for (unsigned k = 0; k < 9; k++) {
		unsigned ga = k % 3, gb = (k / 3) % 3;
		scan_init_lms(&sa, fov[ga], res_deg[ga], R_MAX_M);
		scan_init_lms(&sb, fov[gb], res_deg[gb], R_MAX_M);
		struct pose2 a = {rng_range(&r, -1, 1), rng_range(&r, -1, 1), rng_range(&r, -3, 3)};
		struct pose2 d = {0.1, -0.05, 0.04};
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
		struct icp_result res;
		struct icp_params p;
		icp_params_default(&p, R_MAX_M, SIGMA_M);
		assert_int_equal(icp_match_scans(&sa, &sb, pose_identity(), &p, &sws, &res),
				 NBV_OK);
		assert_true(hypot(res.t.x - d.x, res.t.y - d.y) < MAX_ERR_PL_M);
		assert_true(fabs(geom_angle_diff(res.t.theta, d.theta)) <
			    geom_deg2rad(MAX_ERR_PL_D));
	}
}

/* Both reference types find the exact nearest neighbours, so they agree closely (the
 * normals differ slightly: a beam chain versus a disc of map points). */
static void test_scan_and_map_paths_agree(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 51);
	synth_world_cave(&world);
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	for (int k = 0; k < 6; k++) {
		struct pose2 a = {rng_range(&r, -1, 1), rng_range(&r, -1, 1), rng_range(&r, -3, 3)};
		struct pose2 d = {rng_range(&r, -0.2, 0.2), rng_range(&r, -0.2, 0.2),
				  rng_range(&r, -0.1, 0.1)};
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
		for (int m = 0; m <= 1; m++) {
			struct icp_result r1, r2;
			assert_int_equal(align(PATH_SCAN, (enum icp_metric)m, pose_identity(), &r1),
					 NBV_OK);
			assert_int_equal(align(PATH_MAP, (enum icp_metric)m, pose_identity(), &r2),
					 NBV_OK);
			assert_true(hypot(r1.t.x - r2.t.x, r1.t.y - r2.t.y) < 0.002);
			assert_true(fabs(geom_angle_diff(r1.t.theta, r2.t.theta)) <
				    geom_deg2rad(0.05));
			if (m == ICP_POINT_TO_POINT) {
				/* no normals in the steps: the very same pairs and estimate */
				assert_true(hypot(r1.t.x - r2.t.x, r1.t.y - r2.t.y) < 1e-9);
				assert_int_equal(r1.iterations, r2.iterations);
			}
		}
	}
}

/* A 25 degree heading error puts far points beyond d_max: a start may end in a wrong
 * minimum. It must never be reported valid; the heading restarts recover most. */
static void test_wrong_minimum_and_restarts(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 3);
	synth_world_clutter(&world);
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	struct icp_params p;
	icp_params_default(&p, R_MAX_M, SIGMA_M);
	unsigned ok0 = 0, ok1 = 0, trials = 24, retried = 0;
	for (unsigned k = 0; k < trials; k++) {
		struct pose2 a = {rng_range(&r, -1, 1), rng_range(&r, -1, 1), rng_range(&r, -3, 3)};
		struct pose2 d = {rng_range(&r, -0.2, 0.2), rng_range(&r, -0.2, 0.2),
				  rng_range(&r, -0.1, 0.1)};
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
		struct pose2 g = d;
		g.theta += geom_deg2rad(k % 2 ? 25.0 : -25.0);
		struct icp_result r0, r1;
		p.restarts = 0;
		icp_match_scans(&sa, &sb, g, &p, &sws, &r0);
		assert_int_equal(r0.restarts, 0);
		if (r0.valid) {
			ok0++;
			assert_true(hypot(r0.t.x - d.x, r0.t.y - d.y) < MAX_ERR_PL_M);
		} else {
			assert_true(r0.status == ICP_POOR_FIT || r0.status == ICP_DIVERGED);
		}
		p.restarts = 4;
		icp_match_scans(&sa, &sb, g, &p, &sws, &r1);
		retried += r1.restarts > 0;
		if (r1.valid) {
			ok1++;
			assert_true(hypot(r1.t.x - d.x, r1.t.y - d.y) < MAX_ERR_PL_M);
			assert_true(fabs(geom_angle_diff(r1.t.theta, d.theta)) <
				    geom_deg2rad(MAX_ERR_PL_D));
		}
	}
	assert_true(ok0 < trials); /* the case is hard enough to need them */
	assert_true(retried > 0);
	assert_true(ok1 > ok0);
	assert_true(ok1 >= trials - 2u);
	/* data from another world cannot fit: never valid */
	synth_world_room(&world);
	synth_scan(&world, pose_make(0.5, 0.5, 0.3), SIGMA_M, &r, &sa);
	synth_world_cave(&world);
	synth_scan(&world, pose_make(0.0, 0.0, 1.0), SIGMA_M, &r, &sb);
	struct icp_result res;
	assert_int_equal(icp_match_scans(&sa, &sb, pose_identity(), &p, &sws, &res), NBV_EDEGEN);
	assert_false(res.valid);
}

/* The corridor without end: nothing fixes the position along its axis. */
static void test_corridor_is_degenerate(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 5);
	synth_world_corridor(&world);
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	static const double heading_deg[] = {0.0, 30.0, 90.0, 180.0};
	for (unsigned h = 0; h < 4; h++) {
		struct pose2 a = {0.0, 0.2, geom_deg2rad(heading_deg[h])};
		struct pose2 b = pose_compose(a, pose_make(0.2, 0.05, geom_deg2rad(3.0)));
		synth_scan(&world, a, SIGMA_M, &r, &sa);
		synth_scan(&world, b, SIGMA_M, &r, &sb);
		for (int path = 0; path <= 1; path++) {
			for (int m = 0; m <= 1; m++) {
				struct icp_result res;
				int rc = align((enum path)path, (enum icp_metric)m,
					       pose_make(0.2, 0.0, 0.0), &res);
				if (getenv("NBV_VERBOSE"))
					printf("   h %u path %d m %d rc %d st %d info %.5f it %u\n",
					       h, path, m, rc, res.status, res.info_min,
					       res.iterations);
				assert_int_equal(rc, NBV_EDEGEN);
				assert_false(res.valid);
				assert_int_equal(res.reason, NBV_EDEGEN);
				assert_true(res.status == ICP_DEGENERATE ||
					    res.status == ICP_DIVERGED);
			}
		}
	}
}

/* One straight wall, seen from the front. */
static void test_single_wall_is_degenerate(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 6);
	synth_clear(&world);
	synth_seg(&world, 3.0, -50.0, 3.0, 50.0);
	scan_init_lms(&sa, 180, 0.5, R_MAX_M);
	scan_init_lms(&sb, 180, 0.5, R_MAX_M);
	synth_scan(&world, pose_identity(), SIGMA_M, &r, &sa);
	synth_scan(&world, pose_make(0.1, 0.3, 0.02), SIGMA_M, &r, &sb);
	for (int path = 0; path <= 1; path++) {
		for (int m = 0; m <= 1; m++) {
			struct icp_result res;
			int rc = align((enum path)path, (enum icp_metric)m, pose_identity(), &res);
			assert_int_equal(rc, NBV_EDEGEN);
			assert_false(res.valid);
			assert_int_equal(res.status, ICP_DEGENERATE);
		}
	}
}

/* A corridor with an end wall in view is fine, and its covariance says which axis is
 * the weak one. */
static void test_corridor_with_end_covariance(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 7);
	synth_clear(&world);
	synth_seg(&world, -20, -1, 6, -1);
	synth_seg(&world, -20, 1, 6, 1);
	synth_seg(&world, 6, -1, 6, 1);
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	struct pose2 a = {0.0, 0.1, 0.0}, d = {0.15, -0.05, geom_deg2rad(4.0)};
	synth_scan(&world, a, SIGMA_M, &r, &sa);
	synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
	for (int m = 0; m <= 1; m++) {
		struct icp_result res;
		assert_int_equal(align(PATH_SCAN, (enum icp_metric)m, pose_identity(), &res),
				 NBV_OK);
		assert_true(res.valid);
		if (getenv("NBV_VERBOSE"))
			printf("   m %d t %.4f %.4f %.4f it %u pairs %u cov %.3g %.3g %.3g info "
			       "%.4f\n",
			       m, res.t.x, res.t.y, res.t.theta, res.iterations, res.pairs,
			       res.cov[0][0], res.cov[1][1], res.cov[2][2], res.info_min);
		double bound = m == ICP_POINT_TO_LINE ? MAX_ERR_PL_M : MAX_ERR_PP_M;
		assert_true(hypot(res.t.x - d.x, res.t.y - d.y) < bound);
		for (int i = 0; i < 3; i++) {
			assert_true(res.cov[i][i] > 0.0);
			for (int j = 0; j < 3; j++)
				assert_true(fabs(res.cov[i][j] - res.cov[j][i]) <=
					    1e-9 * (res.cov[i][i] + res.cov[j][j]));
		}
		/* positive definite 2x2 translation block */
		assert_true(res.cov[0][0] * res.cov[1][1] > res.cov[0][1] * res.cov[0][1]);
		/* along the corridor (x) only the end wall constrains */
		assert_true(res.cov[0][0] > 3.0 * res.cov[1][1]);
		assert_true(sqrt(res.cov[1][1]) < 0.01);
	}
}

static void test_empty_and_few(void **s)
{
	(void)s;
	struct icp_params p;
	icp_params_default(&p, R_MAX_M, SIGMA_M);
	struct icp_result res;
	pmap_init(&map, 0.0);
	/* empty reference */
	struct vec2 q[8] = {{1, 0}, {1, 1}, {0, 1}, {2, 2}, {3, 1}, {1, 3}, {2, 0}, {0, 2}};
	res.valid = true;
	assert_int_equal(icp_align(&map, q, 8, pose_identity(), &p, &mws, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_EMPTY);
	/* empty data */
	for (int i = 0; i < 8; i++)
		pmap_add(&map, q[i].x, q[i].y, SIGMA_M);
	res.valid = true;
	assert_int_equal(icp_align(&map, q, 0, pose_identity(), &p, &mws, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_EMPTY);
	/* 8 points < min_pairs */
	res.valid = true;
	assert_int_equal(icp_align(&map, q, 8, pose_identity(), &p, &mws, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_FEW_PAIRS);
	assert_int_equal(res.pairs, 8);
	/* scans: all beams invalid, then only five valid */
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	struct icp_scan_workspace *w = &sws;
	res.valid = true;
	assert_int_equal(icp_match_scans(&sa, &sb, pose_identity(), &p, w, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_EMPTY);
	for (int i = 80; i < 85; i++) {
		sa.status[i] = sb.status[i] = SCAN_BEAM_OK;
		sa.range_m[i] = sb.range_m[i] = 2.0 + 0.01 * i;
	}
	res.valid = true;
	assert_int_equal(icp_match_scans(&sa, &sb, pose_identity(), &p, w, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_FEW_PAIRS);
	/* data entirely out of reach of the reference: no pairs */
	synth_world_room(&world);
	synth_scan(&world, pose_identity(), 0.0, NULL, &sa);
	synth_scan(&world, pose_identity(), 0.0, NULL, &sb);
	res.valid = true;
	assert_int_equal(icp_match_scans(&sa, &sb, pose_make(30.0, 0, 0), &p, w, &res), NBV_EDEGEN);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_FEW_PAIRS);
}

static void test_bad_arguments(void **s)
{
	(void)s;
	struct icp_params p;
	icp_params_default(&p, R_MAX_M, SIGMA_M);
	struct icp_result res;
	struct vec2 q[1] = {{1, 0}};
	pmap_init(&map, 0.0);
	pmap_add(&map, 1, 0, SIGMA_M);
	res.valid = true;
	assert_int_equal(icp_align(NULL, q, 1, pose_identity(), &p, &mws, &res), NBV_EINVAL);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_BAD_ARG);
	assert_int_equal(icp_align(&map, NULL, 1, pose_identity(), &p, &mws, &res), NBV_EINVAL);
	assert_int_equal(icp_align(&map, q, 1, pose_identity(), NULL, &mws, &res), NBV_EINVAL);
	assert_int_equal(icp_align(&map, q, 1, pose_identity(), &p, &mws, NULL), NBV_EINVAL);
	struct icp_params bad = p;
	bad.d_min_m = 2.0 * bad.d_max_m;
	res.valid = true;
	assert_int_equal(icp_align(&map, q, 1, pose_identity(), &bad, &mws, &res), NBV_EINVAL);
	assert_false(res.valid);
	bad = p;
	bad.max_iter = 0;
	assert_int_equal(icp_align(&map, q, 1, pose_identity(), &bad, &mws, &res), NBV_EINVAL);
	bad = p;
	bad.metric = (enum icp_metric)7;
	assert_int_equal(icp_align(&map, q, 1, pose_identity(), &bad, &mws, &res), NBV_EINVAL);
	/* non-finite data or guess */
	struct vec2 qn[1] = {{NAN, 0}};
	assert_int_equal(icp_align(&map, qn, 1, pose_identity(), &p, &mws, &res), NBV_EINVAL);
	assert_int_equal(icp_align(&map, q, 1, pose_make(0, INFINITY, 0), &p, &mws, &res),
			 NBV_EINVAL);
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	assert_int_equal(icp_match_scans(&sa, &sb, pose_make(NAN, 0, 0), &p, &sws, &res),
			 NBV_EINVAL);
	/* too many data points: EFULL, nothing dropped silently */
	res.valid = true;
	assert_int_equal(icp_align(&map, q, ICP_MAX_POINTS + 1u, pose_identity(), &p, &mws, &res),
			 NBV_EFULL);
	assert_false(res.valid);
	assert_int_equal(res.status, ICP_TOO_MANY);
	/* a reference wider than 180 degrees */
	scan_init_lms(&sa, 180, 1.0, R_MAX_M);
	scan_init_lms(&sb, 180, 1.0, R_MAX_M);
	sa.step_rad *= 1.5;
	res.valid = true;
	assert_int_equal(icp_match_scans(&sa, &sb, pose_identity(), &p, &sws, &res), NBV_EINVAL);
	assert_false(res.valid);
}

/* The mission's use: scans 90 degrees apart, the third aligned to the union of the first
 * two (a pmap), starting from a disturbed odometry guess. */
static void test_partial_map_union(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 77);
	synth_world_clutter(&world);
	struct pose2 base = {0.3, -0.2, 0.4};
	scan_init_lms(&sa, 180, 0.5, R_MAX_M);
	scan_init_lms(&sb, 180, 0.5, R_MAX_M);
	pmap_init(&map, 0.0);
	/* scans 1 and 2 at headings 0 and 90 deg, put in the frame of scan 1 exactly */
	synth_scan(&world, base, SIGMA_M, &r, &sa);
	scan_into_map(&sa, NULL);
	struct pose2 rel2 = pose_make(0.01, 0.0, GEOM_PI / 2);
	synth_scan(&world, pose_compose(base, rel2), SIGMA_M, &r, &sa);
	scan_into_map(&sa, &rel2);
	/* scan 3 at 180 deg: half of it overlaps scan 2 */
	struct pose2 rel3 = pose_make(0.02, -0.01, GEOM_PI);
	synth_scan(&world, pose_compose(base, rel3), SIGMA_M, &r, &sb);
	size_t n = scan_to_points(&sb, NULL, pts, SCAN_MAX_BEAMS, NULL);
	struct pose2 guess = pose_make(rel3.x + 0.08, rel3.y - 0.06, rel3.theta + 0.06);
	for (int m = 0; m <= 1; m++) {
		struct icp_params p;
		icp_params_default(&p, R_MAX_M, SIGMA_M);
		p.metric = (enum icp_metric)m;
		struct icp_result res;
		assert_int_equal(icp_align(&map, pts, n, guess, &p, &mws, &res), NBV_OK);
		assert_true(res.valid);
		if (getenv("NBV_VERBOSE"))
			printf("   m %d t %.4f %.4f %.4f it %u pairs %u res %.4f\n", m, res.t.x,
			       res.t.y, res.t.theta, res.iterations, res.pairs, res.residual_m);
		assert_true(res.converged);
		bool pl = m == ICP_POINT_TO_LINE;
		assert_true(hypot(res.t.x - rel3.x, res.t.y - rel3.y) <
			    (pl ? MAX_ERR_PL_M : MAX_ERR_PP_M));
		assert_true(geom_rad2deg(fabs(geom_angle_diff(res.t.theta, rel3.theta))) <
			    (pl ? MAX_ERR_PL_D : MAX_ERR_PP_D));
	}
}

/* The mission's scan 2 against scan 1: a 90 degree turn in place, half the fields of view
 * overlapping, odometry guess off by a few cm and degrees. */
static void test_quarter_turn_scans(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 88);
	for (int w = 0; w < 3; w++) {
		if (w == 0)
			synth_world_room(&world);
		else if (w == 1)
			synth_world_clutter(&world);
		else
			synth_world_cave(&world);
		scan_init_lms(&sa, 180, 0.5, R_MAX_M);
		scan_init_lms(&sb, 180, 0.5, R_MAX_M);
		for (int k = 0; k < 4; k++) {
			struct pose2 a = {rng_range(&r, -1, 1), rng_range(&r, -1, 1),
					  rng_range(&r, -3, 3)};
			struct pose2 d = {rng_range(&r, -0.02, 0.02), rng_range(&r, -0.02, 0.02),
					  (k & 1 ? -1 : 1) * GEOM_PI / 2 +
						  rng_range(&r, -0.02, 0.02)};
			synth_scan(&world, a, SIGMA_M, &r, &sa);
			synth_scan(&world, pose_compose(a, d), SIGMA_M, &r, &sb);
			struct pose2 g = {d.x + 0.05, d.y - 0.04, d.theta + geom_deg2rad(3.0)};
			for (int path = 0; path <= 1; path++) {
				struct icp_result res;
				assert_int_equal(align((enum path)path, ICP_POINT_TO_LINE, g, &res),
						 NBV_OK);
				assert_true(hypot(res.t.x - d.x, res.t.y - d.y) < MAX_ERR_PL_M);
				assert_true(fabs(geom_angle_diff(res.t.theta, d.theta)) <
					    geom_deg2rad(MAX_ERR_PL_D));
			}
		}
	}
}

/*
 * Noise-free scans taken from one position at headings a few mrad off the 90-degree
 * turns (the mission's heading tolerance) sample the same walls at different points.
 * Point-to-line rows do not mind where along a wall a sample lies; point-to-point rows do,
 * and the reference points within the normal disc of a corner used to give them (no line
 * there): the offsets between the samples, up to half a beam spacing and of one sign
 * along the stretch, turned the estimate by 2.1-2.5 mrad from the truth (a corridor's
 * end, r_max 8 m: the office world's heading bias at r_max 8 with all noise off). Now
 * it stays within 0.6 mrad (0.36-0.44) for each of the three sets of headings.
 */
static void test_corner_sampling_bias(void **s)
{
	(void)s;
	/* a 1.5 m corridor, closed at x = 0, and the corner of a side wall at x = 3.5 */
	synth_clear(&world);
	synth_seg(&world, 0.0, 4.25, 20.0, 4.25);
	synth_seg(&world, 0.0, 5.75, 3.5, 5.75);
	synth_seg(&world, 3.5, 5.75, 3.5, 9.0);
	synth_seg(&world, 0.0, 4.25, 0.0, 5.75);
	const double h[4] = {0.0, 1.5754, 3.15087, 4.72619}; /* as a mission turned */
	const double off[3] = {0.0, 0.0046, -0.0031};
	double worst = 0.0;
	for (int o = 0; o < 3; o++) {
		struct pose2 a[4];
		for (int i = 0; i < 4; i++)
			a[i] = pose_make(1.5, 5.0, h[i] + (i > 0 ? off[o] : 0.0));
		pmap_init(&map, 0.0);
		scan_init_lms(&sa, 180, 1.0, R_MAX_M);
		for (int k = 0; k < 3; k++) {
			synth_scan(&world, a[k], 0.0, NULL, &sa);
			if (k < 2) {
				scan_into_map(&sa, &a[k]);
				continue;
			}
			struct icp_params p;
			icp_params_default(&p, R_MAX_M, SIGMA_M);
			p.corner_lines = true;
			size_t n = scan_to_points(&sa, NULL, pts, SCAN_MAX_BEAMS, NULL);
			struct icp_result res;
			assert_int_equal(icp_align(&map, pts, n, a[k], &p, &mws, &res), NBV_OK);
			double e = fabs(geom_angle_diff(res.t.theta, a[k].theta));
			if (getenv("NBV_VERBOSE"))
				printf("   offset %d: %.3f mrad, %.2f mm\n", o, 1e3 * e,
				       1e3 * hypot(res.t.x - a[k].x, res.t.y - a[k].y));
			worst = fmax(worst, e);
			assert_true(hypot(res.t.x - a[k].x, res.t.y - a[k].y) < 0.002);
		}
	}
	assert_true(worst < 0.0006);
}

/* Exact data converges to the exact transform, in few iterations. */
static void test_noise_free_is_exact(void **s)
{
	(void)s;
	synth_world_clutter(&world);
	scan_init_lms(&sa, 180, 0.5, R_MAX_M);
	scan_init_lms(&sb, 180, 0.5, R_MAX_M);
	struct pose2 a = {0.2, 0.1, 0.3}, d = {0.04, -0.03, 0.02};
	synth_scan(&world, a, 0.0, NULL, &sa);
	synth_scan(&world, pose_compose(a, d), 0.0, NULL, &sb);
	struct icp_result res;
	assert_int_equal(align(PATH_SCAN, ICP_POINT_TO_LINE, pose_identity(), &res), NBV_OK);
	assert_true(res.converged);
	assert_true(res.iterations < 30);
	/* residual only from sampling different surface points on the same lines */
	assert_true(hypot(res.t.x - d.x, res.t.y - d.y) < 0.003);
	assert_true(fabs(res.t.theta - d.theta) < geom_deg2rad(0.1));
	/* identical scans: exactly the identity, residual zero. Point-to-point from a guess
	 * closer than a beam spacing (farther, it may lock onto neighbour beams: a true
	 * local minimum of its error), point-to-line from farther. */
	synth_scan(&world, a, 0.0, NULL, &sb);
	assert_int_equal(align(PATH_SCAN, ICP_POINT_TO_LINE, pose_make(0.05, 0.05, 0.05), &res),
			 NBV_OK);
	assert_true(fabs(res.t.x) < 1e-6 && fabs(res.t.y) < 1e-6 && fabs(res.t.theta) < 1e-6);
	assert_true(res.residual_m < 1e-6);
	assert_int_equal(align(PATH_SCAN, ICP_POINT_TO_POINT, pose_make(0.005, 0.005, 0.002), &res),
			 NBV_OK);
	if (getenv("NBV_VERBOSE"))
		printf("   t %.3g %.3g %.3g it %u conv %d res %.3g\n", res.t.x, res.t.y,
		       res.t.theta, res.iterations, res.converged, res.residual_m);
	assert_true(fabs(res.t.x) < 1e-6 && fabs(res.t.y) < 1e-6 && fabs(res.t.theta) < 1e-6);
	assert_true(res.residual_m < 1e-6);
}

/*
 * The scan correspondence search (window of rays around the bearing plus pruned walks,
 * started from any bracket hint) finds the point a search over all reference points finds, on
 * random scans with depth jumps and invalid beams in three geometries, for query points near the
 * scan, anywhere around the sensor (behind it too) and next to it, with small and large rejection
 * distances. Distances are compared to 1e-9 relative: the search computes them along
 * the ray, the brute force from coordinates.
 */
static void test_scan_nearest_exact(void **s)
{
	(void)s;
	static const unsigned fov[3] = {180, 180, 100};
	static const double res[3] = {1.0, 0.5, 0.25};
	static const double dmax[4] = {0.05, 0.2, 0.8, 3.0};
	struct rng r;
	rng_seed(&r, 1818);
	struct icp_params p;
	icp_params_default(&p, R_MAX_M, SIGMA_M);
	unsigned found = 0, queries = 0, window_miss = 0;
	for (int trial = 0; trial < 60; trial++) {
		unsigned g = (unsigned)trial % 3u;
		assert_int_equal(scan_init_lms(&sa, fov[g], res[g], R_MAX_M), NBV_OK);
		assert_int_equal(scan_init_lms(&sb, fov[g], res[g], R_MAX_M), NBV_OK);
		double base = rng_range(&r, 0.5, 7.0);
		for (unsigned i = 0; i < sa.n_beams; i++) {
			if (rng_range(&r, 0, 1) < 0.08)
				base = rng_range(&r, 0.3, 7.9); /* a depth jump */
			base += rng_range(&r, -0.05, 0.05);
			base = base < 0.2 ? 0.2 : base > 7.9 ? 7.9 : base;
			sa.range_m[i] = sb.range_m[i] = base;
			sa.status[i] = rng_range(&r, 0, 1) < 0.1 ? SCAN_BEAM_NO_ECHO : SCAN_BEAM_OK;
			sb.status[i] = SCAN_BEAM_OK;
		}
		if (trial % 7 == 6) /* a reference of 1-3 points: the walk without a window */
			for (unsigned i = 3; i < sa.n_beams; i++)
				sa.status[i] = SCAN_BEAM_NO_ECHO;
		struct icp_result out;
		(void)icp_match_scans(&sa, &sb, pose_identity(), &p, &sws, &out);
		assert_true(sws.n_ref > 0);
		for (int q = 0; q < 300; q++) {
			double px, py;
			int kind = q % 3;
			if (kind == 0) { /* near a reference point */
				unsigned j = rng_below(&r, sws.n_ref);
				px = sws.rx[j] + rng_range(&r, -0.3, 0.3);
				py = sws.ry[j] + rng_range(&r, -0.3, 0.3);
			} else if (kind == 1) { /* anywhere around, behind the sensor too */
				double a = rng_range(&r, -GEOM_PI, GEOM_PI),
				       l = rng_range(&r, 0, 9.0);
				px = l * cos(a);
				py = l * sin(a);
			} else { /* next to the sensor */
				px = rng_range(&r, -0.4, 0.4);
				py = rng_range(&r, -0.4, 0.4);
			}
			double dm = dmax[(unsigned)q % 4u], d2 = -1.0;
			int kb = -1;
			double db = INFINITY;
			for (unsigned j = 0; j < sws.n_ref; j++) {
				double dx = px - sws.rx[j], dy = py - sws.ry[j];
				if (dx * dx + dy * dy < db) {
					db = dx * dx + dy * dy;
					kb = (int)j;
				}
			}
			/* hints: good (next to the nearest), random, past the end */
			unsigned hint = (unsigned)kb + 1u, mode = (unsigned)q / 3u % 3u;
			if (mode == 1)
				hint = rng_below(&r, sws.n_ref + 3u);
			else if (mode == 2)
				hint = sws.n_ref + 7u;
			int k = icp_scan_nearest(&sws, px, py, dm, hint, &d2);
			queries++;
			double tol = 1e-9 * (db > 1e-6 ? db : 1e-6), lim = dm * dm;
			if (db < lim - tol) {
				assert_true(k >= 0);
				double dx = px - sws.rx[k], dy = py - sws.ry[k];
				assert_true(fabs(dx * dx + dy * dy - db) <= tol);
				assert_true(fabs(d2 - db) <= tol);
				window_miss += k != kb; /* only a tie within the tolerance */
				found++;
			} else if (db > lim + tol) {
				assert_int_equal(k, -1);
			}
		}
	}
	assert_true(found > queries / 3u);
	assert_true(window_miss <= queries / 1000u);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_scan_nearest_exact),
		cmocka_unit_test(test_room_scan_pl),
		cmocka_unit_test(test_room_scan_pp),
		cmocka_unit_test(test_room_map_pl),
		cmocka_unit_test(test_room_map_pp),
		cmocka_unit_test(test_clutter_scan_pl),
		cmocka_unit_test(test_clutter_scan_pp),
		cmocka_unit_test(test_clutter_map_pl),
		cmocka_unit_test(test_clutter_map_pp),
		cmocka_unit_test(test_cave_scan_pl),
		cmocka_unit_test(test_cave_map_pp),
		cmocka_unit_test(test_room_361_401),
		cmocka_unit_test(test_mixed_geometries),
		cmocka_unit_test(test_scan_and_map_paths_agree),
		cmocka_unit_test(test_wrong_minimum_and_restarts),
		cmocka_unit_test(test_corridor_is_degenerate),
		cmocka_unit_test(test_single_wall_is_degenerate),
		cmocka_unit_test(test_corridor_with_end_covariance),
		cmocka_unit_test(test_empty_and_few),
		cmocka_unit_test(test_bad_arguments),
		cmocka_unit_test(test_partial_map_union),
		cmocka_unit_test(test_quarter_turn_scans),
		cmocka_unit_test(test_noise_free_is_exact),
		cmocka_unit_test(test_corner_sampling_bias),
	};
	return cmocka_run_group_tests(tests, setup, NULL);
}
