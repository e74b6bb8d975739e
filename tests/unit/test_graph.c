#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/graph.h"
#include "core/nbv_err.h"
#include "core/rng.h"

#define LOOP_NODES 60

static struct graph g, g2;
static struct pose2 truth[GRAPH_MAX_NODES];

static void diag_info(double info[9], double sxy_m, double sth_rad)
{
	memset(info, 0, sizeof(double) * 9);
	info[0] = info[4] = 1.0 / (sxy_m * sxy_m);
	info[8] = 1.0 / (sth_rad * sth_rad);
}

/* Truth: LOOP_NODES poses around a 10 x 6 m rectangle-ish loop (a circle of radius 5 m,
 * heading along it). */
static void make_truth(void)
{
	for (int k = 0; k < LOOP_NODES; k++) {
		double a = 2.0 * 3.14159265358979 * k / LOOP_NODES;
		truth[k] = pose_make(5.0 * sin(a), 5.0 - 5.0 * cos(a), a);
	}
}

/*
 * The graph of the loop: odometry edges (truth + noise of sigma odo_m / odo_rad when
 * rng is not NULL), loop closures between nodes 0..4 and the last 5, exact; the
 * estimate starts from the composed odometry (drifted).
 */
static void build_loop(struct graph *gr, struct rng *rng, double odo_m, double odo_rad, bool robust)
{
	double info[9];
	graph_init(gr);
	struct pose2 est = truth[0];
	assert_int_equal(graph_add_node(gr, est), 0);
	diag_info(info, odo_m, odo_rad);
	for (int k = 1; k < LOOP_NODES; k++) {
		struct pose2 z = pose_between(truth[k - 1], truth[k]);
		if (rng) {
			z.x += odo_m * rng_gauss(rng);
			z.y += odo_m * rng_gauss(rng);
			z.theta += odo_rad * rng_gauss(rng);
		}
		est = pose_compose(est, z);
		assert_int_equal(graph_add_node(gr, est), k);
		assert_true(graph_add_edge(gr, (uint32_t)k - 1, (uint32_t)k, z, info,
					   GRAPH_EDGE_ODOM, false) >= 0);
	}
	double li[9];
	diag_info(li, 0.01, 0.005);
	for (int k = 0; k < 5; k++) {
		uint32_t i = (uint32_t)k, j = (uint32_t)(LOOP_NODES - 5 + k);
		assert_true(graph_add_edge(gr, i, j, pose_between(truth[i], truth[j]), li,
					   GRAPH_EDGE_LOOP, robust) >= 0);
	}
}

static double max_err(const struct graph *gr)
{
	double m = 0;
	for (uint32_t k = 0; k < gr->n_nodes; k++)
		m = fmax(m,
			 hypot(gr->node[k].pose.x - truth[k].x, gr->node[k].pose.y - truth[k].y));
	return m;
}

/* Exact measurements, drifted start: the optimum is the truth. */
static void test_converges_to_truth(void **state)
{
	(void)state;
	make_truth();
	struct rng r;
	rng_seed(&r, 1);
	build_loop(&g, NULL, 0.05, 0.02, true);
	/* drift the start: bend every pose */
	for (uint32_t k = 1; k < g.n_nodes; k++) {
		g.node[k].pose.x += 0.01 * k;
		g.node[k].pose.theta += 0.004 * k;
	}
	assert_true(max_err(&g) > 0.5);
	struct graph_params p;
	graph_params_default(&p);
	struct graph_result res;
	assert_int_equal(graph_optimize(&g, &p, &res), NBV_OK);
	if (getenv("NBV_VERBOSE"))
		printf("   it %u cg %u chi2 %.3g -> %.3g err %.2e\n", res.iterations, res.cg_total,
		       res.chi2_start, res.chi2_end, max_err(&g));
	assert_true(res.converged);
	assert_true(max_err(&g) < 1e-4);
	assert_true(res.chi2_end < 1e-6);
	assert_true(res.max_move_m > 0.5);
	assert_int_equal(res.downweighted, 0);
}

/* Noisy odometry: the loop closures pull the drifted end back. */
static void test_noisy_loop(void **state)
{
	(void)state;
	make_truth();
	struct rng r;
	rng_seed(&r, 2);
	build_loop(&g, &r, 0.02, 0.01, true);
	double before = max_err(&g);
	struct graph_params p;
	graph_params_default(&p);
	struct graph_result res;
	assert_int_equal(graph_optimize(&g, &p, &res), NBV_OK);
	double after = max_err(&g);
	/* the least-squares optimum: the same graph with plain (non-robust) closures */
	rng_seed(&r, 2);
	build_loop(&g2, &r, 0.02, 0.01, false);
	assert_int_equal(graph_optimize(&g2, &p, &res), NBV_OK);
	double d = 0;
	for (uint32_t k = 0; k < g.n_nodes; k++)
		d = fmax(d, hypot(g.node[k].pose.x - g2.node[k].pose.x,
				  g.node[k].pose.y - g2.node[k].pose.y));
	if (getenv("NBV_VERBOSE"))
		printf("   noisy: before %.3f after %.3f (vs least squares %.2e) it %u cg %u\n",
		       before, after, d, res.iterations, res.cg_total);
	assert_true(before > 0.3);
	assert_true(after < before / 2.0);
	assert_true(d < 0.005);
}

/*
 * A wrong loop closure (node 30 claimed 1.5 m beside node 0) added as robust: the map
 * stays within 1 cm of the graph without it. The same edge without the kernel bends it
 * (so the test can fail).
 */
static void test_wrong_closure_rejected(void **state)
{
	(void)state;
	make_truth();
	struct rng r;
	struct graph_params p;
	graph_params_default(&p);
	struct graph_result res;
	rng_seed(&r, 3);
	build_loop(&g2, &r, 0.02, 0.01, true);
	assert_int_equal(graph_optimize(&g2, &p, &res), NBV_OK);
	double li[9];
	diag_info(li, 0.01, 0.005);
	for (int robust = 1; robust >= 0; robust--) {
		rng_seed(&r, 3);
		build_loop(&g, &r, 0.02, 0.01, true);
		assert_true(graph_add_edge(&g, 0, 30, pose_make(1.5, 0.0, 0.3), li, GRAPH_EDGE_LOOP,
					   robust) >= 0);
		assert_int_equal(graph_optimize(&g, &p, &res), NBV_OK);
		double d = 0;
		for (uint32_t k = 0; k < g.n_nodes; k++)
			d = fmax(d, hypot(g.node[k].pose.x - g2.node[k].pose.x,
					  g.node[k].pose.y - g2.node[k].pose.y));
		if (getenv("NBV_VERBOSE"))
			printf("   robust %d: max difference %.4f m, downweighted %u\n", robust, d,
			       res.downweighted);
		if (robust) {
			assert_true(d < 0.01);
			assert_int_equal(res.downweighted, 1);
		} else {
			assert_true(d > 0.1);
		}
	}
}

static void test_deterministic(void **state)
{
	(void)state;
	make_truth();
	struct rng r;
	struct graph_params p;
	graph_params_default(&p);
	struct graph_result r1, r2;
	rng_seed(&r, 4);
	build_loop(&g, &r, 0.02, 0.01, true);
	assert_int_equal(graph_optimize(&g, &p, &r1), NBV_OK);
	rng_seed(&r, 4);
	build_loop(&g2, &r, 0.02, 0.01, true);
	assert_int_equal(graph_optimize(&g2, &p, &r2), NBV_OK);
	for (uint32_t k = 0; k < g.n_nodes; k++)
		assert_memory_equal(&g.node[k].pose, &g2.node[k].pose, sizeof(struct pose2));
	assert_memory_equal(&r1, &r2, sizeof(r1));
}

/* A straight chain of odometry edges: the x variance of node k is k sigma^2 (linear). */
static void test_marginal_chain(void **state)
{
	(void)state;
	double info[9];
	diag_info(info, 0.1, 0.01);
	graph_init(&g);
	assert_int_equal(graph_add_node(&g, pose_identity()), 0);
	for (int k = 1; k <= 20; k++) {
		assert_int_equal(graph_add_node(&g, pose_make(k, 0, 0)), k);
		assert_true(graph_add_edge(&g, (uint32_t)k - 1, (uint32_t)k, pose_make(1, 0, 0),
					   info, GRAPH_EDGE_ODOM, false) >= 0);
	}
	struct graph_params p;
	graph_params_default(&p);
	double cov[3][3];
	assert_int_equal(graph_marginal(&g, 0, &p, cov), NBV_OK);
	assert_true(cov[0][0] == 0.0);
	for (uint32_t k = 1; k <= 20; k += 19) {
		assert_int_equal(graph_marginal(&g, k, &p, cov), NBV_OK);
		assert_true(fabs(cov[0][0] - k * 0.01) < 1e-6);
		assert_true(fabs(cov[2][2] - k * 1e-4) < 1e-8);
		/* y: sum of the lateral variances plus the heading lever arms */
		double y = 0;
		for (uint32_t m = 1; m <= k; m++)
			y += 0.01 + (double)((k - m) * (k - m)) * 1e-4;
		assert_true(fabs(cov[1][1] - y) < 1e-6 * y);
	}
	/* a loop closure back to the start shrinks the end's uncertainty */
	double before = cov[1][1];
	assert_true(graph_add_edge(&g, 0, 20, pose_make(20, 0, 0), info, GRAPH_EDGE_LOOP, false) >=
		    0);
	assert_int_equal(graph_marginal(&g, 20, &p, cov), NBV_OK);
	assert_true(cov[1][1] < 0.2 * before);
}

static void test_bad_args(void **state)
{
	(void)state;
	double info[9], bad[9];
	diag_info(info, 0.1, 0.01);
	memcpy(bad, info, sizeof(bad));
	bad[8] = -1.0;
	graph_init(&g);
	struct graph_params p;
	graph_params_default(&p);
	struct graph_result res;
	assert_int_equal(graph_add_node(&g, pose_identity()), 0);
	assert_int_equal(graph_optimize(&g, &p, &res), NBV_EDEGEN);
	assert_int_equal(graph_add_node(&g, pose_make(1, 0, 0)), 1);
	assert_int_equal(graph_add_edge(&g, 0, 0, pose_identity(), info, GRAPH_EDGE_ODOM, false),
			 NBV_EINVAL);
	assert_int_equal(graph_add_edge(&g, 0, 2, pose_identity(), info, GRAPH_EDGE_ODOM, false),
			 NBV_EINVAL);
	assert_int_equal(graph_add_edge(&g, 0, 1, pose_identity(), bad, GRAPH_EDGE_ODOM, false),
			 NBV_EINVAL);
	/* node 1 has no edge: singular */
	assert_int_equal(graph_add_node(&g, pose_make(2, 0, 0)), 2);
	assert_true(graph_add_edge(&g, 0, 1, pose_make(1, 0, 0), info, GRAPH_EDGE_ODOM, false) >=
		    0);
	assert_int_equal(graph_optimize(&g, &p, &res), NBV_EDEGEN);
	p.max_iter = 0;
	assert_int_equal(graph_optimize(&g, &p, &res), NBV_EINVAL);
	/* full */
	graph_init(&g);
	for (uint32_t k = 0; k < GRAPH_MAX_NODES; k++)
		assert_int_equal(graph_add_node(&g, pose_make(k, 0, 0)), (int32_t)k);
	assert_int_equal(graph_add_node(&g, pose_identity()), NBV_EFULL);
	for (uint32_t k = 0; k < GRAPH_MAX_EDGES; k++)
		assert_true(graph_add_edge(&g, k % 100, k % 100 + 1, pose_make(1, 0, 0), info,
					   GRAPH_EDGE_ODOM, false) >= 0);
	assert_int_equal(graph_add_edge(&g, 0, 1, pose_make(1, 0, 0), info, GRAPH_EDGE_ODOM, false),
			 NBV_EFULL);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_converges_to_truth),     cmocka_unit_test(test_noisy_loop),
		cmocka_unit_test(test_wrong_closure_rejected), cmocka_unit_test(test_deterministic),
		cmocka_unit_test(test_marginal_chain),         cmocka_unit_test(test_bad_args),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
