/*
 * Pose graph benchmark (issue 14): time of graph_optimize() and graph_marginal() on
 * synthetic graphs of N nodes on a corridor loop (a 2:1 rectangle, 0.5 m between nodes),
 * odometry noise 2 cm / 0.5 deg a step, a loop closure from every node within 2 m of one
 * 20+ nodes back, the estimate starting from the composed odometry. Prints nodes, edges,
 * time (fastest of REPS), LM and CG iterations, the largest error against the truth
 * before and after. Asserts nothing.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "core/graph.h"
#include "core/nbv_err.h"
#include "core/rng.h"

#define REPS 3

static struct graph g;
static struct pose2 truth[GRAPH_MAX_NODES], start[GRAPH_MAX_NODES];

static double now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static void diag(double info[9], double sxy, double sth)
{
	memset(info, 0, 9 * sizeof(double));
	info[0] = info[4] = 1.0 / (sxy * sxy);
	info[8] = 1.0 / (sth * sth);
}

/* Node k on a rectangle of perimeter 0.5 n m, sides 2:1. */
static struct pose2 on_loop(unsigned k, unsigned n)
{
	double per = 0.5 * n, a = per / 3.0, b = per / 6.0, s = 0.5 * k;
	s = fmod(s, per);
	if (s < a)
		return pose_make(s, 0, 0);
	if (s < a + b)
		return pose_make(a, s - a, GEOM_PI / 2);
	if (s < 2 * a + b)
		return pose_make(a - (s - a - b), b, GEOM_PI);
	return pose_make(0, b - (s - 2 * a - b), -GEOM_PI / 2);
}

static void build(unsigned n, unsigned laps)
{
	struct rng r;
	rng_seed(&r, 5);
	double io[9], il[9];
	diag(io, 0.02, geom_deg2rad(0.5));
	diag(il, 0.01, geom_deg2rad(0.3));
	graph_init(&g);
	unsigned total = n * laps;
	struct pose2 est = pose_identity();
	for (unsigned k = 0; k < total && k < GRAPH_MAX_NODES; k++) {
		truth[k] = on_loop(k, n);
		if (k > 0) {
			struct pose2 z = pose_between(truth[k - 1], truth[k]);
			z.x += 0.02 * rng_gauss(&r);
			z.y += 0.02 * rng_gauss(&r);
			z.theta += geom_deg2rad(0.5) * rng_gauss(&r);
			est = pose_compose(est, z);
			graph_add_node(&g, est);
			graph_add_edge(&g, k - 1, k, z, io, GRAPH_EDGE_ODOM, false);
			for (unsigned j = 0; j + 20 < k; j++)
				if (hypot(truth[j].x - truth[k].x, truth[j].y - truth[k].y) < 2.0 &&
				    (k + j) % 3 == 0)
					graph_add_edge(&g, j, k, pose_between(truth[j], truth[k]),
						       il, GRAPH_EDGE_LOOP, true);
		} else {
			graph_add_node(&g, est);
		}
	}
}

static double max_err(void)
{
	double m = 0;
	for (uint32_t k = 0; k < g.n_nodes; k++)
		m = fmax(m, hypot(g.node[k].pose.x - truth[k].x, g.node[k].pose.y - truth[k].y));
	return m;
}

int main(void)
{
	static const unsigned sizes[][2] = {{100, 1}, {300, 1}, {300, 2}, {512, 1}, {1000, 1}};
	struct graph_params p;
	graph_params_default(&p);
	p.cg_tol = 1e-6;
	printf("graph: corridor loop, odometry 2 cm / 0.5 deg a step, closures within 2 m "
	       "(times: ms, fastest of %d)\n",
	       REPS);
	printf("%6s %6s %9s %10s %4s %6s %10s %10s\n", "nodes", "edges", "opt_ms", "marg_ms", "it",
	       "cg", "err_before", "err_after");
	for (size_t s = 0; s < sizeof(sizes) / sizeof(sizes[0]); s++) {
		double best = 1e30, bestm = 1e30, eb = 0, ea = 0;
		struct graph_result res;
		memset(&res, 0, sizeof(res));
		for (int rep = 0; rep < REPS; rep++) {
			build(sizes[s][0], sizes[s][1]);
			for (uint32_t k = 0; k < g.n_nodes; k++)
				start[k] = g.node[k].pose;
			eb = max_err();
			double t0 = now_ms();
			graph_optimize(&g, &p, &res);
			double t1 = now_ms();
			double cov[3][3];
			graph_marginal(&g, g.n_nodes - 1, &p, cov);
			double t2 = now_ms();
			best = fmin(best, t1 - t0);
			bestm = fmin(bestm, t2 - t1);
			ea = max_err();
		}
		printf("%6u %6u %9.1f %10.1f %4u %6u %10.3f %10.3f\n", g.n_nodes, g.n_edges, best,
		       bestm, res.iterations, res.cg_total, eb, ea);
	}
	printf("graph struct: %zu bytes\n", sizeof(struct graph));
	return 0;
}
