/*
 * Exploration benchmark (make bench): whole missions (sim/mission.h: the real mapper on
 * the in-process simulator) on every bundled world, sim/worlds/NAME.world and the map_server
 * maps sim/worlds/NAME.yaml, for each strategy (j, gb, frontier, random) and both candidate
 * generators (circle, rim), over several seeds. Per world x strategy x generator it prints
 * the mean and sample standard deviation over the seeds of: observation steps, distance
 * travelled, final ground-truth coverage of the reachable free area, distance travelled
 * when coverage first reached 90 % (over the seeds that reached it, with their count),
 * map RMS error, completeness at 5 cm and the final position error. Then a summary per
 * strategy and generator over all worlds.
 *
 * Settings: mapper defaults (straight motion, step limit 200, gain thresholds) except
 * robot_radius 0.30 m, the simulated base's disc, and the raster N model, as the mission
 * tests (tests/support/mission_check.c) and bench_mapper use; seed s drives the
 * simulator's noise and the mapper's PRNG (rim candidates, random strategy).
 *
 * It also writes one SVG per world, coverage against distance travelled (seed 1, circle
 * generator, one line per strategy), into $NBV_PLOT_DIR (default $NBV_BUILD/plots, i.e.
 * build/plots under make bench).
 *
 * Environment: NBV_BENCH_SEEDS (default 3, 1..50), NBV_BENCH_NMODEL (raster | count),
 * NBV_PLOT_DIR. Progress goes to stderr. Run from the repository root (make bench does).
 */
#include <errno.h>
#include <glob.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "core/explore.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "sim/mission.h"
#include "sim/plot.h"
#include "sim/sim.h"
#include "sim/world.h"

#define MAX_WORLDS 32u
#define MAX_SEEDS  50u
#define GENS       2
#define PM         "\xc2\xb1" /* plus-minus sign, UTF-8 */

static struct mapper mp;

static const char *const strat_color[EXPLORE_STRATEGIES] = {"#1f77b4", "#ff7f0e", "#2ca02c",
							    "#7f7f7f"};

/* One run's numbers. */
struct run {
	double steps, dist_m, cov, d90_m, rms_m, compl, pose_m;
	int status;
};

/* A staircase trace of coverage against distance: coverage changes only at the scans. */
struct trace {
	double x[2 * SIM_MISSION_MAX_STEPS + 2], y[2 * SIM_MISSION_MAX_STEPS + 2];
	size_t n;
	double last_cov;
};

static struct trace traces[EXPLORE_STRATEGIES];

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void on_step(void *ctx, const struct sim_mission_step *st)
{
	struct trace *t = ctx;
	if (t->n + 2 > sizeof(t->x) / sizeof(t->x[0]))
		return;
	/* driven at the old coverage, then the four scans raise it */
	t->x[t->n] = st->distance_m;
	t->y[t->n++] = t->last_cov;
	t->x[t->n] = st->distance_m;
	t->y[t->n++] = st->coverage;
	t->last_cov = st->coverage;
}

static int one_run(const struct sim_world *w, enum explore_strategy st, enum explore_generator g,
		   enum explore_nmodel nm, uint64_t seed, struct trace *tr, struct run *out)
{
	struct sim_config sc;
	sim_config_default(&sc);
	sc.seed = seed;
	struct sim *s = NULL;
	int rc = sim_create(w, &sc, &s);
	if (rc != NBV_OK)
		return rc;
	struct mapper_params p;
	mapper_params_default(&p);
	p.robot_radius_m = 0.30;
	p.n_model = nm;
	p.strategy = st;
	p.generator = g;
	p.seed = seed;
	struct sim_mission_params mprm;
	sim_mission_params_default(&mprm);
	struct sim_mission_result r;
	if (tr) {
		tr->n = 0;
		tr->last_cov = 0.0;
	}
	rc = sim_mission_run(s, &mp, &p, &mprm, &r, tr ? on_step : NULL, tr);
	sim_destroy(s);
	*out = (struct run){(double)r.steps, r.distance_m,   r.coverage,   r.dist_to_mark_m,
			    r.map_err.rms_m, r.completeness, r.pose_err_m, rc};
	return rc;
}

struct stat2 {
	double mean, sd;
	unsigned n;
};

static struct stat2 stats(const struct run *r, unsigned n, size_t off, bool skip_neg)
{
	struct stat2 s = {0, 0, 0};
	double sum = 0, sum2 = 0;
	for (unsigned i = 0; i < n; i++) {
		double v;
		memcpy(&v, (const char *)&r[i] + off, sizeof(v));
		if (skip_neg && v < 0.0)
			continue;
		sum += v;
		s.n++;
	}
	if (!s.n)
		return s;
	s.mean = sum / s.n;
	for (unsigned i = 0; i < n; i++) {
		double v;
		memcpy(&v, (const char *)&r[i] + off, sizeof(v));
		if (skip_neg && v < 0.0)
			continue;
		sum2 += (v - s.mean) * (v - s.mean);
	}
	s.sd = s.n > 1 ? sqrt(sum2 / (s.n - 1)) : 0.0;
	return s;
}

/* "mean±sd", or the value alone when one run counted (no spread to show). */
static const char *fmt_ms(char *buf, size_t len, struct stat2 s, double scale, int prec)
{
	if (s.n == 1)
		snprintf(buf, len, "%.*f", prec, s.mean * scale);
	else
		snprintf(buf, len, "%.*f" PM "%.*f", prec, s.mean * scale, prec, s.sd * scale);
	return buf;
}

/* Per strategy and generator, accumulated over worlds for the summary. */
struct summary {
	double cov_sum, dist_sum, d90_sum;
	unsigned worlds, runs, runs90, best_cov, best_d90;
};

static struct summary summ[EXPLORE_STRATEGIES][GENS];
/* per world: mean d90 of each strategy and generator, and whether every seed reached 0.9 */
static double w_d90[MAX_WORLDS][EXPLORE_STRATEGIES][GENS];
static bool w_all90[MAX_WORLDS][EXPLORE_STRATEGIES][GENS];

static const char *base_name(const char *path, char *buf, size_t len)
{
	const char *b = strrchr(path, '/');
	b = b ? b + 1 : path;
	snprintf(buf, len, "%s", b);
	char *dot = strrchr(buf, '.');
	if (dot)
		*dot = '\0';
	return buf;
}

static void write_plot(const char *dir, const char *name)
{
	char path[512];
	snprintf(path, sizeof(path), "%s/coverage_%s.svg", dir, name);
	FILE *f = fopen(path, "w");
	if (!f) {
		fprintf(stderr, "bench_explore: cannot write %s: %s\n", path, strerror(errno));
		return;
	}
	struct sim_plot_series s[EXPLORE_STRATEGIES];
	for (int k = 0; k < EXPLORE_STRATEGIES; k++)
		s[k] = (struct sim_plot_series){traces[k].x, traces[k].y, traces[k].n,
						explore_strategy_name((enum explore_strategy)k),
						strat_color[k]};
	char title[160];
	snprintf(title, sizeof(title), "%s: coverage vs distance (seed 1, circle candidates)",
		 name);
	struct sim_plot p;
	sim_plot_init(&p, title, "distance travelled (m)", "ground-truth coverage");
	p.y_min = 0.0;
	p.y_max = 1.0;
	p.ref_y[0] = 0.9;
	p.n_refs = 1;
	int rc = sim_plot_svg(f, &p, s, EXPLORE_STRATEGIES);
	if (fclose(f) != 0 || rc != NBV_OK)
		fprintf(stderr, "bench_explore: writing %s failed\n", path);
	else
		fprintf(stderr, "bench_explore: wrote %s\n", path);
}

static unsigned env_seeds(void)
{
	const char *e = getenv("NBV_BENCH_SEEDS");
	if (!e || !*e)
		return 3;
	char *end;
	long v = strtol(e, &end, 10);
	if (*end || v < 1 || v > (long)MAX_SEEDS) {
		fprintf(stderr, "bench_explore: NBV_BENCH_SEEDS=%s out of 1..%u, using 3\n", e,
			MAX_SEEDS);
		return 3;
	}
	return (unsigned)v;
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(const char *const *)a, *(const char *const *)b);
}

int main(void)
{
	unsigned n_seeds = env_seeds();
	enum explore_nmodel nm = EXPLORE_N_RASTER;
	const char *nme = getenv("NBV_BENCH_NMODEL");
	if (nme && *nme && explore_nmodel_parse(nme, &nm) != NBV_OK) {
		fprintf(stderr, "bench_explore: NBV_BENCH_NMODEL=%s unknown\n", nme);
		return 2;
	}
	char plot_dir[400];
	const char *pd = getenv("NBV_PLOT_DIR"), *bd = getenv("NBV_BUILD");
	if (pd && *pd)
		snprintf(plot_dir, sizeof(plot_dir), "%s", pd);
	else
		snprintf(plot_dir, sizeof(plot_dir), "%s/plots", bd && *bd ? bd : "build");
	if (mkdir(plot_dir, 0777) != 0 && errno != EEXIST)
		fprintf(stderr, "bench_explore: cannot create %s: %s\n", plot_dir, strerror(errno));

	glob_t g1, g2;
	memset(&g1, 0, sizeof(g1));
	memset(&g2, 0, sizeof(g2));
	glob("sim/worlds/*.world", 0, NULL, &g1);
	glob("sim/worlds/*.yaml", 0, NULL, &g2);
	const char *worlds[MAX_WORLDS];
	size_t nw = 0;
	for (size_t i = 0; i < g1.gl_pathc && nw < MAX_WORLDS; i++)
		worlds[nw++] = g1.gl_pathv[i];
	size_t n_text = nw;
	for (size_t i = 0; i < g2.gl_pathc && nw < MAX_WORLDS; i++)
		worlds[nw++] = g2.gl_pathv[i];
	qsort(worlds, n_text, sizeof(worlds[0]), cmp_str);
	qsort(worlds + n_text, nw - n_text, sizeof(worlds[0]), cmp_str);
	if (!nw) {
		printf("bench_explore: no worlds under sim/worlds (run from the repository "
		       "root)\n");
		return 1;
	}

	printf("exploration quality: %zu worlds x %d strategies x %d generators x %u seeds "
	       "(mean" PM "sd over seeds; robot 0.30 m, %s N, straight motion, step limit 200)\n"
	       "steps = observation positions, dist = true distance travelled, cover = final "
	       "ground-truth coverage of the reachable free area, d90 = distance travelled when "
	       "coverage first reached 0.9 (mean over the k of n seeds that reached it), rms = map "
	       "error, compl = completeness at 5 cm, pose = final position error\n\n",
	       nw, EXPLORE_STRATEGIES, GENS, n_seeds, explore_nmodel_name(nm));
	printf("| world | strategy | gen | steps | dist (m) | cover | d90 (m) | k/n | rms (mm) | "
	       "compl | pose (m) |\n");
	printf("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
	double t_start = now_s();
	unsigned errors = 0, runs_total = 0;
	for (size_t wi = 0; wi < nw; wi++) {
		struct sim_world *w = NULL;
		struct sim_diag d;
		char name[96];
		base_name(worlds[wi], name, sizeof(name));
		if (sim_world_load(worlds[wi], &w, &d) != NBV_OK) {
			char msg[400];
			printf("| %s | (cannot load: %s) |\n", name,
			       sim_diag_format(&d, msg, sizeof(msg)));
			continue;
		}
		double t_w = now_s();
		struct stat2 cov_m[EXPLORE_STRATEGIES][GENS], d90_m[EXPLORE_STRATEGIES][GENS];
		for (int gi = 0; gi < GENS; gi++) {
			for (int st = 0; st < EXPLORE_STRATEGIES; st++) {
				struct run r[MAX_SEEDS];
				for (unsigned k = 0; k < n_seeds; k++) {
					struct trace *tr = (k == 0 && gi == EXPLORE_GEN_CIRCLE)
								   ? &traces[st]
								   : NULL;
					if (one_run(w, (enum explore_strategy)st,
						    (enum explore_generator)gi, nm, k + 1u, tr,
						    &r[k]) != NBV_OK)
						errors++;
					runs_total++;
				}
				struct stat2 steps =
					stats(r, n_seeds, offsetof(struct run, steps), false);
				struct stat2 dist =
					stats(r, n_seeds, offsetof(struct run, dist_m), false);
				struct stat2 cov =
					stats(r, n_seeds, offsetof(struct run, cov), false);
				struct stat2 d90 =
					stats(r, n_seeds, offsetof(struct run, d90_m), true);
				struct stat2 rms =
					stats(r, n_seeds, offsetof(struct run, rms_m), false);
				struct stat2 cpl =
					stats(r, n_seeds, offsetof(struct run, compl ), false);
				struct stat2 pose =
					stats(r, n_seeds, offsetof(struct run, pose_m), false);
				cov_m[st][gi] = cov;
				d90_m[st][gi] = d90;
				char b[7][48];
				printf("| %s | %s | %s | %s | %s | %s | %s | %u/%u | %s | %s | %s "
				       "|\n",
				       name, explore_strategy_name((enum explore_strategy)st),
				       explore_generator_name((enum explore_generator)gi),
				       fmt_ms(b[0], 48, steps, 1, 1), fmt_ms(b[1], 48, dist, 1, 1),
				       fmt_ms(b[2], 48, cov, 1, 3),
				       d90.n ? fmt_ms(b[3], 48, d90, 1, 1) : "-", d90.n, n_seeds,
				       fmt_ms(b[4], 48, rms, 1e3, 1), fmt_ms(b[5], 48, cpl, 1, 3),
				       fmt_ms(b[6], 48, pose, 1, 3));
				struct summary *sm = &summ[st][gi];
				sm->cov_sum += cov.mean;
				sm->dist_sum += dist.mean;
				sm->worlds++;
				sm->runs += n_seeds;
				sm->runs90 += d90.n;
				w_d90[wi][st][gi] = d90.mean;
				w_all90[wi][st][gi] = d90.n == n_seeds;
			}
			/* winners of this world and generator: highest coverage (ties within
			 * 0.005 all win), shortest d90 among strategies that always reached it */
			double best_c = 0, best_d = INFINITY;
			for (int st = 0; st < EXPLORE_STRATEGIES; st++) {
				best_c = fmax(best_c, cov_m[st][gi].mean);
				if (d90_m[st][gi].n == n_seeds)
					best_d = fmin(best_d, d90_m[st][gi].mean);
			}
			for (int st = 0; st < EXPLORE_STRATEGIES; st++) {
				if (cov_m[st][gi].mean >= best_c - 0.005)
					summ[st][gi].best_cov++;
				if (d90_m[st][gi].n == n_seeds &&
				    d90_m[st][gi].mean <= best_d + 1e-9)
					summ[st][gi].best_d90++;
			}
		}
		write_plot(plot_dir, name);
		fprintf(stderr, "bench_explore: %zu/%zu %s: %.1f s (total %.1f s)\n", wi + 1, nw,
			name, now_s() - t_w, now_s() - t_start);
		sim_world_free(w);
	}
	/* d90 is compared on a common subset: the worlds where, for the generator, every
	 * strategy reached 0.9 on every seed */
	unsigned common[GENS] = {0, 0};
	for (int gi = 0; gi < GENS; gi++)
		for (size_t wi = 0; wi < nw; wi++) {
			bool all = true;
			for (int st = 0; st < EXPLORE_STRATEGIES; st++)
				all = all && w_all90[wi][st][gi];
			if (!all)
				continue;
			common[gi]++;
			for (int st = 0; st < EXPLORE_STRATEGIES; st++)
				summ[st][gi].d90_sum += w_d90[wi][st][gi];
		}
	printf("\nsummary over the %zu worlds (per strategy and generator): mean of the per-world "
	       "mean coverage and distance; runs that reached 0.9; mean d90 over the worlds where "
	       "all four strategies reached 0.9 on every seed (circle: %u worlds, rim: %u); worlds "
	       "where the strategy had the best mean coverage (ties within 0.005 all count) / the "
	       "shortest mean d90 among the strategies that always reached 0.9\n\n",
	       nw, common[0], common[1]);
	printf("| strategy | gen | mean cover | mean dist (m) | runs to 0.9 | mean d90 (m), common "
	       "worlds | best cover | best d90 |\n");
	printf("|---|---|---:|---:|---:|---:|---:|---:|\n");
	for (int gi = 0; gi < GENS; gi++)
		for (int st = 0; st < EXPLORE_STRATEGIES; st++) {
			const struct summary *sm = &summ[st][gi];
			if (!sm->worlds)
				continue;
			printf("| %s | %s | %.3f | %.1f | %u/%u | %.1f | %u | %u |\n",
			       explore_strategy_name((enum explore_strategy)st),
			       explore_generator_name((enum explore_generator)gi),
			       sm->cov_sum / sm->worlds, sm->dist_sum / sm->worlds, sm->runs90,
			       sm->runs, common[gi] ? sm->d90_sum / common[gi] : -1.0, sm->best_cov,
			       sm->best_d90);
		}
	printf("\n%u missions in %.1f s wall (%u ended with a device/mapper error); plots: "
	       "%s/coverage_<world>.svg\n",
	       runs_total, now_s() - t_start, errors, plot_dir);
	globfree(&g1);
	globfree(&g2);
	return 0;
}
