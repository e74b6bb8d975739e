#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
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
	assert_string_equal(rec.err, "FLASER: 3 beams need 14 fields");
}

static void test_other_and_errors(void **state)
{
	(void)state;
	assert_int_equal(parse("# message formats defined"), CARMEN_OTHER);
	assert_int_equal(parse("PARAM robot_frontlaser_offset 0.0 nohost 0"), CARMEN_OTHER);
	assert_int_equal(parse("NEFF 1 2 3"), CARMEN_OTHER);
	assert_int_equal(parse(""), CARMEN_OTHER);
	assert_int_equal(parse("   \t\r\n"), CARMEN_OTHER);
	assert_int_equal(parse("FLASER 0 0 0 0 0 0 0 0 h 0"), NBV_EPARSE);
	assert_int_equal(parse("FLASER 402"), NBV_EPARSE);
	assert_int_equal(parse("FLASER 2.5 1 1 0 0 0 0 0 0 0 h 0"), NBV_EPARSE);
	assert_int_equal(parse("FLASER 2 1 x 0 0 0 0 0 0 0 h 0"), NBV_EPARSE);
	assert_string_equal(rec.err, "FLASER: range 2 of 2 is not a number");
	assert_int_equal(parse("FLASER 2 1 1 0 0 nan 0 0 0 0 h 0"), NBV_EPARSE);
	assert_int_equal(parse("FLASER 2 1 1 0 0 0 0 0 0 t h 0"), NBV_EPARSE);
	assert_int_equal(parse("ODOM 1 2 3"), NBV_EPARSE);
	assert_string_equal(rec.err, "ODOM: needs 10 fields, got 4");
	assert_int_equal(parse("ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25 extra"), NBV_EPARSE);
	assert_int_equal(parse("ODOM 1 2 0.5 0.1 0 q 3.25 pippo 3.25"), NBV_EPARSE);
	/* an embedded NUL ends the line */
	const char nul[] = "ODOM 1 2 0.5 0.1 0 0 3.25 pippo 3.25\0garbage";
	assert_int_equal(carmen_parse_line(nul, sizeof(nul) - 1, &rec), CARMEN_ODOM);
}

static void test_beam_convention(void **state)
{
	(void)state;
	static struct carmen_laser l;
	static struct scan s;
	memset(&l, 0, sizeof(l));
	const unsigned counts[] = {180, 181, 360, 361};
	const double last_deg[] = {89.0, 90.0, 89.5, 90.0};
	for (unsigned k = 0; k < 4; k++) {
		l.n_beams = counts[k];
		for (unsigned i = 0; i < l.n_beams; i++)
			l.range_m[i] = 1.0;
		assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
		assert_true(fabs(scan_beam_angle(&s, 0) + GEOM_PI / 2) < 1e-12);
		assert_true(fabs(geom_rad2deg(scan_beam_angle(&s, counts[k] - 1)) - last_deg[k]) <
			    1e-9);
	}
	l.n_beams = 4;
	l.range_m[0] = 0.0;
	l.range_m[1] = 81.9;
	l.range_m[2] = 9.0;
	l.range_m[3] = 3.0;
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_OK);
	assert_int_equal(s.status[0], SCAN_BEAM_NO_ECHO);
	assert_int_equal(s.status[1], SCAN_BEAM_NO_ECHO);
	assert_int_equal(s.status[2], SCAN_BEAM_OUT_OF_RANGE);
	assert_int_equal(s.status[3], SCAN_BEAM_OK);
	l.n_beams = 0;
	assert_int_equal(carmen_laser_to_scan(&l, 81.9, 8.0, &s), NBV_EINVAL);
}

static void test_format_roundtrip(void **state)
{
	(void)state;
	static struct scan s, back;
	static char line[CARMEN_LINE_MAX];
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		s.range_m[i] = 0.5 + 0.01 * i;
		s.status[i] = i % 7 ? SCAN_BEAM_OK : SCAN_BEAM_NO_ECHO;
	}
	struct pose2 p = pose_make(1.5, -2.25, 0.75);
	int n = carmen_format_flaser(&s, p, 12.5, 81.9, "nbvsim", line, sizeof(line));
	assert_true(n > 0);
	assert_int_equal(carmen_parse_line(line, (size_t)n, &rec), CARMEN_FLASER);
	assert_int_equal(rec.u.laser.n_beams, 181);
	assert_true(fabs(rec.u.laser.pose.y + 2.25) < 1e-6);
	assert_int_equal(carmen_laser_to_scan(&rec.u.laser, 81.9, 8.0, &back), NBV_OK);
	for (unsigned i = 0; i < s.n_beams; i++) {
		assert_int_equal(back.status[i], s.status[i]);
		if (s.status[i] == SCAN_BEAM_OK)
			assert_true(fabs(back.range_m[i] - s.range_m[i]) < 1e-9);
	}
	assert_int_equal(carmen_format_flaser(&s, p, 12.5, 81.9, "h", line, 40), NBV_EFULL);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_header_examples),
		cmocka_unit_test(test_other_and_errors),
		cmocka_unit_test(test_beam_convention),
		cmocka_unit_test(test_format_roundtrip),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
