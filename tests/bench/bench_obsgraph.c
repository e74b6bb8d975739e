/*
 * The observation graph's optimization and map rebuild at 300 nodes (issue 14 target:
 * <= 50 ms together): the synthetic ring corridor of tests/support/ring_obs.h walked
 * three times round with nodes every 0.5 m (drifting by 0.001 rad a node), each node's
 * wall samples within 4 m fused into a global map as the mission does, loops closed by
 * the graph itself; then one more closure is added and the optimization and the rebuild
 * (point map and raster: each node's four stored scans of 181 beams traced) are timed.
 * CPU time of the process (the machine is shared), the spread over 5 repetitions.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "core/obsgraph.h"
#include "tests/support/ring_obs.h"

#define N_NODES 300u
#define STEP_M  0.5
#define REPS    5

static struct obsg og;
static struct pmap global, partial;
static struct raster ras;
static struct fuse_params fprm;
static struct fuse_workspace fusews;
static struct icp_workspace icpws;
static struct scan scans[OBSG_SCANS];
static double sig[4 * SCAN_MAX_BEAMS];

static double now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts); /* CPU time: the machine is shared */
	return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

int main(void)
{
	struct icp_params icp;
	struct obsg_params p;
	icp_params_default(&icp, 4.0, 0.01);
	obsg_params_default(&p, 4.0, &icp);
	if (obsg_init(&og, &p, (struct vec2){1.0, 1.0}) != NBV_OK)
		return 1;
	pmap_init(&global, 0.0);
	pmap_init(&partial, 0.0);
	raster_init(&ras, 0.1, 1.0, 1.0);
	fuse_params_default(&fprm, 4.0, 0.01);
	icp_workspace_init(&icpws);
	const struct obsg_maps maps = {&global, &ras, &fprm, &fusews, &icpws, 4.0};
	const struct scan *sp[OBSG_SCANS];
	struct pose2 rel[OBSG_SCANS];
	for (unsigned i = 0; i < OBSG_SCANS; i++) {
		/* 181 beams, 1 degree, the simulated LMS: 3 m echoes (the raster's work) */
		scan_init_lms(&scans[i], 180, 1.0, 8.0);
		for (unsigned b = 0; b < scans[i].n_beams; b++) {
			scans[i].range_m[b] = 3.0;
			scans[i].status[b] = SCAN_BEAM_OK;
		}
		sp[i] = &scans[i];
		rel[i] = (struct pose2){0, 0, 0.5 * GEOM_PI * i};
	}
	struct pose2 est = ring_true_pose(0.0), prev = est;
	double t_add = now_ms();
	for (uint32_t k = 0; k < N_NODES; k++) {
		struct pose2 t = ring_true_pose(STEP_M * k);
		if (k > 0) {
			struct pose2 d = pose_between(prev, t);
			d.theta += 0.001;
			est = pose_compose(est, d);
		}
		prev = t;
		ring_partial(&partial, t, 4.0);
		struct vec2 w[1600];
		for (uint32_t i = 0; i < partial.n; i++) {
			w[i] = pose_apply(est, (struct vec2){partial.pts[i].x, partial.pts[i].y});
			sig[i] = 0.01;
		}
		struct fuse_stats fst;
		(void)fuse_insert(&global, w, sig, partial.n, &fprm, &fusews, &fst);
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
		if (obsg_add(&og, &o, &maps, &st) != NBV_OK)
			return 1;
		est = st.pose;
	}
	t_add = now_ms() - t_add;
	printf("obsgraph: %u nodes, %u edges, %u closures, %u pool points, map %u points, rms "
	       "%.4f m; adding the nodes took %.0f ms in all\n",
	       og.n_nodes, og.g.n_edges, og.loops, og.n_points, global.n, ring_map_rms(&global),
	       t_add);
	double opt[REPS], reb[REPS];
	unsigned its[REPS], cgs[REPS];
	for (int r = 0; r < REPS; r++) {
		/* move every node a little so the optimization has work and moves nodes */
		for (uint32_t k = 1; k < og.n_nodes; k++)
			og.g.node[k].pose.theta += 0.002;
		struct graph_result gr;
		double t0 = now_ms();
		if (graph_optimize(&og.g, &og.prm.graph, &gr) != NBV_OK)
			return 1;
		double t1 = now_ms();
		if (obsg_rebuild(&og, &maps) != NBV_OK)
			return 1;
		double t2 = now_ms();
		opt[r] = t1 - t0;
		its[r] = gr.iterations;
		cgs[r] = gr.cg_total;
		reb[r] = t2 - t1;
	}
	double omin = opt[0], omax = opt[0], rmin = reb[0], rmax = reb[0], tmin = 1e9, tmax = 0;
	for (int r = 0; r < REPS; r++) {
		omin = fmin(omin, opt[r]), omax = fmax(omax, opt[r]);
		rmin = fmin(rmin, reb[r]), rmax = fmax(rmax, reb[r]);
		tmin = fmin(tmin, opt[r] + reb[r]), tmax = fmax(tmax, opt[r] + reb[r]);
	}
	printf("obsgraph at %u nodes: optimize %.1f .. %.1f ms, rebuild (map + raster) %.1f .. "
	       "%.1f ms, together %.1f .. %.1f ms (target <= 50 ms), %d runs\n",
	       og.n_nodes, omin, omax, rmin, rmax, tmin, tmax, REPS);
	printf("map rms after the last rebuild %.4f m; LM iterations / CG iterations per run:",
	       ring_map_rms(&global));
	for (int r = 0; r < REPS; r++)
		printf(" %u / %u", its[r], cgs[r]);
	printf("\n");
	return 0;
}
