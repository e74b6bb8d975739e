/*
 * ICP benchmark (SPEC 7): time per match and error on synthetic scan pairs ray cast in
 * a cave-like world with Gaussian range noise, for both metrics, for the scan-to-scan
 * fast path (icp_match_scans) and the point-map path (icp_align, the pmap built from
 * the reference scan inside the timed region), at 181, 361 and 401 beams.
 *
 * Two scenarios: "odom" starts from the true transform disturbed by odometry-like error
 * (N(0, 5 cm) per axis, N(0, 2 deg)) on consecutive-scan displacements (up to 0.3 m,
 * 10 deg); "cold" starts from the identity on displacements up to 0.5 m and 20 deg.
 * Time per match: each match runs REPS times on the same input and the fastest run
 * counts (the machine is shared: the minimum is the algorithm, the rest is other
 * processes); the table gives the median and p95 over the pairs of those minima, and
 * (first_us) the median of the first run of each match: a repeat of an identical match
 * runs with branch predictors that have learnt its data (issue 18: on the intel log a
 * match right after a different one takes as long as the first run), so the first run
 * is what a mission sees, the minimum what the code costs without other processes.
 * Prints a table; asserts nothing. Usage: bench_icp [pairs per row, default 200].
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/fuse.h"
#include "core/icp.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/rng.h"
#include "core/scan.h"
/* The bench links only the project libraries (Makefile), not tests/support/: take the
 * synthetic-world helper's source directly. */
#include "tests/support/synth.c"

#define MAX_PAIRS 2000
#define REPS      5

static struct synth_world world, big;
static struct scan sref, sdat;
static struct icp_scan_workspace sws;
static struct icp_workspace mws;
static struct pmap map;
static struct vec2 pts[SCAN_MAX_BEAMS];
static double et[MAX_PAIRS], er[MAX_PAIRS], tus[MAX_PAIRS], tus1[MAX_PAIRS], tus2[MAX_PAIRS];
static struct pmap gmap, part, scratch;
static struct fuse_workspace fws;
static struct vec2 mpts[ICP_MAX_POINTS];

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
		double best = INFINITY, first = 0.0;
		for (int rep = 0; rep < REPS; rep++) {
			double t0 = now_us();
			if (path == PATH_SCAN) {
				icp_match_scans(&sref, &sdat, guess, &p, &sws, &res_);
			} else {
				/* the caller's cost of a reference map: init, fill, align */
				pmap_init(&map, 0.0);
				size_t nr = scan_to_points(&sref, NULL, pts, SCAN_MAX_BEAMS, NULL);
				for (size_t i = 0; i < nr; i++)
					pmap_add(&map, pts[i].x, pts[i].y, sigma);
				size_t nd = scan_to_points(&sdat, NULL, pts, SCAN_MAX_BEAMS, NULL);
				icp_align(&map, pts, nd, guess, &p, &mws, &res_);
			}
			double dt = now_us() - t0;
			best = dt < best ? dt : best;
			first = rep == 0 ? dt : first;
		}
		if (!res_.valid) {
			fails++;
			continue;
		}
		et[n] = 1000.0 * hypot(res_.t.x - truth.x, res_.t.y - truth.y);
		er[n] = geom_rad2deg(fabs(geom_angle_diff(res_.t.theta, truth.theta)));
		tus[n] = best;
		tus1[n] = first;
		iters += res_.iterations;
		n++;
	}
	double t50 = quant(tus, n, 0.5), t95 = quant(tus, n, 0.95), t1 = quant(tus1, n, 0.5);
	printf("%-4s %3u  %-4s %-3s %7.1f %7.1f %8.1f %6.1f | %6.2f %6.2f | %6.3f %6.3f | %4d/%d\n",
	       scen, (unsigned)sref.n_beams, path == PATH_SCAN ? "scan" : "map",
	       metric == ICP_POINT_TO_LINE ? "PL" : "PP", t50, t95, t1, n ? iters / n : 0.0,
	       quant(et, n, 0.5), quant(et, n, 0.95), quant(er, n, 0.5), quant(er, n, 0.95), fails,
	       n + fails);
}

/*
 * The mission step's alignment and fusion at scale (SPEC 2.5, 7): a global map of
 * ~50 000 points (a 20 x 20 grid of 5 m rooms with doorways, walls sampled every
 * d_fuse = 8 cm, sigma 5 mm), a partial map m_k of four 181-beam scans 90 degrees apart
 * fused into a pmap, aligned to the global map from a disturbed guess (icp_align), then
 * fused into it (fuse_insert). Times are best of 3 (fusion on copies of the map).
 */
static void mission_rows(int nsteps)
{
	synth_clear(&big);
	const double door = 1.0;
	pmap_init(&gmap, 0.0);
	/* walls on the grid lines with a doorway in each wall; sampled directly */
	for (int i = 0; i <= 20; i++) {
		for (int j = 0; j < 20; j++) {
			for (int o = 0; o < 2; o++) {
				double x0 = 5.0 * i, y0 = 5.0 * j; /* wall from (x0,y0) along y */
				for (double s = 0.0; s < 5.0; s += 0.08) {
					if (s > 2.0 && s < 2.0 + door && i > 0 && i < 20)
						continue;
					if (o == 0)
						pmap_add(&gmap, x0, y0 + s, 0.005);
					else
						pmap_add(&gmap, y0 + s, x0, 0.005);
				}
			}
		}
	}
	/* the same walls as segments for the ray caster, only around the rooms used */
	for (int i = 0; i <= 20; i++) {
		for (int j = 0; j < 20; j++) {
			double x0 = 5.0 * i, y0 = 5.0 * j;
			if (i > 0 && i < 20) {
				synth_seg(&big, x0, y0, x0, y0 + 2.0);
				synth_seg(&big, x0, y0 + 2.0 + door, x0, y0 + 5.0);
				synth_seg(&big, y0, x0, y0 + 2.0, x0);
				synth_seg(&big, y0 + 2.0 + door, x0, y0 + 5.0, x0);
			} else {
				synth_seg(&big, x0, y0, x0, y0 + 5.0);
				synth_seg(&big, y0, x0, y0 + 5.0, x0);
			}
		}
	}
	printf("\nmission step: m_k = 4 x 181 beams fused, aligned to and fused into M_k of "
	       "%u points\n",
	       (unsigned)gmap.n);
	struct rng r;
	rng_seed(&r, 99);
	struct icp_params p;
	icp_params_default(&p, 8.0, 0.01);
	struct fuse_params fp;
	fuse_params_default(&fp, 8.0, 0.01);
	scan_init_lms(&sref, 180, 1.0, 8.0);
	int n = 0, fails = 0;
	unsigned npart = 0;
	for (int k = 0; k < nsteps; k++) {
		/* a pose inside a room, 1 m from its walls */
		int ci = (int)rng_below(&r, 18) + 1, cj = (int)rng_below(&r, 18) + 1;
		struct pose2 pose = {5.0 * ci + rng_range(&r, 1.0, 4.0),
				     5.0 * cj + rng_range(&r, 1.0, 4.0), rng_range(&r, -3, 3)};
		pmap_init(&part, 0.0);
		for (int s = 0; s < 4; s++) {
			struct pose2 rel = {0.0, 0.0, s * GEOM_PI / 2};
			synth_scan(&big, pose_compose(pose, rel), 0.01, &r, &sref);
			size_t np = scan_to_points(&sref, &rel, pts, SCAN_MAX_BEAMS, NULL);
			fuse_insert(&part, pts, NULL, np, &fp, &fws, NULL);
		}
		size_t nm = 0;
		for (uint32_t i = 0; i < part.n && nm < ICP_MAX_POINTS; i++)
			mpts[nm++] = (struct vec2){part.pts[i].x, part.pts[i].y};
		npart += (unsigned)nm;
		struct pose2 guess = {pose.x + 0.1 * rng_gauss(&r), pose.y + 0.1 * rng_gauss(&r),
				      pose.theta + geom_deg2rad(3.0) * rng_gauss(&r)};
		struct icp_result res_;
		double best = INFINITY, bestf = INFINITY;
		for (int rep = 0; rep < 3; rep++) {
			double t0 = now_us();
			icp_align(&gmap, mpts, nm, guess, &p, &mws, &res_);
			double dt = now_us() - t0;
			best = dt < best ? dt : best;
		}
		if (!res_.valid) {
			fails++;
			continue;
		}
		/* fusion into the global map: timed on copies, then done for real */
		static struct vec2 wp[ICP_MAX_POINTS];
		for (size_t i = 0; i < nm; i++)
			wp[i] = pose_apply(res_.t, mpts[i]);
		for (int rep = 0; rep < 3; rep++) {
			memcpy(&scratch, &gmap, sizeof(gmap)); /* fusion changes the map */
			double t0 = now_us();
			fuse_insert(&scratch, wp, NULL, nm, &fp, &fws, NULL);
			double dt = now_us() - t0;
			bestf = dt < bestf ? dt : bestf;
		}
		fuse_insert(&gmap, wp, NULL, nm, &fp, &fws, NULL);
		et[n] = 1000.0 * hypot(res_.t.x - pose.x, res_.t.y - pose.y);
		er[n] = geom_rad2deg(fabs(geom_angle_diff(res_.t.theta, pose.theta)));
		tus[n] = best;
		tus2[n] = bestf;
		n++;
	}
	printf("m_k pts  align t50_us t95_us | fuse t50_us t95_us | et50 et95 mm | er50 er95 deg | "
	       "fail\n");
	double a50 = quant(tus, n, 0.5), a95 = quant(tus, n, 0.95);
	double f50 = quant(tus2, n, 0.5), f95 = quant(tus2, n, 0.95);
	printf("%7.0f        %7.0f %6.0f | %11.0f %6.0f | %4.1f %4.1f    | %5.3f %5.3f     | "
	       "%d/%d\n",
	       nsteps ? (double)npart / nsteps : 0.0, a50, a95, f50, f95, quant(et, n, 0.5),
	       quant(et, n, 0.95), quant(er, n, 0.5), quant(er, n, 0.95), fails, n + fails);
}

int main(int argc, char **argv)
{
	int npairs = argc > 1 ? atoi(argv[1]) : 200;
	if (npairs < 1 || npairs > MAX_PAIRS)
		npairs = 200;
	synth_world_cave(&world);
	icp_workspace_init(&mws);
	printf("ICP on synthetic cave scans, sigma 0.01 m, r_max 8 m, %d pairs per row\n", npairs);
	printf("time per match in us (median, p95 of the best of %d runs; median of the first "
	       "run), mean iterations; error median/p95 in mm and deg; invalid results / pairs\n",
	       REPS);
	printf("scen beam path met  t50_us  t95_us first_us  iters |  et50   et95 |  er50   er95 | "
	       "fail\n");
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
	mission_rows(npairs / 10 > 5 ? npairs / 10 : 5);
	return 0;
}
