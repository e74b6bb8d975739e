/*
 * Checkpoint size and cost (firmware/checkpoint.h): a real mission (nbvmap explore
 * in-process, simulated, 10 steps) leaves DIR/checkpoint; it is loaded back and saved
 * again N times (atomic write + fsync + rename + directory fsync, as after every step),
 * then a synthetic worst case with the global map full (65536 points). Prints the size
 * and the mean / max wall time of one save and of one load. Measures; asserts nothing.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "firmware/atomic.h"
#include "firmware/checkpoint.h"
#include "firmware/cmd.h"

#define N_SAVES 20

static struct mapper mp;
static struct ckpt_state st;
static struct atomic_file af;
static uint8_t seen[CKPT_SEEN_BYTES];
static struct vec2 paths[3][16384];

static double now_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

static void view(void)
{
	st.mp = &mp;
	st.est = paths[0];
	st.tru = paths[1];
	st.obs = paths[2];
	st.path_cap = 16384;
	st.seen = seen;
}

static int measure(const char *label, const char *path, const struct sim *sim)
{
	double sum = 0, mx = 0;
	uint64_t bytes = 0;
	for (int i = 0; i < N_SAVES; i++) {
		double t = now_ms();
		int rc = ckpt_save(path, &af, &st, sim, &bytes);
		double dt = now_ms() - t;
		if (rc != NBV_OK) {
			fprintf(stderr, "save: %s\n", nbv_strerror(rc));
			return 1;
		}
		sum += dt;
		mx = dt > mx ? dt : mx;
	}
	char err[512];
	double t = now_ms();
	view();
	int rc = ckpt_load(path, &st, err, sizeof err);
	double lt = now_ms() - t;
	if (rc != NBV_OK) {
		fprintf(stderr, "load: %s\n", err);
		return 1;
	}
	printf("%-34s %8.1f KiB  save mean %.2f ms max %.2f ms (%d saves)  load %.2f ms\n", label,
	       (double)bytes / 1024.0, sum / N_SAVES, mx, N_SAVES, lt);
	return 0;
}

int main(void)
{
	char dir[] = "/tmp/nbv_bench_ckpt_XXXXXX";
	if (!mkdtemp(dir))
		return 1;
	char out[64], path[96];
	snprintf(out, sizeof out, "%s/run", dir);
	snprintf(path, sizeof path, "%s/checkpoint", out);
	static char a0[] = "explore", a1[] = "--world", a2[] = "office", a3[] = "--step_limit",
		    a4[] = "10", a5[] = "--out", a7[] = "--quiet";
	char *argv[] = {a0, a1, a2, a3, a4, a5, out, a7, NULL};
	if (cmd_explore(8, argv) != 0)
		fprintf(stderr, "mission ended with an error (still measuring)\n");
	/* the mission's config, mapper parameters: load the configuration first */
	struct nbv_config cfg;
	char err[512];
	if (ckpt_resume_config(out, &cfg, err, sizeof err) != NBV_OK) {
		fprintf(stderr, "%s\n", err);
		return 1;
	}
	struct mapper_params prm;
	if (cfg_mapper_params(&cfg, &prm, err, sizeof err) != NBV_OK ||
	    mapper_init(&mp, &prm, (struct pose2){0, 0, 0}) != NBV_OK)
		return 1;
	memset(&st, 0, sizeof st);
	view();
	if (ckpt_load(path, &st, err, sizeof err) != NBV_OK) {
		fprintf(stderr, "%s\n", err);
		return 1;
	}
	struct stat sst;
	if (stat(path, &sst) != 0)
		return 1;
	printf("office, 10 steps: %u map points, %u steps, %u coverage cells; the mission's "
	       "checkpoint (with the simulator) %.1f KiB\n",
	       mp.global.n, st.steps, st.n_cells, (double)sst.st_size / 1024.0);
	/* without a simulator section: what a hardware run writes */
	int bad = measure("office 10 steps (hardware layout)", path, NULL);
	/* worst case: the global map full */
	pmap_clear(&mp.global);
	for (uint32_t i = 0; i < PMAP_CAPACITY; i++)
		(void)pmap_add(&mp.global, 0.01 * (double)(i % 2000), 0.05 * (double)(i / 2000),
			       0.01);
	bad |= measure("map full (65536 points)", path, NULL);
	char cmd[128];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	if (system(cmd) != 0)
		return 1;
	return bad;
}
