/*
 * Wire level: the Robuter driver opens `slcan:/dev/pts/N` (the real slcan backend over
 * the termios byte link) and drives the CiA 402 emulator behind a fake Lawicel adapter
 * (sim/slcan_bridge) on the pty master, all on real time with the emulator's thread.
 * Asserts behaviour only: bring-up, motion in the commanded direction, quick stop.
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
#include "drivers/canbus.h"
#include "drivers/robuter.h"
#include "drivers/serlink.h"
#include "sim/cia402_emu.h"
#include "sim/slcan_bridge.h"

static struct canbus bus;
static struct cia402_emu emu;
static struct slcan_bridge br;
static struct serlink_pty pty;
static struct robuter R;

static void test_drive_over_slcan_pty(void **state)
{
	(void)state;
	assert_int_equal(canbus_init(&bus), NBV_OK);
	struct canlink ep_bridge, ep_emu;
	canbus_attach(&bus, &ep_bridge);
	canbus_attach(&bus, &ep_emu);
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(1),
					  cia402_emu_default_config(2)};
	assert_int_equal(cia402_emu_init(&emu, ep_emu, ec, 2), NBV_OK);
	assert_int_equal(serlink_pty_open(&pty), NBV_OK);
	assert_int_equal(slcan_bridge_init(&br, pty.master_fd, ep_bridge), NBV_OK);
	assert_int_equal(cia402_emu_thread_start(&emu, 1), NBV_OK);
	assert_int_equal(slcan_bridge_start(&br), NBV_OK);

	char spec[200], why[800];
	snprintf(spec, sizeof spec, "slcan:%s@1000000", pty.path);
	struct canlink l;
	int rc = canlink_open_spec(&l, spec, why, sizeof why);
	if (rc)
		print_error("%s\n", why);
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(br.bitrate_code, 8);
	assert_true(br.open);

	struct robuter_config c;
	robuter_default_config(&c);
	/* Real time on a loaded machine: tolerate late cycles (behaviour, not timing). */
	c.stale_cycles = 100;
	c.controller_consumer_ms = 5000;
	c.drive_consumer_ms = 5000;
	c.sdo_timeout_ms = 1000;
	assert_int_equal(robuter_init(&R, l, &c, NULL, NULL), NBV_OK);
	struct base b = robuter_base(&R);
	rc = base_enable(&b);
	if (rc)
		print_error("enable: %s\n", base_last_error(&b));
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(base_set_velocity(&b, 0.3, 0), NBV_OK);
	struct base_odom o;
	for (int k = 0; k < 30; k++) {
		rc = base_read_odom(&b, &o, 1000);
		if (rc)
			print_error("read_odom: %s\n", base_last_error(&b));
		assert_int_equal(rc, NBV_OK);
	}
	assert_true(o.pose.x > 0.02);
	assert_true(fabs(o.pose.y) < 0.01);
	assert_true(o.v_mps > 0.2);
	assert_int_equal(base_quick_stop(&b), NBV_OK);
	for (int k = 0; k < 15; k++)
		(void)base_read_odom(&b, &o, 1000);
	cia402_emu_lock(&emu);
	double v0 = emu.d[0].vel_cps, v1 = emu.d[1].vel_cps;
	cia402_emu_unlock(&emu);
	assert_true(v0 == 0.0 && v1 == 0.0);
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_true(st.rx_frames > 100 && st.tx_frames > 60);
	assert_int_equal(st.rx_dropped, 0);
	assert_true(br.frames_to_bus > 60 && br.errors == 0);

	canlink_free(&l);
	slcan_bridge_stop(&br);
	cia402_emu_thread_stop(&emu);
	serlink_pty_close(&pty);
	canbus_destroy(&bus);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_drive_over_slcan_pty),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
