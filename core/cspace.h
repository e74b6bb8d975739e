/*
 * Configuration-space planner (issue 13 item 2): paths that keep their promise.
 *
 * The robot is a disc of radius r plus a margin m. A point of the plan is safe when every
 * map point is at least need = r + m away and no unknown raster cell is nearer than the
 * known-free half-width (SPEC 2.8, core/reach.h). The planner works on a square window of
 * CSPACE_DIM^2 cells of cell_m (default 0.05 m) centred on the robot, once per step:
 *
 * 1. Obstacles: every map point marks the fine cell that holds it; every fine cell whose
 *    centre lies in a raster cell that is not known (free or occupied) is "unknown".
 * 2. Two exact Euclidean distance transforms (Felzenszwalb and Huttenlocher 2012, two
 *    separable passes, O(cells)) give each cell centre its distance to the nearest
 *    point cell and to the nearest unknown cell, over the raster's known box only.
 * 3. One Dijkstra flood from the robot serves every goal of the step (the local
 *    candidates and the far frontiers). A cell is entered when its raster cell is free,
 *    the unknown distance keeps the known-free corridor, and it is clear of map points
 *    by need + s, where s = L^2 / (8 need) (L the diagonal step) is what the straight
 *    step between two clear cell centres can lose at worst: then every 8-connected edge
 *    of the graph is itself clear. Clearance is decided exactly: the point cells put a
 *    map point within h = cell_m / sqrt(2) of its cell centre, so d - h >= need + s is
 *    surely clear, d + h < need + s surely blocked, and only the thin band between
 *    asks the point map (an exact disc query, pmap). Any door wider than
 *    2 * need + cell_m (+ 2 s, 3 mm) leaves a strip of centres that are clear and
 *    connected, so 0.9 m doors pass at r 0.3 + m 0.1 with 0.05 m cells; 0.2 m cells
 *    needed 1.1 m.
 * 4. Cost: each step costs its length times 1 + w exp(-(d - need) / lambda) (mean of its
 *    two cells), d the cell's clearance: like the inflation layer of the ROS costmap and
 *    navfn, the path keeps away from walls where it can, and a door is crossed in its
 *    middle.
 * 5. Legs: the cell chain to a goal is pulled taut into at most REACH_MAX_LEGS straight
 *    legs from the goal end. Each leg is checked exactly against the map points (the
 *    robot's swept disc, reach_segment) and must keep the clearance the chain it
 *    replaces had, up to need + lambda: smoothing never buys length with clearance.
 *    Where lower bounds from the two transforms along a leg (sampled every half cell)
 *    already keep those distances, the exact tests are skipped: they would pass.
 *
 * cspace_check_legs() re-checks a plan (the remaining legs from where the robot stands)
 * against the current maps: the controller calls it after every map update during a
 * move, and a change on the path says so before the robot gets there.
 *
 * Memory: about 26 bytes a cell, 6.5 MB at 512 x 512, inside the struct. Every loop is
 * bounded by the cell count or a named cap.
 */
#ifndef NBV_CSPACE_H
#define NBV_CSPACE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"

#ifndef CSPACE_DIM
#define CSPACE_DIM 512u /* cells a side: 25.6 m at 0.05 m, +-12.8 m around the robot */
#endif
#define CSPACE_CELLS     (CSPACE_DIM * CSPACE_DIM)
#define CSPACE_MAX_CHAIN 8192u /* cells of one goal's chain: 410 m of path at 0.05 m */

/* Tuning of the planner; the robot's size and margins are the reach_params. */
struct cspace_params {
	double cell_m;        /* cell side (m), default 0.05 */
	double clear_weight;  /* w: extra cost per metre at the clearance limit, default 2 */
	double clear_decay_m; /* lambda: the extra cost falls by e every lambda of clearance
				 beyond need (m), default 0.3 (also what taut legs keep) */
	double tight_share;   /* tight cells: a cell clear of the map points by r + tight_share
				 x m but not by r + m may be passed (at CSPACE_TIGHT_PEN extra
				 cost a metre), never stopped in: a goal, a collected goal and
				 cspace_cell_cost() take only full cells. 1 (default): none */
};

void cspace_params_default(struct cspace_params *p);
/* NBV_OK, or NBV_EINVAL when a value is out of range (cell 0.01..1 m, w 0..100,
 * lambda 0.01..10 m, tight_share 0..1). */
int cspace_params_check(const struct cspace_params *p);

#define CSPACE_BUCKETS   256u /* bucket queue ring: > (1 + w) sqrt 2 + 1 steps for w <= 100 */
#define CSPACE_MAX_GOALS 64u  /* goals one flood collects (far frontiers) */
/* Clearance penalties tabled by squared distance (cells^2): 7 decay lengths beyond need at
 * the defaults (0.4 + 7 x 0.3 = 2.5 m, 50 cells), where w exp(-7) < 1e-3 w; beyond: 0. */
#define CSPACE_PEN_TABLE 4096u
/* Extra cost a metre through a tight cell (on top of w): a path spends as little of its
 * length as it can below the full margin, a door's width and no more. */
#define CSPACE_TIGHT_PEN 20.0

/* A goal the flood settled: a cell marked by cspace_mark_goal, in the order of cost. */
struct cspace_goal {
	int32_t cx, cy; /* its cell */
	float cost_m;   /* flood cost (m) */
};

/*
 * The planner's workspace and the last flood's result. Fields are public for tests and
 * the run log; change them only through the functions. The maps and parameters given to
 * cspace_begin() must stay unchanged until the step's last cspace_flood/cspace_path.
 */
struct cspace {
	double cell_m;              /* cell side (m) */
	struct vec2 origin;         /* world position of cell (0,0)'s lower-left corner */
	int32_t start_cx, start_cy; /* the robot's cell (the window's middle) */
	int32_t bx0, by0, bx1, by1; /* box the transforms cover (inclusive), empty: bx0 > bx1 */
	double need_m;              /* r + m of the last flood (m) */
	double tight_need_m;        /* r + tight_share x m (m), need_m when tight cells are off */
	double keep_m;              /* clearance beyond need that legs keep (lambda, m) */
	const struct pmap *map;     /* the maps of this flood (caller-owned) */
	const struct raster *ras;
	struct reach_params rp;
	struct cspace_params cp;
	float obs_d2[CSPACE_CELLS];      /* squared distance to the nearest map point's cell
					    (cells^2), exact below CSPACE_PEN_TABLE, beyond at least
					    that or INFINITY */
	float unk_d2[CSPACE_CELLS];      /* squared distance to the nearest unknown cell (cells^2),
					    exact up to the known-free corridor's test, beyond at
					    least that (unset when free_halfwidth_m is 0) */
	float pen[CSPACE_CELLS];         /* clearance penalty of an entered cell: w exp(..) */
	float pen_tab[CSPACE_PEN_TABLE]; /* the penalty by squared distance (cells^2) */
	uint8_t obs_cls[CSPACE_PEN_TABLE]; /* clearance classes by squared distance (cspace.c) */
	double unk_need2; /* least squared distance to unknown of an entered cell (cells^2) */
	float cost[CSPACE_CELLS];    /* flood cost from the start (m), INFINITY if unreached */
	uint8_t dir[CSPACE_CELLS];   /* step into the cell from its parent (0..7), 255 none */
	uint8_t state[CSPACE_CELLS]; /* low bits: 0 unseen, 1 blocked, 2 open, 3 closed;
					bit 2: a goal cell (cspace_mark_goal); bits
					3-5 internal (clearance, escape, tight) */
	/* bucket queue (Dial): open cells in doubly linked lists by floor(cost / cell_m);
	 * exact because every step costs at least one cell_m */
	int32_t q_next[CSPACE_CELLS], q_prev[CSPACE_CELLS];
	int32_t q_head[CSPACE_BUCKETS];
	uint32_t q_n;                               /* cells queued */
	uint32_t q_cur;                             /* bucket number (not wrapped) being emptied */
	struct cspace_goal goals[CSPACE_MAX_GOALS]; /* settled goal cells, by cost */
	uint32_t n_goals;
	uint32_t n_goal_cells;               /* cells marked as goals */
	double goal_sep_m;                   /* the separation of the last cspace_flood */
	uint32_t chain[CSPACE_MAX_CHAIN];    /* cspace_path: the cell chain goal -> start */
	float chain_clear[CSPACE_MAX_CHAIN]; /* its clearance from the transform (m) */
	float chain_exact[CSPACE_MAX_CHAIN]; /* exact, computed on demand (NaN: not yet) */
	int32_t env_v[CSPACE_DIM];           /* transform scratch: envelope parabolas */
	float env_z[CSPACE_DIM + 1u];        /* and their boundaries */
	float row_f[CSPACE_DIM], row_d[CSPACE_DIM];
	uint32_t expanded;     /* cells settled so far */
	uint32_t exact_checks; /* clearance decided by the point map (the band) */
};

/*
 * Build the configuration space around `start` (transforms, the start queued); nothing is
 * settled yet. NBV_OK, or NBV_EINVAL for bad arguments.
 */
int cspace_begin(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		 const struct reach_params *rp, const struct cspace_params *cp, struct vec2 start);

/*
 * Mark the cells within radius_m of p (every stride-th cell) as goals: when the flood
 * settles one that lies at least sep_m from the goals collected so far, it is collected
 * (cs->goals, by cost).
 */
void cspace_mark_goal(struct cspace *cs, struct vec2 p, double radius_m, int32_t stride);

/*
 * Go on with the flood (Dijkstra, resumable): settle cells in order of cost until the next
 * would cost more than max_cost_m, or want_goals goals are collected (0: no goal limit), or
 * nothing is left. A settled goal cell is collected when it lies at least sep_m from every
 * goal collected before (pass the same sep_m to every call of a step). Returns the number
 * of goals collected in all.
 */
uint32_t cspace_flood(struct cspace *cs, double max_cost_m, uint32_t want_goals, double sep_m);

/*
 * Flood on (as cspace_flood, same goal separation) until the cell holding p is settled or
 * the next cell would cost more than max_cost_m. True when p's cell is settled (reached).
 */
bool cspace_settle(struct cspace *cs, struct vec2 p, double max_cost_m);

/* cspace_begin() then cspace_flood(max_cost_m, 0, 0). */
int cspace_plan(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		const struct reach_params *rp, const struct cspace_params *cp, struct vec2 start,
		double max_cost_m);

/* Cell of a world point in the window; false when outside. */
bool cspace_cell(const struct cspace *cs, struct vec2 p, int32_t *cx, int32_t *cy);
/* Centre of cell (cx, cy). */
struct vec2 cspace_centre(const struct cspace *cs, int32_t cx, int32_t cy);
/* Flood cost of cell (cx, cy) / of the cell holding p (m); INFINITY when unreached or a
 * tight cell (a way through, not a place to stop). */
double cspace_cell_cost(const struct cspace *cs, int32_t cx, int32_t cy);
double cspace_cost(const struct cspace *cs, struct vec2 p);
/* Clearance of the cell holding p from the transform (m, within cell_m / sqrt 2 of the
 * exact distance to the nearest map point) when below sqrt(CSPACE_PEN_TABLE) cells (3.2 m
 * at 0.05 m); beyond, at least that or INFINITY. */
double cspace_clearance(const struct cspace *cs, struct vec2 p);

/*
 * A path from the flood's start to goal (goal's cell reached): at most max_legs
 * (<= REACH_MAX_LEGS) waypoints written to legs, the last one goal itself, each leg
 * checked exactly (see the header comment). Returns the number of waypoints (>= 1) and
 * their total length in *len_m, or -REACH_NO_PATH when the goal is unreached or its
 * chain cannot be pulled into max_legs safe legs.
 */
int cspace_path(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		const struct reach_params *rp, struct vec2 goal, struct vec2 *legs,
		unsigned max_legs, double *len_m);

/*
 * Re-check a plan against the current maps: the legs from `from` (where the robot is)
 * through legs[0..n) with reach_segment(). Returns REACH_OK, or the first failing leg's
 * verdict with its index in *bad_leg (if not NULL).
 */
enum reach_verdict cspace_check_legs(const struct pmap *map, const struct raster *ras,
				     const struct reach_params *rp, struct vec2 from,
				     const struct vec2 *legs, unsigned n, unsigned *bad_leg);

#endif
