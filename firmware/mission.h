/*
 * The mapping mission (SPEC 2) on the device interfaces: at each observation position
 * take four scans 90 degrees apart (rotating in place, closed loop on odometry), run the
 * mapper step (partial map, localization, fusion, candidates, J), log the step, then
 * drive to the selected candidate; until the mapper says the mission ends, the step
 * limit is reached, or something fails.
 *
 * Outputs (in cfg->out, created if missing; formats in README and outputs.h; none when
 * cfg->outputs is false, the same mission otherwise: the benchmarks and the mission tests
 * run it that way and read struct mission_summary):
 *   run.jsonl     one JSON object a step, appended as one write() + fsync() per line
 *                 (firmware/atomic.h), so the file always ends with a whole record;
 *   map.txt       the global map (rewritten atomically every snapshot_every steps and
 *                 at the end);
 *   map.svg       the picture (same schedule);
 *   summary.json  the final summary (atomic), also printed as the last stderr lines.
 *
 * Safety: any device error, a move that does not finish, SIGINT/SIGTERM (through
 * mission_stop_flag()) stop the base (quick stop) before the mission returns; the
 * outputs are still written.
 *
 * Memory: the mapper (~10 MB) and the record buffers are static, set up once per run;
 * nothing is allocated during the mission. Not reentrant (one mission a process).
 */
#ifndef NBV_MISSION_H
#define NBV_MISSION_H

#include <signal.h>
#include <stdbool.h>
#include <stdint.h>

#include "firmware/config.h"
#include "firmware/devices.h"

#define MISSION_PATH_CAP      16384u  /* trajectory points kept for map.svg */
#define MISSION_WALLS_CAP     65536u  /* true wall segments drawn in map.svg */
#define MISSION_BLOCKED_MARKS 256u    /* blocked-move stops marked in map.svg */
#define MISSION_RECORD_MAX    262144u /* bytes of one run.jsonl line (64 candidates ~ 40 KB) */
#define MISSION_REST_WAIT_S   5.0     /* after the final stop: wait this long for standstill (s) */
/* blocked = continue: this many blocked moves in a row end the mission anyway (exit 4):
 * the mapper keeps choosing a goal the robot cannot reach, so it is not learning. */
#define MISSION_BLOCKED_RUN_MAX 3u

#define MISSION_TRACE_CAP 1024u /* steps whose (distance, coverage) the summary keeps */
#define MISSION_COV_MARKS 2u    /* coverage marks whose first crossing is recorded */
/* The marks: 90 % and 95 % of the reachable free area (simulated runs). */
extern const double mission_cov_marks[MISSION_COV_MARKS];

/* Coverage after a step's scans against the true distance travelled (simulated runs). */
struct mission_trace_pt {
	double distance_m; /* true distance travelled before the scans */
	double coverage;   /* ground-truth coverage after them */
};

/* How the mission went; filled in whatever the outcome. */
struct mission_summary {
	uint32_t steps;      /* observation positions merged into the map */
	double distance_m;   /* odometry path length */
	double turned_rad;   /* odometry absolute rotation */
	double mission_s;    /* base clock from the first to the last sample */
	double wall_s;       /* wall-clock duration */
	uint32_t map_points; /* |M| at the end */
	double free_area_m2; /* known free area at the end */
	char end[32];        /* why it stopped: an explore_end name, or "device_failure",
				"safety_stop", "interrupted", "error" */
	int status;          /* NBV_OK or the error that ended it */
	int exit_code;       /* enum nbv_exit */
	char message[256];   /* the reason in words (for stderr) */
	bool truth;          /* the fields below are known (simulated run) */
	struct dev_truth_metrics tm;
	double pose_err_m;      /* final |estimated - true| position */
	double pose_err_rad;    /* final heading error */
	uint32_t blocked_moves; /* moves stopped at an obstacle that the mission continued after */
	uint32_t icp_fallbacks; /* global alignments that failed (the odometry pose was kept) */
	/* simulated runs: */
	double true_distance_m;                  /* true path length */
	double dist_to_cov_m[MISSION_COV_MARKS]; /* true distance when coverage first reached
						    mission_cov_marks[i], -1: never */
	double max_pose_err_m;                   /* largest position error at any step */
	uint32_t n_trace;                        /* trace[0..n_trace): the first steps */
	struct mission_trace_pt trace[MISSION_TRACE_CAP];
};

/* The flag SIGINT/SIGTERM handlers set; the mission polls it every control cycle. */
volatile sig_atomic_t *mission_stop_flag(void);

/* Install SIGINT and SIGTERM handlers that set the stop flag. */
void mission_install_signals(void);

/*
 * Run the whole mission on the opened devices. Returns the exit code (also in
 * out->exit_code): NBV_EXIT_OK when it ended by a mission rule (no candidate, low
 * gain, step limit, cannot turn, map full), NBV_EXIT_DEVICE, NBV_EXIT_SAFETY or
 * NBV_EXIT_ERROR (outputs could not be written).
 */
int mission_run(const struct nbv_config *cfg, struct nbv_devices *dev, struct mission_summary *out);

/*
 * dev_open(cfg), mission_run, dev_close: the whole of `nbvmap explore` minus its messages,
 * for the benchmarks and tests (with cfg->outputs false they run the same mission and
 * read *out). Returns the exit code; a device that does not open gives NBV_EXIT_USAGE
 * (simulator configuration) or NBV_EXIT_DEVICE with the reason in out->message.
 */
int mission_run_config(const struct nbv_config *cfg, struct mission_summary *out);

/* The mapper of the mission that ran last (its map and pose stay until the next one). */
struct mapper;
struct mapper *mission_mapper(void);

#endif
