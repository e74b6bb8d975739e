/*
 * Small text formats the simulator and the programs share (SPEC 6).
 *
 * CARMEN FLASER lines (front laser with poses):
 *
 *     FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname
 *            logger_timestamp
 *
 * ranges in metres, poses in metres / radians, timestamps in seconds. Beam angles are
 * not in the line; CARMEN's convention fixes them: 180 and 360 beams span 179 and 179.5
 * degrees (steps 1 and 0.5), 181 and 361 span 180; 101, 201 and 401 beams are the
 * LMS 100-degree variants. Other counts: an even n spans 180 (n - 1) / n degrees, an odd
 * n spans 180 degrees. The scan is centred on the laser's heading. Beams without a
 * range (no echo and the other LMS special values) are written as the device maximum
 * (nodata_m, e.g. 8.183 or 81.83, as CARMEN logs do) and read back as SCAN_BEAM_NO_ECHO
 * when >= nodata_m; ranges above the mission r_max read back as SCAN_BEAM_OUT_OF_RANGE.
 *
 * Example (3 beams would not be a real LMS; the tests use 181):
 *     "FLASER 3 1.000 2.500 8.183 0.5 0.25 1.570796 0.5 0.25 1.570796 12.5 nbvsim 12.5"
 *
 * Point lists ("x y [more columns]" per line, '#' comments, blank lines ignored): the
 * map.txt of the controller (x y sigma) and trajectory files (x y theta).
 */
#ifndef NBV_SIM_TEXTIO_H
#define NBV_SIM_TEXTIO_H

#include <stddef.h>
#include <stdio.h>

#include "core/geom.h"
#include "core/scan.h"
#include "sim/world.h"

#define SIM_FLASER_LINE_MAX 8192u /* 401 ranges of up to 10 characters plus the poses */
#define SIM_FLASER_HOST_MAX 32u

struct sim_flaser {
	struct scan scan;   /* ranges, statuses, angles, t_s = logger timestamp */
	struct pose2 laser; /* laser pose (m, rad) */
	struct pose2 odom;  /* odometry pose */
	double ipc_t_s;     /* ipc_timestamp */
	double logger_t_s;  /* logger_timestamp */
	char host[SIM_FLASER_HOST_MAX];
};

/*
 * Sensor-frame start angle and step (rad) of a CARMEN scan of n beams. NBV_OK, or
 * NBV_EINVAL for n == 0 or n > SCAN_MAX_BEAMS.
 */
int sim_flaser_angles(unsigned n, double *start_rad, double *step_rad);

/*
 * Format one FLASER line (with a trailing newline) into buf. Returns the length
 * (> 0) or NBV_EFULL if it does not fit, NBV_EINVAL for bad arguments.
 */
int sim_flaser_format(char *buf, size_t len, const struct scan *s, double nodata_m,
		      struct pose2 laser, struct pose2 odom, double t_s, const char *host);

/*
 * Parse one FLASER line (len bytes, a trailing newline allowed). r_max_m goes into the
 * scan; ranges >= nodata_m are no-echo beams. NBV_OK; NBV_EPARSE with a reason in diag
 * (line 0: the caller knows the line number); NBV_EUNSUP for other message types.
 */
int sim_flaser_parse(const char *line, size_t len, double r_max_m, double nodata_m,
		     struct sim_flaser *out, struct sim_diag *diag);

/*
 * Parse a point list: up to cap rows of at least two numbers; xy[k] gets columns 1-2
 * and, if third is not NULL, third[k] column 3 (0 when absent). *n gets the row count.
 * NBV_OK; NBV_EPARSE (diag: file, line, reason); NBV_EFULL when more than cap rows.
 */
int sim_points_parse(const char *buf, size_t len, const char *file, struct vec2 *xy, double *third,
		     size_t cap, size_t *n, struct sim_diag *diag);

#endif
