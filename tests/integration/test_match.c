/*
 * nbvmap match on a real CARMEN log (ACES, 440 scans, raw odometry in its ODOM lines) and
 * on hand-made logs. (The Orebro log is not used here: its ODOM lines repeat the previous
 * corrected pose, so they carry no raw odometry.)
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/match.h"

static struct match_run run;

static void test_aces_beats_odometry(void **state)
{
	(void)state;
	match_params_default(&run.p);
	assert_int_equal(match_log(&run, "tests/data/carmen/aces-corrected.log.gz"), NBV_OK);
	assert_int_equal(run.n_scans, 440);
	assert_int_equal(run.n_pairs, 439);
	struct match_stats st;
	match_stats(&run, &st);
	printf("aces: ICP median %.4f m %.3f deg, odometry %.4f m %.3f deg, %u/%u valid\n",
	       st.icp_med_m, st.icp_med_deg, st.odo_med_m, st.odo_med_deg, st.n_valid, st.n_pairs);
	/* The reference is itself a SLAM estimate (~2 cm noise): bounds are loose. */
	assert_true(st.n_valid >= 0.9 * st.n_pairs);
	assert_true(st.icp_med_m < 0.04);
	assert_true(st.icp_med_deg < 0.6);
	assert_true(st.icp_med_m < st.odo_med_m);
	assert_true(st.icp_p95_deg < st.odo_p95_deg);
	/* the trajectory starts at the first log pose and composes the results */
	struct pose2 end = run.traj[0];
	for (unsigned i = 0; i < run.n_pairs; i++)
		end = pose_compose(end, run.pair[i].icp);
	assert_true(fabs(end.x - run.traj[run.n_pairs].x) < 1e-9);
}

static struct match_pair first[50];

/* Timing repeats (--reps) rerun the same match: the results must not change, the time is
 * the fastest run's. A tighter fit limit (--max-fit) can only turn matches invalid. */
static void test_reps_and_fit_limit(void **state)
{
	(void)state;
	match_params_default(&run.p);
	run.p.limit = 50;
	assert_int_equal(match_log(&run, "tests/data/carmen/aces-corrected.log.gz"), NBV_OK);
	assert_int_equal(run.n_pairs, 50);
	memcpy(first, run.pair, sizeof(first));
	unsigned valid1 = 0;
	for (unsigned i = 0; i < 50; i++)
		valid1 += first[i].valid ? 1u : 0u;
	run.p.reps = 3;
	assert_int_equal(match_log(&run, "tests/data/carmen/aces-corrected.log.gz"), NBV_OK);
	for (unsigned i = 0; i < 50; i++) {
		assert_int_equal(run.pair[i].valid, first[i].valid);
		assert_true(run.pair[i].icp.x == first[i].icp.x);
		assert_true(run.pair[i].icp.theta == first[i].icp.theta);
		assert_int_equal(run.pair[i].iterations, first[i].iterations);
		assert_true(run.pair[i].time_us > 0.0 && isfinite(run.pair[i].time_us));
	}
	run.p.reps = 1;
	run.p.icp.max_fit_m = 0.005; /* half a centimetre: below the log's real residuals */
	assert_int_equal(match_log(&run, "tests/data/carmen/aces-corrected.log.gz"), NBV_OK);
	unsigned valid2 = 0;
	for (unsigned i = 0; i < 50; i++) {
		valid2 += run.pair[i].valid ? 1u : 0u;
		assert_true(!run.pair[i].valid || first[i].valid);
	}
	assert_true(valid2 < valid1);
}

static void write_file(const char *path, const char *text)
{
	FILE *f = fopen(path, "w");
	assert_non_null(f);
	fputs(text, f);
	fclose(f);
}

static void test_errors_name_file_and_line(void **state)
{
	(void)state;
	match_params_default(&run.p);
	assert_int_equal(match_log(&run, "tests/data/carmen/no-such.log"), NBV_ENOENT);
	char path[] = "/tmp/nbv_match_XXXXXX";
	int fd = mkstemp(path);
	assert_true(fd >= 0);
	close(fd);
	write_file(path, "# comment\nODOM 0 0 0 0 0 0 1 h 1\nFLASER 2 1 1 0 0 0\n");
	assert_int_equal(match_log(&run, path), NBV_EPARSE);
	char want[128];
	snprintf(want, sizeof(want), "%s:3: FLASER: odom_x missing (2 beams need 13 fields, got 7)",
		 path);
	assert_string_equal(run.err, want);
	unlink(path);
}

/* A plain-text log of a synthetic square room: the laser moves 0.2 m per scan. */
static void test_plain_log_and_laser_offset(void **state)
{
	(void)state;
	char path[] = "/tmp/nbv_match_XXXXXX";
	int fd = mkstemp(path);
	assert_true(fd >= 0);
	FILE *f = fdopen(fd, "w");
	assert_non_null(f);
	fprintf(f, "PARAM robot_frontlaser_offset 0.5 nohost 0\n");
	for (int k = 0; k < 6; k++) {
		double lx = 0.2 * k; /* laser x; the robot is 0.5 m behind it */
		fprintf(f, "ODOM %.3f 0 0 0 0 0 %d h %d\n", lx - 0.5 + 0.01 * k, k, k);
		fprintf(f, "FLASER 181");
		for (int i = 0; i < 181; i++) {
			double a = (-90.0 + i) * GEOM_PI / 180.0, c = cos(a), s = sin(a);
			/* square room [-3, 4] x [-2.5, 3] */
			double tx = c > 1e-9 ? (4.0 - lx) / c : c < -1e-9 ? (-3.0 - lx) / c : 1e9;
			double ty = s > 1e-9 ? 3.0 / s : s < -1e-9 ? -2.5 / s : 1e9;
			fprintf(f, " %.4f", tx < ty ? tx : ty);
		}
		fprintf(f, " %.3f 0 0 %.3f 0 0 %d h %d\n", lx, lx, k, k);
	}
	fclose(f);
	match_params_default(&run.p);
	assert_int_equal(match_log(&run, path), NBV_OK);
	assert_int_equal(run.n_pairs, 5);
	for (unsigned i = 0; i < run.n_pairs; i++) {
		/* odometry said 0.21 m per step; the scans say 0.2 */
		assert_true(fabs(run.pair[i].odom.x - 0.21) < 1e-6);
		assert_true(run.pair[i].valid);
		assert_true(fabs(run.pair[i].icp.x - 0.2) < 0.005);
		assert_true(fabs(run.pair[i].icp.y) < 0.005);
	}
	unlink(path);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_aces_beats_odometry),
		cmocka_unit_test(test_reps_and_fit_limit),
		cmocka_unit_test(test_errors_name_file_and_line),
		cmocka_unit_test(test_plain_log_and_laser_offset),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
