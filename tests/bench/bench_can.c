/*
 * CAN stack benchmark (make bench): candump frame/line parsing rate, replay of the
 * committed recorded drive through the candump transport into the listen-only Robuter
 * driver, and the driver against the CiA 402 emulator on virtual time (simulated
 * seconds per wall second). Prints numbers; asserts nothing.
 * Usage: bench_can [repetitions, default 20] (run from the repository root).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"
#include "drivers/robuter.h"
/* Benches link only the libraries (Makefile): take the harness source directly. */
#include "tests/support/can_harness.c"

#define LOG       "tests/data/robuter_drive.log"
#define MAX_LINES 4096

static char lines[MAX_LINES][CANDUMP_LINE_MAX];
static size_t lens[MAX_LINES];
static struct can_harness H;
static struct robuter R;

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
	int reps = argc > 1 ? atoi(argv[1]) : 20;
	if (reps < 1)
		reps = 1;
	FILE *fp = fopen(LOG, "r");
	if (!fp) {
		printf("bench_can: %s not found (run from the repository root)\n", LOG);
		return 0;
	}
	size_t n = 0;
	while (n < MAX_LINES && fgets(lines[n], sizeof lines[n], fp)) {
		lens[n] = strlen(lines[n]);
		n++;
	}
	fclose(fp);

	/* 1. Line parsing, both modes. */
	for (int m = 0; m < 2; m++) {
		struct candump_line l;
		unsigned ok = 0;
		double t0 = now_s();
		for (int r = 0; r < reps * 10; r++)
			for (size_t i = 0; i < n; i++)
				ok += candump_parse_line(lines[i], lens[i],
							 m ? CANDUMP_STRICT : CANDUMP_COMPAT,
							 &l) == 1;
		double dt = now_s() - t0;
		printf("candump parse (%s): %zu lines x %d: %.2f M lines/s (%u ok)\n",
		       m ? "strict" : "compat", n, reps * 10, (double)ok / dt * 1e-6, ok);
	}

	/* 2. Replay of the recorded drive into the listen-only driver. */
	double t0 = now_s();
	unsigned samples = 0;
	double log_s = 0;
	for (int r = 0; r < reps; r++) {
		static struct candump_reader rd;
		if (candump_reader_open(&rd, LOG, CANDUMP_STRICT))
			return 1;
		struct robuter_config c;
		robuter_default_config(&c);
		c.listen_only = true;
		static struct robuter lr;
		robuter_init(&lr, candump_reader_link(&rd), &c, candump_reader_clock, &rd);
		struct base b = robuter_base(&lr);
		struct base_odom o;
		while (base_read_odom(&b, &o, 10000) == NBV_OK)
			samples++;
		log_s = candump_reader_clock(&rd);
		candump_reader_ops.close(&rd);
	}
	double dt = now_s() - t0;
	printf("replay %s: %u samples in %.3f s: %.0f samples/s, %.0fx real time (%.2f s of "
	       "log per run)\n",
	       LOG, samples, dt, samples / dt, log_s * reps / dt, log_s);

	/* 3. Driver + emulator on virtual time (1 ms emulator steps). */
	t0 = now_s();
	double sim_s = 0;
	unsigned cycles = 0;
	for (int r = 0; r < reps; r++) {
		can_harness_init(&H, NULL);
		robuter_init(&R, H.ctrl, &H.cfg, can_harness_clock, &H);
		struct base b = robuter_base(&R);
		if (base_enable(&b) != NBV_OK) {
			printf("enable failed: %s\n", base_last_error(&b));
			return 1;
		}
		base_set_velocity(&b, 0.4, 0.3);
		struct base_odom o;
		for (int k = 0; k < 500; k++)
			if (base_read_odom(&b, &o, 200) == NBV_OK)
				cycles++;
		sim_s += H.t_s;
		can_harness_destroy(&H);
	}
	dt = now_s() - t0;
	printf("driver vs emulator: %u cycles (50 Hz), %.1f s simulated in %.3f s: %.0fx real "
	       "time\n",
	       cycles, sim_s, dt, sim_s / dt);
	return 0;
}
