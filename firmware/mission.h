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
/* Driving with eyes open: a localized correction farther than these from odometry is
 * refused (between two localizations at a few Hz odometry cannot be that wrong). */
#define MISSION_DRIVE_MAX_DXY_M   0.05
#define MISSION_DRIVE_MAX_DTH_RAD 0.03
/* A streamed point within this of a map point is known (the plan accounts for it). */
#define MISSION_KNOWN_M 0.15
/* The protective field looks this far beyond the braking distance along the path. */
#define MISSION_FIELD_AHEAD_M 1.0

#define MISSION_TRACE_CAP 1024u /* steps whose (distance, coverage) the summary keeps */
#define MISSION_COV_MARKS 2u    /* coverage marks whose first crossing is recorded */
/* The marks: 90 % and 95 % of the reachable free area (simulated runs). */
extern const double mission_cov_marks[MISSION_COV_MARKS];

/* Coverage after a step's scans against the true distance travelled (simulated runs). */
struct mission_trace_pt {
	double distance_m; /* true distance travelled before the scans */
	double coverage;   /* ground-truth coverage after them */
};

#define MISSION_FRONTIER_CELLS 16384u /* frontier cells examined at the end */
#define MISSION_FRONTIERS_MAX  32u    /* clusters listed in the summary (largest first) */
#define MISSION_FRONTIER_MIN   3u     /* cells: smaller clusters are noise, not listed */
#define MISSION_FRONTIER_GOALS 32u    /* frontier goals the mission drives to itself */
#define MISSION_FRONTIER_SEP_M 1.0    /* a goal this close to a tried one is not retried */

/* A connected set of frontier cells (free next to unknown) left at the end. */
struct mission_frontier {
	struct vec2 at;   /* the cell nearest the cluster's centroid (world) */
	uint32_t cells;   /* raster cells in the cluster */
	char verdict[24]; /* "reachable", "no_path" (no clear way in the planner's window),
			     "outside_window", "tried" (driven to, still a frontier),
			     "plan_failed" (a way exists, not in REACH_MAX_LEGS legs) */
	double path_m;    /* planned path length when reachable, else -1 */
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
	uint32_t protective_stops; /* moves stopped because a new obstacle came near the path */
	uint32_t recoveries;       /* back-offs after a blocked move or where it could not turn */
	uint32_t drive_scans;      /* scans streamed while moving */
	uint32_t drive_localized;  /* of which localized against the map (pose corrected) */
	uint32_t drive_loc_failed; /* localization attempts that kept the odometry */
	/* capacities (issue 18): what was lost at a compile-time limit, never silently */
	uint32_t points_dropped; /* new map points refused by the full point map */
	uint32_t raster_dropped; /* raster writes beyond its extent (since this process) */
	/* simulated runs: */
	double true_distance_m;                  /* true path length */
	double dist_to_cov_m[MISSION_COV_MARKS]; /* true distance when coverage first reached
						    mission_cov_marks[i], -1: never */
	double max_pose_err_m;                   /* largest position error at any step */
	uint32_t frontier_goals;                 /* frontier goals driven to after the mapper
						    found nothing worth its criterion */
	uint32_t frontier_cells;                 /* frontier cells in the map at the end */
	uint32_t n_frontiers;                    /* frontiers[0..n): clusters, largest first */
	uint32_t frontiers_total;                /* clusters of >= MISSION_FRONTIER_MIN cells */
	struct mission_frontier frontiers[MISSION_FRONTIERS_MAX];
	uint32_t n_trace; /* trace[0..n_trace): the first steps */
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
