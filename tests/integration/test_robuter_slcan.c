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
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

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

/* Start emulator + bridge on a fresh pty; the caller talks to pty.path. */
static bool served;

static void pump(void *user)
{
	(void)slcan_bridge_poll(user, 0);
}

static void serve(void)
{
	assert_int_equal(canbus_init(&bus), NBV_OK);
	served = true;
	struct canlink ep_bridge, ep_emu;
	canbus_attach(&bus, &ep_bridge);
	canbus_attach(&bus, &ep_emu);
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(1),
					  cia402_emu_default_config(2)};
	assert_int_equal(cia402_emu_init(&emu, ep_emu, ec, 2), NBV_OK);
	assert_int_equal(serlink_pty_open(&pty), NBV_OK);
	assert_int_equal(slcan_bridge_init(&br, pty.master_fd, ep_bridge), NBV_OK);
	/* The adapter on the drives' thread, as in the wire simulator (cia402_emu.h). */
	cia402_emu_set_pump(&emu, pump, pty.master_fd, &br);
	assert_int_equal(cia402_emu_thread_start(&emu, 1), NBV_OK);
}

static void unserve(void)
{
	if (!served)
		return;
	served = false;
	slcan_bridge_stop(&br);
	cia402_emu_thread_stop(&emu);
	serlink_pty_close(&pty);
	canbus_destroy(&bus);
}

/* A failed assertion leaves a test early: its threads must stop before the next test
 * reuses the bus (a bus re-initialised under a running thread hangs). */
static int teardown(void **state)
{
	(void)state;
	unserve();
	return 0;
}

static void test_drive_over_slcan_pty(void **state)
{
	(void)state;
	serve();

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
	for (int k = 0; k < 20; k++) {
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
	unserve();
}

/* The CLI end to end: status, a recorded test drive, and the replay of that record. */
static void test_cli_status_drive_record_replay(void **state)
{
	(void)state;
	const char *build = getenv("NBV_BUILD");
	if (!build)
		build = "build";
	serve();
	char rec[] = "/tmp/nbv_rec_XXXXXX", out[] = "/tmp/nbv_out_XXXXXX";
	int f1 = mkstemp(rec), f2 = mkstemp(out);
	assert_true(f1 >= 0 && f2 >= 0);
	close(f1);
	close(f2);
	char cmd[1024];
	snprintf(cmd, sizeof cmd, "%s/nbvmap base status --can slcan:%s >%s 2>&1", build, pty.path,
		 out);
	int rc = system(cmd);
	assert_true(WIFEXITED(rc) && WEXITSTATUS(rc) == 0);
	FILE *fp = fopen(out, "r");
	char text[4096] = "";
	size_t n = fread(text, 1, sizeof text - 1, fp);
	text[n] = '\0';
	fclose(fp);
	assert_non_null(strstr(text, "node 1 (left)"));
	assert_non_null(strstr(text, "statusword 0x0240 (switch on disabled)"));
	assert_non_null(strstr(text, "device type 0x00020192"));
	/* A guarded drive beyond the limits is refused before anything is sent. */
	snprintf(cmd, sizeof cmd, "%s/nbvmap base drive --can slcan:%s --v 2 >/dev/null 2>&1",
		 build, pty.path);
	rc = system(cmd);
	assert_true(WIFEXITED(rc) && WEXITSTATUS(rc) == 2);
	snprintf(cmd, sizeof cmd,
		 "%s/nbvmap base drive --can slcan:%s --v 0.2 --omega 0.2 --duration 0.5 "
		 "--stale-cycles 100 --rt-cycle-prio 80 --record %s >%s 2>&1",
		 build, pty.path, rec, out);
	rc = system(cmd);
	if (!WIFEXITED(rc) || WEXITSTATUS(rc) != 0) {
		fp = fopen(out, "r");
		n = fread(text, 1, sizeof text - 1, fp);
		text[n] = '\0';
		fclose(fp);
		print_error("drive: %s\n", text);
	}
	assert_true(WIFEXITED(rc) && WEXITSTATUS(rc) == 0);
	unserve();
	/* The record replays into a trajectory that went forward and turned left. */
	snprintf(cmd, sizeof cmd,
		 "%s/nbvmap base replay --candump %s --strict --out %s "
		 "--print-every 0 >/dev/null",
		 build, rec, out);
	rc = system(cmd);
	assert_true(WIFEXITED(rc) && WEXITSTATUS(rc) == 0);
	fp = fopen(out, "r");
	char line[200];
	double t = 0, x = 0, y = 0, th = 0;
	unsigned samples = 0;
	while (fgets(line, sizeof line, fp))
		if (line[0] != '#' && sscanf(line, "%lf %lf %lf %lf", &t, &x, &y, &th) == 4)
			samples++;
	fclose(fp);
	assert_true(samples > 20);
	assert_true(x > 0.02 && th > 0.02);
	remove(rec);
	remove(out);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_teardown(test_drive_over_slcan_pty, teardown),
		cmocka_unit_test_teardown(test_cli_status_drive_record_replay, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
