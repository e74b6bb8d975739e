#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/carmen.h"

static struct carmen_record rec;

static int parse(const char *s)
{
	return carmen_parse_line(s, strlen(s), &rec);
}

static void test_header_examples(void **state)
{
	(void)state;
	assert_int_equal(parse("FLASER 3 1.0 2.5 81.9 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0\n"),
			 CARMEN_FLASER);
	assert_int_equal(rec.u.laser.n_beams, 3);
	assert_true(fabs(rec.u.laser.range_m[1] - 2.5) < 1e-12);
	assert_true(fabs(rec.u.laser.pose.theta - 0.3) < 1e-12);
	assert_string_equal(rec.u.laser.host, "host");
	assert_int_equal(parse("ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25"), CARMEN_ODOM);
	assert_true(fabs(rec.u.odom.pose.x - 1.0) < 1e-12);
	assert_true(fabs(rec.u.odom.ipc_t_s - 3.25) < 1e-12);
	assert_int_equal(parse("FLASER 3 1.0 2.5 0.1 0.2 0.3 0.1 0.2 0.3 5.0 host 5.0"),
			 NBV_EPARSE);
	/* a range is missing, so the hostname sits where ipc_timestamp belongs */
	assert_string_equal(
		rec.err, "FLASER: ipc_timestamp is not a number (3 beams need 14 fields, got 13)");
}

static void test_other_and_errors(void **state)
{
	(void)state;
	assert_int_equal(parse("# message formats defined"), CARMEN_OTHER);
	assert_int_equal(parse("PARAM robot_frontlaser_offset 0.0 nohost 0"), CARMEN_OTHER);
	assert_int_equal(parse("NEFF 1 2 3"), CARMEN_OTHER);
	assert_int_equal(parse("   \t\r\n"), CARMEN_OTHER);
	/* an embedded NUL ends the line */
	const char nul[] = "ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25\0garbage";
	assert_int_equal(carmen_parse_line(nul, sizeof(nul) - 1, &rec), CARMEN_ODOM);
	/* control bytes: binary data, not a record nor an "other" line */
	assert_int_equal(parse("\x01\x02\x7F junk"), NBV_EPARSE);
	assert_non_null(strstr(rec.err, "binary data"));
}

/* Every refused line says why, naming the first problem in reading order. */
static void test_bad_lines(void **state)
{
	(void)state;
	static const struct {
		const char *line;
		int rc;
		const char *reason;
	} t[] = {
		/* records that are not errors: the kind says what they are */
		{"ODOM 0 0 0 0 0 0 1.0 pippo 1.0", CARMEN_ODOM, ""},
		{"", CARMEN_OTHER, ""},
		{"FLASER", NBV_EPARSE, "FLASER: beam count missing"},
		{"FLASER 0 1 2 3 4 5 6 7 h 8", NBV_EPARSE,
		 "FLASER: beam count is not an integer in 1..401"},
		{"FLASER 2.5 1 1", NBV_EPARSE, "FLASER: beam count is not an integer in 1..401"},
		{"FLASER 500 1", NBV_EPARSE, "FLASER: beam count is not an integer in 1..401"},
		{"FLASER 402", NBV_EPARSE, "FLASER: beam count is not an integer in 1..401"},
		{"FLASER 3 1 2", NBV_EPARSE, "FLASER: only 2 of 3 ranges"},
		{"FLASER 3 1 x 2", NBV_EPARSE,
		 "FLASER: range 2 of 3 is not a number (3 beams need 14 fields, got 5)"},
		{"FLASER 2 1 x 0 0 0 0 0 0 0 h 0", NBV_EPARSE,
		 "FLASER: range 2 of 2 is not a number"},
		{"FLASER 2 1 nan 0 0 0 0 0 0 1.0 h 1.0", NBV_EPARSE,
		 "FLASER: range 2 of 2 is not a number"},
		{"FLASER 2 1 2 0 0 0 0 0", NBV_EPARSE,
		 "FLASER: odom_theta missing (2 beams need 13 fields, got 9)"},
		{"FLASER 2 1 1 0 0 nan 0 0 0 0 h 0", NBV_EPARSE, "FLASER: theta is not a number"},
		{"FLASER 2 1 1 0 0 0 0 0 0 t h 0", NBV_EPARSE,
		 "FLASER: ipc_timestamp is not a number"},
		{"FLASER 2 1 2 0 0 0 0 0 0 1.0", NBV_EPARSE,
		 "FLASER: hostname missing (2 beams need 13 fields, got 11)"},
		{"FLASER 2 1 2 0 0 0 0 0 0 1.0 h", NBV_EPARSE,
		 "FLASER: logger_timestamp missing (2 beams need 13 fields, got 12)"},
		{"FLASER 2 1 2 0 0 0 0 0 0 1.0 h x", NBV_EPARSE,
		 "FLASER: logger_timestamp is not a number"},
		{"FLASER 2 1 2 0 0 0 0 0 0 1.0 h 1.0 extra", NBV_EPARSE,
		 "FLASER: extra fields after logger_timestamp (2 beams need 13 fields, got 14)"},
		{"ODOM 1 2 3", NBV_EPARSE, "ODOM: tv missing (needs 10 fields, got 4)"},
		{"ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25 extra", NBV_EPARSE,
		 "ODOM: extra fields after logger_timestamp (needs 10 fields, got 11)"},
		{"ODOM 1 2 0.5 0.1 0 q 3.25 pippo 3.25", NBV_EPARSE, "ODOM: accel is not a number"},
	};
	for (size_t k = 0; k < sizeof(t) / sizeof(t[0]); k++) {
		int rc = parse(t[k].line);
		if (rc != t[k].rc || strcmp(rec.err, t[k].reason) != 0)
			fprintf(stderr, "case %zu '%s': %d '%s'\n", k, t[k].line, rc, rec.err);
		assert_int_equal(rc, t[k].rc);
		assert_string_equal(rec.err, t[k].reason);
	}

	/* more fields than any FLASER line has, and a line longer than the limit */
	static char big[CARMEN_LINE_MAX + 64];
	size_t n = (size_t)snprintf(big, sizeof(big), "FLASER 401");
	for (unsigned i = 0; i < 401 + 9 + 5; i++)
		n += (size_t)snprintf(big + n, sizeof(big) - n, " 1");
	assert_int_equal(carmen_parse_line(big, n, &rec), NBV_EPARSE);
	assert_string_equal(rec.err, "FLASER: extra fields after logger_timestamp (401 beams "
				     "need 412 fields, got more than 413)");
	memset(big, ' ', sizeof(big));
	assert_int_equal(carmen_parse_line(big, CARMEN_LINE_MAX + 1, &rec), NBV_EPARSE);
	assert_string_equal(rec.err, "line longer than 8192 bytes");
	assert_int_equal(carmen_parse_line(big, CARMEN_LINE_MAX, &rec), CARMEN_OTHER);
}

static void test_beam_convention(void **state)
{
	(void)state;
	static struct carmen_laser l;
	static struct scan s, lms;
	memset(&l, 0, sizeof(l));
	static const struct {
		unsigned n;
		double first_deg, last_deg;
	} t[] = {
		{180, -90.0, 89.0}, {181, -90.0, 90.0}, {360, -90.0, 89.5}, {361, -90.0, 90.0},
		{101, -50.0, 50.0}, {201, -50.0, 50.0}, {401, -50.0, 50.0}, {2, -90.0, 90.0},
		{7, -90.0, 90.0},   {400, -90.0, 90.0},
	};
	for (size_t k = 0; k < sizeof(t) / sizeof(t[0]); k++) {
		l.n_beams = t[k].n;
		for (unsigned i = 0; i < l.n_beams; i++)
			l.range_m[i] = 1.0;
		assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
		assert_int_equal(s.n_beams, t[k].n);
		assert_true(fabs(geom_rad2deg(scan_beam_angle(&s, 0)) - t[k].first_deg) < 1e-9);
		assert_true(fabs(geom_rad2deg(scan_beam_angle(&s, t[k].n - 1)) - t[k].last_deg) <
			    1e-9);
		double a, st;
		assert_int_equal(carmen_beam_angles(t[k].n, &a, &st), NBV_OK);
		assert_true(a == s.start_rad && st == s.step_rad);
	}
	/* the LMS 100-degree variants are exactly the layout of scan_init_lms */
	static const double res[] = {1.0, 0.5, 0.25};
	for (unsigned k = 0; k < 3; k++) {
		assert_int_equal(scan_init_lms(&lms, 100, res[k], 8.0), NBV_OK);
		l.n_beams = lms.n_beams;
		assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
		assert_true(s.start_rad == lms.start_rad && s.step_rad == lms.step_rad);
	}
	/* and the 180-degree ones agree with it to rounding */
	for (unsigned k = 0; k < 2; k++) {
		assert_int_equal(scan_init_lms(&lms, 180, res[k], 8.0), NBV_OK);
		l.n_beams = lms.n_beams;
		assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
		assert_true(fabs(s.start_rad - lms.start_rad) < 1e-15);
		assert_true(fabs(s.step_rad - lms.step_rad) < 1e-15);
	}
	double a, st;
	assert_int_equal(carmen_beam_angles(0, &a, &st), NBV_EINVAL);
	assert_int_equal(carmen_beam_angles(1, &a, &st), NBV_EINVAL);
	assert_int_equal(carmen_beam_angles(402, &a, &st), NBV_EINVAL);

	l.n_beams = 6;
	l.range_m[0] = 0.0;
	l.range_m[1] = 81.9;
	l.range_m[2] = 9.0;
	l.range_m[3] = 3.0;
	l.range_m[4] = -1.0;
	l.range_m[5] = 100.0;
	l.logger_t_s = 4.5;
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
	/* zero and negative ranges are failed measurements, not free space */
	assert_int_equal(s.status[0], SCAN_BEAM_ERROR);
	assert_int_equal(s.status[1], SCAN_BEAM_NO_ECHO);
	assert_int_equal(s.status[2], SCAN_BEAM_OUT_OF_RANGE);
	assert_true(s.range_m[2] == 9.0);
	assert_int_equal(s.status[3], SCAN_BEAM_OK);
	assert_true(s.range_m[3] == 3.0);
	assert_int_equal(s.status[4], SCAN_BEAM_ERROR);
	assert_int_equal(s.status[5], SCAN_BEAM_NO_ECHO);
	assert_true(s.range_m[0] == 0.0 && s.range_m[1] == 0.0 && s.range_m[5] == 0.0);
	assert_true(s.t_s == 4.5 && s.r_max_m == 8.0);
	assert_int_equal(carmen_laser_to_scan(&l, 0.0, 8.0, &s), NBV_EINVAL);
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 0.0, &s), NBV_EINVAL);
	l.n_beams = 1;
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_EINVAL);
	l.n_beams = 0;
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_EINVAL);
}

/* The shape of a line from the CARMEN logs: 180 beams, 81.83 = no return. */
static void test_parse_real(void **state)
{
	(void)state;
	static char line[4096];
	static struct scan s;
	int pos = snprintf(line, sizeof(line), "FLASER 180");
	for (int i = 0; i < 180; i++)
		pos += snprintf(line + pos, sizeof(line) - (size_t)pos, " %s",
				i == 7 ? "81.83" : "1.09");
	snprintf(line + pos, sizeof(line) - (size_t)pos,
		 " 0.0 0.0 0.0 0.0 0.0 0.0 0.204947 pippo 0.204947\n");
	assert_int_equal(parse(line), CARMEN_FLASER);
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, 81.83, 50.0, &s), NBV_OK);
	assert_int_equal(s.n_beams, 180);
	assert_int_equal(s.status[7], SCAN_BEAM_NO_ECHO);
	assert_true(scan_beam_valid(&s, 8));
	assert_true(fabs(s.range_m[8] - 1.09) < 1e-12);
	assert_true(fabs(s.step_rad - geom_deg2rad(1.0)) < 1e-12);
	assert_true(fabs(s.start_rad + geom_deg2rad(90.0)) < 1e-12); /* the fan starts at -90 */
	assert_true(s.t_s == 0.204947);
	assert_string_equal(rec.u.laser.host, "pippo");

	/* zero and negative ranges are errors, not ranges */
	assert_int_equal(parse("FLASER 2 0 -1 0 0 0 0 0 0 1.0 h 1.0"), CARMEN_FLASER);
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, 8.183, 8.0, &s), NBV_OK);
	assert_int_equal(s.status[0], SCAN_BEAM_ERROR);
	assert_int_equal(s.status[1], SCAN_BEAM_ERROR);
}

static void test_format_roundtrip(void **state)
{
	(void)state;
	static struct scan s, back;
	static char line[CARMEN_LINE_MAX + 1];
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		s.range_m[i] = 0.5 + 0.01 * i;
		s.status[i] = i % 7 ? SCAN_BEAM_OK : SCAN_BEAM_NO_ECHO;
	}
	struct pose2 p = pose_make(1.5, -2.25, 0.75), o = pose_make(1.4, -2.2, 0.7);
	int n = carmen_format_flaser(&s, p, o, 12.5, 81.9, "nbvsim", line, sizeof(line));
	assert_true(n > 0 && (size_t)n == strlen(line));
	assert_true(line[n - 1] == '\n');
	assert_int_equal(carmen_parse_line(line, (size_t)n, &rec), CARMEN_FLASER);
	assert_int_equal(rec.u.laser.n_beams, 181);
	assert_true(fabs(rec.u.laser.pose.y + 2.25) < 1e-6);
	assert_true(fabs(rec.u.laser.odom_pose.x - 1.4) < 1e-6);
	assert_true(fabs(rec.u.laser.odom_pose.theta - 0.7) < 1e-6);
	assert_string_equal(rec.u.laser.host, "nbvsim");
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, 81.9, 8.0, &back), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		assert_int_equal(back.status[i], s.status[i]);
		if (s.status[i] == SCAN_BEAM_OK)
			assert_true(fabs(back.range_m[i] - s.range_m[i]) < 1e-9);
	}
	assert_int_equal(carmen_format_flaser(&s, p, o, 12.5, 81.9, "h", line, 40), NBV_EFULL);
	/* what cannot be read back is not written */
	assert_int_equal(carmen_format_flaser(&s, p, o, 12.5, 81.9, "a b", line, sizeof(line)),
			 NBV_EINVAL);
	assert_int_equal(carmen_format_flaser(&s, pose_make(NAN, 0, 0), o, 12.5, 81.9, "h", line,
					      sizeof(line)),
			 NBV_EINVAL);
	assert_int_equal(carmen_format_flaser(&s, p, o, INFINITY, 81.9, "h", line, sizeof(line)),
			 NBV_EINVAL);
	assert_int_equal(carmen_format_flaser(&s, p, o, 12.5, 0.0, "h", line, sizeof(line)),
			 NBV_EINVAL);
	/* an empty host gets a name, so the line keeps its field count */
	n = carmen_format_flaser(&s, p, o, 12.5, 81.9, "", line, sizeof(line));
	assert_int_equal(carmen_parse_line(line, (size_t)n, &rec), CARMEN_FLASER);
	assert_string_equal(rec.u.laser.host, "nbv");
	/* a line longer than the reader accepts is refused even with room in buf */
	static char huge[2 * CARMEN_LINE_MAX];
	assert_int_equal(carmen_format_flaser(&s, p, o, 12.5, 1e300, "h", huge, sizeof(huge)),
			 NBV_EFULL);
	s.n_beams = 0;
	assert_int_equal(carmen_format_flaser(&s, p, o, 12.5, 81.9, "h", line, sizeof(line)),
			 NBV_EINVAL);
}

/* The simulator's scans: LMS special values and out-of-range beams, two poses. */
static void test_format_lms_scan(void **state)
{
	(void)state;
	static struct scan s, f;
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		s.range_m[i] = 0.5 + 0.037 * i;
		s.status[i] = SCAN_BEAM_OK;
	}
	s.status[3] = SCAN_BEAM_NO_ECHO;
	s.status[4] = SCAN_BEAM_DAZZLE;
	s.range_m[180] = 8.1;
	s.status[180] = SCAN_BEAM_OUT_OF_RANGE;
	s.range_m[179] = 7.5;
	s.status[5] = SCAN_BEAM_ERROR;
	s.range_m[6] = 0.0004; /* rounds to 0 mm: an error, never free space */
	static char line[CARMEN_LINE_MAX + 1];
	struct pose2 laser = pose_make(1.25, -2.5, 0.75), odom = pose_make(1.2, -2.4, 0.7);
	int n = carmen_format_flaser(&s, laser, odom, 12.5, 8.183, "host1", line, sizeof(line));
	assert_true(n > 0 && (size_t)n == strlen(line));
	assert_true(strncmp(line, "FLASER 181 0.500 0.537 ", 23) == 0);
	assert_non_null(strstr(line, " 8.183 8.183 0.000 0.000 "));
	assert_true(line[n - 1] == '\n');
	assert_int_equal(carmen_parse_line(line, (size_t)n, &rec), CARMEN_FLASER);
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, 8.183, 8.0, &f), NBV_OK);
	assert_int_equal(f.n_beams, 181);
	for (unsigned i = 0; i < 181; i++) {
		if (i == 3 || i == 4) {
			assert_int_equal(f.status[i], SCAN_BEAM_NO_ECHO);
		} else if (i == 5 || i == 6) {
			assert_int_equal(f.status[i], SCAN_BEAM_ERROR);
		} else if (i == 180) {
			assert_int_equal(f.status[i], SCAN_BEAM_OUT_OF_RANGE);
			assert_true(fabs(f.range_m[i] - 8.1) < 1e-12);
		} else {
			assert_int_equal(f.status[i], SCAN_BEAM_OK);
			assert_true(fabs(f.range_m[i] - s.range_m[i]) < 0.0005 + 1e-12);
		}
	}
	const struct carmen_laser *l = &rec.u.laser;
	assert_true(fabs(l->pose.x - 1.25) < 1e-6 && fabs(l->odom_pose.theta - 0.7) < 1e-6);
	assert_true(l->logger_t_s == 12.5 && l->ipc_t_s == 12.5 && f.t_s == 12.5);
	assert_string_equal(l->host, "host1");
	assert_true(fabs(f.start_rad + GEOM_PI / 2.0) < 1e-12);
	/* too small a buffer */
	assert_int_equal(carmen_format_flaser(&s, laser, odom, 0.0, 8.183, "h", line, 100),
			 NBV_EFULL);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_header_examples), cmocka_unit_test(test_other_and_errors),
		cmocka_unit_test(test_bad_lines),       cmocka_unit_test(test_beam_convention),
		cmocka_unit_test(test_parse_real),      cmocka_unit_test(test_format_roundtrip),
		cmocka_unit_test(test_format_lms_scan),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
