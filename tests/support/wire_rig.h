/*
 * Wire-level mission rig for the integration tests: the wire simulator (sim/wire.h) on
 * a world, the controller (`nbvmap explore --lms PTY --can slcan:PTY`, in-process
 * through cmd_explore on a thread of its own, or the built program as a child), and the
 * ground truth: coverage from the simulator, map error of the map.txt the controller
 * wrote, the drives' state. The main thread watches the truth and injects faults when a
 * behaviour is seen (the robot moves), never at a wall-clock time.
 */
#ifndef NBV_TEST_WIRE_RIG_H
#define NBV_TEST_WIRE_RIG_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <sys/types.h>

#include "core/geom.h"
#include "sim/metrics.h"
#include "sim/wire.h"
#include "sim/world.h"

/* The small room world of the wire tests (relative to the repository root). */
#define WIRE_WORLD "tests/data/wire_room.world"

/*
 * A short mission with fast motion: two observation positions, 1 m/s, 3 rad/s, high
 * accelerations, looser arrival tolerances than the defaults (a real-time run spends
 * most of its time in the proportional tails), the LMS at 500 kBd, and 25 cycles of
 * missing drive feedback before a safety stop instead of 5: the drive emulator is a
 * thread on a shared machine, and stalls of 150 ms (and once > 200 ms) of that thread
 * were measured on an idle 2-core VM (sim_wire_stats_text: "longest drive step"); the
 * mission's odometry deadline is above those 25 cycles (500 ms) so that the driver's
 * verdict, not the deadline, reports missing feedback. The cycle and scanner reader
 * threads run with the robot's real-time priorities (firmware/deploy/robot.conf), as
 * the emulators run SCHED_FIFO (sim/emu_thread.h); where that is not permitted the
 * controller says so on stderr and runs them at normal priority.
 *
 * Heartbeats every control cycle (WIRE_HB_PERIOD_MS) with the consumer times left at
 * their defaults (300 ms at the controller, 250 ms at the drives): a consumer sees a
 * lapse when one heartbeat arrives more than (consumer time - producer time) later
 * than the one before it did. Between the emulators and the controller every byte
 * crosses a pseudo-terminal, and the kernel moves pty bytes in a workqueue
 * (flush_to_ldisc) whose worker runs at normal priority, below every SCHED_FIFO thread
 * of the rig and beside the CPU hogs (README, "Running on the wire": traced in the
 * loaded soak, the worker started up to 85 ms after the write; a probe between two
 * SCHED_FIFO threads saw 164 ms). At the default 100 ms producer time the margin for
 * that delay is 200 / 150 ms; at 20 ms it is 280 / 230 ms. The safety bounds (the
 * consumer times, what a lapse means, the reaction) are the same as on the robot.
 */
#define WIRE_HB_PERIOD_MS 20
#define WIRE_STR_(x)      #x
#define WIRE_STR(x)       WIRE_STR_(x)
#define WIRE_OPTS                                                                                  \
	"--r_max_m 4 --step_limit 2 --v_max_mps 1.0 --omega_max_radps 3 --acc_max_mps2 2 "         \
	"--alpha_max_radps2 6 --heading_tol_rad 0.02 --pos_tol_m 0.02 --lms_baud 500000 "          \
	"--can_stale_cycles 25 --odom_timeout_ms 800 --rt_cycle_prio 80 --rt_reader_prio 70 "      \
	"--can_hb_period_ms " WIRE_STR(WIRE_HB_PERIOD_MS) " --can_drive_hb_period_ms " WIRE_STR(   \
		WIRE_HB_PERIOD_MS) " --seed 1 --quiet"

#define WIRE_SYNC_HZ 50.0 /* the controller's cycle (the [can] sync_hz default) */

struct wire_rig {
	struct sim_world *world;
	struct sim_wire *sw;
	struct pose2 start; /* true start pose: the controller's odometry frame in the world */
	char dir[64];       /* temporary directory of the run */
	char out[128];      /* the controller's output directory */
	/* the controller in-process */
	pthread_t th;
	bool th_started;
	atomic_bool done;
	int exit_code;
	int argc;
	char *argv[96];
	char args[4096];
	/* ... or as a child process */
	pid_t pid;
};

/* Load the world, start the wire simulator (tweak may adjust its parameters; NULL). */
void wire_rig_start(struct wire_rig *r, const char *world_path,
		    void (*tweak)(struct sim_wire_params *p));
/* Stop everything and remove the temporary directory. */
void wire_rig_stop(struct wire_rig *r);

/* Run `nbvmap explore --lms .. --can .. --out DIR/name WIRE_OPTS extra` in a thread. */
void wire_rig_explore(struct wire_rig *r, const char *name, const char *extra);
/* The same as a child process (the built program: NBV_BUILD/nbvmap), stderr to DIR/err. */
void wire_rig_explore_child(struct wire_rig *r, const char *name, const char *extra);
/* Wait for the controller (thread or child); its exit code. */
int wire_rig_join(struct wire_rig *r);
/* True once the controller has ended. */
bool wire_rig_done(struct wire_rig *r);

/* The true robot moves (|v| > 0.1 m/s or |omega| > 0.3 rad/s). */
bool wire_rig_moving(struct wire_rig *r);
/*
 * Poll (every 2 ms, at most max_polls times) until cond(r) holds. True when it did;
 * false when the controller ended first or the bound was reached.
 */
bool wire_rig_wait(struct wire_rig *r, bool (*cond)(struct wire_rig *r), unsigned max_polls);

/* Coverage (from the simulator) and map error of DIR/name/map.txt in the world frame. */
void wire_rig_map_error(struct wire_rig *r, const char *name, struct sim_map_error *me);

/*
 * The drives after the controller ended: waits (at most 100 cycles of emulator time
 * after t_fault_s) until both stand still, asserts that and that neither is in
 * operation enabled, and returns the SYNC periods from t_fault_s (drive emulator time) until they
 * came to a standstill.
 */
double wire_rig_stop_cycles(struct wire_rig *r, double t_fault_s);
/* Drive emulator time now. */
double wire_rig_emu_time(struct wire_rig *r);

/*
 * The outputs of run DIR/name after the controller ended: summary.json valid JSON with
 * exit_code == code and end == end (NULL: not checked), every run.jsonl line valid JSON
 * and the last one the "end" record. Returns summary.json's text (static buffer).
 */
const char *wire_rig_check_outputs(struct wire_rig *r, const char *name, int code, const char *end);
/* Poll until the robot moves near cruise speed (|v| > 0.5 m/s or |omega| > 2 rad/s;
 * bounded), then return the drive emulator time. */
double wire_rig_when_moving(struct wire_rig *r);

/* Read a whole file into a static buffer; its length (asserts it exists). */
size_t wire_rig_slurp(const char *path, char **text);
/* A number member of a (nested: "truth.coverage") key of a JSON object; NAN if absent. */
double wire_rig_json_num(const char *s, size_t n, const char *dotted_key);

#endif
