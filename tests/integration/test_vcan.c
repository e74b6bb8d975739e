/*
 * SocketCAN on a real kernel vcan interface, where the kernel has one. The probe always
 * runs and checks that a failure is reported clearly (EAFNOSUPPORT on a kernel without
 * CAN, ENODEV without vcan0); the other tests call skip() with the reason when vcan0
 * cannot be opened (create it with: modprobe vcan; ip link add dev vcan0 type vcan; ip
 * link set up vcan0). `make test-vcan` runs this binary in a VM whose kernel has CAN
 * (tests/vcan/vm.sh), where nothing skips: there vcan1 (NBV_VCAN_IFACE2) is a second
 * interface and vcan2 (NBV_VCAN_FULL_IFACE) has a plugged transmit queue of 4 frames.
 *
 * Checked: classic, extended and RTR frames, acceptance filters, interface filtering,
 * error frames through CAN_RAW_ERR_FILTER (injected from a raw socket, as a controller's
 * driver delivers them) and the bus state they set, receive stamps (SO_TIMESTAMP: the
 * arrival time, not the read time), a full transmit queue (ENOBUFS), the
 * Robuter driver against the CiA 402 emulator on kernel CAN: bus-off is a safety stop,
 * the interface going down mid-run a device error after which the drives stop.
 */
#include <linux/can.h>
#include <linux/can/error.h>
#include <math.h>
#include <net/if.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"
#include "drivers/canlink_socketcan.h"
#include "drivers/robuter.h"
#include "firmware/cmd.h"
#include "sim/cia402_emu.h"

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
	assert_int_equal(canlink_recv(&b, &g, 5000), NBV_OK);
	assert_true(canlink_frame_equal(&f, &g));
	struct canlink_frame e = canlink_frame_make(0x1ABCDEF0, d, 3);
	e.rtr = true;
	assert_int_equal(canlink_send(&a, &e, 100), NBV_OK);
	assert_int_equal(canlink_recv(&b, &g, 5000), NBV_OK);
	assert_true(g.ext && g.rtr && g.id == 0x1ABCDEF0 && g.dlc == 3);
	/* Only 0x18x passes the filter. */
	struct canlink_socketcan_filter flt = {.id = 0x180, .mask = 0x7F0, .ext = false};
	assert_int_equal(canlink_socketcan_set_filters(&sb, &flt, 1), NBV_OK);
	struct canlink_frame x = canlink_frame_make(0x281, d, 1);
	assert_int_equal(canlink_send(&a, &x, 100), NBV_OK);
	assert_int_equal(canlink_send(&a, &f, 100), NBV_OK);
	assert_int_equal(canlink_recv(&b, &g, 5000), NBV_OK);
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

static const char *env_or(const char *name, const char *dflt)
{
	const char *v = getenv(name);
	return v && v[0] ? v : dflt;
}

/* Open a link on ifname (asserting it opens). */
static struct canlink open_on(struct canlink_socketcan *s, const char *ifname)
{
	canlink_socketcan_init(s);
	int rc = canlink_socketcan_ops.open(s, ifname);
	if (rc)
		print_error("open %s: %s\n", ifname, s->err);
	assert_int_equal(rc, NBV_OK);
	return canlink_socketcan_link(s);
}

static void need_iface(const char *ifname)
{
	need_vcan();
	char w[256];
	if (canlink_socketcan_probe(ifname, w, sizeof w) != NBV_OK) {
		print_message("SKIP: %s not available: %s\n", ifname, w);
		skip();
	}
}

/* Inject a frame as a CAN controller's driver would (error frames included). */
static void raw_inject(const char *ifname, uint32_t can_id, const uint8_t *data, uint8_t len)
{
	int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
	assert_true(fd >= 0);
	struct sockaddr_can a;
	memset(&a, 0, sizeof a);
	a.can_family = AF_CAN;
	a.can_ifindex = (int)if_nametoindex(ifname);
	assert_true(a.can_ifindex > 0);
	assert_int_equal(bind(fd, (struct sockaddr *)&a, sizeof a), 0);
	struct can_frame cf;
	memset(&cf, 0, sizeof cf);
	cf.can_id = can_id;
	cf.len = len;
	if (len)
		memcpy(cf.data, data, len);
	assert_int_equal(write(fd, &cf, sizeof cf), (ssize_t)sizeof cf);
	close(fd);
}

/* Set or clear IFF_UP (ip link set IFACE up/down). */
static void iface_set_up(const char *ifname, bool up)
{
	int fd = socket(AF_INET, SOCK_DGRAM, 0);
	assert_true(fd >= 0);
	struct ifreq ifr;
	memset(&ifr, 0, sizeof ifr);
	snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", ifname);
	assert_int_equal(ioctl(fd, SIOCGIFFLAGS, &ifr), 0);
	if (up)
		ifr.ifr_flags = (short)(ifr.ifr_flags | IFF_UP);
	else
		ifr.ifr_flags = (short)(ifr.ifr_flags & ~IFF_UP);
	assert_int_equal(ioctl(fd, SIOCSIFFLAGS, &ifr), 0);
	close(fd);
}

static void sleep_ms(unsigned ms)
{
	struct timespec ts = {.tv_sec = ms / 1000u, .tv_nsec = (long)(ms % 1000u) * 1000000L};
	nanosleep(&ts, NULL);
}

static void test_interface_filtering(void **state)
{
	(void)state;
	const char *if2 = env_or("NBV_VCAN_IFACE2", "vcan1");
	need_iface(if2);
	struct canlink_socketcan s0, s1, r0, r1;
	struct canlink a = open_on(&s0, IFACE), b = open_on(&s1, if2);
	struct canlink ra = open_on(&r0, IFACE), rb = open_on(&r1, if2);
	uint8_t d[2] = {0xA0, 0xB1};
	struct canlink_frame f0 = canlink_frame_make(0x123, d, 2),
			     f1 = canlink_frame_make(0x456, d, 1), g;
	assert_int_equal(canlink_send(&a, &f0, 100), NBV_OK);
	assert_int_equal(canlink_send(&b, &f1, 100), NBV_OK);
	/* Each receiver sees its own interface's frame only. */
	assert_int_equal(canlink_recv(&ra, &g, 5000), NBV_OK);
	assert_true(canlink_frame_equal(&g, &f0));
	assert_int_equal(canlink_recv(&ra, &g, 100), NBV_ETIMEDOUT);
	assert_int_equal(canlink_recv(&rb, &g, 5000), NBV_OK);
	assert_true(canlink_frame_equal(&g, &f1));
	assert_int_equal(canlink_recv(&rb, &g, 100), NBV_ETIMEDOUT);
	/* A sender does not receive its own frames (no CAN_RAW_RECV_OWN_MSGS). */
	assert_int_equal(canlink_recv(&a, &g, 100), NBV_ETIMEDOUT);
	struct canlink_status st;
	canlink_status(&ra, &st);
	assert_int_equal(st.rx_frames, 1);
	assert_int_equal(st.state, CANLINK_STATE_ACTIVE);
	canlink_close(&a);
	canlink_close(&b);
	canlink_close(&ra);
	canlink_close(&rb);
}

static void test_error_frames_and_bus_state(void **state)
{
	(void)state;
	need_vcan();
	struct canlink_socketcan s;
	struct canlink l = open_on(&s, IFACE);
	struct canlink_frame g;
	uint8_t d[8] = {0};
	/* A class outside the link's error filter (lost arbitration) is not delivered. */
	raw_inject(IFACE, CAN_ERR_FLAG | CAN_ERR_LOSTARB, d, CAN_ERR_DLC);
	assert_int_equal(canlink_recv(&l, &g, 200), NBV_ETIMEDOUT);
	/* Controller error passive: delivered as an error frame, state passive. */
	d[1] = CAN_ERR_CRTL_RX_PASSIVE;
	raw_inject(IFACE, CAN_ERR_FLAG | CAN_ERR_CRTL, d, CAN_ERR_DLC);
	assert_int_equal(canlink_recv(&l, &g, 5000), NBV_OK);
	assert_true(g.err);
	assert_int_equal(g.id, CANLINK_ERR_CRTL);
	assert_int_equal(g.data[1], CANLINK_ERR_CRTL_RX_PASSIVE);
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_int_equal(st.state, CANLINK_STATE_PASSIVE);
	/* Bus-off: sends are refused with the reason until the controller restarts. */
	memset(d, 0, sizeof d);
	raw_inject(IFACE, CAN_ERR_FLAG | CAN_ERR_BUSOFF, d, CAN_ERR_DLC);
	assert_int_equal(canlink_recv(&l, &g, 5000), NBV_OK);
	assert_true(g.err && g.id == CANLINK_ERR_BUSOFF);
	canlink_status(&l, &st);
	assert_int_equal(st.state, CANLINK_STATE_BUSOFF);
	struct canlink_frame f = canlink_frame_make(0x080, NULL, 0);
	assert_int_equal(canlink_send(&l, &f, 100), NBV_ESTATE);
	assert_non_null(strstr(canlink_last_error(&l), "bus-off"));
	raw_inject(IFACE, CAN_ERR_FLAG | CAN_ERR_RESTARTED, d, CAN_ERR_DLC);
	assert_int_equal(canlink_recv(&l, &g, 5000), NBV_OK);
	canlink_status(&l, &st);
	assert_int_equal(st.state, CANLINK_STATE_ACTIVE);
	assert_int_equal(st.err_frames, 3);
	assert_int_equal(canlink_send(&l, &f, 100), NBV_OK);
	canlink_close(&l);
}

static double mono_now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void test_receive_timestamps(void **state)
{
	(void)state;
	need_vcan();
	struct canlink_socketcan sa, sb;
	struct canlink a = open_on(&sa, IFACE), b = open_on(&sb, IFACE);
	uint8_t d[1] = {0x5A};
	struct canlink_frame f = canlink_frame_make(0x705, d, 1), g;
	double t0 = mono_now_s();
	assert_int_equal(canlink_send(&a, &f, 100), NBV_OK);
	/* The frame waits in the receiver's socket; the kernel stamped its arrival. */
	sleep_ms(300);
	assert_int_equal(canlink_recv(&b, &g, 5000), NBV_OK);
	double t1 = mono_now_s();
	print_message("timestamp: frame read %.3f s after its SO_TIMESTAMP stamp\n", t1 - g.t_s);
	assert_true(canlink_frame_equal(&f, &g));
	assert_true(g.t_s > 0.0);
	assert_true(g.t_s >= t0 - 0.005 && g.t_s <= t1);
	assert_true(t1 - g.t_s >= 0.25);
	canlink_close(&a);
	canlink_close(&b);
}

static void test_full_tx_queue(void **state)
{
	(void)state;
	const char *full = env_or("NBV_VCAN_FULL_IFACE", "vcan2");
	need_iface(full);
	struct canlink_socketcan s;
	struct canlink l = open_on(&s, full);
	uint8_t d[8] = {1, 2, 3, 4, 5, 6, 7, 8};
	struct canlink_frame f = canlink_frame_make(0x201, d, 8);
	/* The plugged queue holds a few frames; then the kernel answers ENOBUFS and send()
	 * gives up after its timeout (nonblocking: timeout 0) instead of blocking. */
	unsigned sent = 0;
	int rc = NBV_OK;
	for (unsigned k = 0; k < 64 && rc == NBV_OK; k++) {
		rc = canlink_send(&l, &f, 0);
		if (rc == NBV_OK)
			sent++;
	}
	print_message("full queue: %u frames queued, then: %s\n", sent, canlink_last_error(&l));
	assert_true(sent >= 1 && sent < 64);
	assert_int_equal(rc, NBV_ETIMEDOUT);
	assert_non_null(strstr(canlink_last_error(&l), "ENOBUFS"));
	/* With a timeout it still ends, with the same verdict. */
	assert_int_equal(canlink_send(&l, &f, 50), NBV_ETIMEDOUT);
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_int_equal(st.tx_frames, sent);
	assert_int_equal(st.tx_errors, 2);
	canlink_close(&l);
}

/* The Robuter driver on one socket, the two drives' emulator on another, same interface. */
struct rig {
	struct canlink_socketcan sc_ctrl, sc_emu;
	struct cia402_emu emu;
	struct robuter r;
	struct base b;
};
static struct rig G;

static void rig_start(const char *ifname)
{
	memset(&G, 0, sizeof G);
	struct canlink ctrl = open_on(&G.sc_ctrl, ifname), emu = open_on(&G.sc_emu, ifname);
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(1),
					  cia402_emu_default_config(2)};
	assert_int_equal(cia402_emu_init(&G.emu, emu, ec, 2), NBV_OK);
	assert_int_equal(cia402_emu_thread_start(&G.emu, 1), NBV_OK);
	/* The behaviours, not the timing, are under test here: on an emulated CPU shared
	 * with a busy host, a process may not run for a few hundred ms, so the CANopen
	 * timeouts get ten times their defaults (the defaults are tested on simulated clocks
	 * in test_robuter_emu). */
	struct robuter_config c;
	robuter_default_config(&c);
	c.sdo_timeout_ms *= 10u;
	c.enable_timeout_ms *= 10u;
	c.drive_consumer_ms *= 10u;
	c.controller_consumer_ms *= 10u;
	c.stale_cycles *= 10u;
	assert_int_equal(robuter_init(&G.r, ctrl, &c, NULL, NULL), NBV_OK);
	G.b = robuter_base(&G.r);
	int rc = base_enable(&G.b);
	if (rc)
		print_error("enable: %s\n", base_last_error(&G.b));
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(base_set_velocity(&G.b, 0.3, 0.2), NBV_OK);
	struct base_odom o;
	for (unsigned k = 0; k < 25; k++) {
		rc = base_read_odom(&G.b, &o, 5000);
		if (rc)
			print_error("read_odom: %s\n", base_last_error(&G.b));
		assert_int_equal(rc, NBV_OK);
	}
	assert_true(o.pose.x > 0.0);
}

/* Both drives stopped: standing still, no longer in operation enabled (bounded wait). */
static bool drives_stopped(unsigned max_ms)
{
	for (unsigned t = 0; t <= max_ms; t += 10) {
		cia402_emu_lock(&G.emu);
		bool ok = true;
		for (unsigned i = 0; i < 2; i++)
			ok = ok && G.emu.d[i].vel_cps == 0.0 &&
			     G.emu.d[i].st != CIA402_OPERATION_ENABLED;
		cia402_emu_unlock(&G.emu);
		if (ok)
			return true;
		sleep_ms(10);
	}
	return false;
}

static void rig_stop(void)
{
	cia402_emu_thread_stop(&G.emu);
	pthread_mutex_destroy(&G.emu.mu);
	canlink_close(&G.emu.link);
	canlink_close(&G.r.co.link);
}

static void test_robuter_busoff_is_safety_stop(void **state)
{
	(void)state;
	need_vcan();
	rig_start(IFACE);
	uint8_t d[8] = {0};
	raw_inject(IFACE, CAN_ERR_FLAG | CAN_ERR_BUSOFF, d, CAN_ERR_DLC);
	struct base_odom o;
	int rc = NBV_OK;
	for (unsigned k = 0; k < 50 && rc == NBV_OK; k++)
		rc = base_read_odom(&G.b, &o, 5000);
	print_message("bus-off: %s\n", base_last_error(&G.b));
	assert_int_equal(rc, NBV_ESAFETY);
	assert_int_equal(nbv_exit_code(rc), NBV_EXIT_SAFETY);
	assert_non_null(strstr(base_last_error(&G.b), "bus-off"));
	/* Nothing reaches the drives any more: their heartbeat consumer stops them. */
	assert_true(drives_stopped(20000));
	rig_stop();
}

static void test_robuter_interface_down(void **state)
{
	(void)state;
	const char *if2 = env_or("NBV_VCAN_IFACE2", "vcan1");
	need_iface(if2);
	rig_start(if2);
	iface_set_up(if2, false);
	struct base_odom o;
	int rc = NBV_OK;
	for (unsigned k = 0; k < 50 && rc == NBV_OK; k++)
		rc = base_read_odom(&G.b, &o, 5000);
	char msg[256];
	snprintf(msg, sizeof msg, "%s", base_last_error(&G.b));
	print_message("interface down: %s\n", msg);
	iface_set_up(if2, true);
	assert_int_equal(nbv_exit_code(rc), NBV_EXIT_DEVICE);
	assert_true(strstr(msg, "ENETDOWN") != NULL);
	/* The drives, cut off from the controller, stop on their heartbeat consumer. */
	assert_true(drives_stopped(20000));
	/* The driver does not carry on as if nothing happened once the bus is back: motion
	 * needs a new enable. */
	rc = base_set_velocity(&G.b, 0.3, 0.0);
	print_message("after the interface is back: %s\n", base_last_error(&G.b));
	assert_int_equal(rc, NBV_ESTATE);
	assert_non_null(strstr(base_last_error(&G.b), "enable again"));
	rig_stop();
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_probe_reports_reason),
		cmocka_unit_test(test_frames_and_filters),
		cmocka_unit_test(test_replay_log_over_vcan),
		cmocka_unit_test(test_interface_filtering),
		cmocka_unit_test(test_error_frames_and_bus_state),
		cmocka_unit_test(test_receive_timestamps),
		cmocka_unit_test(test_full_tx_queue),
		cmocka_unit_test(test_robuter_busoff_is_safety_stop),
		cmocka_unit_test(test_robuter_interface_down),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
