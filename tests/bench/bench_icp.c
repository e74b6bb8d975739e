/*
 * ICP benchmark (SPEC 7): time per match and error on synthetic scan pairs ray cast in
 * a cave-like world with Gaussian range noise, for both metrics, for the scan-to-scan
 * fast path (icp_match_scans) and the point-map path (icp_align, the pmap built from
 * the reference scan inside the timed region), at 181, 361 and 401 beams.
 *
 * Two scenarios: "odom" starts from the true transform disturbed by odometry-like error
 * (N(0, 5 cm) per axis, N(0, 2 deg)) on consecutive-scan displacements (up to 0.3 m,
 * 10 deg); "cold" starts from the identity on displacements up to 0.5 m and 20 deg.
 * Prints a table; asserts nothing. Usage: bench_icp [pairs per row, default 300].
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/icp.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/rng.h"
#include "core/scan.h"
/* The bench links only the project libraries (Makefile), not tests/support/: take the
 * synthetic-world helper's source directly. */
#include "tests/support/synth.c"

#define MAX_PAIRS 2000

static struct synth_world world;
static struct scan sref, sdat;
static struct icp_scan_workspace sws;
static struct icp_workspace mws;
static struct pmap map;
static struct vec2 pts[SCAN_MAX_BEAMS];
static double et[MAX_PAIRS], er[MAX_PAIRS], tus[MAX_PAIRS];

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
	if (n == 0)
		return NAN;
	qsort(v, (size_t)n, sizeof(*v), cmp_d);
	int i = (int)floor(q * (n - 1) + 0.5);
	return v[i];
}

/* A sensor pose with at least 0.5 m of free space around it. */
static struct pose2 free_pose(struct rng *r)
{
	for (int tries = 0; tries < 1000; tries++) {
		struct pose2 p = {rng_range(r, -2.5, 2.5), rng_range(r, -2.5, 2.5),
				  rng_range(r, -GEOM_PI, GEOM_PI)};
		int ok = 1;
		for (int k = 0; k < 16 && ok; k++)
			ok = synth_cast(&world, (struct vec2){p.x, p.y}, k * GEOM_PI / 8, 10.0) >
			     0.6;
		if (ok)
			return p;
	}
	return pose_identity();
}

enum path { PATH_SCAN, PATH_MAP };

static void run_row(const char *scen, unsigned fov, double res, enum path path,
		    enum icp_metric metric, int npairs, uint64_t seed, int cold)
{
	struct rng r;
	rng_seed(&r, seed);
	const double sigma = 0.01, r_max = 8.0;
	struct icp_params p;
	icp_params_default(&p, r_max, sigma);
	p.metric = metric;
	scan_init_lms(&sref, fov, res, r_max);
	scan_init_lms(&sdat, fov, res, r_max);
	int n = 0, fails = 0;
	double iters = 0;
	for (int k = 0; k < npairs; k++) {
		struct pose2 a = free_pose(&r);
		double dmax = cold ? 0.5 : 0.3, amax = geom_deg2rad(cold ? 20.0 : 10.0);
		struct pose2 d = {rng_range(&r, -dmax, dmax), rng_range(&r, -dmax, dmax),
				  rng_range(&r, -amax, amax)};
		struct pose2 b = pose_compose(a, d);
		if (synth_cast(&world, (struct vec2){b.x, b.y}, 0.0, 10.0) < 0.3)
			continue;
		synth_scan(&world, a, sigma, &r, &sref);
		synth_scan(&world, b, sigma, &r, &sdat);
		struct pose2 truth = pose_between(a, b);
		struct pose2 guess = pose_identity();
		if (!cold)
			guess = pose_make(truth.x + 0.05 * rng_gauss(&r),
					  truth.y + 0.05 * rng_gauss(&r),
					  truth.theta + geom_deg2rad(2.0) * rng_gauss(&r));
		struct icp_result res_;
		double t0 = now_us();
		if (path == PATH_SCAN) {
			icp_match_scans(&sref, &sdat, guess, &p, &sws, &res_);
		} else {
			pmap_init(&map, 0.0);
			size_t nr = scan_to_points(&sref, NULL, pts, SCAN_MAX_BEAMS, NULL);
			for (size_t i = 0; i < nr; i++)
				pmap_add(&map, pts[i].x, pts[i].y, sigma);
			size_t nd = scan_to_points(&sdat, NULL, pts, SCAN_MAX_BEAMS, NULL);
			icp_align(&map, pts, nd, guess, &p, &mws, &res_);
		}
		double t1 = now_us();
		if (!res_.valid) {
			fails++;
			continue;
		}
		et[n] = 1000.0 * hypot(res_.t.x - truth.x, res_.t.y - truth.y);
		er[n] = geom_rad2deg(fabs(geom_angle_diff(res_.t.theta, truth.theta)));
		tus[n] = t1 - t0;
		iters += res_.iterations;
		n++;
	}
	double t50 = quant(tus, n, 0.5), t95 = quant(tus, n, 0.95);
	printf("%-4s %3u  %-4s %-3s %7.1f %7.1f %6.1f | %6.2f %6.2f | %6.3f %6.3f | %4d/%d\n", scen,
	       (unsigned)sref.n_beams, path == PATH_SCAN ? "scan" : "map",
	       metric == ICP_POINT_TO_LINE ? "PL" : "PP", t50, t95, n ? iters / n : 0.0,
	       quant(et, n, 0.5), quant(et, n, 0.95), quant(er, n, 0.5), quant(er, n, 0.95), fails,
	       n + fails);
}

int main(int argc, char **argv)
{
	int npairs = argc > 1 ? atoi(argv[1]) : 300;
	if (npairs < 1 || npairs > MAX_PAIRS)
		npairs = 300;
	synth_world_cave(&world);
	icp_workspace_init(&mws);
	printf("ICP on synthetic cave scans, sigma 0.01 m, r_max 8 m, %d pairs per row\n", npairs);
	printf("time per match in us (median, p95), mean iterations; error median/p95 in mm "
	       "and deg; invalid results / pairs\n");
	printf("scen beam path met  t50_us  t95_us  iters |  et50   et95 |  er50   er95 | fail\n");
	static const struct {
		unsigned fov;
		double res;
	} geo[] = {{180, 1.0}, {180, 0.5}, {100, 0.25}};
	for (int cold = 0; cold <= 1; cold++)
		for (unsigned g = 0; g < 3; g++)
			for (int path = 0; path <= 1; path++)
				for (int m = 1; m >= 0; m--)
					run_row(cold ? "cold" : "odom", geo[g].fov, geo[g].res,
						(enum path)path, (enum icp_metric)m, npairs,
						1000u + g, cold);
	return 0;
}
