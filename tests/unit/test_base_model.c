#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "sim/base_model.h"
#include "sim/world.h"

static void run(struct sim_base_model *m, double v, double w, double secs)
{
	sim_base_model_command(m, v, w);
	int n = (int)floor(secs / m->p.dt_s + 0.5);
	for (int k = 0; k < n; k++)
		sim_base_model_step(m, NULL, 0.0);
}

static void test_limits(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_exact(&p);
	struct sim_base_model m;
	assert_int_equal(sim_base_model_init(&m, &p, 1, pose_make(0, 0, 0)), NBV_OK);
	/* the command is clipped to v_max */
	assert_int_equal(sim_base_model_command(&m, 2.0, -5.0), NBV_OK);
	assert_true(m.v_cmd_mps == p.v_max_mps && m.omega_cmd_radps == -p.omega_max_radps);
	assert_int_equal(sim_base_model_command(&m, NAN, 0.0), NBV_EINVAL);
	sim_base_model_command(&m, 0.5, 0.0);
	/* one step: speed rises by a_max * dt */
	sim_base_model_step(&m, NULL, 0.0);
	assert_true(fabs(m.v_mps - p.a_max_mps2 * p.dt_s) < 1e-12);
	assert_true(fabs(m.t_s - 0.02) < 1e-12);
	/* after 1 s (0.5 m/s at 0.5 m/s^2) full speed, distance = 0.25 m ramp */
	for (int k = 1; k < 50; k++)
		sim_base_model_step(&m, NULL, 0.0);
	assert_true(fabs(m.v_mps - 0.5) < 1e-12);
	assert_true(fabs(m.truth.x - 0.25) < 1e-9);
	/* another 2 s at full speed: 1 m more */
	run(&m, 0.5, 0.0, 2.0);
	assert_true(fabs(m.truth.x - 1.25) < 1e-9);
	assert_true(fabs(m.truth.y) < 1e-12);
	/* stop: ramps down in 1 s, 0.25 m */
	run(&m, 0.0, 0.0, 1.5);
	assert_true(m.v_mps == 0.0);
	assert_true(fabs(m.truth.x - 1.5) < 1e-9);
	/* quick stop deceleration overrides the limit */
	run(&m, 0.5, 0.0, 2.0);
	sim_base_model_command(&m, 0.0, 0.0);
	sim_base_model_step(&m, NULL, p.quick_stop_mps2);
	assert_true(fabs(m.v_mps - (0.5 - p.quick_stop_mps2 * p.dt_s)) < 1e-12);
	/* bad parameters */
	p.dt_s = 0.0;
	assert_int_equal(sim_base_model_init(&m, &p, 1, pose_make(0, 0, 0)), NBV_EINVAL);
}

/* Perfect odometry equals the truth expressed in the start frame, on any path. */
static void test_exact_odometry(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_exact(&p);
	struct sim_base_model m;
	struct pose2 start = pose_make(2.0, -1.0, 0.7);
	sim_base_model_init(&m, &p, 5, start);
	run(&m, 0.4, 0.3, 3.0);
	run(&m, 0.0, -1.0, 2.0);
	run(&m, 0.3, 0.0, 4.0);
	struct pose2 rel = pose_between(start, m.truth);
	assert_true(fabs(rel.x - m.odom.x) < 1e-9 && fabs(rel.y - m.odom.y) < 1e-9);
	assert_true(fabs(geom_angle_diff(rel.theta, m.odom.theta)) < 1e-9);
	/* a full circle at constant speed comes back (exact arc integration) */
	sim_base_model_init(&m, &p, 5, pose_make(0, 0, 0));
	m.v_mps = 0.2;
	m.omega_radps = 0.5;
	sim_base_model_command(&m, 0.2, 0.5);
	int n = (int)floor(2.0 * GEOM_PI / 0.5 / p.dt_s + 0.5);
	for (int k = 0; k < n; k++)
		sim_base_model_step(&m, NULL, 0.0);
	double over = (double)n * p.dt_s * 0.5 - 2.0 * GEOM_PI; /* overshoot of the last step */
	assert_true(hypot(m.truth.x, m.truth.y) < fabs(over) * 0.4 + 1e-9);
}

/* The wheel travel reconstructs the noisy odometry with the nominal track. */
static void test_wheels_match_odometry(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_default(&p);
	struct sim_base_model m;
	sim_base_model_init(&m, &p, 11, pose_make(0, 0, 0));
	struct pose2 rec = pose_identity();
	double l0 = 0, r0 = 0;
	for (int k = 0; k < 600; k++) {
		if (k % 100 == 0)
			sim_base_model_command_wheels(&m, 0.1 * (k % 300 ? 1 : -1), 0.3);
		sim_base_model_step(&m, NULL, 0.0);
		double dl = m.wheel_left_m - l0, dr = m.wheel_right_m - r0;
		l0 = m.wheel_left_m;
		r0 = m.wheel_right_m;
		double ds = 0.5 * (dl + dr), dth = (dr - dl) / p.track_m;
		double h = rec.theta + dth / 2.0;
		double c = fabs(dth) < 1e-9 ? 1.0 : sin(dth / 2.0) / (dth / 2.0);
		rec = pose_make(rec.x + ds * c * cos(h), rec.y + ds * c * sin(h),
				geom_angle_norm(rec.theta + dth));
	}
	assert_true(fabs(rec.x - m.odom.x) < 1e-9 && fabs(rec.y - m.odom.y) < 1e-9);
	assert_true(fabs(geom_angle_diff(rec.theta, m.odom.theta)) < 1e-9);
	assert_true(m.dist_m > 0.5);
}

struct stats {
	double mean, sd;
};

static struct stats stats_of(const double *x, int n)
{
	double s = 0, s2 = 0;
	for (int k = 0; k < n; k++)
		s += x[k];
	double mean = s / n;
	for (int k = 0; k < n; k++)
		s2 += (x[k] - mean) * (x[k] - mean);
	struct stats r = {mean, sqrt(s2 / (n - 1))};
	return r;
}

#define RUNS 300

/* Straight runs: distance error mean = scale * L, deviation = sigma sqrt(L). */
static void test_distance_error_statistics(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_exact(&p);
	p.scale_dist = 0.02;
	p.sigma_dist_m_per_m = 0.02;
	double err[RUNS], dth[RUNS];
	double L = 0.0;
	for (int k = 0; k < RUNS; k++) {
		struct sim_base_model m;
		sim_base_model_init(&m, &p, (uint64_t)k + 1000, pose_make(0, 0, 0));
		run(&m, 0.5, 0.0, 9.0);
		run(&m, 0.0, 0.0, 1.0);
		L = m.truth.x;
		err[k] = m.odom.x - m.truth.x;
		dth[k] = m.odom.theta;
	}
	assert_true(fabs(L - 4.5) < 1e-9); /* 0.25 ramp up + 4.0 + 0.25 ramp down */
	struct stats s = stats_of(err, RUNS);
	double sd = 0.02 * sqrt(L);
	/* mean within 4 standard errors of scale * L; sd within 15 % (chi, n = 300) */
	assert_true(fabs(s.mean - 0.02 * L) < 4.0 * sd / sqrt(RUNS));
	assert_true(fabs(s.sd - sd) < 0.15 * sd);
	/* no turn error configured: heading exact */
	for (int k = 0; k < RUNS; k++)
		assert_true(fabs(dth[k]) < 1e-12);
}

/* Turning in place and heading drift per metre. */
static void test_turn_error_statistics(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_exact(&p);
	p.scale_turn = -0.03;
	p.sigma_turn_rad_per_rad = 0.03;
	double err[RUNS];
	double turned = 0.0;
	for (int k = 0; k < RUNS; k++) {
		struct sim_base_model m;
		sim_base_model_init(&m, &p, (uint64_t)k + 5000, pose_make(0, 0, 0));
		run(&m, 0.0, 1.0, 2.0);
		run(&m, 0.0, 0.0, 1.0);
		turned = m.turn_rad;
		err[k] = geom_angle_diff(m.odom.theta, m.truth.theta);
	}
	struct stats s = stats_of(err, RUNS);
	double sd = 0.03 * sqrt(turned);
	assert_true(fabs(s.mean + 0.03 * turned) < 4.0 * sd / sqrt(RUNS));
	assert_true(fabs(s.sd - sd) < 0.15 * sd);

	/* heading drift: bias rad per metre, random rad per sqrt(m) */
	sim_base_params_exact(&p);
	p.bias_turn_rad_per_m = 0.01;
	p.sigma_turn_rad_per_m = 0.01;
	double L = 0.0;
	for (int k = 0; k < RUNS; k++) {
		struct sim_base_model m;
		sim_base_model_init(&m, &p, (uint64_t)k + 9000, pose_make(0, 0, 0));
		run(&m, 0.5, 0.0, 9.0);
		run(&m, 0.0, 0.0, 1.0);
		L = m.dist_m;
		err[k] = m.odom.theta - m.truth.theta;
	}
	s = stats_of(err, RUNS);
	sd = 0.01 * sqrt(L);
	assert_true(fabs(s.mean - 0.01 * L) < 4.0 * sd / sqrt(RUNS));
	assert_true(fabs(s.sd - sd) < 0.15 * sd);
}

static void test_determinism(void **state)
{
	(void)state;
	struct sim_base_params p;
	sim_base_params_default(&p);
	struct sim_base_model a, b, c;
	sim_base_model_init(&a, &p, 77, pose_make(1, 1, 0));
	sim_base_model_init(&b, &p, 77, pose_make(1, 1, 0));
	sim_base_model_init(&c, &p, 78, pose_make(1, 1, 0));
	for (int k = 0; k < 500; k++) {
		double v = 0.3 * sin(k * 0.01), w = 0.5 * cos(k * 0.013);
		sim_base_model_command(&a, v, w);
		sim_base_model_command(&b, v, w);
		sim_base_model_command(&c, v, w);
		sim_base_model_step(&a, NULL, 0.0);
		sim_base_model_step(&b, NULL, 0.0);
		sim_base_model_step(&c, NULL, 0.0);
	}
	assert_memory_equal(&a.odom, &b.odom, sizeof(a.odom));
	assert_memory_equal(&a.truth, &b.truth, sizeof(a.truth));
	assert_true(a.odom.x != c.odom.x);
	assert_memory_equal(&a.truth, &c.truth, sizeof(a.truth)); /* the truth has no noise */
}

static void test_collision(void **state)
{
	(void)state;
	const char *t = "wall 0 0 4 0\nwall 4 0 4 4\nwall 4 4 0 4\nwall 0 4 0 0\n";
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_parse_text(t, strlen(t), "t", &w, &d), NBV_OK);
	struct sim_base_params p;
	sim_base_params_exact(&p);
	struct sim_base_model m;
	sim_base_model_init(&m, &p, 1, pose_make(2, 2, 0));
	sim_base_model_command(&m, 0.5, 0.0);
	for (int k = 0; k < 500; k++)
		sim_base_model_step(&m, w, 0.0);
	/* stopped at the wall: the disc touches, never crosses */
	assert_true(m.truth.x <= 4.0 - p.robot_radius_m + 1e-9);
	assert_true(m.truth.x > 4.0 - p.robot_radius_m - 0.02);
	assert_true(m.collisions > 0);
	assert_true(m.blocked);
	/* odometry does not run away while blocked */
	assert_true(fabs(m.odom.x - (m.truth.x - 2.0)) < 1e-9);
	/* backing off is allowed */
	sim_base_model_command(&m, -0.2, 0.0);
	for (int k = 0; k < 50; k++)
		sim_base_model_step(&m, w, 0.0);
	assert_false(m.blocked);
	assert_true(m.truth.x < 3.6);
	sim_world_free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_limits),
		cmocka_unit_test(test_exact_odometry),
		cmocka_unit_test(test_wheels_match_odometry),
		cmocka_unit_test(test_distance_error_statistics),
		cmocka_unit_test(test_turn_error_statistics),
		cmocka_unit_test(test_determinism),
		cmocka_unit_test(test_collision),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
