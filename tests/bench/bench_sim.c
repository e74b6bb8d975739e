/*
 * Simulator speed: world loading, one simulated LMS scan (ray casting + noise +
 * quantization + decoding) at random free poses (best of 7 rounds of 1000 scans), a scan
 * with its coverage footprint, and one base-model step. Prints numbers; asserts nothing.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core/geom.h"
#include "core/rng.h"
#include "core/scan.h"
#include "sim/base_model.h"
#include "sim/lms_model.h"
#include "sim/metrics.h"
#include "sim/world.h"

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

#define POSES 256

static void bench_world(const char *path)
{
	struct sim_world *w;
	struct sim_diag d;
	double t0 = now_s();
	if (sim_world_load(path, &w, &d) != 0) {
		char buf[300];
		printf("%s: %s\n", path, sim_diag_format(&d, buf, sizeof(buf)));
		return;
	}
	double t_load = now_s() - t0;
	struct rng r;
	rng_seed(&r, 1);
	struct pose2 poses[POSES];
	int n = 0;
	for (int it = 0; it < 1000000 && n < POSES; it++) {
		struct vec2 p = {rng_range(&r, w->lo.x, w->hi.x), rng_range(&r, w->lo.y, w->hi.y)};
		if (sim_world_cell_at(w, p) == SIM_CELL_FREE && sim_world_is_free(w, p, 0.3))
			poses[n++] = pose_make(p.x, p.y, rng_range(&r, -GEOM_PI, GEOM_PI));
	}
	if (n == 0) {
		sim_world_free(w);
		return;
	}
	printf("%-44s load %7.2f ms, %7zu segments", path, 1e3 * t_load, w->n_seg);
	static const unsigned fov[] = {180, 180, 100};
	static const double res[] = {1.0, 0.5, 0.25};
	for (int v = 0; v < 3; v++) {
		struct sim_lms_params p;
		sim_lms_params_default(&p);
		p.fov_deg = fov[v];
		p.res_deg = res[v];
		struct scan s;
		int reps = 1000;
		double sink = 0.0, us = INFINITY;
		/* best of 7 rounds: the machine is shared, the minimum is the scan's own cost */
		for (int round = 0; round < 7; round++) {
			t0 = now_s();
			for (int k = 0; k < reps; k++) {
				sim_lms_scan(w, poses[(k + round * 37) % n], &p, &r, 0.0, &s);
				sink += s.range_m[0];
			}
			us = fmin(us, 1e6 * (now_s() - t0) / reps);
		}
		printf(", %u beams %6.1f us", sim_lms_beams(&p), us);
		if (sink < 0.0)
			printf("!");
	}
	/* coverage footprint of a 181-beam scan */
	struct sim_coverage cov;
	if (sim_cov_init(&cov, w, w->start) == 0) {
		struct sim_lms_params p;
		sim_lms_params_default(&p);
		uint16_t codes[SCAN_MAX_BEAMS];
		double tr[SCAN_MAX_BEAMS];
		t0 = now_s();
		for (int k = 0; k < 1000; k++) {
			sim_lms_codes(w, poses[k % n], &p, &r, codes, tr);
			sim_cov_add_rays(&cov, poses[k % n], -GEOM_PI / 2.0, geom_deg2rad(1.0), tr,
					 181, 8.0);
		}
		printf(", scan+footprint %6.1f us", 1e6 * (now_s() - t0) / 1000);
		sim_cov_free(&cov);
	}
	printf("\n");
	sim_world_free(w);
}

int main(void)
{
	static const char *const worlds[] = {
		"sim/worlds/office.world",       "sim/worlds/cluttered_hall.world",
		"sim/worlds/open_hall.world",    "sim/worlds/maze.world",
		"sim/worlds/stage_cave.yaml",    "sim/worlds/stage_hospital_section.yaml",
		"sim/worlds/stage_autolab.yaml", "sim/worlds/explorebench_loop.yaml",
	};
	for (size_t k = 0; k < sizeof(worlds) / sizeof(worlds[0]); k++)
		bench_world(worlds[k]);

	struct sim_base_params bp;
	sim_base_params_default(&bp);
	struct sim_base_model m;
	sim_base_model_init(&m, &bp, 1, pose_make(0, 0, 0));
	int steps = 1000000;
	double t0 = now_s();
	for (int k = 0; k < steps; k++) {
		if (k % 100 == 0)
			sim_base_model_command(&m, 0.3, k % 200 ? 0.4 : -0.4);
		sim_base_model_step(&m, NULL, 0.0);
	}
	printf("base model step (no world): %.3f us; simulated %.0f s of driving per wall s\n",
	       1e6 * (now_s() - t0) / steps, (double)steps * bp.dt_s / (now_s() - t0));
	return 0;
}
