/*
 * The whole mission on the wire (issue 8): `nbvmap explore --lms PTY --can slcan:PTY`
 * against the wire simulator (sim/wire.h: LMS emulator on a pty, CiA 402 drives behind
 * an slcan adapter on a second pty, moved by the simulator), compared with the
 * in-process run of the same world and configuration.
 *
 * Real time: the drives and the scanner run on the wall clock, so this binary takes as
 * long as the robot takes to make two observations and one move (~10 s with the fast
 * motion limits of WIRE_OPTS). Nothing asserts a time.
 *
 * Tolerances (the two runs differ in noise draws, control timing and the candidate
 * chosen). Measured: in-process at seed 1 coverage 0.868, RMS 6.0 mm (seeds 1-8:
 * coverage 0.868-0.997, RMS 5.5-10.7 mm: the second position flips between two
 * candidates); on the wire over 18 runs, 3 at a time on 2 cores for 9 of them:
 * coverage 0.867-0.870 or 0.996, RMS 5.4-16.2 mm. Asserted: coverage of the wire run at
 * least the in-process run's minus 0.10 (one-sided: the wire run may pick the candidate
 * that sees more), map error RMS at most 20 mm and at most the in-process run's plus
 * 12 mm, no collision.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "sim/lms_emu.h"
#include "sim/wire.h"
#include "tests/support/json_check.h"
#include "tests/support/wire_rig.h"

#define COVERAGE_TOL 0.10
#define RMS_MAX_M    0.020
#define RMS_EXTRA_M  0.012

static struct wire_rig R;

/* The in-process reference run: exit code, coverage, map error RMS from summary.json. */
static void reference_run(double *coverage, double *rms_m)
{
	static char args[2048];
	static char *argv[96];
	snprintf(args, sizeof args, "explore --world %s --out %s/in %s", WIRE_WORLD, R.dir,
		 WIRE_OPTS);
	int argc = 0;
	char *save = NULL;
	for (char *w = strtok_r(args, " ", &save); w && argc < 95; w = strtok_r(NULL, " ", &save))
		argv[argc++] = w;
	argv[argc] = NULL;
	assert_int_equal(cmd_explore(argc, argv), NBV_EXIT_OK);
	char path[160], *text;
	snprintf(path, sizeof path, "%s/in/summary.json", R.dir);
	size_t n = wire_rig_slurp(path, &text);
	assert_true(json_check(text, n));
	*coverage = wire_rig_json_num(text, n, "truth.coverage");
	*rms_m = wire_rig_json_num(text, n, "truth.map_err_rms_m");
	assert_true(isfinite(*coverage) && isfinite(*rms_m));
}

static void test_wire_mission_matches_in_process(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	double cov_in, rms_in;
	reference_run(&cov_in, &rms_in);

	wire_rig_explore(&R, "wire", NULL);
	int code = wire_rig_join(&R);
	char path[160], *text;
	snprintf(path, sizeof path, "%s/wire/summary.json", R.dir);
	size_t n = wire_rig_slurp(path, &text);
	if (code != NBV_EXIT_OK) {
		char st[512];
		print_error("summary: %s\n%s\n", text, sim_wire_stats_text(R.sw, st, sizeof st));
	}
	assert_int_equal(code, NBV_EXIT_OK);
	assert_true(json_check(text, n));
	assert_int_equal((int)wire_rig_json_num(text, n, "steps"), 2);
	assert_int_equal((int)wire_rig_json_num(text, n, "exit_code"), 0);
	/* Hardware runs have no ground truth: the controller did not claim any. */
	size_t vl;
	const char *truth = json_find_key(text, n, "truth", &vl);
	assert_non_null(truth);
	assert_memory_equal(truth, "null", 4);
	double dist = wire_rig_json_num(text, n, "distance_m");
	assert_true(dist > 0.5);
	/* Eyes open on the real LMS path: the move watch's zero-timeout reads get the
	 * hwdev reader's latest scan (not only one completed after the call, which a poll
	 * almost never sees: 4 of ~300 polls before). At <= 1 m/s the 50 Hz cycle polls
	 * >= 50 times a metre, each finding a new 75 Hz scan: at least half of that. */
	double streamed = wire_rig_json_num(text, n, "drive_scans.streamed");
	print_message("scans streamed to the move watch: %.0f over %.2f m\n", streamed, dist);
	assert_true(streamed >= 25.0 * dist);

	struct sim_wire_truth t;
	sim_wire_truth(R.sw, &t);
	struct sim_map_error me;
	wire_rig_map_error(&R, "wire", &me);
	print_message("in-process: coverage %.3f, map rms %.1f mm; wire: coverage %.3f, map rms "
		      "%.1f mm (mean %.1f, max %.1f mm, %zu points), %.2f m driven, scans %u at "
		      "rest / %u moving\n",
		      cov_in, 1e3 * rms_in, t.coverage, 1e3 * me.rms_m, 1e3 * me.mean_m,
		      1e3 * me.max_m, me.n, dist, t.scans_at_rest, t.scans_moving);
	char st[512];
	print_message("%s\n", sim_wire_stats_text(R.sw, st, sizeof st));
	assert_int_equal(t.collisions, 0);
	/* One-sided: the wire run may choose another (better) candidate than the
	 * in-process run (noise draws, control timing), never cover much less. */
	assert_true(t.coverage >= cov_in - COVERAGE_TOL);
	assert_true(me.rms_m <= RMS_MAX_M);
	assert_true(me.rms_m <= rms_in + RMS_EXTRA_M);
	/* The robot moved on the drives' command, and ended where it stopped: at rest, the
	 * drives disabled by the controller on exit. */
	assert_true(hypot(t.pose.x - R.start.x, t.pose.y - R.start.y) > 0.5);
	(void)wire_rig_stop_cycles(&R, wire_rig_emu_time(&R));
	/* Every scan the mission used was a whole, checked B0 (CRC); none failed decoding
	 * on the emulator's side either. */
	struct lms_emu_stats es;
	lms_emu_get_stats(sim_wire_lms_emu(R.sw), &es);
	assert_true(es.scans_sent > 50);
	assert_int_equal(es.naks_sent, 0);
	wire_rig_stop(&R);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_wire_mission_matches_in_process),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
