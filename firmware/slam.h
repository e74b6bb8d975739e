/*
 * Pose-graph SLAM over a recorded CARMEN log (`nbvmap slam`, issue 14): the mapper's graph
 * (core/graph.h) run on real data, to measure it.
 *
 * Nodes: a new node when the scan's estimated pose is node_dist_m or node_angle_rad away
 * from the current node's; a scan closer than that adds its points to the current node
 * (in the node's frame). Each scan is localized against the local map (the points of the
 * last local_nodes nodes, in the current node's frame) by ICP from the odometry guess;
 * the correction must pass a chi-square test against the combined covariance of the
 * odometry prior and the ICP estimate (gate chi2_gate, 3 dof). A correction that fails,
 * or an invalid ICP result, is retried from the correlative matcher's pose (core/corr.h,
 * unambiguous results only; the normal window, then the wide loop-closure window); when
 * that fails too, the scan follows odometry.
 *
 * Edges: odometry between consecutive nodes (covariance grown per metre and per radian of
 * travel; robust, since raw odometry has gross errors), the localization result (ICP covariance,
 * floored), and loop closures: a new node within loop_radius_m of an older node at least
 * loop_min_sep nodes back is matched (correlative search in a wide window, then ICP) against that
 * node's neighbourhood; an unambiguous, valid, consistent result becomes a robust (DCS) edge. The
 * graph is optimized every optimize_every nodes when closures were added, and at the end.
 *
 * With the log's poses as reference (--truth): absolute trajectory error of the nodes
 * after a rigid alignment (Horn's closed form in 2-D), relative pose error over 1 m and
 * 10 m of (reference) travel, for the graph and for raw odometry.
 */
#ifndef NBV_SLAM_H
#define NBV_SLAM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/corr.h"
#include "core/geom.h"
#include "core/graph.h"
#include "core/icp.h"
#include "core/pmap.h"
#include "core/scan.h"
#include "firmware/match.h"

#define SLAM_NODE_PTS 1024u /* points a node keeps (a few scans of up to 401 beams) */

struct slam_params {
	double max_range_m, r_max_m; /* as match_params */
	double node_dist_m;          /* new node after this much travel (0.5) ... */
	double node_angle_rad;       /* ... or this much turning (15 deg) */
	unsigned local_nodes;        /* nodes of the local map a scan is matched to (10) */
	double odo_xy_per_m;         /* odometry sigma growth: m per m travelled (0.1) */
	double odo_th_per_m;         /* rad per m travelled (0.02) */
	double odo_th_per_rad;       /* rad per rad turned (0.05) */
	double odo_xy_floor_m;       /* sigma floors of one odometry step (0.02 m, 0.01 rad) */
	double odo_th_floor_rad;
	double match_xy_floor_m; /* floors of a match edge's sigma (0.01 m, 0.003 rad) */
	double match_th_floor_rad;
	double chi2_gate;        /* consistency gate, 3 dof (16.27: 99.9 %) */
	double loop_radius_m;    /* loop candidate within this (4 m) ... */
	unsigned loop_min_sep;   /* ... and at least this many nodes back (20) */
	double loop_min_score;   /* correlative score below this is no closure (0.3) */
	double loop_max_fit_m;   /* ICP fit of a closure at most this (0.05) */
	bool loops;              /* loop closures on */
	unsigned optimize_every; /* nodes between optimizations with new closures (25) */
	unsigned limit;          /* stop after this many scans (0: all) */
	struct icp_params icp;
	struct corr_params corr;      /* localization fallback window */
	struct corr_params corr_loop; /* loop closure window */
	struct graph_params graph;
};

struct slam_node {
	struct pose2 odom; /* raw odometry of the laser at the node's first scan */
	struct pose2 ref;  /* the log's pose of that scan */
	double t_s;
	uint32_t pt0, npts; /* its points: pts[pt0 .. pt0 + npts), node frame */
	unsigned scans;
};

struct slam_stats {
	unsigned scans, nodes, edges;
	unsigned icp_ok, corr_ok, odo_only, gate_fail; /* localization outcomes per scan */
	unsigned loops_tried, loops_ambiguous, loops_added, loops_downweighted;
	unsigned odo_downweighted; /* odometry edges the robust kernel set below 0.5 */
	unsigned optimizations;
	double opt_ms_total, opt_ms_max, run_s;
	/* --truth (NAN without a reference) */
	double ate_m, ate_max_m, ate_odo_m;
	double rpe1_m, rpe1_deg, rpe10_m, rpe10_deg, rpe1_odo_m, rpe10_odo_m;
};

/* Everything one run needs (about 30 MB: static, not on a stack). */
struct slam_run {
	struct slam_params p;
	struct graph g;
	struct slam_node node[GRAPH_MAX_NODES];
	struct vec2 pts[GRAPH_MAX_NODES * SLAM_NODE_PTS];
	uint32_t n_pts;
	struct pmap ref;
	struct icp_workspace iws;
	struct corr_workspace cws;
	struct vec2 rbuf[ICP_MAX_POINTS], dbuf[ICP_MAX_POINTS];
	struct scan scan;
	struct match_reader rd;
	struct pmap map; /* the final map, points within 3 cm merged */
	struct slam_stats st;
	char err[256];
};

void slam_params_default(struct slam_params *p);

/*
 * Run the graph over the log at path. Returns NBV_OK, NBV_ENOENT, NBV_EPARSE (run->err
 * says file:line: why) or NBV_EFULL (more nodes than GRAPH_MAX_NODES or edges than
 * GRAPH_MAX_EDGES: the run stops there, optimized, run->err says so).
 */
int slam_log(struct slam_run *run, const char *path);

/* Trajectory errors against the log's poses into run->st (ate_*, rpe_*). */
void slam_truth(struct slam_run *run);

/* Write DIR/map.txt, DIR/map.svg, DIR/traj.txt, DIR/summary.json. NBV_OK or an error. */
int slam_write_outputs(struct slam_run *run, const char *dir, bool truth);

#endif
