/*
 * CARMEN log lines (SPEC 6): the recorded-laser format of the Radish data sets, read by
 * `nbvmap match` and written by `nbvsim scan`.
 *
 * Grammar (one record a line, fields separated by blanks; "old" laser lines, no
 * field-of-view field; ranges in metres, poses in metres / radians, timestamps in s):
 *   FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname
 *          logger_timestamp
 *   ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp
 * Lines starting with '#', PARAM, NEFF, SYNC, other message names and blank lines are
 * recognised as CARMEN_OTHER and skipped. An embedded NUL ends the line. Examples (these
 * are tests):
 *   "FLASER 3 1.0 2.5 81.9 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0" -> 3 beams
 *   "ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25"                        -> odometry
 *   "FLASER 3 1.0 2.5 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0"      -> error: a range is
 *       missing, so "host" sits where ipc_timestamp belongs
 *
 * Beam angles are not in the line (sensor frame, x forward, counter-clockwise):
 *   - 180, 181, 360, 361 beams follow CARMEN's reader: the fan starts at -90 degrees;
 *     180 beams span 179 degrees, 360 span 179.5 (steps 1 and 0.5), 181 and 361 span 180;
 *   - 101, 201, 401 beams are the LMS 100-degree variants (1, 0.5, 0.25 degree steps):
 *     the fan spans 100 degrees from -50, the layout of scan_init_lms(100, res);
 *   - any other count n >= 2 spans 180 degrees from -90 (step 180 / (n - 1)), CARMEN's
 *     default field of view; a single beam makes no fan and is refused by
 *     carmen_laser_to_scan.
 *
 * Beams without a range (no echo and the other LMS special values) are written as the
 * device maximum (max_range_m, e.g. 8.183 or 81.83, as CARMEN's logger does) and read
 * back as SCAN_BEAM_NO_ECHO when >= max_range_m. Ranges <= 0 read as SCAN_BEAM_ERROR
 * and errors are written as 0, so a failed measurement never turns into free space.
 */
#ifndef NBV_CARMEN_H
#define NBV_CARMEN_H

#include <stddef.h>

#include "core/geom.h"
#include "core/scan.h"

#define CARMEN_HOST_LEN 32u  /* host name kept (longer ones are cut) */
#define CARMEN_ERR_LEN  128u /* one parse-error reason (the longest is ~100 chars) */
/* Longest line accepted and written, newline included: 401 ranges of ~8 characters and
 * the poses with room to spare (a buffer of CARMEN_LINE_MAX + 1 bytes holds any line). */
#define CARMEN_LINE_MAX 8192u
/* Longest number token: -DBL_MAX written with %.6f is 317 characters, so every value
 * carmen_format_flaser writes reads back. */
#define CARMEN_NUM_MAX 330u

enum carmen_kind {
	CARMEN_OTHER = 0, /* comment, PARAM, NEFF, unknown message: skip */
	CARMEN_FLASER = 1,
	CARMEN_ODOM = 2,
};

struct carmen_laser {
	unsigned n_beams;
	double range_m[SCAN_MAX_BEAMS];
	struct pose2 pose;      /* laser pose (in "corrected" logs: the SLAM pose) */
	struct pose2 odom_pose; /* the odometry field (in corrected logs: the same pose) */
	double ipc_t_s, logger_t_s;
	char host[CARMEN_HOST_LEN];
};

struct carmen_odom {
	struct pose2 pose; /* raw odometry pose */
	double tv_mps, rv_radps, accel_mps2;
	double ipc_t_s, logger_t_s;
	char host[CARMEN_HOST_LEN];
};

struct carmen_record {
	enum carmen_kind kind;
	union {
		struct carmen_laser laser;
		struct carmen_odom odom;
	} u;
	char err[CARMEN_ERR_LEN]; /* reason when the parse failed */
};

/*
 * Parse one line (len bytes, need not be NUL-terminated; a trailing newline is fine).
 * Returns the kind (>= 0) with *out filled, or NBV_EPARSE with out->err set to the first
 * problem in reading order, e.g. "FLASER: only 2 of 3 ranges", "FLASER: range 2 of 3 is
 * not a number", "FLASER: hostname missing (2 beams need 13 fields, got 11)".
 */
int carmen_parse_line(const char *line, size_t len, struct carmen_record *out);

/*
 * Sensor-frame start angle and step (rad) of a CARMEN scan of n beams (the convention
 * above). Returns NBV_OK, or NBV_EINVAL for n < 2, n > SCAN_MAX_BEAMS or NULL outputs.
 */
int carmen_beam_angles(unsigned n, double *start_rad, double *step_rad);

/*
 * Fill *s from a laser record: angles from carmen_beam_angles(), t_s = logger timestamp,
 * r_max_m = r_max_m. Per beam, in this order: a range <= 0 or not finite is
 * SCAN_BEAM_ERROR (a failed measurement, not free space); >= max_range_m (the logger's
 * "no echo" value, e.g. 81.83 or 8.183) is SCAN_BEAM_NO_ECHO; above r_max_m is
 * SCAN_BEAM_OUT_OF_RANGE (range kept); else SCAN_BEAM_OK. range_m is 0 where there is
 * no range. Returns NBV_OK or NBV_EINVAL (n_beams < 2 or > SCAN_MAX_BEAMS, r_max_m or
 * max_range_m not > 0, NULL pointers).
 */
int carmen_laser_to_scan(const struct carmen_laser *l, double max_range_m, double r_max_m,
			 struct scan *s);

/*
 * Format a scan as one FLASER line, with the trailing newline, into buf (cap bytes):
 * laser pose and odometry pose in their fields, t_s as both timestamps, host as the
 * hostname (NULL or "" -> "nbv"). Beams with status OK or OUT_OF_RANGE and a finite
 * range > 0 are written with their range (mm resolution); SCAN_BEAM_ERROR beams as 0, so
 * they read back as errors; all others (no echo, the other LMS special values) as
 * max_range_m, so carmen_laser_to_scan() with the same max_range_m reads them as no
 * echo. A range below 0.5 mm is written as 0 and reads back as an error. Returns the
 * length written (> 0), NBV_EFULL if the line does not fit cap or CARMEN_LINE_MAX, or
 * NBV_EINVAL (no beams, more than SCAN_MAX_BEAMS, a pose, t_s or max_range_m not finite
 * or max_range_m <= 0, a blank in host, NULL pointers).
 */
int carmen_format_flaser(const struct scan *s, struct pose2 laser, struct pose2 odom, double t_s,
			 double max_range_m, const char *host, char *buf, size_t cap);

#endif
