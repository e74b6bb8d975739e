/*
 * Base faults on the wire (SPEC 3.3, issue 8): the controller (`nbvmap explore --lms PTY
 * --can slcan:PTY`, in-process) against the wire simulator, with a drive fault (EMCY),
 * lost TPDOs, a lost drive heartbeat, and bus-off of the controller's CAN adapter,
 * each injected when the robot turns. Asserted: the exit code and reason (cmd.h: a
 * drive fault is a device failure, 3; the others are safety stops, 4), the outputs
 * whole, and the wheels at standstill within a bounded number of control cycles
 * (drive emulator time in SYNC periods of 20 ms):
 *   EMCY           15  (detected at the next cycle; the faulted drive ramps down in
 *                       its fault reaction, the other is quick-stopped; ramp ~6)
 *   lost TPDOs     35  (can_stale_cycles 25 in WIRE_OPTS, then quick stop and ramp;
 *                       the default 5 gives 15, see test_robuter_emu)
 *   heartbeat      25  (controller consumer time 300 ms = 15 cycles, then the ramp)
 *   bus-off        25  (the controller cannot send: the drives stop themselves on their
 *                       heartbeat consumer time, 250 ms = 12.5 cycles, then the ramp)
 * And the command watchdog of the base's cycle thread: a mission that stops talking
 * while the base moves gets the base quick-stopped.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/base.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/hwdev.h"
#include "sim/cia402_emu.h"
#include "sim/wire.h"
#include "tests/support/wire_rig.h"

static struct wire_rig R;

/* Run a mission, inject when the robot turns, return the cycles until standstill. */
static double fault_run(const char *name, void (*inject)(void), int want_code,
			const char *want_text)
{
	wire_rig_start(&R, WIRE_WORLD, NULL);
	wire_rig_explore(&R, name, "--step_limit 1");
	double t0 = wire_rig_when_moving(&R);
	inject();
	int code = wire_rig_join(&R);
	const char *s = wire_rig_check_outputs(&R, name, want_code, NULL);
	if (!strstr(s, want_text))
		print_error("summary: %s\n", s);
	assert_int_equal(code, want_code);
	assert_non_null(strstr(s, want_text));
	double cyc = wire_rig_stop_cycles(&R, t0);
	print_message("%s: base at standstill %.1f cycles after the fault\n", name, cyc);
	return cyc;
}

static void inject_emcy(void)
{
	struct cia402_emu *e = sim_wire_drive_emu(R.sw);
	cia402_emu_lock(e);
	assert_int_equal(cia402_emu_inject_fault(e, 0, 0x2310, 0), NBV_OK);
	cia402_emu_unlock(e);
}

static void test_drive_fault(void **state)
{
	(void)state;
	double cyc = fault_run("emcy", inject_emcy, NBV_EXIT_DEVICE, "EMCY 0x2310");
	assert_true(cyc <= 15.0);
	wire_rig_stop(&R);
}

static void inject_tpdo_loss(void)
{
	struct cia402_emu *e = sim_wire_drive_emu(R.sw);
	cia402_emu_lock(e);
	assert_int_equal(cia402_emu_drop_tpdos(e, 1, 1000000u), NBV_OK);
	cia402_emu_unlock(e);
}

static void test_lost_tpdos(void **state)
{
	(void)state;
	double cyc = fault_run("tpdo", inject_tpdo_loss, NBV_EXIT_SAFETY, "stale feedback");
	assert_true(cyc <= 35.0);
	wire_rig_stop(&R);
}

static void inject_heartbeat_loss(void)
{
	struct cia402_emu *e = sim_wire_drive_emu(R.sw);
	cia402_emu_lock(e);
	e->d[1].hb_ms = 0; /* the drive stops producing its heartbeat, TPDOs go on */
	cia402_emu_unlock(e);
}

static void test_lost_heartbeat(void **state)
{
	(void)state;
	double cyc =
		fault_run("heartbeat", inject_heartbeat_loss, NBV_EXIT_SAFETY, "heartbeat lost");
	assert_true(cyc <= 25.0);
	wire_rig_stop(&R);
}

static void inject_busoff(void)
{
	assert_int_equal(sim_wire_adapter_busoff(R.sw, true), NBV_OK);
}

static void test_busoff(void **state)
{
	(void)state;
	double cyc = fault_run("busoff", inject_busoff, NBV_EXIT_SAFETY, "bus-off");
	assert_true(cyc <= 25.0);
	/* nothing reached the drives: they stopped on their own heartbeat consumer */
	struct sim_wire_drives d;
	sim_wire_drives(R.sw, &d);
	assert_true(d.hb_timeout[0] && d.hb_timeout[1]);
	wire_rig_stop(&R);
}

/*
 * The command watchdog, on the devices alone: the base moves on a command, then the
 * "mission" goes silent; the cycle thread quick-stops the base and the next read says
 * why. The silence is a sleep (the fault itself); asserted are the reaction and state.
 */
static void test_command_watchdog(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	static struct nbv_config c;
	assert_int_equal(cfg_defaults(&c), NBV_OK);
	snprintf(c.can, sizeof c.can, "slcan:%s", sim_wire_can_path(R.sw));
	/* The robot's cycle priority (firmware/deploy/robot.conf, as WIRE_OPTS): at the
	 * default 0 the cycle thread competes with every CPU hog and its heartbeat lapsed
	 * past the drives' 250 ms consumer (EMCY 0x8130) in the loaded soak. */
	c.rt_cycle_prio = 80;
	c.can_hb_period_ms = WIRE_HB_PERIOD_MS; /* as WIRE_OPTS (wire_rig.h: the margin) */
	c.can_drive_hb_period_ms = WIRE_HB_PERIOD_MS;
	struct hwdev_base *hb;
	struct base b;
	char err[512];
	int rc = hwdev_base_open(&c, NULL, &hb, &b, err, sizeof err);
	if (rc)
		print_error("%s\n", err);
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(base_enable(&b), NBV_OK);
	struct base_odom od;
	for (int k = 0; k < 25; k++) {
		assert_int_equal(base_set_velocity(&b, 0.0, 1.0), NBV_OK);
		assert_int_equal(base_read_odom(&b, &od, 500), NBV_OK);
	}
	assert_true(od.omega_radps > 0.3);
	double t0 = wire_rig_emu_time(&R);
	struct timespec pause = {0, 600 * 1000000L}; /* > HWDEV_CMD_TIMEOUT_MS + the ramp */
	nanosleep(&pause, NULL);
	rc = base_read_odom(&b, &od, 500);
	assert_int_equal(rc, NBV_ESAFETY);
	assert_non_null(strstr(base_last_error(&b), "no command from the mission"));
	/* no new motion before the mission has been told */
	assert_int_equal(base_set_velocity(&b, 0.0, 1.0), NBV_ESTATE);
	double cyc = wire_rig_stop_cycles(&R, t0);
	print_message("watchdog: base at standstill %.1f cycles after the last command\n", cyc);
	assert_true(cyc <= HWDEV_CMD_TIMEOUT_MS / 20.0 + 10.0);
	hwdev_base_close(hb);
	wire_rig_stop(&R);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_drive_fault),      cmocka_unit_test(test_lost_tpdos),
		cmocka_unit_test(test_lost_heartbeat),   cmocka_unit_test(test_busoff),
		cmocka_unit_test(test_command_watchdog),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
