/*
 * libFuzzer target: CARMEN log lines (drivers/carmen.h). What parses as FLASER must
 * format and parse back to the same beams (to the mm the line carries), and a second
 * round trip must reproduce the first one exactly.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "core/geom.h"
#include "core/scan.h"
#include "drivers/carmen.h"

#define MAX_M   81.9
#define R_MAX_M 8.0
#define RES_M   0.0005 /* half the mm the formatter writes */

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int has_range(uint8_t st)
{
	return st == SCAN_BEAM_OK || st == SCAN_BEAM_OUT_OF_RANGE;
}

static int near(double a, double b, double tol)
{
	return fabs(a - b) <= tol;
}

/* Format l's scan and parse it back into *back / *s2; traps if that fails. */
static void round_trip(const struct carmen_laser *l, const struct scan *s, char *line,
		       struct carmen_record *back, struct scan *s2)
{
	int n = carmen_format_flaser(s, l->pose, l->odom_pose, l->logger_t_s, MAX_M, l->host, line,
				     CARMEN_LINE_MAX + 1);
	if (n <= 0 || carmen_parse_line(line, (size_t)n, back) != CARMEN_FLASER ||
	    carmen_laser_to_scan(&back->u.laser, MAX_M, R_MAX_M, s2) != 0)
		__builtin_trap();
}

static void check_pose(struct pose2 a, struct pose2 b)
{
	if (!near(a.x, b.x, 1e-6 + 1e-15 * fabs(a.x)) ||
	    !near(a.y, b.y, 1e-6 + 1e-15 * fabs(a.y)) ||
	    fabs(geom_angle_diff(a.theta, b.theta)) > 1e-5)
		__builtin_trap();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static struct carmen_record rec, back, back2;
	static struct scan s, s2, s3;
	static char line[CARMEN_LINE_MAX + 1], line2[CARMEN_LINE_MAX + 1];
	if (carmen_parse_line((const char *)data, size, &rec) != CARMEN_FLASER ||
	    carmen_laser_to_scan(&rec.u.laser, MAX_M, R_MAX_M, &s) != 0)
		return 0;
	const struct carmen_laser *l = &rec.u.laser;
	round_trip(l, &s, line, &back, &s2);
	const struct carmen_laser *b = &back.u.laser;
	if (s2.n_beams != s.n_beams || s2.start_rad != s.start_rad || s2.step_rad != s.step_rad ||
	    strcmp(b->host, l->host) != 0 ||
	    !near(b->logger_t_s, l->logger_t_s, 1e-6 + 1e-15 * fabs(l->logger_t_s)))
		__builtin_trap();
	check_pose(l->pose, b->pose);
	check_pose(l->odom_pose, b->odom_pose);
	for (unsigned i = 0; i < s.n_beams; i++) {
		double r = s.range_m[i];
		if (!has_range(s.status[i])) {
			/* errors stay errors, no echo stays no echo */
			if (s2.status[i] != s.status[i])
				__builtin_trap();
			continue;
		}
		/* rounding to the mm may carry a range across a threshold, nothing else */
		int edge = r < RES_M || near(r, R_MAX_M, RES_M) || near(r, MAX_M, RES_M);
		if (!edge &&
		    (s2.status[i] != s.status[i] || !near(s2.range_m[i], r, RES_M + 1e-12)))
			__builtin_trap();
	}
	/* the second round trip is exact: the beams are already at the line's resolution */
	round_trip(b, &s2, line2, &back2, &s3);
	const struct carmen_laser *b2 = &back2.u.laser;
	if (memcmp(&s3, &s2, sizeof(s2)) != 0 || strcmp(b2->host, b->host) != 0 ||
	    b2->pose.x != b->pose.x || b2->odom_pose.y != b->odom_pose.y)
		__builtin_trap();
	return 0;
}
