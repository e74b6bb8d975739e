/*
 * Reachability (SPEC 2.8): can the robot, a disc of radius robot_radius_m plus a safety
 * margin, get from p to a candidate q without touching the map?
 *
 * The paper's motion model is one rotation in place followed by one straight move.
 * reach_segment() checks that move against both models of the world:
 * - the point map (the collision model): no map point within robot_radius_m +
 *   margin_m of the segment, found with pmap radius queries centred on samples along
 *   the segment and confirmed with the exact point-to-segment distance;
 * - the free-space raster (what is known to be empty): no unknown cell whose centre is
 *   within free_halfwidth_m of the segment, nor on the segment itself; and q's own
 *   cell must be free (a candidate in unknown space is not a place to go).
 *
 * The planned alternative (reach_plan) searches the shortest 8-connected path on a
 * coarse grid over the raster around p (Dijkstra from p once per step, so every
 * candidate gets its distance from one search), then pulls the path taut into a few
 * straight legs, each re-checked with reach_segment(). C is then the legs' length.
 */
#ifndef NBV_REACH_H
#define NBV_REACH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "core/raster.h"

/* Why a candidate was rejected. Values are stable: they appear in run logs. */
enum reach_verdict {
	REACH_OK = 0,
	REACH_TARGET_OUTSIDE = 1, /* outside the raster */
	REACH_TARGET_UNKNOWN = 2, /* the candidate's cell is not known free */
	REACH_TARGET_BLOCKED = 3, /* a map point within robot radius + margin of it */
	REACH_PATH_BLOCKED = 4,   /* a map point within robot radius + margin of the path */
	REACH_PATH_UNKNOWN = 5,   /* the path leaves known free space */
	REACH_NO_PATH = 6,        /* the planner found no path */
};
#define REACH_VERDICTS 7

/* Stable lower-case name of a verdict ("ok", "target_unknown", ...). */
const char *reach_verdict_name(enum reach_verdict v);

struct reach_params {
	double robot_radius_m;   /* robot disc radius (m), default 0.35 */
	double margin_m;         /* safety margin around the disc (m), default 0.10 */
	double free_halfwidth_m; /* half-width of the corridor that must be known free (m),
				    default 0.20 (tuning: the beams' gaps at 4 m are ~7 cm) */
	double sample_step_m;    /* spacing of the radius queries along a segment (m),
				    default 0.25 */
};

void reach_params_default(struct reach_params *p);

/* True when no map point lies within radius_m of p (the disc is clear). */
bool reach_disc_clear(const struct pmap *map, struct vec2 p, double radius_m);

/*
 * Can the robot move straight from a to b? Checks the target cell (free), the swept
 * disc against the map points and the corridor against the raster, in that order, and
 * returns the first failure or REACH_OK. The robot's own position is not checked for
 * clearance (see reach_disc_clear for the turn check): a point already within the
 * clearance of a blocks only a move that gets closer to it, so a robot that drifted
 * near a wall can still back away.
 */
enum reach_verdict reach_segment(const struct pmap *map, const struct raster *ras,
				 const struct reach_params *p, struct vec2 a, struct vec2 b);

/* ---- planned paths (option) -------------------------------------------------------- */

#ifndef REACH_PLAN_DIM
#define REACH_PLAN_DIM 256u /* coarse cells a side: 51.2 m at 0.2 m (far frontiers too) */
#endif
#define REACH_PLAN_CELLS (REACH_PLAN_DIM * REACH_PLAN_DIM)
#define REACH_MAX_LEGS   8u /* straight legs of a planned path (tuning: rooms off corridors) */

/*
 * Workspace of the planner: a grid of REACH_PLAN_DIM^2 coarse cells centred on the
 * start, each cell plan_cell_m wide; traversable cells are known free with the robot
 * disc (radius + margin) clear of map points at the cell centre. dist_m holds the
 * 8-connected path length from the start; the heap is a binary heap of cell indices
 * with a position table (decrease-key), so it never holds more than one entry a cell.
 * Clearance is decided lazily per cell: a chamfer distance transform of the raster's
 * occupied cells says "surely clear" for most of the free space, and only cells near
 * walls take the exact radius query on the point map. This relies on every map point
 * lying in (or next to) an occupied raster cell, which the mapper's raster guarantees
 * (each point comes from a beam whose end cell it marked); each leg of a returned path
 * is checked exactly (reach_segment) in any case.
 */
struct reach_plan {
	double cell_m;      /* coarse cell side (m) */
	struct vec2 origin; /* world position of cell (0,0)'s lower-left corner */
	int32_t start_cx, start_cy;
	float dist_m[REACH_PLAN_CELLS];   /* path length from the start (m), INFINITY if none */
	int32_t parent[REACH_PLAN_CELLS]; /* previous cell on the path, -1 at the start */
	uint8_t state[REACH_PLAN_CELLS];  /* 0 unseen, 1 blocked, 2 open, 3 closed */
	uint32_t heap[REACH_PLAN_CELLS];
	int32_t heap_pos[REACH_PLAN_CELLS];
	uint32_t chain[REACH_PLAN_CELLS]; /* reach_plan_path: the cell chain goal -> start */
	float clear_m[REACH_PLAN_CELLS];  /* chamfer distance to the nearest coarse cell with an
					     occupied raster cell (m): a cheap "surely clear" */
	uint32_t heap_n;
	uint32_t expanded; /* cells settled by the last search */
};

/*
 * Dijkstra from `start` over cells of plan_cell_m (<= 0: twice the raster cell), up to
 * max_dist_m of path length. Returns NBV_OK, or NBV_EINVAL for bad arguments.
 */
int reach_plan_from(struct reach_plan *pl, const struct pmap *map, const struct raster *ras,
		    const struct reach_params *p, struct vec2 start, double plan_cell_m,
		    double max_dist_m);

/* Path length from the last search's start to the coarse cell holding p (m), INFINITY
 * when unreached or outside the window. */
double reach_plan_dist(const struct reach_plan *pl, struct vec2 p);
/* Centre of the coarse cell holding p and its up to 8 neighbours' (for goal search). */
bool reach_plan_cell(const struct reach_plan *pl, struct vec2 p, int32_t *cx, int32_t *cy);
struct vec2 reach_plan_centre(const struct reach_plan *pl, int32_t cx, int32_t cy);
/* Path length of coarse cell (cx, cy), INFINITY when unreached or outside. */
double reach_plan_cell_dist(const struct reach_plan *pl, int32_t cx, int32_t cy);

/*
 * A path from the last search's start to goal: at most REACH_MAX_LEGS waypoints
 * (excluding the start, ending with goal itself) written to legs, each leg checked by
 * reach_segment() (string pulling with O(log n) checks a leg; uses pl->chain).
 * Returns the number of waypoints (>= 1) and the path length in
 * *len_m, or a negative reach_verdict (-REACH_NO_PATH, ...) when there is none.
 */
int reach_plan_path(struct reach_plan *pl, const struct pmap *map, const struct raster *ras,
		    const struct reach_params *p, struct vec2 goal, struct vec2 *legs,
		    double *len_m);

#endif
