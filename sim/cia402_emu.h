/*
 * CiA 402 wheel-drive emulator on a CAN transport: the other side of drivers/robuter.c,
 * for tests (in-process bus, virtual time) and for wire-level simulation (any transport,
 * optional real-time thread).
 *
 * One emulator hosts up to CIA402_EMU_MAX_DRIVES drives on one link (like drives on one
 * bus behind one adapter). Each drive has: NMT states (boot-up, pre-operational,
 * operational, stopped; reset node/communication), a heartbeat producer (0x1017), a
 * consumer of the controller's heartbeat (0x1016:01) whose timeout sends EMCY 0x8130 and
 * quick-stops the drive, an SDO expedited server for the objects below, RPDOs (applied
 * on receipt for transmission types 254/255, at the next SYNC for 0..240) and TPDOs sent
 * on SYNC (every n-th for type n; event-driven types 254/255 are not transmitted by this
 * emulator) with the configured mapping, the CiA 402 state machine
 * (strict: 0x06 -> 0x07 -> 0x0F, fault reset on the rising edge of bit 7), profile
 * velocity mode with acceleration/deceleration ramps (0x6083/0x6084; quick stop 0x6085,
 * then switch on disabled as quick-stop option code 2), and position integration.
 *
 * Objects: 0x1000, 0x1001, 0x1016:0-1, 0x1017, 0x1018:0-1, 0x1400-3:0-2, 0x1600-3:0-8,
 * 0x1800-3:0-2, 0x1A00-3:0-8, 0x603F, 0x6040, 0x6041, 0x6060, 0x6061, 0x6064, 0x606C,
 * 0x60FF, 0x6083, 0x6084, 0x6085, 0x6502. Velocity objects are in "velocity units";
 * one unit is vel_unit_cps position counts per second (config).
 *
 * Fault injection: a drive fault (EMCY with the given code, error register, 0x603F,
 * fault reaction then fault; optionally sticky for N resets), lost TPDOs, a silent drive
 * (transmits nothing, as a node that went bus-off), and, on the in-process bus, a real
 * bus-off of the emulator's endpoint (canbus_set_busoff).
 *
 * Time: cia402_emu_step(dt) processes the frames waiting on the link and then advances
 * the drives by dt seconds; tests call it from the bus's idle hook, so runs are
 * deterministic and as fast as the CPU allows.
 */
#ifndef NBV_CIA402_EMU_H
#define NBV_CIA402_EMU_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "drivers/canlink.h"
#include "drivers/cia402.h"

#define CIA402_EMU_MAX_DRIVES 4u
#define CIA402_EMU_MAX_MAP                                                                         \
	8u /* mapping entries per PDO (CiA 301 allows 64; 8 x 8 bits fill a frame) */

struct cia402_emu_pdo {
	uint32_t cob;  /* COB-id with bit 31 = disabled */
	uint8_t trans; /* transmission type */
	uint8_t n_map; /* mapped entries */
	uint32_t map[CIA402_EMU_MAX_MAP];
	uint8_t sync_div; /* SYNCs since last transmission */
	bool latched;     /* RPDO data waiting for the next SYNC (types 0..240) */
	uint8_t latch[8];
	uint8_t latch_len;
};

struct cia402_emu_drive {
	uint8_t node;
	uint8_t nmt;       /* enum canopen_nmt_state */
	bool boot_pending; /* send the boot-up message on the next step */
	enum cia402_state st;
	uint16_t cw; /* last controlword */
	int8_t mode, mode_display;
	int32_t target_vel;              /* 0x60FF, velocity units */
	double vel_cps;                  /* actual velocity, counts/s */
	double pos_counts;               /* actual position, counts */
	uint32_t accel, decel, qs_decel; /* 0x6083/4/5, velocity units/s */
	uint16_t hb_ms;                  /* 0x1017 */
	uint32_t hb_consumer;            /* 0x1016:01 = node << 16 | ms */
	double next_hb_s;
	bool ctrl_hb_seen;
	double ctrl_hb_s;
	bool hb_timeout;     /* consumer timeout happened (latched for tests) */
	uint16_t error_code; /* 0x603F */
	uint8_t error_reg;   /* 0x1001 */
	struct cia402_emu_pdo rpdo[4], tpdo[4];
	/* fault injection */
	uint32_t drop_tpdos;    /* lose this many TPDO transmissions */
	bool silent;            /* transmit nothing */
	unsigned sticky_resets; /* fault resets that fail before one succeeds */
	uint16_t pending_fault; /* code of the fault being reacted to */
	/* counters */
	uint32_t sdo_requests, sdo_aborts, emcy_sent, tpdo_sent, rpdo_seen, sync_seen;
};

struct cia402_emu_config {
	uint8_t node_id;
	double vel_unit_cps; /* counts/s per velocity unit, default 1 */
	uint32_t accel;      /* initial 0x6083 (units/s), default 50000 */
	uint32_t decel;      /* initial 0x6084, default 50000 */
	uint32_t qs_decel;   /* initial 0x6085, default 200000 */
};

struct cia402_emu {
	struct canlink link;
	struct cia402_emu_drive d[CIA402_EMU_MAX_DRIVES];
	struct cia402_emu_config cfg[CIA402_EMU_MAX_DRIVES];
	unsigned n;
	double t_s; /* emulator time (s since start) */
	uint32_t frames_in, frames_out, tx_errors;
	/* Called after each step with the true wheel motion (for a simulator or a test). */
	void (*on_step)(void *user, const struct cia402_emu *e, double dt_s);
	void *on_step_user;
	/* Optional pump of the transport in front of the bus (an slcan adapter on a pty):
	 * the thread also sleeps on pump_fd and calls pump() before and after each step. */
	void (*pump)(void *user);
	void *pump_user;
	int pump_fd;
	/* Real-time thread wrapper. */
	pthread_t th;
	pthread_mutex_t mu;
	atomic_bool run;
	uint32_t th_period_ms;
	bool th_started;
};

/* Defaults for a drive with node id. */
struct cia402_emu_config cia402_emu_default_config(uint8_t node_id);
/* Initialise an emulator on link (copied) with n drives. NBV_OK or NBV_EINVAL. */
int cia402_emu_init(struct cia402_emu *e, struct canlink link, const struct cia402_emu_config *cfg,
		    unsigned n);
/*
 * Process the frames waiting on the link, then advance time by dt_s (>= 0). NBV_OK or
 * NBV_EINVAL (dt < 0). Transmit failures are counted in tx_errors, not returned: a drive
 * that went bus-off has nobody to tell.
 */
int cia402_emu_step(struct cia402_emu *e, double dt_s);
/* Handle one received frame (cia402_emu_step does this for every waiting frame). */
void cia402_emu_handle(struct cia402_emu *e, const struct canlink_frame *f);

/* Drive index of node id, or -1. */
int cia402_emu_index(const struct cia402_emu *e, uint8_t node_id);
/* True wheel state of drive i: position (counts) and velocity (counts/s). NBV_OK/EINVAL. */
int cia402_emu_wheel(const struct cia402_emu *e, unsigned i, double *pos_counts, double *vel_cps);
/* Set the true position (e.g. an encoder offset at start). */
int cia402_emu_set_position(struct cia402_emu *e, unsigned i, double pos_counts);

/* Fault injection (NBV_OK or NBV_EINVAL). */
/* A drive fault with EMCY code (e.g. 0x2310 overcurrent); sticky_resets resets fail. */
int cia402_emu_inject_fault(struct cia402_emu *e, unsigned i, uint16_t code,
			    unsigned sticky_resets);
int cia402_emu_drop_tpdos(struct cia402_emu *e, unsigned i, uint32_t n);
int cia402_emu_set_silent(struct cia402_emu *e, unsigned i, bool silent);

/*
 * Real-time wrapper for wire-level use: a thread that sleeps on the bus until a frame
 * comes or the next step is due, and steps the drives on CLOCK_MONOTONIC at every frame
 * and at least every period_ms (no polling). NBV_OK or NBV_EIO.
 * While it runs, use cia402_emu_lock/unlock around accessors.
 */
int cia402_emu_thread_start(struct cia402_emu *e, uint32_t period_ms);
/*
 * Run the transport in front of the bus on the emulator's thread (set before the start):
 * the thread sleeps on fd (readable: the host wrote), on the bus and on its step time,
 * and calls pump(user) before every step (what the host wrote reaches the bus before the
 * drives judge the controller's heartbeat) and after it (replies go out at once). The
 * emulated adapter, bus and drives are then one piece of hardware that cannot be
 * scheduled apart: a late thread judges on everything that arrived meanwhile.
 */
void cia402_emu_set_pump(struct cia402_emu *e, void (*pump)(void *user), int fd, void *user);
void cia402_emu_thread_stop(struct cia402_emu *e);
void cia402_emu_lock(struct cia402_emu *e);
void cia402_emu_unlock(struct cia402_emu *e);

#endif
