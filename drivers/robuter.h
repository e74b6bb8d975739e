/*
 * The Robuter base driver: two CiA 402 wheel drives (left, right) over CANopen on any CAN
 * transport, behind the drivers/base.h interface. No public Robuter CAN protocol exists
 * (reference/can.md section 2), so node ids, PDO layout, scaling and wheel signs are
 * configuration; the defaults are documented in README (and below).
 *
 * Default bus layout (node n = 1 left, 2 right, controller 5):
 *   RPDO1 0x200+n  controller -> drive  controlword 0x6040 (u16) + target velocity 0x60FF
 *                                       (i32), 6 bytes, transmission type 255 (on receipt)
 *   TPDO1 0x180+n  drive -> controller  statusword 0x6041 (u16) + position actual 0x6064
 *                                       (i32), 6 bytes, type 1 (every SYNC)
 *   TPDO2 0x280+n  drive -> controller  velocity actual 0x606C (i32) + error code 0x603F
 *                                       (u16), 6 bytes, type 1
 *   SYNC 0x080 at 50 Hz; controller heartbeat 0x705 every 100 ms; drive heartbeats 0x701/
 *   0x702 every 100 ms (0x1017), drive consumer 0x1016:01 = 0x00050000 | 250 ms;
 *   controller consumer 300 ms. SDO 0x601/0x581, 0x602/0x582. EMCY 0x081/0x082.
 * Scaling: position in encoder counts, counts_per_rev (8024, the Aveiro retrofit's
 * pulses per turn) x gear_ratio (1) per wheel revolution; velocity objects in
 * vel_unit_cps counts/s per unit (1); wheel radius 0.12 m, track 0.60 m; wheel signs +1
 * left, -1 right (mirrored motors: forward is negative counts on the right).
 *
 * Cycle: read_odom() waits until the next SYNC time (processing frames and producing the
 * heartbeat meanwhile), sends the RPDOs with the latest command, sends SYNC (its time is
 * the sample's t_s), and waits for TPDO1 and TPDO2 of both drives. Odometry integrates the
 * wheel position deltas (differential drive, midpoint heading). set_velocity() only
 * stores the command: a controller that stops cycling stops its heartbeat and the drives
 * quick-stop themselves (consumer timeout).
 *
 * Safety (SPEC 3.3): missing TPDOs for stale_cycles cycles, a lost drive heartbeat, a
 * drive leaving Operation Enabled, bus-off -> quick stop of both drives and NBV_ESAFETY;
 * a drive fault (statusword bit 3 or EMCY) -> quick stop of the other drive and
 * NBV_EFAULT. last_error() says which node and why.
 *
 * Listen-only mode (replay of a recording): nothing is sent; a cycle completes when
 * TPDO1 of both drives has arrived; t_s is the time of the last SYNC seen (or of the
 * completing frame) on the injected clock (the log's time for candump replay).
 */
#ifndef NBV_ROBUTER_H
#define NBV_ROBUTER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "drivers/base.h"
#include "drivers/canlink.h"
#include "drivers/canopen.h"
#include "drivers/cia402.h"

/* Sends of a bring-up SDO transfer that times out (canopen_master.sdo_tries): the drives
 * are not moving during the bring-up, and a frame late on a loaded host's serial path (a
 * pty's kernel worker was measured at up to 164 ms under load) or lost on the bus is not
 * a missing drive. */
#define ROBUTER_SDO_TRIES 3u

struct robuter_config {
	uint8_t node_left, node_right;   /* CANopen node ids of the drives (1, 2) */
	uint8_t controller_node;         /* the controller's own node id (5) */
	double wheel_radius_m;           /* 0.12 */
	double track_m;                  /* distance between the wheels, 0.60 */
	double counts_per_rev;           /* encoder counts per motor revolution, 8024 */
	double gear_ratio;               /* motor revolutions per wheel revolution, 1 */
	int sign_left, sign_right;       /* +1 or -1: counts direction for forward motion */
	double vel_unit_cps;             /* counts/s per 0x60FF/0x606C unit, 1 */
	double sync_hz;                  /* SYNC rate = odometry rate, 50 */
	uint32_t controller_hb_ms;       /* controller heartbeat period, 100 */
	uint32_t drive_hb_ms;            /* drive heartbeat period (0x1017), 100 */
	uint32_t drive_consumer_ms;      /* drives' timeout on the controller (0x1016), 250 */
	uint32_t controller_consumer_ms; /* controller's timeout on the drives, 300 */
	unsigned stale_cycles;           /* cycles without TPDOs before stopping, 5 */
	uint32_t sdo_timeout_ms;         /* per SDO send, 100 (ROBUTER_SDO_TRIES sends) */
	uint32_t enable_timeout_ms;      /* CiA 402 bring-up per drive, 2000 */
	unsigned max_fault_resets;       /* fault resets tried at enable, 2 */
	double max_wheel_mps;            /* wheel speed limit (commands are scaled), 1.0 */
	double accel_mps2;               /* profile acceleration (0x6083), 1.0 */
	double decel_mps2;               /* profile deceleration (0x6084), 1.0 */
	double quick_stop_decel_mps2;    /* quick-stop deceleration (0x6085), 3.0 */
	uint32_t stop_timeout_ms;        /* controlled stop: wait for standstill, 3000 */
	bool configure_pdos;             /* write the PDO mapping by SDO at enable, true */
	bool listen_only;                /* never transmit (replay), false */
};

/* The documented defaults. */
void robuter_default_config(struct robuter_config *c);
/* NBV_OK or NBV_EINVAL naming the bad field in why (may be NULL). */
int robuter_check_config(const struct robuter_config *c, char *why, size_t why_len);

struct robuter {
	struct robuter_config cfg;
	struct canopen_master co;
	uint8_t node[2]; /* left, right */
	bool started;    /* enable() succeeded once: cycles may run */
	bool enabled;    /* both drives in Operation Enabled */
	bool quick_stopped;
	bool fault;
	uint16_t fault_code;
	uint16_t cw[2];
	int32_t target[2]; /* velocity units */
	/* feedback */
	uint16_t statusword[2];
	int32_t pos[2];         /* last position actual (counts) */
	int32_t vel[2];         /* last velocity actual (units) */
	uint16_t err_code[2];   /* last 0x603F from TPDO2 */
	uint32_t seq_ref[2][2]; /* TPDO1/2 sequence numbers at the last cycle */
	unsigned missed[2];     /* consecutive cycles without fresh TPDOs */
	uint32_t sync_seen_ref;
	/* odometry */
	bool have_ref;
	struct pose2 pose;
	double v_mps, omega_radps;
	double t_s;
	double next_sync_s;
	uint32_t cycles;
	char err[240];
};

/*
 * Initialise on an open transport. clock NULL = CLOCK_MONOTONIC. Nothing is sent until
 * enable() (listen-only: never). NBV_OK or NBV_EINVAL (bad configuration, see
 * last_error).
 */
int robuter_init(struct robuter *r, struct canlink link, const struct robuter_config *cfg,
		 double (*clock)(void *user), void *clock_user);
/* The base interface bound to r. */
struct base robuter_base(struct robuter *r);

/* Pure kinematics (used by the driver, exposed for tests and the simulator). */
/* Wheel target velocities (units of 0x60FF, signs applied) for (v, omega); scaled down
 * together so that neither wheel exceeds max_wheel_mps. */
void robuter_wheel_targets(const struct robuter_config *c, double v_mps, double omega_radps,
			   int32_t *left, int32_t *right);
/* Wheel travel (m, forward positive) for a count delta of the given side (0 left). */
double robuter_counts_to_m(const struct robuter_config *c, int side, int32_t d_counts);
/* Advance pose by wheel travels d_left, d_right (m). */
void robuter_odom_step(const struct robuter_config *c, struct pose2 *pose, double d_left_m,
		       double d_right_m);

#endif
