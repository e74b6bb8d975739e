/*
 * Scan matching on real CARMEN logs (issues 9 and 18): consecutive scans from the
 * raw-odometry guess, relative pose error against the corrected poses, time per match,
 * beside CSM PL-ICP's figures for the same pairs.
 *
 * Logs: tests/data/carmen (intel, aces, orebro: committed) and, when present, the larger
 * set in $NBV_DATASETS (default ../shared/datasets relative to the repository root: csail
 * with 361 beams, acapulco); an absent log is skipped with a note. Run from the
 * repository root (make bench does).
 *
 * CSM figures: ../shared/datasets/README.md, CSM PL-ICP with its default options and
 * max_correspondence_dist 0.8 m, the same raw-odometry guess, only the matcher call
 * timed, measured side by side with nbvmap on a 2-core machine of the class the project
 * builds on (intel 262 us, aces 1437 us median per match). The other logs have no CSM
 * figure there; theirs (marked *) were measured the same way during issue 18 (CSM
 * dff2557 built beside the project, not part of it), on the same machine class but under
 * heavier load (intel took 343 us in that run, against 262): their ratio flatters us by
 * up to 1.3x. Acapulco's ranges are noisy enough that the default fit limit (5 cm) turns
 * most of its correct matches invalid; it gets a second row with --max-fit 0.15. Our time: the
 * median over the pairs of one timed run per match, as CSM's (noisy on a shared machine), and the
 * median of the fastest of REPS runs per match (repeatable, but the repeats run with warm caches
 * and a trained branch predictor). Prints a table; asserts nothing.
 */
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "firmware/match.h"

#define REPS 5

static struct match_run run;

struct log_ref {
	const char *name;
	const char *dir; /* "data": tests/data/carmen, "shared": $NBV_DATASETS */
	double csm_us;   /* CSM median time per match (0: no figure) */
	double csm_med_m, csm_p95_m, csm_over;
	int session;      /* CSM figure from the issue 18 session, not the README */
	double alt_fit_m; /* > 0: a second row with this ICP fit limit */
};

static const struct log_ref logs[] = {
	{"intel", "data", 262.0, 0.0227, 0.0751, 0.024, 0, 0},
	{"aces", "data", 1437.0, 0.0311, 0.1684, 0.093, 0, 0},
	{"orebro", "data", 2340.0, 0.0390, 2.3373, 0.343, 1, 0}, /* no raw odometry in the log */
	{"csail", "shared", 15261.0, 0.0297, 0.7367, 0.193, 1, 0},
	{"acapulco", "shared", 5548.0, 0.0424, 0.1248, 0.107, 1, 0.15},
};

static int run_log(const char *path, unsigned reps, double fit_m, struct match_stats *st)
{
	match_params_default(&run.p);
	run.p.reps = reps;
	if (fit_m > 0.0)
		run.p.icp.max_fit_m = fit_m;
	if (match_log(&run, path) != NBV_OK) {
		printf("%s: %s\n", path, run.err);
		return 0;
	}
	match_stats(&run, st);
	return 1;
}

int main(void)
{
	const char *shared = getenv("NBV_DATASETS");
	if (!shared || !*shared)
		shared = "../shared/datasets";
	printf("scan matching on real logs (consecutive scans, raw-odometry guess, point-to-line)\n"
	       "error: relative pose error against the corrected poses, median / p95 / share "
	       "over 0.1 m; time: median us per match, one run (best of %d); x CSM: CSM time / "
	       "ours (one run each)\n",
	       REPS);
	printf("%-9s %5s  %-26s %-26s %16s %8s %7s\n", "log", "pairs", "nbvmap error",
	       "CSM PL-ICP error", "nbvmap us", "CSM us", "x CSM");
	for (size_t k = 0; k < sizeof(logs) / sizeof(logs[0]); k++) {
		const struct log_ref *l = &logs[k];
		char path[512];
		if (l->dir[0] == 'd')
			snprintf(path, sizeof(path), "tests/data/carmen/%s-corrected.log.gz",
				 l->name);
		else
			snprintf(path, sizeof(path), "%s/%s-corrected.log.gz", shared, l->name);
		if (access(path, R_OK) != 0) {
			printf("%-9s (skipped: %s not present; NBV_DATASETS=DIR to point at the "
			       "data sets)\n",
			       l->name, path);
			continue;
		}
		for (int row = 0; row < (l->alt_fit_m > 0.0 ? 2 : 1); row++) {
			double fit = row ? l->alt_fit_m : 0.0;
			struct match_stats one, best;
			if (!run_log(path, 1, fit, &one) || !run_log(path, REPS, fit, &best))
				return 1;
			char name[32], ours[64], csm[64], ratio[16], csm_t[16];
			if (row)
				snprintf(name, sizeof(name), "fit %.2f", fit);
			else
				snprintf(name, sizeof(name), "%s", l->name);
			snprintf(ours, sizeof(ours), "%.4f / %.4f m / %4.1f %%", one.icp_med_m,
				 one.icp_p95_m, 100.0 * one.icp_over_10cm);
			snprintf(csm, sizeof(csm), "%.4f / %.4f m / %4.1f %%", l->csm_med_m,
				 l->csm_p95_m, 100.0 * l->csm_over);
			snprintf(csm_t, sizeof(csm_t), "%.0f%s", l->csm_us, l->session ? "*" : "");
			snprintf(ratio, sizeof(ratio), "%.1f", l->csm_us / one.time_med_us);
			printf("%-9s %5u  %-26s %-26s %7.1f (%6.1f) %8s %7s\n", name, one.n_pairs,
			       ours, csm, one.time_med_us, best.time_med_us, csm_t, ratio);
			if (!row)
				printf("%-9s %5s  odometry %.4f / %.4f m / %4.1f %%\n", "", "",
				       one.odo_med_m, one.odo_p95_m, 100.0 * one.odo_over_10cm);
		}
	}
	return 0;
}
