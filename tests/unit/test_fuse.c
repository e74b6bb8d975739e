#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "core/fuse.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/rng.h"

#define R_MAX_M 8.0
#define SIGMA_M 0.01

static struct pmap map;
static struct fuse_workspace fws;

static struct fuse_params defaults(void)
{
	struct fuse_params p;
	fuse_params_default(&p, R_MAX_M, SIGMA_M);
	return p;
}

/* Index of the map point nearest (x, y) by brute force (-1 if the map is empty). */
static int32_t brute(double x, double y)
{
	int32_t best = -1;
	double bd = INFINITY;
	for (uint32_t i = 0; i < map.n; i++) {
		double d = hypot(map.pts[i].x - x, map.pts[i].y - y);
		if (d < bd) {
			bd = d;
			best = (int32_t)i;
		}
	}
	return best;
}

/* The spatial index still agrees with the point array after fusion moved things. */
static void check_index(void)
{
	for (uint32_t i = 0; i < map.n; i++) {
		double d2 = -1;
		int32_t j = pmap_nearest(&map, map.pts[i].x, map.pts[i].y, 0.5, PMAP_NIL, &d2);
		assert_true(j >= 0);
		assert_true(d2 == 0.0);
		assert_true(map.pts[j].x == map.pts[i].x && map.pts[j].y == map.pts[i].y);
	}
}

static void test_defaults(void **s)
{
	(void)s;
	struct fuse_params p = defaults();
	assert_true(fabs(p.d_fuse_m - R_MAX_M / 100.0) < 1e-12);
	assert_true(fabs(p.sigma_min_m - 0.002) < 1e-12);
	assert_true(p.max_passes == 8);
}

static void test_combine_formula(void **s)
{
	(void)s;
	struct pmap_point a = {0.0, 0.0, 0.01, 1}, b = {0.02, 0.04, 0.01, 2};
	struct pmap_point f = fuse_combine(a, b, 0.002);
	/* equal sigmas: the midpoint, sigma / sqrt 2, hits add */
	assert_true(fabs(f.x - 0.01) < 1e-12 && fabs(f.y - 0.02) < 1e-12);
	assert_true(fabs(f.sigma - 0.01 / sqrt(2.0)) < 1e-12);
	assert_int_equal(f.hits, 3);
	/* sigma 0.01 vs 0.02: weights 4 : 1 */
	b.sigma = 0.02;
	f = fuse_combine(a, b, 0.002);
	assert_true(fabs(f.x - 0.02 / 5.0) < 1e-12 && fabs(f.y - 0.04 / 5.0) < 1e-12);
	assert_true(fabs(f.sigma - 1.0 / sqrt(1e4 + 2.5e3)) < 1e-12);
	/* the floor: 0.0025 and 0.0025 would give 0.00177 */
	a.sigma = b.sigma = 0.0025;
	f = fuse_combine(a, b, 0.002);
	assert_true(f.sigma == 0.002);
	/* hits saturate */
	a.hits = UINT32_MAX;
	b.hits = 5;
	assert_true(fuse_combine(a, b, 0.002).hits == UINT32_MAX);
}

/* Three noisy copies of a wall (0.2 m point spacing, copies within 1 cm) collapse to one
 * point per wall point, at the mean, with sigma / sqrt 3 and 3 hits. */
static void test_wall_copies_collapse(void **s)
{
	(void)s;
	struct rng r;
	rng_seed(&r, 42);
	pmap_init(&map, 0.0);
	const unsigned k = 40, copies = 3;
	double mx[40] = {0}, my[40] = {0};
	for (unsigned c = 0; c < copies; c++) {
		for (unsigned i = 0; i < k; i++) {
			double x = -4.0 + 0.2 * i + rng_range(&r, -0.005, 0.005);
			double y = 1.0 + rng_range(&r, -0.005, 0.005);
			assert_true(pmap_add(&map, x, y, SIGMA_M) >= 0);
			mx[i] += x / copies;
			my[i] += y / copies;
		}
	}
	struct fuse_params p = defaults();
	struct fuse_stats st;
	int merges = fuse_map(&map, &p, &st);
	assert_int_equal(merges, (int)(k * (copies - 1)));
	assert_int_equal(st.merged, k * (copies - 1));
	assert_true(st.passes >= 2 && st.passes <= p.max_passes);
	assert_int_equal(map.n, k);
	for (unsigned i = 0; i < k; i++) {
		int32_t j = brute(mx[i], my[i]);
		assert_true(j >= 0);
		assert_true(hypot(map.pts[j].x - mx[i], map.pts[j].y - my[i]) < 1e-9);
		assert_int_equal(map.pts[j].hits, copies);
		assert_true(fabs(map.pts[j].sigma - SIGMA_M / sqrt(3.0)) < 1e-12);
	}
	check_index();
	/* a second run finds nothing more */
	assert_int_equal(fuse_map(&map, &p, &st), 0);
	assert_int_equal(st.passes, 1);
}

/* Many measurements of one spot: sigma stops at the floor, hits count them all. */
static void test_sigma_floor(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	for (int i = 0; i < 64; i++)
		pmap_add(&map, 1.0 + 1e-4 * (i % 8), 2.0 + 1e-4 * (i / 8), SIGMA_M);
	struct fuse_params p = defaults();
	struct fuse_stats st;
	assert_int_equal(fuse_map(&map, &p, &st), 63);
	assert_int_equal(map.n, 1);
	assert_int_equal(map.pts[0].hits, 64);
	/* 0.01 / sqrt(64) = 0.00125 < 0.002 */
	assert_true(map.pts[0].sigma == p.sigma_min_m);
	/* once floored, a cluster weighs less than its hits: the mean is only near */
	assert_true(map.pts[0].x >= 1.0 && map.pts[0].x <= 1.0 + 7e-4);
	assert_true(map.pts[0].y >= 2.0 && map.pts[0].y <= 2.0 + 7e-4);
	check_index();
}

/* Points farther apart than d_fuse stay exactly as they were. */
static void test_far_points_untouched(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	struct fuse_params p = defaults();
	double step = 1.05 * p.d_fuse_m;
	for (int i = 0; i < 30; i++)
		for (int j = 0; j < 30; j++)
			pmap_add(&map, step * i, step * j, SIGMA_M);
	struct fuse_stats st;
	assert_int_equal(fuse_map(&map, &p, &st), 0);
	assert_int_equal(map.n, 900);
	for (uint32_t i = 0; i < map.n; i++) {
		assert_true(map.pts[i].x == step * (i / 30));
		assert_true(map.pts[i].y == step * (i % 30));
		assert_int_equal(map.pts[i].hits, 1);
		assert_true(map.pts[i].sigma == SIGMA_M);
	}
	/* at 0.95 d_fuse, every point has a neighbour in range but pairs are mutual only
	 * along chains: some merge, and no point is moved farther than d_fuse */
	pmap_clear(&map);
	pmap_add(&map, 0.0, 0.0, SIGMA_M);
	pmap_add(&map, 0.95 * p.d_fuse_m, 0.0, SIGMA_M);
	pmap_add(&map, 5.0, 5.0, SIGMA_M);
	assert_int_equal(fuse_map(&map, &p, &st), 1);
	assert_int_equal(map.n, 2);
	assert_true(brute(0.475 * p.d_fuse_m, 0.0) >= 0);
	int32_t j = brute(0.475 * p.d_fuse_m, 0.0);
	assert_true(fabs(map.pts[j].x - 0.475 * p.d_fuse_m) < 1e-12);
	j = brute(5.0, 5.0);
	assert_true(map.pts[j].x == 5.0 && map.pts[j].hits == 1);
	/* an equilateral triangle (ties everywhere) still collapses */
	pmap_clear(&map);
	pmap_add(&map, 0.0, 0.0, SIGMA_M);
	pmap_add(&map, 0.04, 0.0, SIGMA_M);
	pmap_add(&map, 0.02, 0.04 * sqrt(0.75), SIGMA_M);
	assert_int_equal(fuse_map(&map, &p, &st), 2);
	assert_int_equal(map.n, 1);
	assert_int_equal(map.pts[0].hits, 3);
}

/* Mutual nearest: in a chain a - b - c with b nearer to c, b and c merge first. */
static void test_mutual_nearest_order(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	struct fuse_params p = defaults();
	p.max_passes = 1;
	pmap_add(&map, 0.0, 0.0, SIGMA_M);  /* a */
	pmap_add(&map, 0.05, 0.0, SIGMA_M); /* b: 5 cm from a */
	pmap_add(&map, 0.09, 0.0, SIGMA_M); /* c: 4 cm from b */
	struct fuse_stats st;
	assert_int_equal(fuse_map(&map, &p, &st), 1);
	assert_int_equal(map.n, 2);
	int32_t a = brute(0.0, 0.0), bc = brute(0.07, 0.0);
	assert_true(map.pts[a].x == 0.0 && map.pts[a].hits == 1);
	assert_true(fabs(map.pts[bc].x - 0.07) < 1e-12 && map.pts[bc].hits == 2);
	/* the next pass: a (sigma 0.01) and bc (sigma 0.00707) are 7 cm apart: merge */
	p.max_passes = 8;
	assert_int_equal(fuse_map(&map, &p, &st), 1);
	assert_int_equal(map.n, 1);
	assert_true(fabs(map.pts[0].x - 0.07 * 2.0 / 3.0) < 1e-12);
	assert_int_equal(map.pts[0].hits, 3);
}

static void test_insert_fuses_and_adds(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	struct fuse_params p = defaults();
	for (int i = 0; i < 20; i++)
		pmap_add(&map, 0.5 * i, 0.0, SIGMA_M);
	struct vec2 pts[40];
	double sig[40];
	for (int i = 0; i < 20; i++) {
		pts[i] = (struct vec2){0.5 * i + 0.02, 0.01}; /* near map point i */
		sig[i] = 0.02;
		pts[20 + i] = (struct vec2){0.5 * i, 3.0}; /* nowhere near */
		sig[20 + i] = 0.015;
	}
	struct fuse_stats st;
	assert_int_equal(fuse_insert(&map, pts, sig, 40, &p, &fws, &st), NBV_OK);
	assert_int_equal(st.fused, 20);
	assert_int_equal(st.added, 20);
	assert_int_equal(st.full, 0);
	assert_int_equal(st.merged, 0);
	assert_int_equal(map.n, 40);
	for (int i = 0; i < 20; i++) {
		int32_t j = brute(0.5 * i, 0.0);
		/* weights 4 : 1 toward the map point */
		assert_true(fabs(map.pts[j].x - (0.5 * i + 0.02 / 5.0)) < 1e-12);
		assert_true(fabs(map.pts[j].y - 0.01 / 5.0) < 1e-12);
		assert_true(fabs(map.pts[j].sigma - 1.0 / sqrt(1e4 + 2.5e3)) < 1e-12);
		assert_int_equal(map.pts[j].hits, 2);
		j = brute(0.5 * i, 3.0);
		assert_true(map.pts[j].x == 0.5 * i && map.pts[j].sigma == 0.015);
		assert_int_equal(map.pts[j].hits, 1);
	}
	check_index();
	/* NULL sigma: p.sigma_m; two new points near each other fuse among themselves */
	struct vec2 two[2] = {{20.0, 20.0}, {20.03, 20.0}};
	assert_int_equal(fuse_insert(&map, two, NULL, 2, &p, &fws, &st), NBV_OK);
	assert_int_equal(st.added, 1);
	assert_int_equal(st.fused, 1);
	int32_t j = brute(20.015, 20.0);
	assert_true(fabs(map.pts[j].x - 20.015) < 1e-12);
	assert_true(fabs(map.pts[j].sigma - SIGMA_M / sqrt(2.0)) < 1e-12);
}

/* A fusion that moves a point within d_fuse of another map point triggers the clean-up
 * clustering of the touched points (and only of them). */
static void test_insert_cleanup(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	struct fuse_params p = defaults(); /* d_fuse 0.08 */
	pmap_add(&map, 0.0, 0.0, SIGMA_M);
	pmap_add(&map, 0.12, 0.0, SIGMA_M);
	/* far away, a pair closer than d_fuse that nobody touches: must stay */
	pmap_add(&map, 10.0, 0.0, SIGMA_M);
	pmap_add(&map, 10.05, 0.0, SIGMA_M);
	/* a precise new point 5 cm from 0.12 (7 cm from 0) pulls it to 0.0719: now within
	 * d_fuse of (0, 0), and the clean-up merges them */
	struct vec2 q = {0.07, 0.0};
	double sq = 0.002;
	struct fuse_stats st;
	assert_int_equal(fuse_insert(&map, &q, &sq, 1, &p, &fws, &st), NBV_OK);
	assert_int_equal(st.fused, 1);
	assert_int_equal(st.merged, 1);
	assert_int_equal(map.n, 3);
	assert_true(brute(10.0, 0.0) >= 0 && map.pts[brute(10.0, 0.0)].x == 10.0);
	assert_true(map.pts[brute(10.05, 0.0)].x == 10.05);
	int32_t j = brute(0.05, 0.0);
	assert_int_equal(map.pts[j].hits, 3);
	/* 0.0719 at sigma 0.002 (floored) with 0 at sigma 0.01: weights 25 : 1 */
	double x1 = (0.12 * 1e4 + 0.07 * 2.5e5) / 2.6e5;
	assert_true(fabs(map.pts[j].x - x1 * 25.0 / 26.0) < 1e-12);
	check_index();
}

/* fuse_list renumbers its list as removals move the last point. */
static void test_list_renumbering(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	struct fuse_params p = defaults();
	/* pairs (0,1), (2,3) ... (18,19) 3 cm apart, 1 m between pairs */
	for (int i = 0; i < 10; i++) {
		pmap_add(&map, 1.0 * i, 0.0, SIGMA_M);
		pmap_add(&map, 1.0 * i + 0.03, 0.0, SIGMA_M);
	}
	uint32_t idx[20];
	for (uint32_t i = 0; i < 20; i++)
		idx[i] = i; /* each merge removes a low index: the last point moves into it */
	struct fuse_stats st;
	assert_int_equal(fuse_list(&map, idx, 20, &p, &st), 10);
	assert_int_equal(map.n, 10);
	for (uint32_t i = 0; i < 20; i++) {
		assert_true(idx[i] < map.n);
		/* entry i named old point i, of pair i / 2 */
		double x = 1.0 * (i / 2u) + 0.015;
		assert_true(fabs(map.pts[idx[i]].x - x) < 1e-12);
		assert_int_equal(map.pts[idx[i]].hits, 2);
	}
	check_index();
}

static void test_insert_full(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	assert_int_equal(pmap_set_capacity(&map, 10), NBV_OK);
	struct fuse_params p = defaults();
	for (int i = 0; i < 8; i++)
		pmap_add(&map, 1.0 * i, 0.0, SIGMA_M);
	struct vec2 pts[6] = {{0.01, 0}, {20, 0}, {21, 0}, {22, 0}, {1.01, 0}, {23, 0}};
	struct fuse_stats st;
	assert_int_equal(fuse_insert(&map, pts, NULL, 6, &p, &fws, &st), NBV_EFULL);
	assert_int_equal(map.n, 10);
	assert_int_equal(st.added, 2);
	assert_int_equal(st.fused, 2); /* fusion still works when full */
	assert_int_equal(st.full, 2);
	assert_true(brute(22, 0) >= 0 && map.pts[brute(22, 0)].x != 22.0);
	assert_int_equal(map.pts[brute(1.005, 0)].hits, 2);
	check_index();
}

static void test_bad_arguments(void **s)
{
	(void)s;
	pmap_init(&map, 0.0);
	pmap_add(&map, 0, 0, SIGMA_M);
	struct fuse_params p = defaults(), bad = p;
	struct fuse_stats st;
	struct vec2 q[2] = {{1, 1}, {NAN, 0}};
	double sg[2] = {0.01, -1.0};
	assert_int_equal(fuse_map(NULL, &p, &st), NBV_EINVAL);
	assert_int_equal(fuse_map(&map, NULL, &st), NBV_EINVAL);
	bad.d_fuse_m = 0.0;
	assert_int_equal(fuse_map(&map, &bad, &st), NBV_EINVAL);
	bad = p;
	bad.max_passes = 0;
	assert_int_equal(fuse_map(&map, &bad, &st), NBV_EINVAL);
	assert_int_equal(fuse_insert(&map, NULL, NULL, 1, &p, &fws, &st), NBV_EINVAL);
	assert_int_equal(fuse_insert(&map, q, NULL, 1, &p, NULL, &st), NBV_EINVAL);
	/* a bad point anywhere in the input leaves the map untouched */
	assert_int_equal(fuse_insert(&map, q, NULL, 2, &p, &fws, &st), NBV_EINVAL);
	assert_int_equal(fuse_insert(&map, q, sg, 2, &p, &fws, &st), NBV_EINVAL);
	q[1].x = 0;
	assert_int_equal(fuse_insert(&map, q, sg, 2, &p, &fws, &st), NBV_EINVAL);
	assert_int_equal(map.n, 1);
	assert_int_equal(fuse_list(&map, NULL, 3, &p, &st), NBV_EINVAL);
	/* zero points is fine */
	assert_int_equal(fuse_insert(&map, NULL, NULL, 0, &p, &fws, &st), NBV_OK);
	assert_int_equal(st.added + st.fused + st.full, 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_defaults),
		cmocka_unit_test(test_combine_formula),
		cmocka_unit_test(test_wall_copies_collapse),
		cmocka_unit_test(test_sigma_floor),
		cmocka_unit_test(test_far_points_untouched),
		cmocka_unit_test(test_mutual_nearest_order),
		cmocka_unit_test(test_insert_fuses_and_adds),
		cmocka_unit_test(test_insert_cleanup),
		cmocka_unit_test(test_list_renumbering),
		cmocka_unit_test(test_insert_full),
		cmocka_unit_test(test_bad_arguments),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
