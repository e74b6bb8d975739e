/*
 * Correlative matcher benchmark (issue 14): time of corr_set_reference() (the likelihood
 * grids) and corr_match() (the +-0.5 m / +-15 deg search) on synthetic scan pairs in the
 * cave world with 1 cm range noise, displacements up to 0.4 m / 12 deg, at 181, 361 and
 * 401 beams and 1604 points (four 401-beam scans, the mission's partial map; decimated to
 * max_points by the matcher), r_max 8 m. Each call runs REPS times on the same input and
 * the fastest counts (the machine is shared); the table gives median and p95 over the
 * pairs, and the error of the search (before any ICP). Asserts nothing.
 * Usage: bench_corr [pairs per row, default 50].
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/corr.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "tests/support/synth.c"

#define MAX_PAIRS 500
#define REPS      3

static struct synth_world world;
static struct scan sref, sdat;
static struct corr_workspace cws;
static struct vec2 rpts[4 * SCAN_MAX_BEAMS], dpts[4 * SCAN_MAX_BEAMS];
static double tref[MAX_PAIRS], tmat[MAX_PAIRS], em[MAX_PAIRS], ed[MAX_PAIRS];

static double now_us(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec * 1e-3;
}

static int cmp_d(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

static double quant(double *v, int n, double q)
{
	qsort(v, (size_t)n, sizeof(*v), cmp_d);
	return v[(int)(q * (n - 1))];
}

/* Points of `copies` scans from poses around p (4 scans: the partial map's shape). */
static size_t gather(struct rng *r, struct pose2 p, unsigned copies, struct scan *s,
		     struct vec2 *out)
{
	size_t n = 0;
	for (unsigned c = 0; c < copies; c++) {
		struct pose2 q = pose_compose(p, pose_make(0.05 * c, 0.0, 0.02 * c));
		synth_scan(&world, q, 0.01, r, s);
		struct pose2 rel = pose_between(p, q);
		n += scan_to_points(s, copies > 1 ? &rel : NULL, out + n, SCAN_MAX_BEAMS, NULL);
	}
	return n;
}

static void row(const char *name, unsigned fov, double res, unsigned copies, int pairs)
{
	struct rng r;
	rng_seed(&r, 42);
	scan_init_lms(&sref, fov, res, 8.0);
	scan_init_lms(&sdat, fov, res, 8.0);
	struct corr_params cp;
	corr_params_default(&cp);
	int n = 0, amb = 0;
	size_t npts = 0;
	for (int k = 0; k < pairs; k++) {
		/* one draw a statement (argument and initializer order is unspecified) */
		struct pose2 a, d;
		a.x = rng_range(&r, -1.0, 1.0);
		a.y = rng_range(&r, -1.0, 1.0);
		a.theta = rng_range(&r, -GEOM_PI, GEOM_PI);
		double ang = rng_range(&r, 0, 2 * GEOM_PI);
		double len = rng_range(&r, 0.0, 0.4);
		d.x = len * cos(ang);
		d.y = len * sin(ang);
		d.theta = geom_deg2rad(rng_range(&r, -12.0, 12.0));
		size_t nr = gather(&r, a, copies, &sref, rpts);
		size_t nd = gather(&r, pose_compose(a, d), copies, &sdat, dpts);
		npts = nd;
		double best_ref = 1e30, best_mat = 1e30;
		struct corr_result cr;
		for (int rep = 0; rep < REPS; rep++) {
			double t0 = now_us();
			corr_set_reference(&cws, rpts, nr, &cp);
			double t1 = now_us();
			corr_match(&cws, dpts, nd, pose_identity(), &cp, &cr);
			double t2 = now_us();
			best_ref = fmin(best_ref, t1 - t0);
			best_mat = fmin(best_mat, t2 - t1);
		}
		if (!cr.valid)
			continue;
		amb += cr.ambiguous;
		tref[n] = best_ref;
		tmat[n] = best_mat;
		em[n] = hypot(cr.t.x - d.x, cr.t.y - d.y);
		ed[n] = geom_rad2deg(fabs(geom_angle_diff(cr.t.theta, d.theta)));
		n++;
	}
	if (n == 0) {
		printf("%-22s no valid result\n", name);
		return;
	}
	printf("%-22s %5zu %5d %9.0f %9.0f %9.0f %9.0f %8.4f %8.4f %7.2f %4d\n", name, npts, n,
	       quant(tref, n, 0.5), quant(tref, n, 0.95), quant(tmat, n, 0.5), quant(tmat, n, 0.95),
	       quant(em, n, 0.5), quant(em, n, 0.95), quant(ed, n, 0.95), amb);
}

int main(int argc, char **argv)
{
	int pairs = argc > 1 ? atoi(argv[1]) : 50;
	if (pairs < 1 || pairs > MAX_PAIRS)
		pairs = 50;
	synth_world_cave(&world);
	printf("corr: cave world, sigma 1 cm, r_max 8 m, error up to 0.4 m / 12 deg, window "
	       "+-0.5 m +-15 deg, 3 cm cells, %d pairs a row (times: us, fastest of %d)\n",
	       pairs, REPS);
	printf("%-22s %5s %5s %9s %9s %9s %9s %8s %8s %7s %4s\n", "input", "pts", "valid",
	       "ref_med", "ref_p95", "match_med", "match_p95", "err_med", "err_p95", "deg_p95",
	       "amb");
	row("181 beams (180/1)", 180, 1.0, 1, pairs);
	row("361 beams (180/0.5)", 180, 0.5, 1, pairs);
	row("401 beams (100/0.25)", 100, 0.25, 1, pairs);
	row("4 x 401 (1604 pts)", 100, 0.25, 4, pairs);
	printf("corr workspace: %zu bytes\n", sizeof(cws));
	return 0;
}
