/*
 * Motion control on odometry (SPEC 2.10): rotate in place, drive straight, reach a point
 * by the paper's motion model (one rotation, one straight move) and follow planned legs.
 *
 * Every function is a closed loop on the base interface (drivers/base.h): one
 * base_read_odom() per control cycle (its t_s is the clock), one base_set_velocity()
 * after it. Commands respect the speed and acceleration limits: the speed profile is
 * trapezoidal (accelerate at the limit, cruise, brake so that the remaining distance is
 * covered at the braking limit: v <= sqrt(2 a d)), with a proportional tail so that the
 * robot settles on the goal instead of chattering around it. A move ends when the error
 * is inside the tolerance and the robot has come to rest (odometry speeds below
 * MOTION_REST_*), so scans are never taken while moving.
 *
 * Safety: on any error (odometry missing past odom_timeout_ms, a base error, the move
 * timeout, an external stop request) the base is quick-stopped before returning. Targets
 * are in the odometry frame; converting from the map frame is the caller's business.
 */
#ifndef NBV_MOTION_H
#define NBV_MOTION_H

#include <signal.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "drivers/base.h"

#define MOTION_REST_MPS    0.005 /* "at rest": |v| below this (m/s) ... */
#define MOTION_REST_RADPS  0.01  /* ... and |omega| below this (rad/s) */
#define MOTION_KP_LIN      2.0   /* tuning: proportional tail of the speed profile, 1/s */
#define MOTION_KP_ANG      3.0   /* tuning: same for rotations, 1/s */
#define MOTION_K_HEADING   2.0   /* tuning: heading hold while driving, (rad/s)/rad */
#define MOTION_K_LATERAL   4.0   /* tuning: lateral correction, (rad/s)/m: damping 0.7 at 0.5 m/s */
#define MOTION_MAX_RATE_HZ 1000u /* fastest control cycle assumed for the cycle cap */
#define MOTION_MAX_LEGS    256u  /* longest planned path accepted by motion_follow */
#define MOTION_STALL_MPS   0.05  /* stall check: commanded above this (m/s) ... */
#define MOTION_STALL_RADPS 0.1   /* ... or this (rad/s), measured below a fifth of it */

struct motion_limits {
	double v_max_mps;        /* forward speed limit (m/s) */
	double omega_max_radps;  /* turn rate limit (rad/s) */
	double acc_max_mps2;     /* forward acceleration limit (m/s^2) */
	double alpha_max_radps2; /* angular acceleration limit (rad/s^2) */
	double pos_tol_m;        /* arrival tolerance of a straight move (m) */
	double heading_tol_rad;  /* arrival tolerance of a rotation (rad) */
	double timeout_s;        /* each move must end within this (base clock, s) */
	double stall_s; /* commanded to move but not moving for this long: blocked (s), 0: off */
	uint32_t odom_timeout_ms;                  /* deadline of each odometry sample */
	const volatile sig_atomic_t *stop_request; /* non-zero: abort (SIGINT); may be NULL */
};

/* Why a move ended, for messages and logs. Values are stable. */
enum motion_why {
	MOTION_DONE = 0,         /* arrived and at rest */
	MOTION_TIMEOUT = 1,      /* timeout_s elapsed (NBV_ESAFETY) */
	MOTION_STALLED = 2,      /* commanded but not moving for stall_s: blocked (NBV_ESAFETY) */
	MOTION_STOP_REQUEST = 3, /* stop_request set (NBV_ESAFETY) */
	MOTION_BASE_ERROR = 4,   /* the base or its odometry failed (its error) */
	MOTION_BAD_ARGS = 5,     /* NBV_EINVAL before anything moved */
	MOTION_PROTECTIVE = 6,   /* the watch saw an obstacle ahead: controlled stop (NBV_ESAFETY),
				    base enabled */
};

/* "done", "timeout", "stalled", "stop_request", "base_error", "bad_args",
 * "protective_stop". */
const char *motion_why_name(enum motion_why w);

/* What a move did; valid after success and after failure alike. */
struct motion_stats {
	uint32_t cycles;       /* control cycles run */
	double t_start_s;      /* base clock at the first sample */
	double t_end_s;        /* base clock at the last sample */
	double path_m;         /* distance travelled by odometry (m) */
	double turned_rad;     /* absolute rotation by odometry (rad) */
	struct base_odom last; /* last odometry sample */
	int stopped_by;        /* NBV_OK, or the error that made the move quick-stop */
	enum motion_why why;   /* what ended it (MOTION_DONE on success) */
};

/* Limits from sane defaults (the configuration table's), for tests and tools. */
void motion_limits_default(struct motion_limits *lim);

/*
 * Rotate in place by delta_rad (any sign, may exceed pi: 3*pi/2 turns 270 degrees).
 * Returns NBV_OK, NBV_EINVAL (bad limits), NBV_ESAFETY (move timeout or stop request),
 * or the base's error (NBV_ETIMEDOUT when odometry is missing). On error the base has
 * been quick-stopped. st may be NULL.
 */
int motion_rotate_by(const struct base *b, const struct motion_limits *lim, double delta_rad,
		     struct motion_stats *st);

/* Rotate in place to the odometry-frame heading heading_rad (shortest way). As above. */
int motion_rotate_to(const struct base *b, const struct motion_limits *lim, double heading_rad,
		     struct motion_stats *st);

/*
 * Drive straight by dist_m along the current heading (negative: backwards), holding the
 * line (heading and lateral offset). Returns as motion_rotate_by.
 */
int motion_drive(const struct base *b, const struct motion_limits *lim, double dist_m,
		 struct motion_stats *st);

/* Rotate to face the odometry-frame point target, then drive straight to it. */
int motion_goto(const struct base *b, const struct motion_limits *lim, struct vec2 target,
		struct motion_stats *st);

/* motion_goto through each of n points in turn (n <= MOTION_MAX_LEGS, else NBV_EINVAL). */
int motion_follow(const struct base *b, const struct motion_limits *lim, const struct vec2 *pts,
		  size_t n, struct motion_stats *st);

/* What a watch tells the move after a control cycle. */
enum motion_watch_verdict {
	MOTION_WATCH_GO = 0,   /* carry on */
	MOTION_WATCH_STOP = 1, /* protective stop: brake at the limits to rest, NBV_ESAFETY */
};

/*
 * A watch on a move (the mission's eyes while driving): fn runs after every odometry
 * sample of motion_follow_watch with the sample, the index of the point being turned to
 * or driven to, whether the robot is driving (false: turning in place), and the points
 * (odometry frame). It may move points leg..n-1 (a better pose estimate: the straight
 * leg then steers onto the line to the moved point) and returns a verdict. It must not
 * command the base.
 */
struct motion_watch {
	enum motion_watch_verdict (*fn)(void *ctx, const struct base_odom *od, size_t leg,
					bool driving, struct vec2 *pts, size_t n);
	void *ctx;
};

/*
 * motion_follow with a watch (may be NULL: then exactly motion_follow). Each straight
 * leg drives along the line from where it started to the (possibly moving) point.
 * Returns as motion_follow, or NBV_ESAFETY after a protective stop (the base at rest and
 * still enabled, st->why MOTION_PROTECTIVE).
 */
int motion_follow_watch(const struct base *b, const struct motion_limits *lim, struct vec2 *pts,
			size_t n, const struct motion_watch *w, struct motion_stats *st);

/*
 * Command zero and wait (within lim->timeout_s) until the base is at rest. NBV_OK, or an
 * error as above (after a quick stop).
 */
int motion_halt(const struct base *b, const struct motion_limits *lim, struct motion_stats *st);

/*
 * Watch the odometry, without commanding, until the base is at rest (after a stop or a
 * quick stop, when commands may be refused), for at most max_s of base clock. NBV_OK at
 * rest, NBV_ETIMEDOUT if still moving, or the odometry error. Never quick-stops.
 */
int motion_wait_rest(const struct base *b, const struct motion_limits *lim, double max_s,
		     struct motion_stats *st);

#endif
