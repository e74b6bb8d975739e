/*
 * A whole mapping mission on the in-process simulator, for tests and benchmarks: the
 * real mapper (core/mapper.h) against the simulated LMS and base through the driver
 * interfaces, with ground-truth metrics after every step.
 *
 * This is NOT the controller (firmware/ has the real mission loop with its motion
 * control, outputs and safety). The motion here is deliberately plain: rotate in place
 * and drive straight, closed-loop on odometry with a braking-distance speed limit,
 * waiting for rest before every scan. It is enough to move the simulated base the way
 * the mapper planned and so to measure exploration (steps, distance, coverage, map and
 * pose error) per world and strategy.
 */
#ifndef NBV_SIM_MISSION_H
#define NBV_SIM_MISSION_H

#include <stdbool.h>
#include <stdint.h>

#include "core/mapper.h"
#include "sim/sim.h"

#define SIM_MISSION_MAX_STEPS 512u /* bound on observation positions of one run */

struct sim_mission_params {
	uint32_t max_steps;    /* observation positions at most (also bounded by the mapper) */
	double v_mps;          /* cruise speed of straight moves (m/s) */
	double omega_radps;    /* cruise turn rate (rad/s) */
	double move_timeout_s; /* a single rotation or straight move must end within (s) */
	double coverage_mark;  /* fraction whose first crossing is recorded (0.9) */
};

void sim_mission_params_default(struct sim_mission_params *p);

/* Per-step record for callers that want a trace (optional callback). */
struct sim_mission_step {
	uint32_t step;
	const struct mapper_step_result *res;
	double coverage;   /* ground-truth coverage after the step's scans */
	double distance_m; /* true distance travelled so far */
	double pose_err_m; /* |estimate - truth| at the last scan */
};
typedef void (*sim_mission_step_fn)(void *ctx, const struct sim_mission_step *st);

struct sim_mission_result {
	int status;                   /* NBV_OK, or the error that stopped the run */
	enum explore_end end;         /* why the mapper ended (EXPLORE_END_NONE: max_steps) */
	uint32_t steps;               /* observation positions processed */
	double distance_m;            /* true path length */
	double coverage;              /* final ground-truth coverage of the reachable free area */
	double dist_to_mark_m;        /* distance travelled when coverage first reached the mark,
					 or -1 if it never did */
	double est_free_area_m2;      /* the mapper's own known-free area */
	struct sim_map_error map_err; /* final map against the true walls */
	double completeness;          /* fraction of the true (visible) boundary within 5 cm */
	double pose_err_m;            /* final position error of the estimate */
	double pose_err_rad;          /* final heading error */
	double max_pose_err_m;        /* largest position error at any step */
	uint32_t map_points;
	uint32_t collisions;    /* contacts the base model prevented */
	uint32_t blocked_moves; /* moves that timed out (stopped at an obstacle); the mission
				   then observes from where the robot stands */
	uint32_t icp_fallbacks; /* global alignments that fell back to odometry */
	double sim_time_s;      /* virtual mission time */
};

/*
 * Run a mission: m is initialised here (mapper_init with the sim's true start pose, so
 * the map is in the world frame and comparable with the ground truth) with prm. Returns
 * NBV_OK when the mission ended normally (any end reason, result filled), or the
 * first device/mapper error (result filled so far). fn may be NULL.
 */
int sim_mission_run(struct sim *s, struct mapper *m, const struct mapper_params *prm,
		    const struct sim_mission_params *mp, struct sim_mission_result *out,
		    sim_mission_step_fn fn, void *ctx);

#endif
