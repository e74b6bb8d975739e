/*
 * CARMEN log lines (SPEC 6): the recorded-laser format of the Radish data sets, read by
 * `nbvmap match` and written by `nbvsim scan`.
 *
 * Grammar (one record a line, fields separated by blanks; "old" laser lines, no
 * field-of-view field):
 *   FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp host logger_ts
 *   ODOM x y theta tv rv accel ipc_timestamp host logger_ts
 * Lines starting with '#', PARAM, NEFF, SYNC and other message names are recognised as
 * CARMEN_OTHER and skipped. Examples (these are tests):
 *   "FLASER 3 1.0 2.5 81.9 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0" -> 3 beams
 *   "ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25"                        -> odometry
 *   "FLASER 3 1.0 2.5 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0"      -> error (fields)
 *
 * Beam angles follow CARMEN's reader: the fan starts at -90 degrees; 180 beams span
 * 179 degrees, 360 span 179.5, 181 and 361 (and any other count) span 180.
 */
#ifndef NBV_CARMEN_H
#define NBV_CARMEN_H

#include <stddef.h>

#include "core/geom.h"
#include "core/scan.h"

#define CARMEN_HOST_LEN 32u   /* host name kept (longer ones are cut) */
#define CARMEN_ERR_LEN  96u   /* one parse-error reason */
#define CARMEN_LINE_MAX 8192u /* longest line accepted: 401 ranges of ~8 chars + poses */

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
 * Returns the kind (>= 0) with *out filled, or NBV_EPARSE with out->err set.
 */
int carmen_parse_line(const char *line, size_t len, struct carmen_record *out);

/*
 * Fill *s from a laser record with CARMEN's beam-angle convention. Ranges <= 0, not
 * finite, or >= max_range_m (the logger's "no echo" value, e.g. 81.9 or 50) become
 * SCAN_BEAM_NO_ECHO; ranges above r_max_m become SCAN_BEAM_OUT_OF_RANGE.
 * Returns NBV_OK or NBV_EINVAL (no beams, more than SCAN_MAX_BEAMS).
 */
int carmen_laser_to_scan(const struct carmen_laser *l, double max_range_m, double r_max_m,
			 struct scan *s);

/*
 * Format a scan as an FLASER line (no newline) into buf (cap bytes), with the given
 * laser pose in both pose fields and timestamp t_s. Invalid beams are written as
 * max_range_m. Returns the length written (> 0) or NBV_EFULL if cap is too small.
 */
int carmen_format_flaser(const struct scan *s, struct pose2 pose, double t_s, double max_range_m,
			 const char *host, char *buf, size_t cap);

#endif
