/*
 * The real LMS driver against the LMS emulator on a pty: bring-up from an unknown
 * rate at 9600, 38400 and 500000 Bd, variant and unit changes (configuration written
 * only when it changes), streamed and polled scans compared with what the emulator
 * sent, fault injection (1 % byte corruption, garbage, truncation, lost and delayed
 * ACKs, an unsolicited reset).
 *
 * Test mode: the 1000-scan run uses the emulator's speedup (x10: up to 750 scans/s
 * instead of 75, line clock compressed alike) so the binary stays well under 10 s under ASan;
 * the real-time rate is measured by tests/bench/bench_lms.c.
 */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/lms.h"
#include "drivers/lms_proto.h"
#include "drivers/scanner.h"
#include "drivers/serlink.h"
#include "firmware/config.h"
#include "firmware/hwdev.h"
#include "sim/lms_emu.h"

/* ---- synthetic scan source: a 6 m x 4 m room, different every scan ------------------- */

struct room_src {
	pthread_mutex_t mu; /* the emulator thread reads while the test changes the variant */
	unsigned fov_deg;
	double res_deg;
	uint32_t k;
};

static double room_range(double a)
{
	/* sensor at (2, 1.5) looking along +x in a room [0, 6] x [0, 4] */
	const double x0 = 2.0, y0 = 1.5;
	double c = cos(a), s = sin(a), r = 1e9;
	if (c > 1e-9)
		r = fmin(r, (6.0 - x0) / c);
	if (c < -1e-9)
		r = fmin(r, -x0 / c);
	if (s > 1e-9)
		r = fmin(r, (4.0 - y0) / s);
	if (s < -1e-9)
		r = fmin(r, -y0 / s);
	return r;
}

static int room_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	(void)timeout_ms;
	struct room_src *src = ctx;
	pthread_mutex_lock(&src->mu);
	unsigned fov = src->fov_deg;
	double res = src->res_deg;
	uint32_t k = src->k++;
	pthread_mutex_unlock(&src->mu);
	if (scan_init_lms(out, fov, res, 80.0) != NBV_OK)
		return NBV_EINVAL;
	for (unsigned i = 0; i < out->n_beams; i++) {
		double a = scan_beam_angle(out, i);
		/* a per-scan pattern (period 97 scans) makes every scan identifiable */
		out->range_m[i] = room_range(a) + 0.001 * (double)((k + i * 7u) % 97u);
		out->status[i] = SCAN_BEAM_OK;
		if ((i + k) % 53u == 0)
			out->status[i] = SCAN_BEAM_DAZZLE;
		if ((i + k) % 71u == 0)
			out->status[i] = SCAN_BEAM_NO_ECHO;
	}
	return NBV_OK;
}

static const struct scanner_ops room_ops = {.read = room_read};

/* ---- fixture -------------------------------------------------------------------------- */

struct rig {
	struct serlink_pty pty;
	struct serlink_port port;
	struct lms_emu emu;
	struct lms_emu_params ep;
	struct room_src src;
	struct lms_dev dev;
	struct lms_params lp;
	struct scan scan, want;
	uint32_t last_seq;
	int open;
	char log[4096];
};

static struct rig R;

static void log_cb(void *ctx, const char *line)
{
	struct rig *r = ctx;
	size_t n = strlen(r->log);
	if (n + strlen(line) + 2 < sizeof(r->log)) {
		strcat(r->log, line);
		strcat(r->log, "\n");
	}
}

static void rig_open(struct rig *r, unsigned dev_baud, double speedup)
{
	memset(r, 0, sizeof(*r));
	r->pty.master_fd = r->pty.slave_fd = -1;
	r->open = 1;
	assert_int_equal(serlink_pty_open(&r->pty), NBV_OK);
	pthread_mutex_init(&r->src.mu, NULL);
	r->src.fov_deg = 180;
	r->src.res_deg = 0.5;
	lms_emu_params_default(&r->ep);
	r->ep.initial_baud = dev_baud;
	r->ep.send_power_on = 0;
	r->ep.speedup = speedup;
	r->ep.seed = 7;
	r->ep.source.ops = &room_ops;
	r->ep.source.ctx = &r->src;
	/* the host opens its side at 9600, not knowing the device's rate */
	assert_int_equal(serlink_open(&r->port, r->pty.path, 9600, log_cb, r), NBV_OK);
	lms_params_default(&r->lp);
	r->lp.baud_settle_ms = 20;
}

static void rig_start_emu(struct rig *r)
{
	assert_int_equal(lms_emu_start(&r->emu, r->pty.master_fd, &r->ep), NBV_OK);
}

static void rig_close(struct rig *r)
{
	if (!r->open)
		return;
	r->open = 0;
	lms_emu_stop(&r->emu);
	serlink_close(&r->port.link);
	serlink_pty_close(&r->pty);
	pthread_mutex_destroy(&r->src.mu);
}

static int bringup(struct rig *r)
{
	assert_int_equal(lms_init(&r->dev, r->port.link, &r->lp, log_cb, r), NBV_OK);
	int rc = lms_bringup(&r->dev);
	if (rc != NBV_OK)
		print_message("bring-up: %s\nlog:\n%s", lms_last_error(&r->dev), r->log);
	return rc;
}

/*
 * Match a delivered scan with what the emulator sent: the oldest record after the last
 * match that is still in the emulator's ring. Returns its sequence number (> 0) or 0
 * when the scan matches nothing sent: a corrupted scan was delivered.
 */
static uint32_t match_sent(struct rig *r, const struct scan *got)
{
	static struct lms_emu_rec rec;
	static struct lms_b0 b0;
	struct lms_emu_stats st;
	lms_emu_get_stats(&r->emu, &st);
	uint32_t lo = r->last_seq + 1, hi = st.scans_sent;
	if (hi >= LMS_EMU_REC && lo < hi - LMS_EMU_REC + 2)
		lo = hi - LMS_EMU_REC + 2; /* older records are overwritten */
	for (uint32_t s = lo; s <= hi; s++) {
		if (lms_emu_sent(&r->emu, s, &rec) != NBV_OK)
			continue;
		if (lms_b0_decode(rec.payload, rec.len, rec.meas_mode, &b0) != NBV_OK)
			continue;
		if (lms_b0_to_scan(&b0, r->lp.fov_deg, r->lp.res_deg, r->lp.r_cap_m, got->t_s,
				   &r->want) != NBV_OK)
			continue;
		if (r->want.n_beams != got->n_beams)
			continue;
		if (memcmp(r->want.status, got->status, got->n_beams) != 0)
			continue;
		if (memcmp(r->want.range_m, got->range_m, got->n_beams * sizeof(double)) != 0)
			continue;
		r->last_seq = s;
		return s;
	}
	return 0;
}

/* The delivered scan looks like the room: valid beams near the true range. */
static void assert_room_like(const struct scan *s)
{
	unsigned valid = 0;
	for (unsigned i = 0; i < s->n_beams; i++) {
		if (!scan_beam_valid(s, i))
			continue;
		valid++;
		double want = room_range(scan_beam_angle(s, i));
		assert_true(fabs(s->range_m[i] - want) < 0.12);
	}
	assert_true(valid > s->n_beams * 8 / 10);
}

/* A failed assertion leaves the test early: the emulator thread must still stop. */
static struct timespec t_start;

static int setup(void **state)
{
	(void)state;
	clock_gettime(CLOCK_MONOTONIC, &t_start);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	rig_close(&R);
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	print_message("  (%.2f s wall)\n", (double)(t.tv_sec - t_start.tv_sec) +
						   (double)(t.tv_nsec - t_start.tv_nsec) * 1e-9);
	return 0;
}

/* ---- tests ---------------------------------------------------------------------------- */

/* 9600 Bd: fresh power-on (90h awaited), polled scans, shutdown. */
static void test_9600_power_on_polled(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 9600, 1.0);
	r->ep.send_power_on = 1;
	r->ep.power_on_delay_ms = 100;
	rig_start_emu(r);
	r->lp.baud = 9600;
	r->lp.streaming = 0;
	r->lp.power_on_wait_ms = 2000;
	assert_int_equal(bringup(r), NBV_OK);
	assert_non_null(strstr(r->log, "power-on telegram \"LMS200;301063;V02.10"));
	assert_string_equal(r->dev.type, "LMS200;301063;V02.10");
	assert_int_equal(r->dev.baud, 9600);
	/* default unit/mode already configured: nothing written */
	struct lms_emu_stats st;
	lms_emu_get_stats(&r->emu, &st);
	assert_int_equal(st.config_writes, 0);
	assert_int_equal(r->dev.stats.config_writes, 0);
	for (int i = 0; i < 2; i++) {
		assert_int_equal(lms_read_scan(&r->dev, &r->scan, 2000), NBV_OK);
		assert_int_equal(r->scan.n_beams, 181);
		assert_true(match_sent(r, &r->scan) > 0);
		assert_room_like(&r->scan);
	}
	/* a request the device does not know: ACK, then a logical NAK (92h), no retry */
	uint32_t retries = r->dev.stats.retries;
	assert_int_equal(lms_command(&r->dev, 0x45, NULL, 0, 0xC5, 500), NBV_EPROTO);
	assert_int_equal(r->dev.stats.logical_naks, 1);
	assert_int_equal(r->dev.stats.retries, retries);
	assert_non_null(strstr(lms_last_error(&r->dev), "logical NAK"));
	struct scanner_info info;
	struct scanner sc = lms_scanner(&r->dev);
	assert_int_equal(scanner_info(&sc, &info), NBV_OK);
	assert_int_equal(info.baud, 9600);
	assert_int_equal(info.n_beams, 181);
	assert_true(fabs(info.unit_m - 0.001) < 1e-12);
	assert_true(fabs(info.r_max_m - 8.183) < 1e-9);
	assert_int_equal(lms_shutdown(&r->dev), NBV_OK);
	rig_close(r);
}

/* 38400 Bd from an unknown 19200, variant and unit changes, written once only. */
static void test_38400_variant_units(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 19200, 4.0);
	r->src.fov_deg = 100;
	r->src.res_deg = 0.25;
	rig_start_emu(r);
	r->lp.baud = 38400;
	r->lp.fov_deg = 100;
	r->lp.res_deg = 0.25;
	r->lp.unit = LMS_UNIT_CM;
	assert_int_equal(bringup(r), NBV_OK);
	assert_non_null(strstr(r->log, "device answers at 19200 Bd"));
	assert_non_null(strstr(r->log, "switched to 38400 Bd"));
	assert_int_equal(r->dev.baud, 38400);
	assert_int_equal(serlink_fd_get_baud(r->pty.master_fd), 38400);
	struct lms_emu_stats st;
	lms_emu_get_stats(&r->emu, &st);
	assert_int_equal(st.config_writes, 1);
	assert_int_equal(st.variant_sets, 1);
	for (int i = 0; i < 3; i++) {
		assert_int_equal(lms_read_scan(&r->dev, &r->scan, 3000), NBV_OK);
		assert_int_equal(r->scan.n_beams, 401);
		assert_true(fabs(r->scan.start_rad + 50.0 * M_PI / 180.0) < 1e-12);
		assert_true(match_sent(r, &r->scan) > 0);
		assert_room_like(&r->scan);
		/* cm: every valid range is a multiple of 1 cm */
		for (unsigned b = 0; b < r->scan.n_beams; b++)
			if (r->scan.status[b] == SCAN_BEAM_OK)
				assert_true(fabs(r->scan.range_m[b] * 100.0 -
						 floor(r->scan.range_m[b] * 100.0 + 0.5)) < 1e-6);
	}
	/* the same configuration again: no EPROM write, no variant command */
	r->log[0] = 0;
	assert_int_equal(bringup(r), NBV_OK);
	assert_non_null(strstr(r->log, "device answers at 38400 Bd"));
	assert_non_null(strstr(r->log, "configuration unchanged, not written"));
	lms_emu_get_stats(&r->emu, &st);
	assert_int_equal(st.config_writes, 1);
	assert_int_equal(st.variant_sets, 1);
	/* back to mm, 180 / 1 deg with real-time indices: one more write */
	r->lp.unit = LMS_UNIT_MM;
	r->lp.fov_deg = 180;
	r->lp.res_deg = 1.0;
	r->lp.indices = 1;
	pthread_mutex_lock(&r->src.mu);
	r->src.fov_deg = 180;
	r->src.res_deg = 0.5;
	pthread_mutex_unlock(&r->src.mu);
	assert_int_equal(bringup(r), NBV_OK);
	lms_emu_get_stats(&r->emu, &st);
	assert_int_equal(st.config_writes, 2);
	assert_int_equal(st.variant_sets, 2);
	assert_int_equal(lms_read_scan(&r->dev, &r->scan, 3000), NBV_OK);
	assert_int_equal(r->scan.n_beams, 181);
	assert_true(r->dev.b0.has_indices);
	assert_true(match_sent(r, &r->scan) > 0);
	/* shutdown returns the device to 9600 */
	assert_int_equal(lms_shutdown(&r->dev), NBV_OK);
	assert_int_equal(r->dev.baud, 9600);
	assert_int_equal(serlink_fd_get_baud(r->pty.master_fd), 9600);
	rig_close(r);
}

/* 500000 Bd from a unit left streaming at 38400: 1000 scans, none lost or corrupted. */
static void test_500k_1000_scans(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 38400, 10.0);
	r->ep.streaming_at_start = 1;
	rig_start_emu(r);
	r->lp.baud = 500000;
	assert_int_equal(bringup(r), NBV_OK);
	assert_non_null(strstr(r->log, "device answers at 38400 Bd"));
	assert_int_equal(serlink_fd_get_baud(r->pty.master_fd), 500000);
	struct scanner sc = lms_scanner(&r->dev);
	r->last_seq = 0; /* the first match sets the start */
	uint32_t first = 0, lost = 0, unmatched = 0;
	struct lms_emu_stats st0, st1;
	lms_emu_get_stats(&r->emu, &st0);
	for (int i = 0; i < 1000; i++) {
		int rc = scanner_read(&sc, &r->scan, 1000);
		if (rc != NBV_OK)
			print_message("scan %d: %s\n", i, scanner_last_error(&sc));
		assert_int_equal(rc, NBV_OK);
		uint32_t prev = r->last_seq;
		uint32_t s = match_sent(r, &r->scan);
		if (s == 0) {
			unmatched++;
			continue;
		}
		if (i == 0 || prev == 0)
			first = first ? first : s;
		else
			lost += s - prev - 1;
	}
	lms_emu_get_stats(&r->emu, &st1);
	uint64_t overflow = st1.tx_overflow - st0.tx_overflow;
	print_message("500k: 1000 scans, seq %u..%u, lost %u, unmatched %u, retries %u, host "
		      "buffer overflow %llu bytes\n",
		      first, r->last_seq, lost, unmatched, r->dev.stats.retries,
		      (unsigned long long)overflow);
	/* The line has no flow control (lms_emu.h): a test thread descheduled for longer
	 * than the pty buffer holds (~4 kB = 5 scans at 500 kBd, 80 ms) loses bytes, as a
	 * real host would. Those scans are lost (dropped by their CRC), never corrupted;
	 * without such an overflow nothing may be lost. */
	assert_int_equal(unmatched, 0); /* never a corrupted scan */
	if (overflow == 0) {
		assert_int_equal(lost, 0);
		assert_int_equal(r->dev.parser.stats.crc_errors, 0);
	}
	assert_int_equal(r->dev.stats.bad_scans, 0);
	assert_int_equal(lms_shutdown(&r->dev), NBV_OK);
	rig_close(r);
}

/*
 * A USB-serial adapter delivers the line in bursts (FTDI latency timer 16 ms): streamed
 * scans at 38400 Bd, real time, every one delivered and none cut at the default
 * inter-byte timeout; with the device's own 14 ms the same line loses scans (the
 * reason the default is longer).
 */
static int burst_run(struct rig *r, uint32_t interbyte_ms, unsigned n_scans, uint32_t *lost,
		     uint32_t *cut)
{
	rig_open(r, 38400, 1.0);
	r->ep.streaming_at_start = 1;
	r->ep.faults.burst_ms = 16;
	rig_start_emu(r);
	r->lp.baud = 38400;
	r->lp.interbyte_ms = interbyte_ms;
	*lost = 0;
	*cut = 0;
	int rc = bringup(r);
	if (rc != NBV_OK) {
		*cut = r->dev.parser.stats.timeouts;
		rig_close(r);
		return rc;
	}
	struct scanner sc = lms_scanner(&r->dev);
	r->last_seq = 0;
	for (unsigned i = 0; i < n_scans; i++) {
		if (scanner_read(&sc, &r->scan, 3000) != NBV_OK) {
			(*lost)++;
			continue;
		}
		uint32_t prev = r->last_seq;
		uint32_t s = match_sent(r, &r->scan);
		assert_true(s > 0); /* never a corrupted scan */
		if (i > 0)
			*lost += s - prev - 1;
	}
	*cut = r->dev.parser.stats.timeouts;
	(void)lms_shutdown(&r->dev);
	rig_close(r);
	return NBV_OK;
}

static void test_38400_usb_bursts(void **state)
{
	(void)state;
	uint32_t lost = 0, cut = 0;
	assert_int_equal(burst_run(&R, LMS_INTERBYTE_HOST_MS, 20, &lost, &cut), NBV_OK);
	print_message("16 ms bursts, inter-byte timeout %u ms: 20 scans, lost %u, cut %u\n",
		      LMS_INTERBYTE_HOST_MS, lost, cut);
	assert_int_equal(lost, 0);
	assert_int_equal(cut, 0);
	/* the device's own 14 ms on the same adapter: telegrams are cut (bring-up fails) */
	int rc = burst_run(&R, LMS_INTERBYTE_MS, 10, &lost, &cut);
	print_message("16 ms bursts, inter-byte timeout %u ms: bring-up %s, cut %u\n",
		      LMS_INTERBYTE_MS, nbv_strerror(rc), cut);
	assert_true(cut > 0);
}

/*
 * Corruption while streaming: a flipped bit in half the telegrams, 5 % of them behind a
 * garbage burst (resync), 1 % of the request bytes garbled: no corrupted scan is ever
 * delivered. The flips are one bit per telegram because that is what the TL p.107
 * checksum is sure to catch: every single-bit error of a 372-byte B0 changes it (all
 * 2976 positions checked), but it mixes only one shift per byte, so of the 4.4 M two-bit
 * errors 10 304 leave it unchanged (0.23 %, test_lms_proto counts them); at 1 % corrupted
 * bytes (a B0 then has ~3.7 flipped bits) up to ~0.3 corrupted B0s per 600 could pass
 * it (fewer in practice: the decoder's own checks drop some), the likely cause of the
 * unmatched scan this test reported now and then. A line with multi-bit errors needs more than the
 * LMS checksum.
 */
static void test_500k_corruption(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 500000, 16.0);
	rig_start_emu(r);
	r->lp.baud = 500000;
	assert_int_equal(bringup(r), NBV_OK);
	struct lms_emu_stats st0, st1;
	lms_emu_get_stats(&r->emu, &st0);
	r->last_seq = 0;
	struct lms_emu_faults f = {0};
	f.flip = 0.5;
	f.garbage = 0.05;
	f.rx_corrupt = 0.01;
	lms_emu_set_faults(&r->emu, &f);
	uint32_t got = 0;
	r->lp.stall_ms = 0;
	r->dev.prm.stall_ms = 0; /* corrupted streams are not stalls here */
	/* until the emulator has sent 600 scans with faults (bounded by iterations) */
	for (int i = 0; i < 5000; i++) {
		lms_emu_get_stats(&r->emu, &st1);
		if (st1.scans_sent - st0.scans_sent >= 600)
			break;
		int rc = lms_read_scan(&r->dev, &r->scan, 20);
		if (rc == NBV_ETIMEDOUT)
			continue;
		assert_int_equal(rc, NBV_OK);
		assert_true(match_sent(r, &r->scan) > 0); /* never a corrupted scan */
		got++;
	}
	uint32_t sent = st1.scans_sent - st0.scans_sent;
	print_message("a flipped bit in 50%% of the B0s: %u of %u scans recovered (%.1f %%), "
		      "%u CRC errors caught\n",
		      got, sent, 100.0 * got / (sent ? sent : 1), r->dev.parser.stats.crc_errors);
	assert_true(got > 0);
	assert_true(r->dev.parser.stats.crc_errors > 0);
	/* faults off: the link is good again */
	memset(&f, 0, sizeof(f));
	lms_emu_set_faults(&r->emu, &f);
	assert_int_equal(lms_read_scan(&r->dev, &r->scan, 1000), NBV_OK);
	assert_true(match_sent(r, &r->scan) > 0);
	rig_close(r);
}

/* Garbage bursts, truncated frames, lost and delayed ACKs during bring-up and streaming. */
static void test_link_faults(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 500000, 4.0);
	r->ep.faults.garbage = 0.2;
	r->ep.faults.truncate = 0.05;
	r->ep.faults.ack_drop = 0.2;
	r->ep.faults.ack_delay_ms = 20;
	r->ep.faults.tx_drop = 0.0005;
	rig_start_emu(r);
	r->lp.baud = 500000;
	assert_int_equal(bringup(r), NBV_OK);
	r->last_seq = 0;
	int good = 0;
	for (int i = 0; i < 60; i++) {
		/* Bounded by the driver's stall time (2 s, lms.h): within it a scan must come
		 * through the faults, however the test thread is scheduled. */
		int rc = lms_read_scan(&r->dev, &r->scan, 2000);
		assert_int_equal(rc, NBV_OK);
		assert_true(match_sent(r, &r->scan) > 0);
		good++;
	}
	assert_int_equal(good, 60);
	assert_true(r->dev.parser.stats.stray > 0);
	rig_close(r);
}

/* An unsolicited reset while streaming at 500 kBd: the driver brings the device back. */
static void test_unsolicited_reset(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 500000, 4.0);
	r->ep.power_on_delay_ms = 40;
	rig_start_emu(r);
	r->lp.baud = 500000;
	r->lp.stall_ms = 300;
	assert_int_equal(bringup(r), NBV_OK);
	for (int i = 0; i < 5; i++)
		assert_int_equal(lms_read_scan(&r->dev, &r->scan, 500), NBV_OK);
	/* a caller that reads seldom (longer than stall_ms) is not a stall, and gets a new
	 * scan, not the oldest of a backlog */
	struct timespec pause = {0, 500000000L};
	nanosleep(&pause, NULL);
	struct lms_emu_stats st;
	lms_emu_get_stats(&r->emu, &st);
	uint32_t newest = st.scans_sent; /* ~150 scans were made during the pause */
	assert_int_equal(lms_read_scan(&r->dev, &r->scan, 500), NBV_OK);
	assert_int_equal(r->dev.stats.resets, 0);
	r->last_seq = newest > 10 ? newest - 10 : 0;
	uint32_t seq = match_sent(r, &r->scan);
	assert_true(seq + 1 >= newest);
	lms_emu_inject_reset(&r->emu);
	int ok = 0;
	/* scans still buffered in the pty come first; count those after the recovery */
	for (int i = 0; i < 200 && ok < 5; i++) {
		int rc = lms_read_scan(&r->dev, &r->scan, 200);
		if (rc == NBV_OK && r->dev.stats.resets > 0)
			ok++;
		else if (rc == NBV_OK)
			continue;
		else
			assert_int_equal(rc, NBV_ETIMEDOUT);
	}
	assert_int_equal(ok, 5);
	assert_true(r->dev.stats.resets >= 1);
	assert_non_null(strstr(r->log, "bringing the device up again"));
	lms_emu_get_stats(&r->emu, &st);
	assert_int_equal(st.resets, 1);
	assert_int_equal(r->dev.baud, 500000);
	/* status byte severity: warning (2) passes and is counted, error (3) fails */
	struct lms_emu_faults f = {0};
	f.status = 0x12;
	lms_emu_set_faults(&r->emu, &f);
	uint32_t warn = r->dev.stats.status_warnings;
	assert_int_equal(lms_command(&r->dev, LMS_CMD_STATUS, NULL, 0, 0xB1, 1000), NBV_OK);
	assert_int_equal(r->dev.stats.status_warnings, warn + 1);
	f.status = 0x13;
	lms_emu_set_faults(&r->emu, &f);
	assert_int_equal(lms_command(&r->dev, LMS_CMD_STATUS, NULL, 0, 0xB1, 1000), NBV_EFAULT);
	assert_non_null(strstr(lms_last_error(&r->dev), "severity 3"));
	/* the device keeps streaming: B0s now carry the error status and are refused */
	assert_int_equal(lms_read_scan(&r->dev, &r->scan, 1000), NBV_EFAULT);
	rig_close(r);
}

/*
 * The robot's scanner (firmware/hwdev.h) when the device does not come back after a
 * reset (here: every byte it receives is garbled from then on, so no request of a
 * bring-up gets through): the reader thread retries the bring-up HWDEV_LMS_RESTARTS
 * times, HWDEV_LMS_RESTART_PAUSE_MS apart, then the scanner counts as lost and read()
 * says so. Bounded by reads, not by time: each failed bring-up ends on the driver's own
 * timeouts (a few seconds at most), the loop gives up after 400 reads of 500 ms.
 */
static void test_restart_retries_then_lost(void **state)
{
	(void)state;
	struct rig *r = &R;
	rig_open(r, 38400, 4.0);
	r->ep.power_on_delay_ms = 40;
	rig_start_emu(r);
	static struct nbv_config c;
	assert_int_equal(cfg_defaults(&c), NBV_OK);
	assert_true(strlen(r->pty.path) < sizeof c.lms);
	memcpy(c.lms, r->pty.path, strlen(r->pty.path) + 1);
	c.lms_baud = 38400;
	struct hwdev_lms *l = NULL;
	struct scanner sc;
	char err[256];
	assert_int_equal(hwdev_lms_open(&c, &l, &sc, err, sizeof err), NBV_OK);
	assert_int_equal(scanner_start(&sc), NBV_OK);
	assert_int_equal(scanner_read(&sc, &r->scan, 2000), NBV_OK);
	struct lms_emu_faults f = {0};
	f.rx_corrupt = 1.0;
	lms_emu_set_faults(&r->emu, &f);
	lms_emu_inject_reset(&r->emu);
	int rc = NBV_OK;
	for (int i = 0; i < 400; i++) {
		rc = scanner_read(&sc, &r->scan, 500);
		if (rc != NBV_OK && rc != NBV_ETIMEDOUT)
			break;
	}
	const char *why = scanner_last_error(&sc);
	print_message("after the reset: %s: %s\n", nbv_strerror(rc), why);
	assert_int_equal(rc, NBV_EIO);
	char want[160];
	snprintf(want, sizeof want,
		 "scanner lost: its bring-up after a reset failed %u times in a row (%u retries, "
		 "%u ms apart): ",
		 HWDEV_LMS_RESTARTS + 1u, HWDEV_LMS_RESTARTS, HWDEV_LMS_RESTART_PAUSE_MS);
	assert_non_null(strstr(why, want));
	assert_true(strlen(why) > strlen(want) + 4); /* and the driver's last reason */
	/* stays lost: no new bring-up behind the caller's back */
	assert_int_equal(scanner_read(&sc, &r->scan, 100), NBV_EIO);
	(void)scanner_stop(&sc);
	hwdev_lms_close(l);
	rig_close(r);
}

/*
 * The test thread is the host's scanner reader: it runs with the robot's reader priority
 * (firmware/deploy/robot.conf: rt_reader_prio = 70) as the emulator runs SCHED_FIFO
 * (sim/emu_thread.h), so a CPU hog cannot starve it past the pty buffer (80 ms at 500 kBd,
 * see test_500k_1000_scans). Where that is not permitted it says so and runs as before.
 */
#define TEST_READER_PRIO 70

int main(void)
{
	hwdev_rt_thread("test scanner reader", TEST_READER_PRIO);
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_9600_power_on_polled, setup, teardown),
		cmocka_unit_test_setup_teardown(test_38400_variant_units, setup, teardown),
		cmocka_unit_test_setup_teardown(test_500k_1000_scans, setup, teardown),
		cmocka_unit_test_setup_teardown(test_38400_usb_bursts, setup, teardown),
		cmocka_unit_test_setup_teardown(test_500k_corruption, setup, teardown),
		cmocka_unit_test_setup_teardown(test_link_faults, setup, teardown),
		cmocka_unit_test_setup_teardown(test_unsolicited_reset, setup, teardown),
		cmocka_unit_test_setup_teardown(test_restart_retries_then_lost, setup, teardown),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
