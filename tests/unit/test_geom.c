#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"

static void pose_near(struct pose2 a, struct pose2 b, double eps)
{
	assert_true(fabs(a.x - b.x) < eps);
	assert_true(fabs(a.y - b.y) < eps);
	assert_true(fabs(geom_angle_diff(a.theta, b.theta)) < eps);
}

static void test_angle_norm(void **state)
{
	(void)state;
	assert_true(fabs(geom_angle_norm(3.0 * GEOM_PI) - GEOM_PI) < 1e-12);
	assert_true(fabs(geom_angle_norm(-GEOM_PI) - GEOM_PI) < 1e-12);
	assert_true(fabs(geom_angle_norm(0.5) - 0.5) < 1e-15);
	assert_true(fabs(geom_angle_norm(-7.0) - (-7.0 + 2.0 * GEOM_PI)) < 1e-12);
	assert_true(fabs(geom_angle_diff(0.1, 2.0 * GEOM_PI - 0.1) - 0.2) < 1e-12);
	for (int i = -1000; i <= 1000; i++) {
		double a = geom_angle_norm(i * 0.37);
		assert_true(a > -GEOM_PI && a <= GEOM_PI);
	}
}

static void test_compose_inverse(void **state)
{
	(void)state;
	for (int i = 0; i < 200; i++) {
		struct pose2 a = pose_make(sin(i) * 5, cos(i * 1.3) * 4, i * 0.21);
		struct pose2 b = pose_make(cos(i * 0.7) * 3, sin(i * 2.1), -i * 0.13);
		pose_near(pose_compose(a, pose_inverse(a)), pose_identity(), 1e-12);
		pose_near(pose_compose(pose_inverse(a), a), pose_identity(), 1e-12);
		pose_near(pose_compose(a, pose_between(a, b)), b, 1e-12);
		/* apply(compose(a,b), p) == apply(a, apply(b, p)) */
		struct vec2 p = {0.3 * i, -0.2};
		struct vec2 q1 = pose_apply(pose_compose(a, b), p);
		struct vec2 q2 = pose_apply(a, pose_apply(b, p));
		assert_true(vec2_dist(q1, q2) < 1e-12);
		/* associativity */
		struct pose2 c = pose_make(1, 2, 3);
		pose_near(pose_compose(pose_compose(a, b), c), pose_compose(a, pose_compose(b, c)),
			  1e-12);
	}
}

static void test_apply_known(void **state)
{
	(void)state;
	struct pose2 a = pose_make(1.0, 2.0, GEOM_PI / 2.0);
	struct vec2 p = {1.0, 0.0};
	struct vec2 q = pose_apply(a, p);
	assert_true(fabs(q.x - 1.0) < 1e-12 && fabs(q.y - 3.0) < 1e-12);
}

static void test_segments(void **state)
{
	(void)state;
	struct vec2 a = {0, 0}, b = {2, 0}, p = {1, 1}, p2 = {3, 0};
	assert_true(fabs(geom_seg_dist2(p, a, b) - 1.0) < 1e-12);
	assert_true(fabs(geom_seg_dist2(p2, a, b) - 1.0) < 1e-12);
	double t = -1;
	struct vec2 o = {1, -1}, d = {0, 2};
	assert_true(geom_ray_seg(o, d, a, b, &t));
	assert_true(fabs(t - 0.5) < 1e-12);
	struct vec2 d2 = {2, 0};
	assert_false(geom_ray_seg(o, d2, a, b, &t));
}

static void test_scan_lms(void **state)
{
	(void)state;
	static struct scan s;
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	assert_int_equal(s.n_beams, 181);
	assert_int_equal(scan_init_lms(&s, 180, 0.5, 8.0), NBV_OK);
	assert_int_equal(s.n_beams, 361);
	assert_int_equal(scan_init_lms(&s, 100, 0.25, 8.0), NBV_OK);
	assert_int_equal(s.n_beams, 401);
	assert_int_equal(scan_init_lms(&s, 180, 0.25, 8.0), NBV_EINVAL);
	assert_int_equal(scan_init_lms(&s, 90, 1.0, 8.0), NBV_EINVAL);
	assert_int_equal(scan_init_lms(&s, 180, 1.0, 8.0), NBV_OK);
	assert_int_equal(scan_valid_count(&s), 0);
	/* LMS 90 deg = straight ahead = beam 90 */
	assert_true(fabs(scan_beam_angle(&s, 90)) < 1e-12);
	s.range_m[90] = 2.0;
	s.status[90] = SCAN_BEAM_OK;
	s.range_m[0] = 1.0;
	s.status[0] = SCAN_BEAM_OK;
	s.range_m[10] = 9.0; /* beyond r_max */
	s.status[10] = SCAN_BEAM_OK;
	s.range_m[20] = 3.0;
	s.status[20] = SCAN_BEAM_DAZZLE;
	assert_int_equal(scan_valid_count(&s), 2);
	struct vec2 pts[4];
	uint16_t idx[4];
	assert_int_equal(scan_to_points(&s, NULL, pts, 4, idx), 2);
	assert_int_equal(idx[0], 0);
	assert_true(fabs(pts[0].x) < 1e-12 && fabs(pts[0].y + 1.0) < 1e-12); /* right */
	assert_true(fabs(pts[1].x - 2.0) < 1e-12 && fabs(pts[1].y) < 1e-12);
	struct pose2 f = pose_make(1, 1, GEOM_PI);
	assert_int_equal(scan_to_points(&s, &f, pts, 1, NULL), 1);
	assert_true(fabs(pts[0].x - 1.0) < 1e-12 && fabs(pts[0].y - 2.0) < 1e-12);
}

static void test_strerror(void **state)
{
	(void)state;
	assert_string_equal(nbv_strerror(NBV_EFULL), "capacity full");
	assert_string_equal(nbv_strerror(-999), "unknown error");
}

/* geom_eig3 on random symmetric matrices (and a diagonal one, already converged):
 * v is orthonormal and v diag(l) v^T gives the matrix back; values-only agrees. */
static void test_eig3(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 3);
	for (int trial = 0; trial < 200; trial++) {
		double a[3][3], l[3], v[3][3], l2[3];
		for (int i = 0; i < 3; i++)
			for (int j = i; j < 3; j++)
				a[i][j] = a[j][i] = trial == 0 ? (i == j ? 1.0 + i : 0.0)
							       : 10.0 * rng_uniform(&r) - 5.0;
		geom_eig3(a, l, v);
		geom_eig3(a, l2, NULL);
		for (int i = 0; i < 3; i++) {
			assert_true(fabs(l[i] - l2[i]) < 1e-12);
			for (int j = 0; j < 3; j++) {
				double back = 0.0, dot = 0.0;
				for (int k = 0; k < 3; k++) {
					back += v[i][k] * l[k] * v[j][k];
					dot += v[k][i] * v[k][j];
				}
				assert_true(fabs(back - a[i][j]) < 1e-9);
				assert_true(fabs(dot - (i == j ? 1.0 : 0.0)) < 1e-9);
			}
		}
	}
}

static void test_rng(void **state)
{
	(void)state;
	struct rng a, b;
	rng_seed(&a, 42);
	rng_seed(&b, 42);
	double sum = 0, sum2 = 0;
	for (int i = 0; i < 20000; i++) {
		assert_true(rng_next(&a) == rng_next(&b));
		double g = rng_gauss(&a);
		(void)rng_gauss(&b);
		sum += g;
		sum2 += g * g;
		double u = rng_uniform(&a);
		(void)rng_uniform(&b);
		assert_true(u >= 0.0 && u < 1.0);
		assert_true(rng_below(&a, 7) < 7);
		(void)rng_below(&b, 7);
	}
	assert_true(fabs(sum / 20000) < 0.03);
	assert_true(fabs(sum2 / 20000 - 1.0) < 0.05);
	rng_seed(&b, 43);
	assert_true(rng_next(&a) != rng_next(&b));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_angle_norm),  cmocka_unit_test(test_compose_inverse),
		cmocka_unit_test(test_apply_known), cmocka_unit_test(test_segments),
		cmocka_unit_test(test_scan_lms),    cmocka_unit_test(test_strerror),
		cmocka_unit_test(test_rng),         cmocka_unit_test(test_eig3),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
