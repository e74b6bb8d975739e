/*
 * LMS link benchmarks. Prints numbers; asserts nothing.
 *  1. Scans per second sustained through the real driver against the emulator on a pty
 *     at 500000 Bd in real time (the device's 75 Hz at 1 deg, 181 beams), with lost
 *     scans and the driver thread's CPU time per scan.
 *  2. The same with the emulator's clocks compressed (x20): the driver's headroom.
 *  3. Parser throughput: MB/s of B0 frames through the streaming parser alone, with the
 *     B0 decoder, and of random garbage (resynchronisation work).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "drivers/lms.h"
#include "drivers/lms_proto.h"
#include "drivers/serlink.h"
#include "sim/lms_emu.h"

static double now_s(clockid_t c)
{
	struct timespec ts;
	clock_gettime(c, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* A round room of radius 3 m, slightly different every scan. */
static uint32_t src_k;
static int circle_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	(void)ctx;
	(void)timeout_ms;
	scan_init_lms(out, 180, 0.5, 80.0);
	uint32_t k = src_k++;
	for (unsigned i = 0; i < out->n_beams; i++) {
		out->range_m[i] = 3.0 + 0.001 * (double)((k + i) % 50u);
		out->status[i] = SCAN_BEAM_OK;
	}
	return NBV_OK;
}
static const struct scanner_ops circle_ops = {.read = circle_read};

static struct serlink_pty pty;
static struct serlink_port port;
static struct lms_emu emu;
static struct lms_dev dev;
static struct scan scan;

static void run_stream(double speedup, double seconds)
{
	struct lms_emu_params ep;
	lms_emu_params_default(&ep);
	ep.initial_baud = 500000;
	ep.send_power_on = 0;
	ep.speedup = speedup;
	ep.source.ops = &circle_ops;
	if (serlink_pty_open(&pty) != NBV_OK || lms_emu_start(&emu, pty.master_fd, &ep) != NBV_OK ||
	    serlink_open(&port, pty.path, 9600, NULL, NULL) != NBV_OK) {
		printf("lms stream: cannot set up the pty and emulator\n");
		return;
	}
	struct lms_params lp;
	lms_params_default(&lp);
	lp.baud = 500000;
	lp.baud_settle_ms = 20;
	if (lms_init(&dev, port.link, &lp, NULL, NULL) != NBV_OK || lms_bringup(&dev) != NBV_OK) {
		printf("lms stream: bring-up failed: %s\n", lms_last_error(&dev));
		goto out;
	}
	/* settle: the first scans after 20 24 */
	for (int i = 0; i < 5; i++)
		lms_read_scan(&dev, &scan, 1000);
	struct lms_emu_stats s0, s1;
	lms_emu_get_stats(&emu, &s0);
	uint32_t got0 = dev.stats.scans;
	double w0 = now_s(CLOCK_MONOTONIC), c0 = now_s(CLOCK_THREAD_CPUTIME_ID);
	double p0 = now_s(CLOCK_PROCESS_CPUTIME_ID);
	unsigned timeouts = 0;
	while (now_s(CLOCK_MONOTONIC) - w0 < seconds) {
		int rc = lms_read_scan(&dev, &scan, 500);
		if (rc == NBV_ETIMEDOUT)
			timeouts++;
		else if (rc != NBV_OK)
			break;
	}
	double wall = now_s(CLOCK_MONOTONIC) - w0, cpu = now_s(CLOCK_THREAD_CPUTIME_ID) - c0;
	double pcpu = now_s(CLOCK_PROCESS_CPUTIME_ID) - p0;
	lms_emu_get_stats(&emu, &s1);
	uint32_t got = dev.stats.scans - got0;
	uint32_t sent = s1.scans_sent - s0.scans_sent;
	printf("lms stream 500000 Bd x%-4.0f %5u scans in %.2f s = %6.1f scans/s (device sent %u, "
	       "lost %d, rotations skipped %u, timeouts %u)\n",
	       speedup, got, wall, got / wall, sent, (int)sent - (int)got,
	       s1.scans_skipped - s0.scans_skipped, timeouts);
	printf("    driver thread CPU %.1f us/scan (%.1f %% of a core); whole process (with "
	       "emulator) %.1f us/scan\n",
	       got ? 1e6 * cpu / got : 0.0, 100.0 * cpu / wall, got ? 1e6 * pcpu / got : 0.0);
	lms_shutdown(&dev);
out:
	lms_emu_stop(&emu);
	serlink_close(&port.link);
	serlink_pty_close(&pty);
}

static struct lms_parser parser;
static struct lms_b0 b0;

static void run_parser(void)
{
	enum { N = 8 << 20 };
	uint8_t *buf = malloc(N), *noise = malloc(N);
	if (!buf || !noise) {
		free(buf);
		free(noise);
		return;
	}
	/* 181-value mm B0 frames back to back, with real-time indices */
	uint8_t d[2 + 2 * 181 + 2];
	d[0] = 181;
	d[1] = 0x40;
	for (int i = 0; i < 181; i++) {
		uint16_t v = (uint16_t)(1000 + 13 * i);
		d[2 + 2 * i] = (uint8_t)v;
		d[3 + 2 * i] = (uint8_t)(v >> 8);
	}
	d[364] = 1;
	d[365] = 2;
	size_t n = 0;
	int flen = 0;
	while (n + LMS_FRAME_MAX < N) {
		flen = lms_build_response(buf + n, N - n, 0, 0xB0, d, sizeof(d), 0x10);
		n += (size_t)flen;
	}
	struct rng r;
	rng_seed(&r, 3);
	for (size_t i = 0; i < N; i++)
		noise[i] = (uint8_t)rng_below(&r, 256);
	for (int pass = 0; pass < 3; pass++) {
		const uint8_t *in = pass == 2 ? noise : buf;
		size_t len = pass == 2 ? (size_t)N : n;
		lms_parser_init(&parser, LMS_PARSE_RESPONSES, 0);
		struct lms_event ev;
		unsigned frames = 0, decoded = 0;
		double t0 = now_s(CLOCK_MONOTONIC);
		for (int rep = 0; rep < 4; rep++) {
			size_t off = 0;
			while (off < len) {
				off += lms_parser_feed(&parser, in + off,
						       len - off < 4096 ? len - off : 4096, 0);
				while (lms_parser_next(&parser, &ev) != LMS_EV_NONE) {
					if (ev.kind != LMS_EV_FRAME)
						continue;
					frames++;
					if (pass == 1 &&
					    lms_b0_decode(ev.frame.data, ev.frame.data_len, 0,
							  &b0) == NBV_OK)
						decoded++;
				}
			}
		}
		double dt = now_s(CLOCK_MONOTONIC) - t0;
		static const char *const what[] = {"B0 frames, parser only", "B0 frames + decoder",
						   "random bytes (resync)"};
		printf("lms parser: %-24s %7.1f MB/s (%u frames%s, %.2f us per %d-byte frame)\n",
		       what[pass], 4.0 * (double)len / dt / 1e6, frames,
		       pass == 1 ? (decoded == frames ? ", all decoded" : ", DECODE FAILED") : "",
		       frames ? 1e6 * dt / frames : 0.0, flen);
	}
	free(buf);
	free(noise);
}

int main(void)
{
	run_parser();
	run_stream(1.0, 4.0);
	run_stream(20.0, 2.0);
	return 0;
}
