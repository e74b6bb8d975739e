/*
 * Exploration benchmark (make bench): whole missions of THE mission loop, the one
 * `nbvmap explore` runs (firmware/mission.h, mission_run_config with outputs = false), on
 * every bundled world, sim/worlds/NAME.world and the map_server maps sim/worlds/NAME.yaml,
 * for each strategy (j, gb, frontier, random), range cap (r_max 8 m and 4 m) and seed.
 * Every run is `nbvmap explore --world W --strategy S --r_max_m R --seed K --outputs false`
 * (all other parameters at their defaults): its summary.json has the same numbers.
 *
 * Per world x r_max x strategy it prints the median and the interquartile range over the
 * seeds of: distance travelled to 90 % and 95 % ground-truth coverage of the reachable free
 * area (a run that never reached the mark counts as infinitely far, so a median of "-"
 * means half the seeds did not get there), final coverage, distance, steps, map rms error;
 * and the totals of blocked moves, contact cycles (base cycles the simulator refused
 * because the disc touched a wall) and ICP fallbacks. Then per world x r_max, J against
 * each other strategy, paired by seed: wins/losses on d90 and d95 and the two-sided exact
 * Wilcoxon signed-rank p-value (unreached = infinitely far, ranked last). Then the issue-13
 * targets: worlds where J's median d90 <= 0.8 x frontier's and <= gb's, and blocked moves
 * and contacts over the whole bench.
 *
 * The seed drives the simulator's noise and the mapper's PRNG (rim candidates, random).
 * It also writes one SVG per world, coverage against true distance (seed 1, r_max 8, one
 * line per strategy), into $NBV_PLOT_DIR (default $NBV_BUILD/plots, build/plots under make
 * bench).
 *
 * Environment: NBV_BENCH_SEEDS (default 10, 1..50), NBV_BENCH_RMAX (default "8,4"),
 * NBV_BENCH_WORLDS (comma-separated substrings of the world names, default all),
 * NBV_BENCH_SET (extra "key=value,key=value" parameters for every run, e.g.
 * "generator=rim"), NBV_PLOT_DIR. Progress goes to stderr. Run from the repository root
 * (make bench does).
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
#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/mission.h"
#include "sim/plot.h"

#define MAX_WORLDS 32u
#define MAX_SEEDS  50u
#define MAX_RMAX   4u
#define NS         EXPLORE_STRATEGIES
#define MARKS      MISSION_COV_MARKS

static const char *const strat_color[NS] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#7f7f7f"};

/* One run's numbers (from its struct mission_summary). */
struct run {
	double d[MARKS]; /* true distance to the coverage marks, INFINITY: never */
	double cov, dist_m, steps, rms_m;
	unsigned blocked, contacts, fallbacks;
	int code;
	char end[32];
};

static struct run runs[MAX_WORLDS][MAX_RMAX][NS][MAX_SEEDS];
static struct mission_summary sum;
static struct nbv_config cfg;

/* Coverage against distance of seed 1 at the first r_max, per strategy, for the plot. */
struct trace {
	double x[2 * MISSION_TRACE_CAP + 2], y[2 * MISSION_TRACE_CAP + 2];
	size_t n;
};
static struct trace traces[NS];

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int set(const char *name, const char *value)
{
	char err[CFG_ERR_MAX];
	int rc = cfg_set(&cfg, name, value, "bench_explore", CFG_FROM_FILE, 0, err, sizeof err);
	if (rc != NBV_OK)
		fprintf(stderr, "bench_explore: %s\n", err);
	return rc;
}

/* NBV_BENCH_SET: "k=v,k=v" on top of the defaults. */
static int set_extra(const char *spec)
{
	char buf[1024];
	snprintf(buf, sizeof buf, "%s", spec ? spec : "");
	for (char *save = NULL, *tok = strtok_r(buf, ",", &save); tok;
	     tok = strtok_r(NULL, ",", &save)) {
		char *eq = strchr(tok, '=');
		if (!eq) {
			fprintf(stderr, "bench_explore: NBV_BENCH_SET: '%s' is not key=value\n",
				tok);
			return NBV_EINVAL;
		}
		*eq = '\0';
		if (set(tok, eq + 1) != NBV_OK)
			return NBV_EINVAL;
	}
	return NBV_OK;
}

static void trace_from(struct trace *t, const struct mission_summary *s)
{
	t->n = 0;
	double last = 0.0;
	for (uint32_t i = 0; i < s->n_trace && t->n + 2 <= sizeof t->x / sizeof t->x[0]; i++) {
		/* driven at the old coverage, then the four scans raise it */
		t->x[t->n] = s->trace[i].distance_m;
		t->y[t->n++] = last;
		t->x[t->n] = s->trace[i].distance_m;
		t->y[t->n++] = s->trace[i].coverage;
		last = s->trace[i].coverage;
	}
}

static int one_run(const char *world, const char *extra, double r_max, int strat, unsigned seed,
		   struct trace *tr, struct run *out)
{
	char v[32];
	if (cfg_defaults(&cfg) != NBV_OK || set("world", world) != NBV_OK ||
	    set("strategy", explore_strategy_name((enum explore_strategy)strat)) != NBV_OK ||
	    set("quiet", "true") != NBV_OK || set("outputs", "false") != NBV_OK)
		return NBV_EINVAL;
	snprintf(v, sizeof v, "%g", r_max);
	if (set("r_max_m", v) != NBV_OK)
		return NBV_EINVAL;
	snprintf(v, sizeof v, "%u", seed);
	if (set("seed", v) != NBV_OK || set_extra(extra) != NBV_OK)
		return NBV_EINVAL;
	int code = mission_run_config(&cfg, &sum);
	memset(out, 0, sizeof *out);
	for (unsigned i = 0; i < MARKS; i++)
		out->d[i] = sum.dist_to_cov_m[i] >= 0.0 ? sum.dist_to_cov_m[i] : INFINITY;
	out->cov = sum.tm.coverage;
	out->dist_m = sum.true_distance_m;
	out->steps = sum.steps;
	out->rms_m = sum.tm.map_err_rms_m;
	out->blocked = sum.blocked_moves;
	out->contacts = sum.tm.collisions;
	out->fallbacks = sum.icp_fallbacks;
	out->code = code;
	snprintf(out->end, sizeof out->end, "%s", sum.end);
	if (tr)
		trace_from(tr, &sum);
	if (strcmp(sum.end, "error") == 0 && sum.steps == 0) {
		fprintf(stderr, "bench_explore: %s: %s\n", world, sum.message);
		return NBV_EINVAL;
	}
	return NBV_OK;
}

/* ---- statistics ------------------------------------------------------------------------- */

static int cmp_dbl(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return x < y ? -1 : x > y ? 1 : 0;
}

/* Quantile q of v[0..n) (sorted copy, linear interpolation; infinities stay infinite). */
static double quantile(const double *v, unsigned n, double q)
{
	double s[MAX_SEEDS];
	memcpy(s, v, n * sizeof s[0]);
	qsort(s, n, sizeof s[0], cmp_dbl);
	double pos = q * (double)(n - 1);
	unsigned i = (unsigned)pos;
	if (i + 1 >= n)
		return s[n - 1];
	double f = pos - (double)i;
	if (f == 0.0)
		return s[i];
	if (isinf(s[i]) || isinf(s[i + 1]))
		return INFINITY;
	return s[i] + f * (s[i + 1] - s[i]);
}

/* "median [q1, q3]" with "-" for infinity. */
static const char *fmt_miqr(char *buf, size_t len, const double *v, unsigned n, double scale,
			    int prec)
{
	double m = quantile(v, n, 0.5), a = quantile(v, n, 0.25), b = quantile(v, n, 0.75);
	char s[3][16];
	double x[3] = {m, a, b};
	for (int i = 0; i < 3; i++) {
		if (isinf(x[i]))
			snprintf(s[i], sizeof s[i], "-");
		else
			snprintf(s[i], sizeof s[i], "%.*f", prec, x[i] * scale);
	}
	if (n == 1)
		snprintf(buf, len, "%s", s[0]);
	else
		snprintf(buf, len, "%s [%s, %s]", s[0], s[1], s[2]);
	return buf;
}

/*
 * Two-sided exact Wilcoxon signed-rank test of the paired differences x[i] - y[i]
 * (infinities allowed: inf - finite = +inf, ranked largest; inf - inf and exact ties are
 * dropped). Ties in |d| get mid-ranks; the exact null distribution is counted over the
 * doubled ranks. Returns the p-value (1 when no pair is left); wins / losses: pairs with
 * x < y / x > y.
 */
static double wilcoxon(const double *x, const double *y, unsigned n, unsigned *wins,
		       unsigned *losses)
{
	double ad[MAX_SEEDS];
	int sg[MAX_SEEDS];
	unsigned m = 0;
	*wins = *losses = 0;
	for (unsigned i = 0; i < n; i++) {
		if (isinf(x[i]) && isinf(y[i]))
			continue;
		double d = isinf(x[i]) ? INFINITY : isinf(y[i]) ? -INFINITY : x[i] - y[i];
		if (d == 0.0)
			continue;
		ad[m] = fabs(d);
		sg[m] = d < 0 ? -1 : 1;
		if (d < 0)
			(*wins)++;
		else
			(*losses)++;
		m++;
	}
	if (m == 0)
		return 1.0;
	/* doubled mid-ranks */
	unsigned r2[MAX_SEEDS];
	for (unsigned i = 0; i < m; i++) {
		unsigned less = 0, eq = 0;
		for (unsigned j = 0; j < m; j++) {
			if (ad[j] < ad[i])
				less++;
			else if (ad[j] == ad[i])
				eq++;
		}
		r2[i] = 2u * less + eq + 1u; /* 2 x (less + (eq + 1) / 2) */
	}
	unsigned wplus = 0, total = 0;
	for (unsigned i = 0; i < m; i++) {
		total += r2[i];
		if (sg[i] > 0)
			wplus += r2[i];
	}
	/* count of sign assignments per doubled rank sum */
	static double cnt[2 * MAX_SEEDS * (MAX_SEEDS + 1) + 2];
	memset(cnt, 0, (total + 1) * sizeof cnt[0]);
	cnt[0] = 1.0;
	unsigned reach = 0;
	for (unsigned i = 0; i < m; i++) {
		for (unsigned k = reach + 1; k-- > 0;)
			if (cnt[k] != 0.0)
				cnt[k + r2[i]] += cnt[k];
		reach += r2[i];
	}
	double all = pow(2.0, (double)m);
	unsigned w = wplus < total - wplus ? wplus : total - wplus;
	double tail = 0.0;
	for (unsigned k = 0; k <= w; k++)
		tail += cnt[k];
	double p = 2.0 * tail / all;
	return p > 1.0 ? 1.0 : p;
}

/* ---- output ----------------------------------------------------------------------------- */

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

static void write_plot(const char *dir, const char *name, double r_max)
{
	char path[512];
	snprintf(path, sizeof(path), "%s/coverage_%s.svg", dir, name);
	FILE *f = fopen(path, "w");
	if (!f) {
		fprintf(stderr, "bench_explore: cannot write %s: %s\n", path, strerror(errno));
		return;
	}
	struct sim_plot_series s[NS];
	for (int k = 0; k < NS; k++)
		s[k] = (struct sim_plot_series){traces[k].x, traces[k].y, traces[k].n,
						explore_strategy_name((enum explore_strategy)k),
						strat_color[k]};
	char title[160];
	snprintf(title, sizeof(title), "%s: coverage vs distance (seed 1, r_max %g m)", name,
		 r_max);
	struct sim_plot p;
	sim_plot_init(&p, title, "true distance travelled (m)", "ground-truth coverage");
	p.y_min = 0.0;
	p.y_max = 1.0;
	p.ref_y[0] = 0.9;
	p.ref_y[1] = 0.95;
	p.n_refs = 2;
	int rc = sim_plot_svg(f, &p, s, NS);
	if (fclose(f) != 0 || rc != NBV_OK)
		fprintf(stderr, "bench_explore: writing %s failed\n", path);
}

static unsigned env_seeds(void)
{
	const char *e = getenv("NBV_BENCH_SEEDS");
	if (!e || !*e)
		return 10;
	char *end;
	long v = strtol(e, &end, 10);
	if (*end || v < 1 || v > (long)MAX_SEEDS) {
		fprintf(stderr, "bench_explore: NBV_BENCH_SEEDS=%s out of 1..%u, using 10\n", e,
			MAX_SEEDS);
		return 10;
	}
	return (unsigned)v;
}

static unsigned env_rmax(double *r)
{
	const char *e = getenv("NBV_BENCH_RMAX");
	if (!e || !*e)
		e = "8,4";
	unsigned n = 0;
	char buf[128];
	snprintf(buf, sizeof buf, "%s", e);
	for (char *save = NULL, *tok = strtok_r(buf, ",", &save); tok && n < MAX_RMAX;
	     tok = strtok_r(NULL, ",", &save)) {
		double v = strtod(tok, NULL);
		if (v > 0.0)
			r[n++] = v;
	}
	if (!n)
		r[n++] = 8.0;
	return n;
}

static bool world_selected(const char *name)
{
	const char *e = getenv("NBV_BENCH_WORLDS");
	if (!e || !*e)
		return true;
	char buf[512];
	snprintf(buf, sizeof buf, "%s", e);
	for (char *save = NULL, *tok = strtok_r(buf, ",", &save); tok;
	     tok = strtok_r(NULL, ",", &save))
		if (strstr(name, tok))
			return true;
	return false;
}

static int cmp_str(const void *a, const void *b)
{
	return strcmp(*(const char *const *)a, *(const char *const *)b);
}

static void col(const struct run *r, unsigned n, size_t off, double *out)
{
	for (unsigned i = 0; i < n; i++)
		memcpy(&out[i], (const char *)&r[i] + off, sizeof out[i]);
}

int main(void)
{
	unsigned n_seeds = env_seeds();
	double rmax[MAX_RMAX];
	unsigned n_rmax = env_rmax(rmax);
	const char *extra = getenv("NBV_BENCH_SET");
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
	const char *all[MAX_WORLDS], *worlds[MAX_WORLDS];
	size_t na = 0, nw = 0;
	for (size_t i = 0; i < g1.gl_pathc && na < MAX_WORLDS; i++)
		all[na++] = g1.gl_pathv[i];
	size_t n_text = na;
	for (size_t i = 0; i < g2.gl_pathc && na < MAX_WORLDS; i++)
		all[na++] = g2.gl_pathv[i];
	qsort(all, n_text, sizeof(all[0]), cmp_str);
	qsort(all + n_text, na - n_text, sizeof(all[0]), cmp_str);
	for (size_t i = 0; i < na; i++)
		if (world_selected(all[i]))
			worlds[nw++] = all[i];
	if (!nw) {
		printf("bench_explore: no worlds under sim/worlds (run from the repository "
		       "root)\n");
		return 1;
	}

	printf("exploration: %zu worlds x %d strategies x %u r_max x %u seeds through the "
	       "mission of `nbvmap explore` (defaults%s%s; outputs off)\n"
	       "median [IQR] over the seeds; d90 / d95 = true distance travelled when the "
	       "ground-truth coverage of the reachable free area first reached 90 / 95 %% "
	       "(\"-\": not reached, counted as infinitely far; k/n = seeds that reached it); "
	       "blk = blocked moves, contact = base cycles stopped by a wall contact, fb = ICP "
	       "fallbacks (totals over the seeds)\n\n",
	       nw, NS, n_rmax, n_seeds, extra && *extra ? ", " : "", extra ? extra : "");
	printf("| world | r_max | strategy | d90 (m) | k/n | d95 (m) | k/n | cover | dist (m) | "
	       "steps | rms (mm) | blk | contact | fb | ends |\n");
	printf("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n");
	double t_start = now_s();
	unsigned errors = 0, runs_total = 0;
	unsigned long blk_total = 0, contact_total = 0, missions_blk = 0, missions_contact = 0;
	for (size_t wi = 0; wi < nw; wi++) {
		char name[96];
		base_name(worlds[wi], name, sizeof(name));
		double t_w = now_s();
		for (unsigned ri = 0; ri < n_rmax; ri++) {
			for (int st = 0; st < NS; st++) {
				struct run *r = runs[wi][ri][st];
				for (unsigned k = 0; k < n_seeds; k++) {
					struct trace *tr = k == 0 && ri == 0 ? &traces[st] : NULL;
					if (one_run(worlds[wi], extra, rmax[ri], st, k + 1u, tr,
						    &r[k]) != NBV_OK)
						errors++;
					runs_total++;
					blk_total += r[k].blocked;
					contact_total += r[k].contacts;
					missions_blk += r[k].blocked ? 1u : 0u;
					missions_contact += r[k].contacts ? 1u : 0u;
				}
				double v[MAX_SEEDS];
				char b[6][64];
				unsigned k90 = 0, k95 = 0, blk = 0, con = 0, fb = 0;
				for (unsigned k = 0; k < n_seeds; k++) {
					k90 += isinf(r[k].d[0]) ? 0u : 1u;
					k95 += isinf(r[k].d[1]) ? 0u : 1u;
					blk += r[k].blocked;
					con += r[k].contacts;
					fb += r[k].fallbacks;
				}
				/* the end reasons, counted */
				char ends[160] = "";
				for (unsigned k = 0; k < n_seeds; k++) {
					bool seen = false;
					for (unsigned j = 0; j < k; j++)
						seen = seen || strcmp(r[j].end, r[k].end) == 0;
					if (seen)
						continue;
					unsigned c = 0;
					for (unsigned j = k; j < n_seeds; j++)
						c += strcmp(r[j].end, r[k].end) == 0 ? 1u : 0u;
					size_t l = strlen(ends);
					snprintf(ends + l, sizeof ends - l, "%s%s %u",
						 l ? ", " : "", r[k].end, c);
				}
				col(r, n_seeds, offsetof(struct run, d[0]), v);
				fmt_miqr(b[0], 64, v, n_seeds, 1, 1);
				col(r, n_seeds, offsetof(struct run, d[1]), v);
				fmt_miqr(b[1], 64, v, n_seeds, 1, 1);
				col(r, n_seeds, offsetof(struct run, cov), v);
				fmt_miqr(b[2], 64, v, n_seeds, 1, 3);
				col(r, n_seeds, offsetof(struct run, dist_m), v);
				fmt_miqr(b[3], 64, v, n_seeds, 1, 1);
				col(r, n_seeds, offsetof(struct run, steps), v);
				fmt_miqr(b[4], 64, v, n_seeds, 1, 0);
				col(r, n_seeds, offsetof(struct run, rms_m), v);
				fmt_miqr(b[5], 64, v, n_seeds, 1e3, 0);
				printf("| %s | %g | %s | %s | %u/%u | %s | %u/%u | %s | %s | %s | "
				       "%s | "
				       "%u | %u | %u | %s |\n",
				       name, rmax[ri],
				       explore_strategy_name((enum explore_strategy)st), b[0], k90,
				       n_seeds, b[1], k95, n_seeds, b[2], b[3], b[4], b[5], blk,
				       con, fb, ends);
			}
			if (ri == 0)
				write_plot(plot_dir, name, rmax[ri]);
		}
		fprintf(stderr, "bench_explore: %zu/%zu %s: %.1f s (total %.1f s)\n", wi + 1, nw,
			name, now_s() - t_w, now_s() - t_start);
	}

	/* J against each baseline, paired by seed */
	printf("\nJ against the baselines, paired by seed: wins-losses of J (shorter distance "
	       "to the mark; a mark reached against one not reached counts) and the two-sided "
	       "exact Wilcoxon signed-rank p; ratio = J's median d90 / the baseline's (\"only "
	       "J\": the baseline's median seed did not reach 90 %%)\n\n");
	printf("| world | r_max | vs | d90 W-L | p | d95 W-L | p | d90 ratio |\n");
	printf("|---|---:|---|---:|---:|---:|---:|---:|\n");
	unsigned target_worlds[MAX_RMAX] = {0};
	unsigned pooled_w[NS][MARKS] = {{0}}, pooled_l[NS][MARKS] = {{0}};
	for (size_t wi = 0; wi < nw; wi++) {
		char name[96];
		base_name(worlds[wi], name, sizeof(name));
		for (unsigned ri = 0; ri < n_rmax; ri++) {
			double dj[MARKS][MAX_SEEDS], med_j, med[NS];
			for (unsigned k = 0; k < n_seeds; k++)
				for (unsigned m = 0; m < MARKS; m++)
					dj[m][k] = runs[wi][ri][EXPLORE_STRAT_J][k].d[m];
			med_j = quantile(dj[0], n_seeds, 0.5);
			for (int st = 0; st < NS; st++) {
				double v[MAX_SEEDS];
				for (unsigned k = 0; k < n_seeds; k++)
					v[k] = runs[wi][ri][st][k].d[0];
				med[st] = quantile(v, n_seeds, 0.5);
			}
			for (int st = 0; st < NS; st++) {
				if (st == EXPLORE_STRAT_J)
					continue;
				double p[MARKS];
				unsigned w[MARKS], l[MARKS];
				for (unsigned m = 0; m < MARKS; m++) {
					double v[MAX_SEEDS];
					for (unsigned k = 0; k < n_seeds; k++)
						v[k] = runs[wi][ri][st][k].d[m];
					p[m] = wilcoxon(dj[m], v, n_seeds, &w[m], &l[m]);
					pooled_w[st][m] += w[m];
					pooled_l[st][m] += l[m];
				}
				char ratio[32];
				if (isinf(med_j) || isinf(med[st]))
					snprintf(ratio, sizeof ratio, "%s",
						 isinf(med_j) && isinf(med[st]) ? "-"
						 : isinf(med_j) ? "only the baseline"
								: "only J");
				else
					snprintf(ratio, sizeof ratio, "%.2f", med_j / med[st]);
				printf("| %s | %g | %s | %u-%u | %.3f | %u-%u | %.3f | %s |\n",
				       name, rmax[ri],
				       explore_strategy_name((enum explore_strategy)st), w[0], l[0],
				       p[0], w[1], l[1], p[1], ratio);
			}
			bool ok = !isinf(med_j) && med_j <= 0.8 * med[EXPLORE_STRAT_FRONTIER] &&
				  med_j <= med[EXPLORE_STRAT_GB];
			target_worlds[ri] += ok ? 1u : 0u;
		}
	}
	printf("\npooled over all worlds, r_max and seeds (wins-losses of J):");
	for (int st = 0; st < NS; st++)
		if (st != EXPLORE_STRAT_J)
			printf(" vs %s d90 %u-%u d95 %u-%u;",
			       explore_strategy_name((enum explore_strategy)st), pooled_w[st][0],
			       pooled_l[st][0], pooled_w[st][1], pooled_l[st][1]);
	printf("\n\ntargets (issue 13):\n");
	for (unsigned ri = 0; ri < n_rmax; ri++)
		printf("- r_max %g: J's median d90 <= 0.8 x frontier's and <= gb's on %u of %zu "
		       "worlds\n",
		       rmax[ri], target_worlds[ri], nw);
	printf("- blocked moves: %lu in %lu of %u missions; contact cycles: %lu in %lu "
	       "missions\n",
	       blk_total, missions_blk, runs_total, contact_total, missions_contact);
	printf("\n%u missions in %.1f s wall (%u could not start); plots: "
	       "%s/coverage_<world>.svg\n",
	       runs_total, now_s() - t_start, errors, plot_dir);
	globfree(&g1);
	globfree(&g2);
	return errors ? 1 : 0;
}
