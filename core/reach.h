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
 * The planned alternative is the configuration-space planner of core/cspace.h: one
 * flood a step on 0.05 m cells that serves every goal, paths pulled into straight legs,
 * each leg re-checked with reach_segment(). C is then the legs' length.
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

/*
 * True when a map point lies closer than r_m to the segment a-b (radius queries every
 * step_m along it, confirmed with the exact point-to-segment distance). A point already
 * within r_m of a blocks only if the segment gets closer to it.
 */
bool reach_seg_blocked(const struct pmap *map, struct vec2 a, struct vec2 b, double r_m,
		       double step_m);

/* straight legs of a planned path: the taut legs keep the clearance of the cell chain, so a
 * path along a corridor and through two doors takes 10-20 (16 ended missions plan_failed) */
#define REACH_MAX_LEGS 32u

#endif
