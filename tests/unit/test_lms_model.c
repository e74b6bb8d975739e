#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "sim/lms_model.h"
#include "sim/world.h"

/* A 6 x 4 m room. */
static const char room[] = "wall 0 0 6 0\nwall 6 0 6 4\nwall 6 4 0 4\nwall 0 4 0 0\n";

static struct sim_world *load_text(const char *t)
{
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_parse_text(t, strlen(t), "t", &w, &d), NBV_OK);
	return w;
}

/* Exact range from (x, y) at world angle a to the walls of the 6 x 4 room. */
static double room_range(double x, double y, double a)
{
	double c = cos(a), s = sin(a), t = INFINITY;
	if (c > 1e-12)
		t = fmin(t, (6.0 - x) / c);
	if (c < -1e-12)
		t = fmin(t, -x / c);
	if (s > 1e-12)
		t = fmin(t, (4.0 - y) / s);
	if (s < -1e-12)
		t = fmin(t, -y / s);
	return t;
}

static void test_variants(void **state)
{
	(void)state;
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	assert_int_equal(sim_lms_beams(&p), 181);
	p.res_deg = 0.5;
	assert_int_equal(sim_lms_beams(&p), 361);
	p.res_deg = 0.25;
	assert_int_equal(sim_lms_beams(&p), 0); /* 721 beams: not an LMS variant */
	assert_int_equal(sim_lms_params_check(&p), NBV_EINVAL);
	p.fov_deg = 100;
	assert_int_equal(sim_lms_beams(&p), 401);
	p.res_deg = 0.5;
	assert_int_equal(sim_lms_beams(&p), 201);
	p.res_deg = 1.0;
	assert_int_equal(sim_lms_beams(&p), 101);
	p.fov_deg = 90;
	assert_int_equal(sim_lms_beams(&p), 0);
	sim_lms_params_default(&p);
	assert_true(fabs(sim_lms_device_max_m(&p) - 8.183) < 1e-12);
	p.r_max_m = 9.0; /* above the mm maximum */
	assert_int_equal(sim_lms_params_check(&p), NBV_EINVAL);
	p.unit_cm = true;
	assert_int_equal(sim_lms_params_check(&p), NBV_OK);
	assert_true(fabs(sim_lms_device_max_m(&p) - 81.83) < 1e-12);
	p.sigma_m = -1.0;
	assert_int_equal(sim_lms_params_check(&p), NBV_EINVAL);
}

/* Noise-free ranges equal the geometry to within half a unit, every variant and unit. */
static void test_square_room_exact(void **state)
{
	(void)state;
	struct sim_world *w = load_text(room);
	static const unsigned fovs[] = {180, 180, 100, 100, 100};
	static const double ress[] = {1.0, 0.5, 1.0, 0.5, 0.25};
	struct pose2 poses[] = {{1.0, 1.5, 0.3}, {3.0, 2.0, -2.0}, {5.2, 0.7, 2.5}};
	for (int cm = 0; cm < 2; cm++) {
		for (size_t v = 0; v < 5; v++) {
			for (size_t k = 0; k < 3; k++) {
				struct sim_lms_params p;
				sim_lms_params_default(&p);
				p.fov_deg = fovs[v];
				p.res_deg = ress[v];
				p.unit_cm = cm != 0;
				p.noise_free = true;
				struct scan s;
				assert_int_equal(sim_lms_scan(w, poses[k], &p, NULL, 3.5, &s),
						 NBV_OK);
				assert_int_equal(s.n_beams, sim_lms_beams(&p));
				assert_true(s.t_s == 3.5);
				double unit = cm ? 0.01 : 0.001;
				for (unsigned i = 0; i < s.n_beams; i++) {
					double a = poses[k].theta + scan_beam_angle(&s, i);
					double r = room_range(poses[k].x, poses[k].y, a);
					assert_int_equal(s.status[i], SCAN_BEAM_OK);
					assert_true(fabs(s.range_m[i] - r) <= 0.5 * unit + 1e-9);
					/* the range is a whole number of units */
					double q = s.range_m[i] / unit;
					assert_true(fabs(q - floor(q + 0.5)) < 1e-6);
				}
			}
		}
	}
	sim_world_free(w);
}

/* Gaussian noise: over many beams the error has mean ~0 and deviation ~sigma. */
static void test_noise_statistics(void **state)
{
	(void)state;
	struct sim_world *w = load_text(room);
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	struct rng r;
	rng_seed(&r, 7);
	struct pose2 pose = {3.0, 2.0, 0.4};
	double sum = 0.0, sum2 = 0.0;
	size_t n = 0;
	for (int k = 0; k < 100; k++) {
		struct scan s;
		assert_int_equal(sim_lms_scan(w, pose, &p, &r, 0.0, &s), NBV_OK);
		for (unsigned i = 0; i < s.n_beams; i++) {
			double e = s.range_m[i] -
				   room_range(pose.x, pose.y, pose.theta + scan_beam_angle(&s, i));
			sum += e;
			sum2 += e * e;
			n++;
		}
	}
	double mean = sum / (double)n, sd = sqrt(sum2 / (double)n - mean * mean);
	/* n = 18100: the mean's deviation is 0.01 / sqrt(n) = 7.4e-5 */
	assert_true(fabs(mean) < 4e-4);
	/* sigma^2 plus the quantization variance (1 mm)^2 / 12 */
	double expect = sqrt(0.01 * 0.01 + 1e-6 / 12.0);
	assert_true(fabs(sd - expect) < 0.0005);
	sim_world_free(w);
}

static void test_max_range_and_specials(void **state)
{
	(void)state;
	/* a long corridor: 30 m to the east end, 1 m to the sides */
	struct sim_world *w =
		load_text("wall 0 0 30 0\nwall 30 0 30 2\nwall 30 2 0 2\nwall 0 2 0 0\n"
			  "wall 60 -1 60 3\n");
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	p.noise_free = true;
	uint16_t codes[SCAN_MAX_BEAMS];
	double tr[SCAN_MAX_BEAMS];
	struct pose2 pose = {1.0, 1.0, 0.0};
	int n = sim_lms_codes(w, pose, &p, NULL, codes, tr);
	assert_int_equal(n, 181);
	/* straight ahead (beam 90): 29 m > 8.183 m, within the echo range: value > max */
	assert_int_equal(codes[90], SIM_LMS_CODE_OVER_MAX);
	assert_true(fabs(tr[90] - 29.0) < 1e-9);
	/* to the right (beam 0): 1 m -> 1000 mm */
	assert_int_equal(codes[0], 1000);
	struct scan s;
	assert_int_equal(sim_lms_decode(&p, codes, 181, 0.0, &s), NBV_OK);
	assert_int_equal(s.status[90], SCAN_BEAM_NO_ECHO);
	assert_false(scan_beam_valid(&s, 90));
	assert_true(scan_beam_valid(&s, 0));
	/* cm mode: 29 m is a valid 2900 cm reading, but beyond r_max 8 m */
	p.unit_cm = true;
	assert_int_equal(sim_lms_codes(w, pose, &p, NULL, codes, NULL), 181);
	assert_int_equal(codes[90], 2900);
	assert_int_equal(sim_lms_decode(&p, codes, 181, 0.0, &s), NBV_OK);
	assert_int_equal(s.status[90], SCAN_BEAM_OUT_OF_RANGE);
	p.r_max_m = 50.0;
	assert_int_equal(sim_lms_decode(&p, codes, 181, 0.0, &s), NBV_OK);
	assert_int_equal(s.status[90], SCAN_BEAM_OK);
	assert_true(fabs(s.range_m[90] - 29.0) < 1e-9);
	/* nothing at all (looking west out of an open end, 59 m to the next wall is beyond the
	 * 30 m echo range): no echo */
	sim_world_free(w);
	w = load_text("wall 0 0 30 0\nwall 30 0 30 2\nwall 30 2 0 2\nwall 70 -1 70 3\n");
	sim_lms_params_default(&p);
	p.noise_free = true;
	struct pose2 west = {29.0, 1.0, GEOM_PI};
	assert_int_equal(sim_lms_codes(w, west, &p, NULL, codes, tr), 181);
	assert_int_equal(codes[90], SIM_LMS_CODE_NO_ECHO);
	assert_true(!isfinite(tr[90]));
	/* r_max below the device maximum: 5 m < range <= 8.18 m is out of range */
	p.r_max_m = 5.0;
	struct pose2 mid = {23.0, 1.0, GEOM_PI / 2.0}; /* right beam sees the east wall at 7 m */
	assert_int_equal(sim_lms_scan(w, mid, &p, NULL, 0.0, &s), NBV_OK);
	assert_int_equal(s.status[0], SCAN_BEAM_OUT_OF_RANGE);
	assert_true(fabs(s.range_m[0] - 7.0) < 1e-9);
	assert_int_equal(s.status[90], SCAN_BEAM_OK);
	sim_world_free(w);
}

static void test_code_status(void **state)
{
	(void)state;
	static const struct {
		uint16_t code;
		enum scan_beam_status st;
	} t[] = {
		{0, SCAN_BEAM_OK},
		{1234, SCAN_BEAM_OK},
		{0x1FF6, SCAN_BEAM_OK},
		{0x1FF7, SCAN_BEAM_NO_ECHO},
		{0x1FF8, SCAN_BEAM_ERROR},
		{0x1FFA, SCAN_BEAM_ERROR},
		{0x1FFB, SCAN_BEAM_SIGNAL_LOW},
		{0x1FFD, SCAN_BEAM_OVERFLOW},
		{0x1FFE, SCAN_BEAM_DAZZLE},
		{0x1FFF, SCAN_BEAM_NO_ECHO},
		{0x2000 | 1234, SCAN_BEAM_OK}, /* field A flag bit is not part of the range */
	};
	for (size_t k = 0; k < sizeof(t) / sizeof(t[0]); k++)
		assert_int_equal(sim_lms_code_status(t[k].code), t[k].st);
	/* decode: a zero range is an error, flags are masked */
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	uint16_t codes[181];
	for (int i = 0; i < 181; i++)
		codes[i] = (uint16_t)(0x8000u | 2000u);
	codes[5] = 0;
	codes[6] = SIM_LMS_CODE_DAZZLE;
	struct scan s;
	assert_int_equal(sim_lms_decode(&p, codes, 181, 1.0, &s), NBV_OK);
	assert_int_equal(s.status[0], SCAN_BEAM_OK);
	assert_true(fabs(s.range_m[0] - 2.0) < 1e-12);
	assert_int_equal(s.status[5], SCAN_BEAM_ERROR);
	assert_int_equal(s.status[6], SCAN_BEAM_DAZZLE);
	assert_int_equal(sim_lms_decode(&p, codes, 180, 1.0, &s), NBV_EINVAL);
}

static void test_dropout_and_determinism(void **state)
{
	(void)state;
	struct sim_world *w = load_text(room);
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	p.dropout_prob = 1.0;
	struct rng r;
	rng_seed(&r, 3);
	struct pose2 pose = {2.0, 2.0, 0.0};
	uint16_t a[SCAN_MAX_BEAMS], b[SCAN_MAX_BEAMS];
	assert_int_equal(sim_lms_codes(w, pose, &p, &r, a, NULL), 181);
	for (int i = 0; i < 181; i++)
		assert_int_equal(a[i], SIM_LMS_CODE_WEAK);
	/* noisy scans need a generator */
	assert_int_equal(sim_lms_codes(w, pose, &p, NULL, a, NULL), NBV_EINVAL);
	p.dropout_prob = 0.1;
	struct rng r1, r2;
	rng_seed(&r1, 99);
	rng_seed(&r2, 99);
	int weak = 0, differ = 0;
	for (int k = 0; k < 20; k++) {
		sim_lms_codes(w, pose, &p, &r1, a, NULL);
		sim_lms_codes(w, pose, &p, &r2, b, NULL);
		assert_memory_equal(a, b, 181 * sizeof(a[0]));
		for (int i = 0; i < 181; i++)
			weak += a[i] == SIM_LMS_CODE_WEAK;
	}
	assert_true(weak > 250 && weak < 480); /* 10 % of 3620 */
	rng_seed(&r2, 100);
	sim_lms_codes(w, pose, &p, &r1, a, NULL);
	sim_lms_codes(w, pose, &p, &r2, b, NULL);
	for (int i = 0; i < 181; i++)
		differ += a[i] != b[i];
	assert_true(differ > 100);
	sim_world_free(w);
}

/*
 * In a closed world that fits the echo range a beam stops just past the device maximum;
 * the codes and the random sequence must be those of walking every beam out.
 */
static void test_shortcut_equivalence(void **state)
{
	(void)state;
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_load("sim/worlds/open_hall.world", &w, &d), NBV_OK);
	double diag = hypot(w->hi.x - w->lo.x, w->hi.y - w->lo.y);
	struct sim_lms_params walk, cut;
	sim_lms_params_default(&walk);
	walk.echo_range_m = diag - 0.01; /* does not fit: every beam is walked out */
	cut = walk;
	cut.echo_range_m = diag + 0.01; /* fits: beams stop at 8.183 m + margin */
	struct rng r1, r2;
	rng_seed(&r1, 5);
	rng_seed(&r2, 5);
	uint16_t a[SCAN_MAX_BEAMS], b[SCAN_MAX_BEAMS];
	double ta[SCAN_MAX_BEAMS], tb[SCAN_MAX_BEAMS];
	int over = 0;
	for (int k = 0; k < 20; k++) {
		struct pose2 pose = {12.0, 8.0, 0.3 * k};
		assert_int_equal(sim_lms_codes(w, pose, &walk, &r1, a, ta), 181);
		assert_int_equal(sim_lms_codes(w, pose, &cut, &r2, b, tb), 181);
		assert_memory_equal(a, b, sizeof(a[0]) * 181);
		for (int i = 0; i < 181; i++) {
			over += a[i] == SIM_LMS_CODE_OVER_MAX;
			if (isfinite(tb[i]))
				assert_true(ta[i] == tb[i]);
			else
				assert_true(ta[i] > SIM_LMS_MAX_MM_M);
		}
	}
	assert_true(over > 100); /* the hall's far walls are beyond 8.183 m from its middle */
	sim_world_free(w);
}

/* The beam order is LMS order: right to left; beam (n-1)/2 looks along the heading. */
static void test_beam_geometry(void **state)
{
	(void)state;
	struct sim_world *w = load_text(room);
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	p.noise_free = true;
	p.fov_deg = 100;
	p.res_deg = 0.25;
	struct pose2 pose = {3.0, 1.0, GEOM_PI / 2.0}; /* looking north, 3 m to the wall */
	struct scan s;
	assert_int_equal(sim_lms_scan(w, pose, &p, NULL, 0.0, &s), NBV_OK);
	assert_int_equal(s.n_beams, 401);
	assert_true(fabs(s.range_m[200] - 3.0) < 0.0005);
	assert_true(fabs(s.start_rad + geom_deg2rad(50.0)) < 1e-12);
	/* beam 0 is 50 deg to the right: x grows along it */
	double a0 = pose.theta + scan_beam_angle(&s, 0);
	assert_true(cos(a0) > 0.7);
	assert_true(fabs(s.range_m[0] - room_range(3.0, 1.0, a0)) < 0.0005);
	sim_world_free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_variants),
		cmocka_unit_test(test_square_room_exact),
		cmocka_unit_test(test_noise_statistics),
		cmocka_unit_test(test_max_range_and_specials),
		cmocka_unit_test(test_code_status),
		cmocka_unit_test(test_dropout_and_determinism),
		cmocka_unit_test(test_beam_geometry),
		cmocka_unit_test(test_shortcut_equivalence),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
