/*
 * The in-process simulator (SPEC 4): a world, the true robot, the base model and the
 * LMS model behind the driver interfaces drivers/scanner.h and drivers/base.h, on a
 * virtual clock. The mission, the tests and the wire emulators share one struct sim.
 *
 * Time: base read_odom() advances the world by one cycle (base dt, default 20 ms) and
 * returns the noisy odometry at the new virtual time. Scanner read() returns a scan
 * from the TRUE pose (with noise) at the current virtual time, without advancing it,
 * and adds its footprint to the coverage. Streaming: a read with timeout 0 (a poll, as
 * the mission does every control cycle while driving) returns the scan of the current
 * slot of the LMS's 75 Hz rotation on the virtual clock, once per slot (NBV_ETIMEDOUT
 * when the slot's scan was already delivered): the scanner streams at 75 Hz as the real
 * one does. Streamed scans draw their noise from a generator of their own per slot (so
 * streaming does not change the noise of the scans at rest) and do not count for
 * coverage: coverage measures what the mapper was given, the four scans at rest. Nothing waits on a
 * wall clock, so a mission runs as fast as the CPU allows and identically for a given seed (the
 * base and the scanner draw from separate streams derived from the seed, so the number of scans
 * taken does not change the odometry noise and vice versa).
 *
 * Faults for safety tests: sim_fail_scanner()/sim_fail_odom() make the next n reads
 * fail with a given error (a failed odometry read still advances the world: time goes
 * on, and the status reports the feedback's age); sim_base_fault() puts the base in a
 * drive fault.
 *
 * Wire emulators: the LMS emulator takes raw codes with sim_scan_codes(); the CiA 402
 * emulator commands wheel speeds on sim_base_model(), powers the drives through the
 * in-process base operations (enable, quick_stop: without power the model's command is
 * zero) and calls sim_step() once per SYNC.
 *
 * Not thread-safe: one thread drives a sim (the wire emulators serialise their calls).
 */
#ifndef NBV_SIM_SIM_H
#define NBV_SIM_SIM_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/scan.h"
#include "drivers/base.h"
#include "drivers/scanner.h"
#include "sim/base_model.h"
#include "sim/lms_model.h"
#include "sim/metrics.h"
#include "sim/world.h"

#define SIM_SCAN_RATE_HZ 75.0 /* LMS 2xx rotation rate (reported, not enforced) */

struct sim_config {
	struct sim_lms_params lms;
	struct sim_base_params base;
	uint64_t seed;
	bool use_start;     /* start at `start` instead of the world's start */
	struct pose2 start; /* m, rad */
	bool coverage;      /* track coverage (default true) */
};

/* Defaults: sim_lms_params_default, sim_base_params_default, seed 1, coverage on. */
void sim_config_default(struct sim_config *c);

struct sim;

/*
 * Create a simulator on world w (borrowed: it must outlive the sim). NBV_OK and *out;
 * NBV_EINVAL for bad parameters; NBV_EIO out of memory. A start whose cell is solid
 * gives NBV_EINVAL. Coverage of a world whose start is not in a closed region is still
 * tracked (over the OUTSIDE class).
 */
int sim_create(const struct sim_world *w, const struct sim_config *c, struct sim **out);
void sim_destroy(struct sim *s);

/* The device interfaces; valid while the sim lives. */
struct scanner sim_scanner(struct sim *s);
struct base sim_base(struct sim *s);

/* Ground truth and state. */
const struct sim_world *sim_world_of(const struct sim *s);
struct pose2 sim_true_pose(const struct sim *s);
struct pose2 sim_odom_pose(const struct sim *s);
double sim_time_s(const struct sim *s);
uint64_t sim_steps(const struct sim *s);
uint32_t sim_collisions(const struct sim *s);
unsigned sim_scans_taken(const struct sim *s);
const struct sim_config *sim_config_of(const struct sim *s);
/* Coverage so far (NULL when not tracked). */
const struct sim_coverage *sim_coverage(const struct sim *s);
double sim_coverage_fraction(const struct sim *s);
/* The base model itself (the CiA 402 emulator commands wheels and reads travel). */
struct sim_base_model *sim_base_model(struct sim *s);

/*
 * Checkpoints (firmware/checkpoint.h): the scanner's private state, so a resumed
 * mission continues the same noise stream. The base model is reached through
 * sim_base_model(), the coverage through sim_coverage() / sim_set_coverage_seen().
 */
struct sim_scan_state {
	struct rng rng; /* range-noise / dropout stream */
	unsigned scans; /* scans taken */
};
void sim_get_scan_state(const struct sim *s, struct sim_scan_state *out);
void sim_set_scan_state(struct sim *s, const struct sim_scan_state *st);
/* Cells of the coverage raster (world grid w * h), 0 when coverage is not tracked. */
size_t sim_coverage_cells(const struct sim *s);
/*
 * Replace the coverage's seen cells by seen[0..n) (nonzero = seen) and recount.
 * NBV_OK, or NBV_EINVAL when n is not sim_coverage_cells() or coverage is off.
 */
int sim_set_coverage_seen(struct sim *s, const uint8_t *seen, size_t n);

/* Advance one cycle, as read_odom does. */
void sim_step(struct sim *s);
/*
 * Replace the world (tests: an obstacle appears). w must have the same raster geometry
 * (an edited copy of the world: coverage and reachability stay those of the first).
 * Borrowed like the first. NBV_OK or NBV_EINVAL.
 */
int sim_set_world(struct sim *s, const struct sim_world *w);
/* Streamed scans delivered (reads with timeout 0). */
unsigned sim_scans_streamed(const struct sim *s);
/* Move the true robot (tests). NBV_OK or NBV_EINVAL when p is in a solid cell. */
int sim_set_true_pose(struct sim *s, struct pose2 p);

/*
 * One scan's raw LMS codes from the true pose at the current time (the LMS wire
 * emulator encodes these into B0 telegrams); counts as a scan (coverage). Returns the
 * number of beams or NBV_EINVAL.
 */
int sim_scan_codes(struct sim *s, uint16_t codes[SCAN_MAX_BEAMS]);
/*
 * The bookkeeping half of sim_scan_codes for a scan ray-cast elsewhere (the LMS wire
 * emulator casts outside the simulator's lock, sim/wire.c): counts the scan and adds
 * its true ranges true_m[0..n), cast from p with lp, to the coverage.
 */
void sim_scan_account(struct sim *s, struct pose2 p, const struct sim_lms_params *lp,
		      const double *true_m, unsigned n);

/*
 * Change the LMS variant / units / noise at run time (the LMS emulator reconfigures the
 * device). NBV_OK or NBV_EINVAL (parameters unchanged).
 */
int sim_set_lms_params(struct sim *s, const struct sim_lms_params *p);

/* Fault injection: the next n reads return err (a negative nbv_err). */
void sim_fail_scanner(struct sim *s, unsigned n, int err);
void sim_fail_odom(struct sim *s, unsigned n, int err);
/* Drive fault (EMCY code, 0 clears): the base quick-stops and refuses to move. */
void sim_base_fault(struct sim *s, uint16_t code);

#endif
