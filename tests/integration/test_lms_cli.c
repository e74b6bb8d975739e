/*
 * `nbvmap lms probe|info|stream` against the LMS emulator on a pty (the same code path
 * as a real port: serlink_open falls back to termios for the pty). Asserts exit codes
 * and the device state the commands leave behind.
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
#include "core/scan.h"
#include "drivers/serlink.h"
#include "firmware/cmd.h"
#include "firmware/cmd_lms.h"
#include "sim/lms_emu.h"

static int wall_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	(void)ctx;
	(void)timeout_ms;
	/* a wall 2 m ahead: range 2 / sin(angle from the wall) */
	scan_init_lms(out, 180, 0.5, 80.0);
	for (unsigned i = 0; i < out->n_beams; i++) {
		double a = scan_beam_angle(out, i);
		out->status[i] = SCAN_BEAM_NO_ECHO;
		if (cos(a) > 0.3) {
			out->range_m[i] = 2.0 / cos(a);
			out->status[i] = SCAN_BEAM_OK;
		}
	}
	return NBV_OK;
}
static const struct scanner_ops wall_ops = {.read = wall_read};

static struct serlink_pty pty;
static struct lms_emu emu;
static int emu_on;

static int setup(void **state)
{
	(void)state;
	if (serlink_pty_open(&pty) != NBV_OK)
		return -1;
	struct lms_emu_params ep;
	lms_emu_params_default(&ep);
	ep.initial_baud = 19200; /* the tools do not know it */
	ep.send_power_on = 0;
	ep.speedup = 4.0;
	ep.source.ops = &wall_ops;
	if (lms_emu_start(&emu, pty.master_fd, &ep) != NBV_OK)
		return -1;
	emu_on = 1;
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	if (emu_on)
		lms_emu_stop(&emu);
	emu_on = 0;
	serlink_pty_close(&pty);
	return 0;
}

static int run(int argc, const char **argv)
{
	return cmd_lms(argc, (char **)argv);
}

static void test_probe_info_stream(void **state)
{
	(void)state;
	const char *probe[] = {"lms", "probe", "--dev", pty.path, NULL};
	assert_int_equal(run(4, probe), NBV_EXIT_OK);
	/* probe changes nothing: still 19200 */
	assert_int_equal(serlink_fd_get_baud(pty.master_fd), 19200);

	const char *info[] = {"lms", "info", "--dev", pty.path, "--baud", "38400", "--keep", NULL};
	assert_int_equal(run(7, info), NBV_EXIT_OK);
	assert_int_equal(serlink_fd_get_baud(pty.master_fd), 38400); /* --keep */

	const char *stream[] = {"lms",     "stream", "--dev",  pty.path, "--baud", "500000",
				"--count", "20",     "--unit", "cm",     NULL};
	assert_int_equal(run(10, stream), NBV_EXIT_OK);
	struct lms_emu_stats st;
	lms_emu_get_stats(&emu, &st);
	assert_true(st.scans_sent >= 20);
	assert_int_equal(st.config_writes, 1); /* the unit changed once */
	/* without --keep the device is back at 9600 */
	assert_int_equal(serlink_fd_get_baud(pty.master_fd), 9600);

	const char *poll[] = {"lms",     "stream", "--dev",  pty.path, "--poll",
			      "--count", "3",      "--unit", "cm",     NULL};
	assert_int_equal(run(9, poll), NBV_EXIT_OK);
	lms_emu_get_stats(&emu, &st);
	assert_int_equal(st.config_writes, 1); /* unchanged: not written again */
}

static void test_device_errors(void **state)
{
	(void)state;
	const char *nodev[] = {"lms", "probe", "--dev", "/nonexistent/tty", NULL};
	assert_int_equal(run(4, nodev), NBV_EXIT_DEVICE);
	const char *nodevarg[] = {"lms", "info", NULL};
	assert_int_equal(run(2, nodevarg), NBV_EXIT_USAGE);
	const char *badres[] = {"lms", "info", "--dev", pty.path, "--res", "0.25", NULL};
	assert_int_equal(run(6, badres), NBV_EXIT_USAGE); /* 0.25 needs --fov 100 */
	/* emulate: runs for the time given, refuses a missing world */
	const char *emu_ok[] = {"lms", "emulate", "--seconds", "0.2", "--dev-baud", "38400", NULL};
	assert_int_equal(run(6, emu_ok), NBV_EXIT_OK);
	const char *emu_bad[] = {"lms", "emulate", "--world", "/nonexistent.world", NULL};
	assert_int_equal(run(4, emu_bad), NBV_EXIT_USAGE);
	const char *emu_baud[] = {"lms", "emulate", "--dev-baud", "1200", NULL};
	assert_int_equal(run(4, emu_baud), NBV_EXIT_USAGE);
	/* a silent device */
	lms_emu_stop(&emu);
	emu_on = 0;
	const char *probe[] = {"lms", "probe", "--dev", pty.path, NULL};
	assert_int_equal(run(4, probe), NBV_EXIT_DEVICE);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_probe_info_stream, setup, teardown),
		cmocka_unit_test_setup_teardown(test_device_errors, setup, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
