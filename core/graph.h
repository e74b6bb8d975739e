/*
 * SE(2) pose graph (issue 14): one node per observation position, edges carrying a
 * measured relative pose with its information matrix (odometry, localization, loop
 * closures), optimized by sparse Levenberg-Marquardt in the manner of SPA (Konolige et
 * al. 2010) and g2o's 2-D SLAM: the error of edge (i, j) with measurement z is
 *   e = ( R(z)^T (R(i)^T (t_j - t_i) - t_z),  theta_j - theta_i - theta_z ),
 * the normal equations (J^T W J + lambda D) dx = -J^T W e are assembled block-wise (one
 * 3 x 3 block per node and per edge, so memory is linear in nodes and edges, no fill-in)
 * and solved by conjugate gradients, preconditioned by the exact factorization of the
 * block-tridiagonal part (the chain of consecutive nodes; graph.c); the update is
 * additive on (x, y, theta). Node 0 (and any node marked fixed) holds the gauge.
 *
 * Robust kernel: edges added with robust set get dynamic covariance scaling (Agarwal et
 * al., ICRA 2013): at each iteration their information is scaled by s^2 with
 * s = min(1, 2 phi / (phi + chi2)), chi2 = e^T W e, so that a loop closure the rest of the
 * graph contradicts loses its weight instead of bending the map. phi starts large
 * (dcs_phi_start) and shrinks per iteration to its final value (graduated
 * non-convexity): from a drifted start a correct closure has a large chi2 too, and plain DCS would
 * ignore it.
 *
 * Marginal covariance of a node: the 3 x 3 block of the inverse of the final J^T W J
 * (gauge fixed), from three preconditioned CG solves.
 *
 * Memory: all in struct graph, no heap: 488 B a node (pose, normal-equation and
 * preconditioner blocks, eight solver vectors) and 200 B an edge (measurement,
 * information, its off-diagonal block): 1.29 MB at 1024 nodes / 4096 edges (bench_memory
 * prints sizeof).
 */
#ifndef NBV_GRAPH_H
#define NBV_GRAPH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"

/* Nodes: a mission's observation positions (issue 14: >= 512) and the 910 keyframes of the
 * intel log. */
#define GRAPH_MAX_NODES 1024u
/* Edges: odometry + localization per node and a few loop closures each. */
#define GRAPH_MAX_EDGES 4096u
#define GRAPH_DIM       (3u * GRAPH_MAX_NODES)

enum graph_edge_kind {
	GRAPH_EDGE_ODOM = 0,  /* dead-reckoned motion */
	GRAPH_EDGE_MATCH = 1, /* scan matching against the previous nodes */
	GRAPH_EDGE_LOOP = 2,  /* loop closure */
};

struct graph_node {
	struct pose2 pose; /* estimate, world frame */
	bool fixed;        /* held in place (the gauge) */
};

struct graph_edge {
	uint32_t i, j;  /* from, to: z is the pose of j in i's frame */
	struct pose2 z; /* measurement */
	double info[9]; /* information of (x m, y m, theta rad), row-major, SPD */
	bool robust;    /* dynamic covariance scaling applies */
	uint8_t kind;   /* enum graph_edge_kind */
	double scale;   /* last DCS weight s^2 (1 for non-robust edges) */
	double chi2;    /* last e^T W e (unscaled) */
};

struct graph_params {
	unsigned max_iter;    /* LM iterations (20) */
	unsigned cg_iter;     /* CG iterations per solve, cap (3 x nodes is exact; 400) */
	double cg_tol;        /* relative residual of a CG solve (1e-9) */
	double lambda0;       /* initial damping, relative to the diagonal (1e-4) */
	double eps_dx;        /* stop: largest update component below this (1e-6) */
	double dcs_phi;       /* DCS phi (1: Agarwal's value, chi2 units) */
	double dcs_phi_start; /* phi of the first iteration (1e4) ... */
	double dcs_shrink;    /* ... times this per iteration down to dcs_phi (0.3) */
};

/* Outcome of one optimization. */
struct graph_result {
	bool converged; /* the update fell below eps_dx before max_iter */
	unsigned iterations;
	unsigned cg_total; /* CG iterations, all solves */
	double chi2_start; /* robust-weighted sum of chi2 before and after */
	double chi2_end;
	double max_move_m;     /* largest node translation caused by the optimization */
	unsigned downweighted; /* robust edges whose final DCS weight is below 0.5 */
};

struct graph {
	uint32_t n_nodes, n_edges;
	struct graph_node node[GRAPH_MAX_NODES];
	struct graph_edge edge[GRAPH_MAX_EDGES];
	/* solver scratch: normal equations (diagonal blocks, one off-diagonal block per
	 * edge), right-hand side, CG vectors, preconditioner */
	double hd[GRAPH_MAX_NODES][3][3];
	double he[GRAPH_MAX_EDGES][3][3];
	double pre[GRAPH_MAX_NODES][3][3]; /* inverse pivots of the chain preconditioner */
	double sub[GRAPH_MAX_NODES][3][3]; /* its off-diagonal blocks (n, n + 1) */
	double b[GRAPH_DIM], x[GRAPH_DIM], r[GRAPH_DIM], z[GRAPH_DIM], p[GRAPH_DIM], q[GRAPH_DIM];
	double rhs[GRAPH_DIM];
	struct pose2 saved[GRAPH_MAX_NODES]; /* poses before a trial step */
	struct pose2 entry[GRAPH_MAX_NODES]; /* poses on entry to graph_optimize() */
};

void graph_params_default(struct graph_params *p);

/* Empty graph. */
void graph_init(struct graph *g);

/* Add a node at pose; node 0 is fixed. Returns its index (>= 0) or NBV_EFULL. */
int32_t graph_add_node(struct graph *g, struct pose2 pose);

/*
 * Add an edge: the pose of node j in node i's frame measured as z with information info
 * (3 x 3 row-major, symmetric positive definite, units 1/m^2, 1/(m rad), 1/rad^2). Returns the edge
 * index
 * (>= 0), NBV_EINVAL (bad nodes, i == j, non-finite or non-positive information) or
 * NBV_EFULL.
 */
int32_t graph_add_edge(struct graph *g, uint32_t i, uint32_t j, struct pose2 z,
		       const double info[9], enum graph_edge_kind kind, bool robust);

/* e^T W e of edge k at the current poses (unscaled). */
double graph_edge_chi2(const struct graph *g, uint32_t k);

/*
 * Optimize the node poses. Returns NBV_OK (res filled), NBV_EINVAL (bad arguments),
 * NBV_EDEGEN (no node free to move, or the system is singular: a node without a path of
 * edges to a fixed node).
 */
int graph_optimize(struct graph *g, const struct graph_params *p, struct graph_result *res);

/*
 * Marginal covariance of node k (relative to the fixed nodes) at the current poses, the
 * robust weights of the last optimization kept. Returns NBV_OK, NBV_EINVAL, NBV_EDEGEN
 * (singular system; cov is then set to a large diagonal).
 */
int graph_marginal(struct graph *g, uint32_t k, const struct graph_params *p, double cov[3][3]);

#endif
