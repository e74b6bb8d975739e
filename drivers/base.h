/*
 * The mobile-base interface: a differential-drive base commanded in (v, omega) with
 * odometry feedback. The CiA 402 Robuter driver and the in-process simulator fill the
 * same table.
 *
 * Time: read_odom() waits for the base's next odometry sample (one control cycle, e.g.
 * one SYNC period on CAN, one simulation step in the simulator) and its t_s is the
 * mission clock. The in-process simulator advances its virtual clock there, so a
 * mission runs as fast as the CPU allows and identically for a given seed.
 */
#ifndef NBV_BASE_H
#define NBV_BASE_H

#include <stdbool.h>
#include <stdint.h>

#include "core/geom.h"

struct base_odom {
	struct pose2 pose;  /* odometry pose (m, rad) in the odometry frame */
	double t_s;         /* time of the sample (s, base's clock) */
	double v_mps;       /* measured forward speed (m/s) */
	double omega_radps; /* measured turn rate (rad/s) */
};

struct base_status {
	bool enabled;              /* drives in operation (CiA 402 Operation Enabled) */
	bool fault;                /* a drive reports a fault */
	bool quick_stopped;        /* quick stop active */
	uint32_t heartbeat_age_ms; /* since the last drive heartbeat / feedback */
	uint16_t fault_code;       /* CiA 301 EMCY error code, 0 if none */
	char text[64];             /* human-readable state */
};

struct base_ops {
	/* Bring the drives to operation. NBV_OK or a negative error. */
	int (*enable)(void *ctx);
	/* Command forward speed v (m/s) and turn rate omega (rad/s). */
	int (*set_velocity)(void *ctx, double v_mps, double omega_radps);
	/* Wait for the next odometry sample. NBV_OK, NBV_ETIMEDOUT or another error. */
	int (*read_odom)(void *ctx, struct base_odom *out, uint32_t timeout_ms);
	/* Controlled stop (decelerate to zero, stay enabled). */
	int (*stop)(void *ctx);
	/* Quick stop (fastest safe deceleration, drives leave operation). */
	int (*quick_stop)(void *ctx);
	int (*status)(void *ctx, struct base_status *out);
	/* Text of the last error with its detail (optional: may be NULL). */
	const char *(*last_error)(void *ctx);
};

struct base {
	const struct base_ops *ops;
	void *ctx;
};

int base_enable(const struct base *b);
int base_set_velocity(const struct base *b, double v_mps, double omega_radps);
int base_read_odom(const struct base *b, struct base_odom *out, uint32_t timeout_ms);
int base_stop(const struct base *b);
int base_quick_stop(const struct base *b);
int base_status(const struct base *b, struct base_status *out);
const char *base_last_error(const struct base *b);

#endif
