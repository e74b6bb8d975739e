/*
 * SocketCAN on a real kernel vcan interface, where the kernel has one. The probe always
 * runs and checks that a failure is reported clearly (EAFNOSUPPORT on a kernel without
 * CAN, ENODEV without vcan0); the frame and replay tests call skip() with the reason
 * when vcan0 cannot be opened (create it with: modprobe vcan; ip link add dev vcan0 type
 * vcan; ip link set up vcan0). The replay test plays the committed log onto vcan0 from
 * one socket while the listen-only driver reconstructs the odometry from another.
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
#include "drivers/candump.h"
#include "drivers/canlink_socketcan.h"
#include "drivers/robuter.h"

#define IFACE "vcan0"

static char why[256];
static int probe_rc;

static void test_probe_reports_reason(void **state)
{
	(void)state;
	probe_rc = canlink_socketcan_probe(IFACE, why, sizeof why);
	print_message("vcan probe: %s\n", why);
	switch (probe_rc) {
	case NBV_OK: break;
	case NBV_EUNSUP:
		/* No CAN in the kernel: the message names the errno and what to do. */
		assert_true(strstr(why, "EAFNOSUPPORT") || strstr(why, "EPROTONOSUPPORT"));
		assert_non_null(strstr(why, "slcan or candump"));
		break;
	case NBV_ENOENT: assert_non_null(strstr(why, "ENODEV")); break;
	default:
		/* e.g. EPERM in a restricted container: still a clear message. */
		assert_non_null(strstr(why, "socketcan:"));
		break;
	}
	/* Opening by spec fails the same way, and the link is left closed. */
	struct canlink l;
	char w2[256];
	int rc = canlink_open_spec(&l, "socketcan:" IFACE, w2, sizeof w2);
	assert_int_equal(rc, probe_rc);
	if (rc == NBV_OK)
		canlink_free(&l);
	assert_int_equal(canlink_open_spec(&l, "socketcan:this-name-is-too-long-for-ifnamsiz", w2,
					   sizeof w2),
			 NBV_EINVAL);
}

static void need_vcan(void)
{
	if (probe_rc != NBV_OK) {
		print_message("SKIP: vcan0 not available: %s\n", why);
		skip();
	}
}

static void test_frames_and_filters(void **state)
{
	(void)state;
	need_vcan();
	struct canlink_socketcan sa, sb;
	canlink_socketcan_init(&sa);
	canlink_socketcan_init(&sb);
	struct canlink a = canlink_socketcan_link(&sa), b = canlink_socketcan_link(&sb);
	assert_int_equal(canlink_socketcan_ops.open(&sa, IFACE), NBV_OK);
	assert_int_equal(canlink_socketcan_ops.open(&sb, IFACE), NBV_OK);
	uint8_t d[8] = {1, 2, 3, 4, 5, 6, 7, 8};
	struct canlink_frame f = canlink_frame_make(0x181, d, 8), g;
	assert_int_equal(canlink_send(&a, &f, 100), NBV_OK);
	assert_int_equal(canlink_recv(&b, &g, 500), NBV_OK);
	assert_true(canlink_frame_equal(&f, &g));
	struct canlink_frame e = canlink_frame_make(0x1ABCDEF0, d, 3);
	e.rtr = true;
	assert_int_equal(canlink_send(&a, &e, 100), NBV_OK);
	assert_int_equal(canlink_recv(&b, &g, 500), NBV_OK);
	assert_true(g.ext && g.rtr && g.id == 0x1ABCDEF0 && g.dlc == 3);
	/* Only 0x18x passes the filter. */
	struct canlink_socketcan_filter flt = {.id = 0x180, .mask = 0x7F0, .ext = false};
	assert_int_equal(canlink_socketcan_set_filters(&sb, &flt, 1), NBV_OK);
	struct canlink_frame x = canlink_frame_make(0x281, d, 1);
	assert_int_equal(canlink_send(&a, &x, 100), NBV_OK);
	assert_int_equal(canlink_send(&a, &f, 100), NBV_OK);
	assert_int_equal(canlink_recv(&b, &g, 500), NBV_OK);
	assert_int_equal(g.id, 0x181);
	assert_int_equal(canlink_recv(&b, &g, 50), NBV_ETIMEDOUT);
	canlink_close(&a);
	canlink_close(&b);
}

static void test_replay_log_over_vcan(void **state)
{
	(void)state;
	need_vcan();
	static struct candump_reader rd;
	assert_int_equal(candump_reader_open(&rd, "tests/data/robuter_drive.log", CANDUMP_STRICT),
			 NBV_OK);
	struct canlink src = candump_reader_link(&rd);
	struct canlink_socketcan sa, sb;
	canlink_socketcan_init(&sa);
	canlink_socketcan_init(&sb);
	struct canlink tx = canlink_socketcan_link(&sa), rx = canlink_socketcan_link(&sb);
	assert_int_equal(canlink_socketcan_ops.open(&sa, IFACE), NBV_OK);
	assert_int_equal(canlink_socketcan_ops.open(&sb, IFACE), NBV_OK);
	struct robuter_config c;
	robuter_default_config(&c);
	c.listen_only = true;
	static struct robuter r;
	assert_int_equal(robuter_init(&r, rx, &c, NULL, NULL), NBV_OK);
	struct base b = robuter_base(&r);
	unsigned n = 0;
	struct base_odom o;
	struct canlink_frame f;
	/* One frame out, then collect whatever samples it completed (bounded by the log). */
	for (unsigned k = 0; k < 100000 && canlink_recv(&src, &f, 0) == NBV_OK; k++) {
		assert_int_equal(canlink_send(&tx, &f, 100), NBV_OK);
		while (base_read_odom(&b, &o, 2) == NBV_OK)
			n++;
	}
	while (base_read_odom(&b, &o, 50) == NBV_OK)
		n++;
	/* The committed odometry: same number of samples, same final pose. */
	FILE *fp = fopen("tests/data/robuter_drive.odom", "r");
	assert_non_null(fp);
	char line[200];
	unsigned m = 0;
	double t, x = 0, y = 0, th = 0;
	while (fgets(line, sizeof line, fp))
		if (line[0] != '#' && sscanf(line, "%lf %lf %lf %lf", &t, &x, &y, &th) == 4)
			m++;
	fclose(fp);
	assert_int_equal(n, m);
	assert_true(fabs(o.pose.x - x) < 1e-5 && fabs(o.pose.y - y) < 1e-5);
	assert_true(fabs(geom_angle_diff(o.pose.theta, th)) < 1e-5);
	canlink_close(&src);
	canlink_close(&tx);
	canlink_close(&rx);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_probe_reports_reason),
		cmocka_unit_test(test_frames_and_filters),
		cmocka_unit_test(test_replay_log_over_vcan),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
