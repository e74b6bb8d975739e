/*
 * The simulated differential-drive base (SPEC 4): true kinematics with velocity and
 * acceleration limits, integrated at a fixed step (default 20 ms, the 50 Hz control
 * cycle), and odometry with systematic and random error.
 *
 * Per step the true motion is ds (m) and dth (rad). The odometry sees
 *
 *     ds_o  = ds  (1 + scale_dist) + N(0, sigma_dist_m_per_m^2 |ds|)
 *     dth_o = dth (1 + scale_turn) + bias_turn_rad_per_m ds
 *             + N(0, sigma_turn_rad_per_rad^2 |dth| + sigma_turn_rad_per_m^2 |ds|)
 *
 * so the random error grows with the square root of the distance (and angle) travelled:
 * over L metres the distance error has mean scale_dist L and deviation
 * sigma_dist_m_per_m sqrt(L). The noisy increments are also accumulated as wheel
 * travel (left, right) with the nominal track, so a CiA 402 emulator can report
 * encoder positions from which the driver reconstructs exactly this odometry.
 *
 * Collisions: with a world, a step that would bring the robot's disc (robot_radius_m)
 * closer to an obstacle than it already is, and within the radius, is not taken; the
 * base stops (its speed set to zero; the command stays) and a collision is counted. The
 * wheels do not turn, so odometry stays honest about the blocked motion.
 *
 * Everything is deterministic for a given seed (core/rng.h).
 */
#ifndef NBV_SIM_BASE_MODEL_H
#define NBV_SIM_BASE_MODEL_H

#include <stdbool.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/rng.h"
#include "sim/world.h"

#define SIM_BASE_DT_S 0.02 /* 50 Hz control cycle (SPEC 3.2 SYNC default) */

struct sim_base_params {
	double dt_s;             /* integration step = one odometry sample */
	double v_max_mps;        /* |v| limit */
	double omega_max_radps;  /* |omega| limit */
	double a_max_mps2;       /* |dv/dt| limit */
	double alpha_max_radps2; /* |domega/dt| limit */
	double quick_stop_mps2;  /* deceleration of a quick stop (and its turn analogue) */
	double wheel_radius_m;   /* nominal, for the wheel interface (SPEC 3.2: 0.12) */
	double track_m;          /* nominal wheel separation (SPEC 3.2: 0.60) */
	double robot_radius_m;   /* disc for collision checks (0: no checks) */
	/* odometry error */
	double scale_dist;             /* systematic relative distance error (e.g. 0.01) */
	double scale_turn;             /* systematic relative turn error */
	double bias_turn_rad_per_m;    /* systematic heading drift per metre driven */
	double sigma_dist_m_per_m;     /* random distance error, m per sqrt(m) */
	double sigma_turn_rad_per_rad; /* random turn error, rad per sqrt(rad) turned */
	double sigma_turn_rad_per_m;   /* random turn error, rad per sqrt(m) driven */
};

/*
 * Defaults: dt 0.02 s, v 0.5 m/s, omega 1.0 rad/s, a 0.5 m/s^2, alpha 1.5 rad/s^2,
 * quick stop 2 m/s^2, wheel radius 0.12 m, track 0.60 m, robot radius 0.30 m; odometry
 * error scale 0.5 % (distance and turn), bias 0.002 rad/m, random 0.01 m/sqrt(m), 0.01
 * rad/sqrt(rad), 0.005 rad/sqrt(m): a typical wheeled indoor base.
 */
void sim_base_params_default(struct sim_base_params *p);

/* Parameters with zero odometry error (perfect odometry), otherwise the defaults. */
void sim_base_params_exact(struct sim_base_params *p);

/* NBV_OK or NBV_EINVAL (non-positive step or limits, negative deviations). */
int sim_base_params_check(const struct sim_base_params *p);

struct sim_base_model {
	struct sim_base_params p;
	struct rng rng;
	double t_s;                        /* virtual time of the last step */
	uint64_t steps;                    /* steps taken */
	struct pose2 truth;                /* true pose (world frame) */
	struct pose2 odom;                 /* odometry pose (odometry frame, starts at identity) */
	double v_mps, omega_radps;         /* true current speeds */
	double v_cmd_mps, omega_cmd_radps; /* commanded (already clipped to the limits) */
	double odom_v_mps, odom_omega_radps; /* speeds measured over the last step */
	double wheel_left_m, wheel_right_m;  /* accumulated measured wheel travel */
	double dist_m, turn_rad;             /* true |distance| and |turn| travelled */
	uint32_t collisions;                 /* steps refused because of a collision */
	bool blocked;                        /* the last step was refused */
};

/* Set up at the true pose `start` at time 0 with the odometry at the identity. */
int sim_base_model_init(struct sim_base_model *m, const struct sim_base_params *p, uint64_t seed,
			struct pose2 start);

/* Command (v, omega), clipped to the limits. NBV_OK or NBV_EINVAL (not finite). */
int sim_base_model_command(struct sim_base_model *m, double v_mps, double omega_radps);

/* Command wheel surface speeds (m/s) through the nominal track. As above. */
int sim_base_model_command_wheels(struct sim_base_model *m, double left_mps, double right_mps);

/*
 * Advance one step of p.dt_s. decel_mps2 > 0 overrides the acceleration limit (quick
 * stop); pass 0 for the normal limits. world may be NULL (no collisions).
 */
void sim_base_model_step(struct sim_base_model *m, const struct sim_world *world,
			 double decel_mps2);

/* Put the robot at a true pose (tests); odometry is untouched. */
void sim_base_model_teleport(struct sim_base_model *m, struct pose2 truth);

#endif
