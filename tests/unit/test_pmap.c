#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/pmap.h"

static struct pmap map;

/* xorshift: deterministic test data */
static uint64_t rng = 88172645463325252ull;
static double urand(void)
{
	rng ^= rng << 13;
	rng ^= rng >> 7;
	rng ^= rng << 17;
	return (double)(rng >> 11) / 9007199254740992.0;
}

static int32_t brute_nearest(double x, double y, double maxd, uint32_t excl, double *d2)
{
	int32_t best = -1;
	double bd = maxd * maxd;
	for (uint32_t i = 0; i < map.n; i++) {
		if (i == excl)
			continue;
		double dx = map.pts[i].x - x, dy = map.pts[i].y - y;
		if (dx * dx + dy * dy < bd) {
			bd = dx * dx + dy * dy;
			best = (int32_t)i;
		}
	}
	*d2 = bd;
	return best;
}

static size_t brute_radius(double x, double y, double r)
{
	size_t n = 0;
	for (uint32_t i = 0; i < map.n; i++) {
		double dx = map.pts[i].x - x, dy = map.pts[i].y - y;
		n += dx * dx + dy * dy <= r * r;
	}
	return n;
}

static void check_queries(int rounds)
{
	for (int q = 0; q < rounds; q++) {
		double x = urand() * 24 - 12, y = urand() * 24 - 12, r = urand() * 3;
		double d2a = 0, d2b = 0;
		int32_t a = pmap_nearest(&map, x, y, r, PMAP_NIL, &d2a);
		int32_t b = brute_nearest(x, y, r, PMAP_NIL, &d2b);
		if (b < 0) {
			assert_int_equal(a, -1);
		} else {
			assert_true(a >= 0);
			assert_true(fabs(d2a - d2b) < 1e-12);
		}
		assert_int_equal(pmap_count_radius(&map, x, y, r), brute_radius(x, y, r));
	}
}

static void test_index_matches_brute_force(void **state)
{
	(void)state;
	pmap_init(&map, 0.3);
	for (int i = 0; i < 3000; i++)
		assert_true(pmap_add(&map, urand() * 20 - 10, urand() * 20 - 10, 0.01) >= 0);
	check_queries(500);
	/* move a third of them, remove another third, keep checking */
	for (uint32_t i = 0; i < 1000; i++)
		assert_int_equal(
			pmap_move(&map, i * 3u % map.n, urand() * 20 - 10, urand() * 20 - 10),
			NBV_OK);
	check_queries(300);
	for (int i = 0; i < 1000; i++)
		assert_int_equal(pmap_remove(&map, (uint32_t)(urand() * map.n)), NBV_OK);
	assert_int_equal(map.n, 2000);
	check_queries(300);
	pmap_transform(&map, pose_make(0.5, -1.0, 0.3));
	check_queries(300);
	/* exclude: the nearest to a point itself, excluding itself */
	for (uint32_t i = 0; i < 50; i++) {
		double d2a, d2b;
		int32_t a = pmap_nearest(&map, map.pts[i].x, map.pts[i].y, 5.0, i, &d2a);
		int32_t b = brute_nearest(map.pts[i].x, map.pts[i].y, 5.0, i, &d2b);
		assert_int_equal(a >= 0, b >= 0);
		assert_true(a != (int32_t)i);
		if (a >= 0)
			assert_true(fabs(d2a - d2b) < 1e-12);
	}
}

static void test_radius_lists(void **state)
{
	(void)state;
	pmap_init(&map, 0);
	for (int i = 0; i < 10; i++)
		pmap_add(&map, i * 0.1, 0, 0.01);
	uint32_t out[4];
	assert_int_equal(pmap_radius(&map, 0, 0, 0.45, out, 4), 5); /* truncated at 4 */
	assert_int_equal(pmap_count_radius(&map, 0, 0, 100.0), 10); /* wide disc */
	assert_int_equal(pmap_nearest(&map, 5, 5, 1.0, PMAP_NIL, NULL), -1);
}

static void test_full_is_reported(void **state)
{
	(void)state;
	pmap_init(&map, 0);
	assert_int_equal(pmap_set_capacity(&map, 100), NBV_OK);
	for (int i = 0; i < 100; i++)
		assert_int_equal(pmap_add(&map, i, 0, 0.01), i);
	assert_int_equal(pmap_add(&map, 0, 1, 0.01), NBV_EFULL);
	assert_int_equal(map.n, 100);
	assert_int_equal(pmap_set_capacity(&map, 50), NBV_EINVAL);
	assert_int_equal(pmap_remove(&map, 100), NBV_EINVAL);
	assert_int_equal(pmap_move(&map, 100, 0, 0), NBV_EINVAL);
	/* the compile-time capacity is at least 65536 (issue 2) */
	assert_true(PMAP_CAPACITY >= 65536u);
	pmap_init(&map, 0);
	for (uint32_t i = 0; i < PMAP_CAPACITY; i++)
		assert_true(pmap_add(&map, (double)(i % 256), (double)(i / 256), 0.01) >= 0);
	assert_int_equal(pmap_add(&map, 0, 0, 0.01), NBV_EFULL);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_index_matches_brute_force),
		cmocka_unit_test(test_radius_lists),
		cmocka_unit_test(test_full_is_reported),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
