/*
 * The observation graph (core/obsgraph.h) on a synthetic ring corridor
 * (tests/support/ring_obs.h): nodes every 2 m around a 56 m loop, each with the wall
 * samples within 4 m as its partial map, the estimates drifting by a heading error per
 * node as odometry does, fused into a global map as the mapper does. When the robot comes
 * back to the start the loop closes and the rebuilt map lies on the true walls; a wrong
 * closure added afterwards leaves the map where it was; the same input gives the same map.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/obsgraph.h"
#include "tests/support/ring_obs.h"

#define STEP_M   2.0
#define RANGE_M  4.0
#define N_NODES  29 /* 0 .. 28: node 28 stands where node 0 does */
#define BIAS_RAD 0.004

static struct obsg og;
static struct pmap global, partial, copy;
static struct raster ras;
static struct fuse_params fprm;
static struct fuse_workspace fusews;
static struct icp_workspace icpws;
static struct icp_params icp;
static struct scan scans[OBSG_SCANS];
static double sig[4 * SCAN_MAX_BEAMS];

struct run_out {
	double err_at_close_m; /* estimate's error when the first loop closes, before */
	double rms_before_m;   /* map RMS then, before */
	double rms_after_m;
	unsigned loops;
};

static const struct obsg_maps maps = {&global, &ras, &fprm, &fusews, &icpws, 0.0};

static void run_ring(struct run_out *out)
{
	struct obsg_params p;
	icp_params_default(&icp, RANGE_M, 0.01);
	obsg_params_default(&p, RANGE_M, &icp);
	p.loop_radius_m = 3.0;
	/* odometry as good as the drift below (0.004 rad a node) */
	p.odo_k_th_radpm = 0.002;
	p.odo_th_floor_rad = 0.004;
	p.odo_k_xy_mpm = 0.01;
	assert_int_equal(obsg_init(&og, &p, (struct vec2){1.0, 1.0}), NBV_OK);
	pmap_init(&global, 0.0);
	pmap_init(&partial, 0.0);
	raster_init(&ras, 0.1, 1.0, 1.0);
	fuse_params_default(&fprm, RANGE_M, 0.01);
	icp_workspace_init(&icpws);
	const struct scan *sp[OBSG_SCANS];
	struct pose2 rel[OBSG_SCANS];
	for (unsigned i = 0; i < OBSG_SCANS; i++) {
		memset(&scans[i], 0, sizeof scans[i]); /* no beams: the raster stays unknown */
		sp[i] = &scans[i];
		rel[i] = pose_identity();
	}
	struct pose2 est = ring_true_pose(0.0), prev_true = est;
	memset(out, 0, sizeof(*out));
	for (unsigned k = 0; k < N_NODES; k++) {
		struct pose2 t = ring_true_pose(STEP_M * k);
		if (k > 0) {
			struct pose2 d = pose_between(prev_true, t);
			d.theta += BIAS_RAD;
			est = pose_compose(est, d);
		}
		prev_true = t;
		ring_partial(&partial, t, RANGE_M);
		/* the mapper's fusion at the estimate */
		struct vec2 w[1600];
		for (uint32_t i = 0; i < partial.n; i++) {
			w[i] = pose_apply(est, (struct vec2){partial.pts[i].x, partial.pts[i].y});
			sig[i] = 0.01;
		}
		struct fuse_stats fst;
		(void)fuse_insert(&global, w, sig, partial.n, &fprm, &fusews, &fst);
		double err = hypot(est.x - t.x, est.y - t.y), rms = ring_map_rms(&global);
		struct obsg_obs o = {.partial = &partial,
				     .sigma = sig,
				     .scans = sp,
				     .rel = rel,
				     .odom = est,
				     .pose = est,
				     .loc_ok = true,
				     .cov_xx = 1e-4,
				     .cov_yy = 1e-4,
				     .cov_tt = 1e-5,
				     .fused = true};
		struct obsg_step st;
		assert_int_equal(obsg_add(&og, &o, &maps, &st), NBV_OK);
		assert_true(st.added);
		if (st.loop_added && out->loops == 0) {
			/* the first closure: what the drift was when it came */
			out->err_at_close_m = err;
			out->rms_before_m = rms;
			out->loops = 1;
		}
		est = st.pose; /* the estimate follows the graph, as the mapper's does */
	}
	out->rms_after_m = ring_map_rms(&global);
	out->loops = og.loops;
}

static void test_ring_closes(void **state)
{
	(void)state;
	struct run_out r;
	run_ring(&r);
	printf("ring: error at closure %.3f m, map rms %.4f -> %.4f m, %u closures\n",
	       r.err_at_close_m, r.rms_before_m, r.rms_after_m, r.loops);
	assert_true(r.err_at_close_m > 0.5); /* the drift the closure has to undo */
	assert_true(r.rms_before_m > 0.1);
	assert_true(r.loops >= 1);
	assert_true(og.rebuilds >= 1);
	assert_true(r.rms_after_m <= 0.02);
}

/* RMS distance of a's points to their nearest in b (capped at 1 m). */
static double map_diff(const struct pmap *a, const struct pmap *b)
{
	double s = 0.0;
	for (uint32_t i = 0; i < a->n; i++) {
		double d2 = 1.0;
		if (pmap_nearest(b, a->pts[i].x, a->pts[i].y, 1.0, PMAP_NIL, &d2) < 0)
			d2 = 1.0;
		s += d2;
	}
	return a->n ? sqrt(s / a->n) : 1.0;
}

static void copy_map(struct pmap *dst, const struct pmap *src)
{
	pmap_clear(dst);
	for (uint32_t i = 0; i < src->n; i++)
		(void)pmap_add(dst, src->pts[i].x, src->pts[i].y, src->pts[i].sigma);
}

static void test_wrong_closure(void **state)
{
	(void)state;
	struct run_out r;
	run_ring(&r);
	pmap_init(&copy, 0.0);
	copy_map(&copy, &global);
	/* node 14 (the far side) claimed one metre and ten degrees off, as confident as a
	 * real closure */
	struct pose2 z = pose_between(og.g.node[0].pose, og.g.node[14].pose);
	z.x += 1.0;
	z.theta += geom_deg2rad(10.0);
	struct obsg_step st;
	memset(&st, 0, sizeof st);
	assert_int_equal(obsg_close(&og, 0, 14, z, 0.01, 0.005, &maps, &st), NBV_OK);
	double d = map_diff(&global, &copy);
	printf("wrong closure: %s, map moved %.4f m rms, %u closures down-weighted\n",
	       st.loop_why == OBSG_REJ_INCONSISTENT ? "rejected by the graph" : "added", d,
	       st.downweighted);
	/* refused by the consistency test, or added and down-weighted by the kernel */
	assert_true(st.loop_why == OBSG_REJ_INCONSISTENT || st.downweighted >= 1);
	assert_true(d <= 0.01);
	assert_true(ring_map_rms(&global) <= 0.02);
}

static void test_deterministic(void **state)
{
	(void)state;
	struct run_out r1, r2;
	run_ring(&r1);
	pmap_init(&copy, 0.0);
	copy_map(&copy, &global);
	run_ring(&r2);
	assert_int_equal(copy.n, global.n);
	for (uint32_t i = 0; i < global.n; i++) {
		assert_true(copy.pts[i].x == global.pts[i].x);
		assert_true(copy.pts[i].y == global.pts[i].y);
	}
	assert_true(r1.rms_after_m == r2.rms_after_m);
}

static void test_bad_args(void **state)
{
	(void)state;
	struct obsg_params p;
	obsg_params_default(&p, 8.0, NULL);
	p.loop_min_hops = 1;
	assert_int_equal(obsg_init(&og, &p, (struct vec2){0, 0}), NBV_EINVAL);
	obsg_params_default(&p, 8.0, NULL);
	assert_int_equal(obsg_init(&og, &p, (struct vec2){0, 0}), NBV_OK);
	struct obsg_step st;
	assert_int_equal(obsg_add(&og, NULL, &maps, &st), NBV_EINVAL);
	assert_int_equal(obsg_close(&og, 0, 1, pose_identity(), 0.01, 0.01, &maps, &st),
			 NBV_EINVAL); /* no nodes */
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_ring_closes),
		cmocka_unit_test(test_wrong_closure),
		cmocka_unit_test(test_deterministic),
		cmocka_unit_test(test_bad_args),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
