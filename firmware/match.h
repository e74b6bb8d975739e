/*
 * Scan matching on a recorded CARMEN log (`nbvmap match`, issue 9): consecutive scans are
 * aligned by ICP from the raw-odometry guess, and where the log's laser poses are a
 * reference (the "corrected" Radish logs), the relative pose error of every pair is
 * measured against it, and the raw odometry's error beside it.
 *
 * Raw odometry: in the corrected logs the FLASER pose and its odometry field both hold
 * the SLAM pose, so the guess is rebuilt from the ODOM lines: the last ODOM pose before
 * each FLASER is the robot's raw odometry at that scan. Logs without ODOM lines use the
 * FLASER odometry field. PARAM robot_frontlaser_offset (m, forward) moves the odometry
 * motion to the laser.
 */
#ifndef NBV_MATCH_H
#define NBV_MATCH_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "core/geom.h"
#include "core/icp.h"
#include "core/scan.h"
#include "drivers/carmen.h"

#define MATCH_MAX_PAIRS 20000u /* scan pairs per log kept for statistics (Radish logs: < 1000) */

struct match_params {
	struct icp_params icp;
	double max_range_m; /* ranges at or above are "no echo" (logger's max value) */
	double r_max_m;     /* ranges above are not used */
	unsigned limit;     /* stop after this many pairs (0: all) */
	unsigned reps;      /* time each match as the fastest of reps runs (0, 1: one run) */
};

/* One matched pair of consecutive scans: all poses are of scan k in scan k-1's frame. */
struct match_pair {
	struct pose2 odom;   /* raw-odometry guess */
	struct pose2 icp;    /* ICP result (the guess again when invalid) */
	struct pose2 ref;    /* reference relative pose from the log's laser poses */
	bool valid;          /* ICP result valid */
	unsigned iterations; /* ICP iterations */
	unsigned pairs;      /* correspondences */
	double residual_m;   /* ICP residual */
	double time_us;      /* wall time of the icp_match_scans() call */
};

/* Error statistics over the pairs, ICP and odometry alone. */
struct match_stats {
	unsigned n_pairs, n_valid;
	double icp_med_m, icp_p95_m, icp_med_deg, icp_p95_deg, icp_over_10cm;
	double odo_med_m, odo_p95_m, odo_med_deg, odo_p95_deg, odo_over_10cm;
	double time_med_us, time_mean_us, time_p95_us;
};

/* Everything one run needs (about 2 MB: static or heap at start-up). */
struct match_run {
	struct match_params p;
	struct match_pair pair[MATCH_MAX_PAIRS];
	unsigned n_pairs;
	unsigned n_scans;
	struct pose2 traj[MATCH_MAX_PAIRS + 1]; /* ICP trajectory (first scan at its log pose) */
	double traj_t[MATCH_MAX_PAIRS + 1];
	double err_m[MATCH_MAX_PAIRS], err_rad[MATCH_MAX_PAIRS]; /* scratch for statistics */
	struct icp_scan_workspace ws;
	struct scan prev, cur;
	char err[256]; /* reason of a failed run: file:line and why */
};

/*
 * One pass over a CARMEN log (plain or gzip), one FLASER scan at a time with its raw
 * odometry (rebuilt as described above, moved to the laser) and the log's laser pose. The
 * one reader of logs for `nbvmap match` and `nbvmap slam`.
 */
struct match_reader {
	void *gz; /* gzFile */
	const char *path;
	unsigned lineno;
	long pos;          /* uncompressed offset after the last line (NUL-byte check) */
	struct pose2 odom; /* last ODOM pose */
	bool have_odom;
	double laser_off_m; /* PARAM robot_frontlaser_offset */
	double max_range_m, r_max_m;
	struct carmen_record rec;
	char line[CARMEN_LINE_MAX + 2];
	char err[256]; /* reason of a failure: file:line and why */
};

/* Open path; NBV_OK or NBV_ENOENT (r->err says why). */
int match_reader_open(struct match_reader *r, const char *path, double max_range_m, double r_max_m);
/*
 * Next ODOM or FLASER record into r->rec (ODOM also updates r->odom; PARAM
 * robot_frontlaser_offset sets r->laser_off_m). Returns CARMEN_ODOM, CARMEN_FLASER, 0 at
 * the end, or NBV_EPARSE as match_reader_next().
 */
int match_reader_record(struct match_reader *r);
/*
 * Next laser scan into *s, with the raw odometry pose of the laser (*odom), the log's
 * laser pose (*ref) and the logger timestamp (*t_s). Returns 1 (a scan), 0 (end of the
 * log) or NBV_EPARSE (a bad line or a broken / cut gzip stream; r->err says file:line:
 * why).
 */
int match_reader_next(struct match_reader *r, struct scan *s, struct pose2 *odom, struct pose2 *ref,
		      double *t_s);
void match_reader_close(struct match_reader *r);

/* Defaults for real logs: point-to-line ICP, r_max 40 m, no echo at >= 80 m, sigma 0.01. */
void match_params_default(struct match_params *p);

/*
 * Read the CARMEN log at path (plain or gzip) and match every consecutive scan pair.
 * Returns NBV_OK, NBV_ENOENT (cannot open), NBV_EPARSE (malformed line; run->err says
 * file:line: reason) or NBV_EFULL (more than MATCH_MAX_PAIRS pairs; the first ones are
 * kept and matched, run->err says so).
 */
int match_log(struct match_run *run, const char *path);

/* The topics `match --bag` reads. */
struct match_topics {
	const char *scan; /* sensor_msgs/LaserScan, "/scan" */
	const char *odom; /* nav_msgs/Odometry (or PoseStamped), "/odom"; without it the
			     odom -> base_link transforms of /tf */
	const char *ref;  /* reference poses (Odometry or PoseStamped), e.g. Stage's
			     "/base_pose_ground_truth"; without them the odometry */
};

/*
 * The same on a ROS bag (drivers/rosbag.h; uncompressed, bz2 or lz4 chunks), in the
 * bag's order: the latest odometry and reference message before each scan are its
 * odometry and reference pose, a base_link -> laser transform on any tf topic its laser
 * offset. Errors as match_log ("bag: message N on /topic: why", or the reader's).
 */
int match_bag(struct match_run *run, const char *path, const struct match_topics *tp);

/* Statistics of the pairs matched so far. */
void match_stats(struct match_run *run, struct match_stats *st);

/* Relative pose error of estimate e against reference r: translation (m) and |angle|. */
void match_pose_error(struct pose2 e, struct pose2 r, double *err_m, double *err_rad);

/* Write the trajectory (t x y theta) and the per-pair table. NBV_OK or an error. */
int match_write_outputs(const struct match_run *run, const char *dir);

#endif
