/*
 * The mission's observation graph (issue 14 item 3): one node per observation position,
 * holding that position's partial map m_k in its own frame (the frame of its first scan)
 * and its four scans, so that the global point map and the free-space raster can be
 * rebuilt from the nodes at any set of node poses.
 *
 * Edges (core/graph.h, SE(2)):
 * - the mapper's localization of node k against the global map, as an edge from the older
 *   node whose partial map overlaps k's most at the estimates (anchor() in obsgraph.c:
 *   the map the localization matched), with the scans' covariance plus floors and the
 *   odometry's information added (the estimate is the posterior of both: no separate
 *   odometry edge, whose systematic error would bend the chain, and no sequential match,
 *   which would count the same points twice). Near an old part of the map the anchor is
 *   an old node; when it is far along the graph the localization has closed a loop: that
 *   edge is a robust closure, without the odometry's information. A heading-only
 *   localization is an edge from k - 1 with odometry's translation covariance.
 * - where the localization failed or closed a loop, the chain k - 1 -> k gets odometry
 *   (first scan to first scan; covariance obsg_obs.odo_cov, the mapper's motion model over
 *   every scan's turn and the travel, else (odo_xy_floor + k_xy d)^2 per axis and
 *   (odo_th_floor + k_theta d + k_turn |turn|)^2 in heading) and a sequential match: m_k
 *   against the partial maps of the last OBSG_SEQ_NODES nodes (in k - 1's frame) from the
 *   odometry guess, by ICP guarded against partial overlap (refine() in obsgraph.c), its
 *   covariance plus floors; none when ICP fails.
 * - loop closures: when node k stands within loop_radius_m (2 r_max) of an older node j
 *   that is at least loop_min_hops edges away in the graph (breadth-first, so a closed loop
 *   is not closed again at the next node), k's partial map is matched against the partial
 *   maps of j's neighbourhood (nodes j - 1 .. j + 1 in j's frame): the correlative matcher
 *   (core/corr.h, +-1.5 m, +-45 deg) first, an ambiguous or weak peak rejects the
 *   closure, then refine() from its pose, which must stay close to it, then a consistency
 *   test against the graph (the two nodes' marginal covariances: loop_gate_chi2). The edge
 *   is robust (dynamic covariance scaling), so a wrong closure the rest of the graph
 *   contradicts loses its weight instead of bending the map.
 *
 * After a closure whose scan edge disagrees with the estimates (opt_min_chi2; an odometry
 * edge alone is no reason) the graph is optimized (Levenberg-Marquardt, core/graph.h);
 * when a node moved by more than rebuild_min_move_m the global point map is rebuilt
 * (cleared, every merged or settled node's partial map inserted at its new pose by
 * fuse_insert(), in node order: at unchanged poses this is the map the incremental fusion
 * built) and so is the raster (cleared, those nodes' stored scans traced again from their
 * new sensor poses).
 *
 * Free space: the nodes keep their scans, compactly (one uint16 a beam: range in mm, or a
 * no-echo / skip code; SCAN_MAX_BEAMS beams a scan), not a per-node raster: 3.2 KB a node,
 * and the raster rebuilt from them is exactly what incremental tracing gives. Ranges above
 * 65.533 m are stored as 65.533 m (the raster at r_max <= 65 m is unaffected).
 *
 * Memory (all in struct obsg, no heap): the graph (core/graph.h, 1.29 MB), the point pool
 * (OBSG_POOL_POINTS x 12 B = 3.1 MB: x, y, sigma as float, node frame), the scans
 * (OBSG_MAX_NODES x 4 x SCAN_MAX_BEAMS x 2 B = 1.6 MB), the loop matcher's correlative
 * workspace (2.3 MB) and reference point map (struct pmap, 3.7 MB): about 12 MB at 512
 * nodes (bench_memory prints sizeof(struct obsg)). When the pool or the node table is
 * full the graph stops growing (obsg.full) and the mapper goes on without it.
 */
#ifndef NBV_OBSGRAPH_H
#define NBV_OBSGRAPH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/corr.h"
#include "core/fuse.h"
#include "core/geom.h"
#include "core/graph.h"
#include "core/icp.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/scan.h"

#define OBSG_MAX_NODES   512u           /* observation positions (issue 14: >= 512) */
#define OBSG_SCANS       4u             /* scans per observation (MAPPER_SCANS) */
#define OBSG_POOL_POINTS (1u << 18)     /* partial-map points of all nodes: 512 a node */
#define OBSG_REF_POINTS  ICP_MAX_POINTS /* loop reference: neighbourhood points, cap */
#define OBSG_SEQ_NODES   3u             /* the sequential match's reference: the last three nodes */
/* Beam codes of the stored scans (else the range in mm). */
#define OBSG_BEAM_SKIP   0u     /* dazzle, overflow, error, missing: traced not at all */
#define OBSG_BEAM_NOECHO 65535u /* no echo / beyond r_max: traced free up to noecho */
#define OBSG_RANGE_MAX   65533u /* mm */

struct obsg_params {
	bool enable;            /* "loop": build the graph, close loops (true) */
	double loop_radius_m;   /* closure candidates within this of the node (r_max) */
	uint32_t loop_min_hops; /* ... and at least this many edges away (6) */
	double loop_min_score;  /* correlative score below this: no closure (0.3) */
	double loop_max_fit_m;  /* ICP fit above this: no closure (0.05 m) */
	double loop_agree_m;    /* ICP farther than this from the correlative pose: none (0.15 m) */
	double opt_min_chi2;    /* after a closure, optimize when one of the node's new
				   edges has a chi2 above this at the estimates (9) */
	double loop_gate_chi2;  /* a closure whose difference from the estimates, against the
				   nodes' marginal covariances and its own, is above this is
				   rejected (100: 10 sigma; a drifted open chain passes) */
	double odo_xy_floor_m;  /* odometry covariance: floor (0.02 m) ... */
	double odo_k_xy_mpm;    /* ... plus this per metre (0.01) */
	double odo_th_floor_rad; /* heading floor (0.01 rad) ... */
	double odo_k_th_radpm;   /* ... plus this per metre (0.005; the simulated base drifts 0.002
				    rad/m plus noise) ... */
	double odo_k_turn;       /* ... plus this per radian turned (0.02) */
	double match_xy_floor_m; /* added to localization / closure sigmas (0.01 m) */
	double match_th_floor_rad; /* (0.005 rad) */
	double rebuild_min_move_m; /* rebuild the maps when a node moved more (0.005 m) */
	uint32_t inject_wrong_at;  /* fault test: at this node (> 0) add a wrong closure to node
				      0 (1 m, 10 deg off), 0: off */
	struct corr_params corr;   /* the closure search (0.05 m cells, +-1.5 m, +-45 deg) */
	struct icp_params icp;     /* the closure refinement (the mapper's ICP) */
	struct graph_params graph; /* the optimizer's defaults */
};

/* Defaults for range cap r_max_m (loop radius) and ICP parameters icp (copied). */
void obsg_params_default(struct obsg_params *p, double r_max_m, const struct icp_params *icp);

/* One observation as the mapper hands it over after fusing it. */
struct obsg_obs {
	const struct pmap *partial;      /* m_k, node frame */
	const double *sigma;             /* sigma of each of its points as fused (partial->n) */
	const struct scan *const *scans; /* the four scans */
	const struct pose2 *rel;         /* their sensor poses in the node frame */
	struct pose2 odom;               /* odometry pose of the first scan */
	struct pose2 pose;               /* world pose estimate of the node (localized) */
	bool loc_ok;                     /* the localization against the map was used */
	bool loc_rot_only;               /* ... and gave the heading only */
	double cov_xx, cov_yy, cov_tt;   /* its covariance diagonal */
	bool fused; /* the mapper merged m_k into the global map (else it waits, unmerged, until
		       a loop closure settles the node: obsg_rebuild()) */
	/* covariance of the odometry from the previous node's first scan to this one's, in
	 * the previous node's frame (the base's motion model over every leg and turn driven
	 * between them); all zero: the graph's own odo_* model on the net motion */
	double odo_cov[3][3];
};

/* The maps the graph rebuilds and the mapper's tools to do it with. */
struct obsg_maps {
	struct pmap *global;
	struct raster *ras;
	const struct fuse_params *fprm;
	struct fuse_workspace *fusews;
	struct icp_workspace *icpws;
	double noecho_m; /* raster_add_scan()'s noecho_m */
};

/* Why a closure candidate was rejected (logged: values stable). */
enum obsg_reject {
	OBSG_REJ_NONE = 0,
	OBSG_REJ_CORR = 1,         /* the correlative search failed */
	OBSG_REJ_AMBIGUOUS = 2,    /* its peak is ambiguous */
	OBSG_REJ_SCORE = 3,        /* its score is below loop_min_score */
	OBSG_REJ_ICP = 4,          /* ICP failed from its pose */
	OBSG_REJ_FIT = 5,          /* ICP's fit is above loop_max_fit_m */
	OBSG_REJ_DISAGREE = 6,     /* ICP left the correlative pose */
	OBSG_REJ_INCONSISTENT = 7, /* the graph contradicts it (loop_gate_chi2) */
};

/* What one obsg_add() did (the run log records it). */
struct obsg_step {
	bool added;            /* the node was added (false: graph off or full) */
	uint32_t node;         /* its index */
	bool loop_tried;       /* a closure candidate was matched */
	bool loop_ambiguous;   /* ... and the correlative peak was ambiguous */
	bool loop_added;       /* a closure edge was added */
	uint32_t anchor;       /* the node the localization edge starts from */
	bool loc_closed;       /* ... far along the graph: the localization closed a loop */
	bool seq_ok;           /* the sequential match gave an edge */
	uint8_t loop_why;      /* why a tried closure was not added: enum obsg_reject */
	double loop_score;     /* the correlative score of the tried closure */
	struct pose2 loop_z;   /* the closure's measurement (k in loop_to's frame) */
	uint32_t loop_to;      /* the old node of the closure */
	bool optimized;        /* the graph was optimized */
	bool rebuilt;          /* the maps were rebuilt */
	double max_move_m;     /* the optimization's largest node move */
	unsigned downweighted; /* closure edges the robust kernel weighs below 0.5 */
	unsigned iterations;   /* LM iterations */
	struct pose2 pose;     /* the node's pose after the step (world) */
};

struct obsg_node {
	uint32_t first, n;            /* its points: pool[first .. first + n) */
	bool fused;                   /* merged into the map when added (obsg_obs.fused) */
	struct pose2 odom;            /* odometry pose of its first scan */
	struct pose2 rel[OBSG_SCANS]; /* sensor poses of its scans, node frame */
	uint16_t n_beams[OBSG_SCANS]; /* geometry of each scan */
	double start_rad[OBSG_SCANS], step_rad[OBSG_SCANS];
};

struct obsg_point {
	float x, y, sigma;
};

struct obsg {
	struct obsg_params prm;
	struct vec2 centre; /* the raster's centre (raster_init) */
	bool full;          /* node table or pool full: the graph stopped growing */
	uint32_t n_nodes, n_points;
	uint32_t loops, loops_tried, loops_ambiguous, rebuilds, optimizations;
	struct obsg_node node[OBSG_MAX_NODES];
	uint16_t beams[OBSG_MAX_NODES][OBSG_SCANS][SCAN_MAX_BEAMS];
	struct obsg_point pool[OBSG_POOL_POINTS];
	struct graph g;
	/* workspaces */
	struct corr_workspace cws;
	struct pmap ref;
	struct vec2 rbuf[OBSG_REF_POINTS], dbuf[OBSG_REF_POINTS];
	double sbuf[OBSG_REF_POINTS];
	struct scan scan; /* a stored scan decoded */
	uint32_t hop[OBSG_MAX_NODES], queue[OBSG_MAX_NODES];
};

/* Empty graph; centre is the raster's centre (the start position). NBV_OK / NBV_EINVAL. */
int obsg_init(struct obsg *g, const struct obsg_params *p, struct vec2 centre);

/*
 * Add the observation just fused into mp->global (node k = g->n_nodes): its edges, a loop
 * closure if one is found, the optimization and the rebuild of the maps when the closure
 * moved nodes. out->pose is the node's pose afterwards (the caller's estimate). Returns
 * NBV_OK (out->added false when the graph is off or full), NBV_EINVAL.
 */
int obsg_add(struct obsg *g, const struct obsg_obs *o, const struct obsg_maps *mp,
	     struct obsg_step *out);

/*
 * Add a loop-closure edge from node i to node j with measurement z (j in i's frame) and
 * sigmas (m, rad), robust, then optimize and rebuild as obsg_add() does. For tests and
 * fault injection. NBV_OK, NBV_EINVAL, NBV_EFULL.
 */
int obsg_close(struct obsg *g, uint32_t i, uint32_t j, struct pose2 z, double sigma_xy_m,
	       double sigma_th_rad, const struct obsg_maps *mp, struct obsg_step *out);

/* Rebuild the global point map and the raster from the nodes at their graph poses. Returns
 * NBV_OK or NBV_EFULL (the map filled up: what fit is in). */
int obsg_rebuild(struct obsg *g, const struct obsg_maps *mp);

#endif
