/*
 * The wire-level simulator (SPEC 4, `nbvmap sim`): the in-process simulator (sim/sim.h)
 * behind the two wire emulators, so that the controller runs unchanged against device
 * paths:
 *
 *   LMS 2xx   sim/lms_emu on the master of a pty; the host opens the slave
 *             (sim_wire_lms_path(), e.g. /dev/pts/5) with the real LMS driver. Every
 *             scan is ray-cast from the TRUE pose at the moment the emulator's mirror
 *             completes it, at the variant and unit the host configured (3B / 77).
 *   Base      two CiA 402 drives (sim/cia402_emu, real-time thread, 1 ms steps) on an
 *             in-process CAN bus, reached through a fake Lawicel adapter
 *             (sim/slcan_bridge) on a second pty: the host opens `slcan:` +
 *             sim_wire_can_path().
 *
 * Coupling (why the robot moves): after every emulator step the drives' actual wheel
 * velocities command the simulator's base model (sim_base_model_command_wheels), which
 * integrates the TRUE motion at 1 ms (collisions included) and the noisy wheel travel of
 * its odometry error model; the drives' encoder positions are then set from that noisy
 * travel. So the controller's odometry (reconstructed from the encoders) has exactly the
 * simulator's odometry error, the true pose follows the drives, and a drive that stops
 * (quick stop, fault, heartbeat timeout) stops the robot. The base model's own speed and
 * acceleration limits are set far above the drives' so the drives' profile ramps govern.
 *
 * Coverage: the emulator streams scans all the time (75 Hz), but the mission only uses
 * scans taken at rest. So only scans ray-cast while the true robot is at rest (the
 * controller's at-rest thresholds, SIM_WIRE_REST_*) add their footprint to the
 * simulator's coverage; the others are ray-cast without. Coverage is then comparable
 * with an in-process run of the same world.
 *
 * Threads: the LMS emulator runs a thread, the drive emulator another that also pumps
 * the slcan bridge (cia402_emu_set_pump: the adapter, bus and drives are one piece of
 * hardware that a loaded machine cannot schedule apart); the
 * simulator is shared under one mutex (sim_wire_lock / sim_wire_unlock). Lock order:
 * the drive emulator's mutex (cia402_emu_lock) before the simulator's, never the other
 * way round (the emulator's step callback takes the simulator's mutex).
 *
 * Memory: sim_wire_start() allocates everything (~0.5 MB plus the simulator); nothing is
 * allocated afterwards.
 */
#ifndef NBV_SIM_WIRE_H
#define NBV_SIM_WIRE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "drivers/canbus.h"
#include "drivers/cia402.h"
#include "sim/cia402_emu.h"
#include "sim/lms_emu.h"
#include "sim/sim.h"
#include "sim/world.h"

#define SIM_WIRE_REST_MPS    0.005 /* at rest: |v| below (firmware/motion.h MOTION_REST_MPS) */
#define SIM_WIRE_REST_RADPS  0.01  /* ... and |omega| below (MOTION_REST_RADPS) */
#define SIM_WIRE_MODEL_DT_S  0.001 /* base model step: the drive emulator's step */
#define SIM_WIRE_MAX_CATCHUP 200u  /* model steps per emulator step at most (0.2 s late) */
#define SIM_WIRE_PATH_LEN    128u

/*
 * What to simulate. The drive scaling must match the controller's configuration (the
 * defaults are drivers/robuter.h's: left node 1, right 2, wheel radius 0.12 m, track
 * 0.60 m, 8024 counts per revolution, gear 1, signs +1 / -1, 1 count/s per unit).
 */
struct sim_wire_params {
	struct sim_config sim; /* world simulation: seed, start, LMS noise, odometry error;
				  the base's dt and limits are overridden (see above) */
	/* NULL: the drives behind the slcan adapter on a pty (above). Else the drives on
	 * this CAN transport instead (canlink_open_spec, e.g. "socketcan:vcan0"): the host
	 * opens the same bus; no adapter, no pty (sim_wire_can_path() is ""). */
	const char *can_spec;
	unsigned lms_initial_baud; /* device rate at start (9600: as after power-on) */
	int lms_power_on;          /* send the 90h power-on telegram at start (1) */
	double lms_speedup;        /* LMS emulator clock compression, 1 = real time (1) */
	uint8_t node_left, node_right;
	double wheel_radius_m, track_m;
	double counts_per_rev, gear_ratio;
	int sign_left, sign_right;
	double vel_unit_cps;
	uint32_t can_period_ms; /* longest drive emulator step (5; it also steps at every frame) */
};

/* The defaults documented above (sim_config_default for the simulation). */
void sim_wire_params_default(struct sim_wire_params *p);

struct sim_wire;

/*
 * Create the simulator on world w (borrowed: it must outlive the wire), the two ptys and
 * the emulators, and start their threads. Returns NBV_OK with *out, NBV_EINVAL (bad
 * parameters or a start pose in a wall; why in err), NBV_EIO (pty, thread, memory).
 */
int sim_wire_start(const struct sim_world *w, const struct sim_wire_params *p,
		   struct sim_wire **out, char *err, size_t err_len);

/* Stop every thread, close the ptys, free everything (safe on NULL). */
void sim_wire_stop(struct sim_wire *sw);

/* The pty slave the LMS driver opens ("/dev/pts/N"). */
const char *sim_wire_lms_path(const struct sim_wire *sw);
/* The pty slave of the slcan adapter (use as "slcan:" path). */
const char *sim_wire_can_path(const struct sim_wire *sw);

/* Ground truth, a consistent snapshot (takes the simulator's lock). */
struct sim_wire_truth {
	struct pose2 pose; /* true pose (world frame) */
	double v_mps;      /* true speeds */
	double omega_radps;
	double t_s;             /* simulated time (model steps x 1 ms) */
	double coverage;        /* fraction, from scans at rest */
	unsigned scans_at_rest; /* scans that counted for coverage */
	unsigned scans_moving;  /* scans ray-cast while moving */
	uint32_t collisions;
};
void sim_wire_truth(struct sim_wire *sw, struct sim_wire_truth *out);

/*
 * The state of the drives (takes the drive emulator's lock): emulator time, actual
 * velocities, CiA 402 states, and when both wheels last came to a standstill.
 */
struct sim_wire_drives {
	double t_s;                /* drive emulator time (s) */
	double vel_cps[2];         /* left, right actual velocity (counts/s) */
	enum cia402_state st[2];   /* CiA 402 states */
	bool hb_timeout[2];        /* the drive's heartbeat consumer timed out */
	uint32_t emcy_sent[2];     /* EMCY messages sent */
	uint32_t syncs[2];         /* SYNCs seen */
	bool standstill;           /* both velocities are zero now */
	double standstill_since_s; /* emulator time since when (valid when standstill) */
};
void sim_wire_drives(struct sim_wire *sw, struct sim_wire_drives *out);

/*
 * The parts, for fault injection and metrics. The simulator may only be used between
 * sim_wire_lock() and sim_wire_unlock(); the drive emulator between cia402_emu_lock()
 * and cia402_emu_unlock(); the LMS emulator through its thread-safe functions
 * (lms_emu_set_faults, lms_emu_inject_reset, lms_emu_get_stats).
 */
struct sim *sim_wire_sim(struct sim_wire *sw);
struct cia402_emu *sim_wire_drive_emu(struct sim_wire *sw);
struct lms_emu *sim_wire_lms_emu(struct sim_wire *sw);
void sim_wire_lock(struct sim_wire *sw);
void sim_wire_unlock(struct sim_wire *sw);

/* Counters of the emulators and the adapter as one line (diagnostics). Returns buf. */
const char *sim_wire_stats_text(struct sim_wire *sw, char *buf, size_t len);

/*
 * Unplug the scanner: stop the LMS emulator and close both sides of its pty, so the host
 * sees a hang-up. Idempotent.
 */
void sim_wire_unplug_lms(struct sim_wire *sw);

/*
 * Bus-off of the adapter's controller (the host's CAN interface): it reports the state
 * to the host (an slcan "sb" line) and can no longer send. false restarts it.
 * NBV_OK or NBV_EINVAL.
 */
int sim_wire_adapter_busoff(struct sim_wire *sw, bool busoff);

#endif
