/*
 * Scanner faults on the wire (SPEC 3.3, issue 8): the controller (`nbvmap explore
 * --lms PTY --can slcan:PTY`, in-process) against the wire simulator, with the LMS
 * emulator unplugged, reset, or sending garbage. Asserted: the base is quick-stopped
 * within a bounded number of control cycles (drive emulator time, in SYNC periods),
 * the exit code and reason, the outputs whole; or the mission recovers and completes.
 * Faults are injected when a behaviour is seen (the robot turns, the drives are not
 * enabled yet), never at a time.
 *
 * Bounds (cycles of 20 ms from the fault to both wheels at standstill): unplugged 15
 * (the reader sees the hang-up at once; the guard quick-stops at the next cycle; the
 * ramp at the quick-stop deceleration takes ~6); reset 20 (no scan for the guard's
 * 150 ms = 7.5 cycles, then the ramp).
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
#include "sim/cia402_emu.h"
#include "sim/lms_emu.h"
#include "sim/wire.h"
#include "tests/support/wire_rig.h"

#define UNPLUG_MAX_CYCLES 15.0
#define RESET_MAX_CYCLES  20.0

static struct wire_rig R;

static void test_unplugged_while_turning(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	wire_rig_explore(&R, "unplug", "--step_limit 1");
	double t0 = wire_rig_when_moving(&R);
	sim_wire_unplug_lms(R.sw);
	assert_int_equal(wire_rig_join(&R), NBV_EXIT_SAFETY);
	double cyc = wire_rig_stop_cycles(&R, t0);
	print_message("unplugged: base at standstill %.1f cycles after the fault\n", cyc);
	assert_true(cyc <= UNPLUG_MAX_CYCLES);
	const char *s = wire_rig_check_outputs(&R, "unplug", NBV_EXIT_SAFETY, "safety_stop");
	assert_non_null(strstr(s, "scanner failed while the base moves"));
	wire_rig_stop(&R);
}

static void test_reset_while_turning(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	wire_rig_explore(&R, "reset", "--step_limit 1");
	double t0 = wire_rig_when_moving(&R);
	lms_emu_inject_reset(sim_wire_lms_emu(R.sw));
	assert_int_equal(wire_rig_join(&R), NBV_EXIT_SAFETY);
	double cyc = wire_rig_stop_cycles(&R, t0);
	print_message("reset: base at standstill %.1f cycles after the fault\n", cyc);
	assert_true(cyc <= RESET_MAX_CYCLES);
	const char *s = wire_rig_check_outputs(&R, "reset", NBV_EXIT_SAFETY, "safety_stop");
	assert_non_null(strstr(s, "scanner failed while the base moves: no scan for"));
	struct lms_emu_stats es;
	lms_emu_get_stats(sim_wire_lms_emu(R.sw), &es);
	assert_true(es.resets >= 1);
	wire_rig_stop(&R);
}

/* Streaming has begun but the drives are not in operation yet: the robot stands. */
static bool streaming_before_enable(struct wire_rig *r)
{
	struct lms_emu_stats es;
	lms_emu_get_stats(sim_wire_lms_emu(r->sw), &es);
	struct sim_wire_drives d;
	sim_wire_drives(r->sw, &d);
	return es.scans_sent > 0 && d.st[0] != CIA402_OPERATION_ENABLED;
}

/*
 * Recoveries, in one mission (each real-time mission costs seconds):
 *   - garbage bursts, truncated frames and flipped bits on the line all along: the
 *     driver resyncs and drops every scan that fails its CRC, so the map stays clean (a
 *     corrupted range would show as a point far from any wall);
 *   - a reset while the robot stands (after the scanner's bring-up, before the drives
 *     are enabled): the driver's stall recovery brings the scanner up again while the
 *     base keeps cycling, and the mission completes.
 */
static void test_reset_at_rest_and_garbage_recover(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	struct lms_emu_faults f;
	memset(&f, 0, sizeof f);
	f.garbage = 0.1;
	f.truncate = 0.02;
	f.tx_corrupt = 0.0005;
	lms_emu_set_faults(sim_wire_lms_emu(R.sw), &f);
	wire_rig_explore(&R, "recover", "--step_limit 1");
	/* 10000 polls of 2 ms at most; the window lasts the drives' bring-up (SDO). */
	assert_true(wire_rig_wait(&R, streaming_before_enable, 10000));
	struct lms_emu_stats before;
	lms_emu_get_stats(sim_wire_lms_emu(R.sw), &before);
	lms_emu_inject_reset(sim_wire_lms_emu(R.sw));
	int code = wire_rig_join(&R);
	const char *s = wire_rig_check_outputs(&R, "recover", code, NULL);
	if (code != NBV_EXIT_OK)
		print_error("summary: %s\n", s);
	assert_int_equal(code, NBV_EXIT_OK);
	assert_non_null(strstr(s, "\"end\":\"step_limit\""));
	struct lms_emu_stats es;
	lms_emu_get_stats(sim_wire_lms_emu(R.sw), &es);
	assert_true(es.resets >= 1);
	/* brought up again: the rate switched back to 500 kBd after the reset */
	assert_true(es.baud_switches > before.baud_switches);
	struct sim_map_error me;
	wire_rig_map_error(&R, "recover", &me);
	print_message("recovered: map rms %.1f mm, max %.1f mm over %zu points\n", 1e3 * me.rms_m,
		      1e3 * me.max_m, me.n);
	assert_true(me.rms_m < 0.015);
	assert_true(me.max_m < 0.10);
	wire_rig_stop(&R);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_unplugged_while_turning),
		cmocka_unit_test(test_reset_while_turning),
		cmocka_unit_test(test_reset_at_rest_and_garbage_recover),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
