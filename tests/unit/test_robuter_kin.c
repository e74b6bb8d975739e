/*
 * Robuter kinematics: odometry from known wheel trajectories (straight, turn in place,
 * arc) against closed-form poses, wheel targets with signs, scaling and the speed limit,
 * and configuration checks.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/robuter.h"

static struct robuter_config C;

static int setup(void **state)
{
	(void)state;
	robuter_default_config(&C);
	return 0;
}

static double cpm(void)
{
	return C.counts_per_rev * C.gear_ratio / (2 * GEOM_PI * C.wheel_radius_m);
}

/* Feed n equal steps of wheel counts (already signed as the drives report them). */
static struct pose2 run(int32_t dl_counts, int32_t dr_counts, unsigned n)
{
	struct pose2 p = pose_identity();
	for (unsigned i = 0; i < n; i++)
		robuter_odom_step(&C, &p, robuter_counts_to_m(&C, 0, dl_counts),
				  robuter_counts_to_m(&C, 1, dr_counts));
	return p;
}

static void test_straight(void **state)
{
	(void)state;
	/* 1000 counts per step forward: right wheel counts negative (sign -1). */
	struct pose2 p = run(1000, -1000, 50);
	double d = 50 * 1000 / cpm();
	assert_true(fabs(p.x - d) < 1e-12);
	assert_true(fabs(p.y) < 1e-12 && fabs(p.theta) < 1e-12);
	/* Backwards. */
	p = run(-1000, 1000, 50);
	assert_true(fabs(p.x + d) < 1e-12);
	/* One wheel revolution = 2 pi r. */
	p = run(8024, -8024, 1);
	assert_true(fabs(p.x - 2 * GEOM_PI * 0.12) < 1e-12);
}

static void test_turn_in_place(void **state)
{
	(void)state;
	/* Left wheel back, right wheel forward: counter-clockwise. */
	int32_t k = 100;
	struct pose2 p = run(-k, -k, 40);
	double a = 40 * k / cpm();
	assert_true(fabs(p.x) < 1e-12 && fabs(p.y) < 1e-12);
	assert_true(fabs(p.theta - geom_angle_norm(2 * a / C.track_m)) < 1e-12);
	/* A full turn: each wheel travels pi * track. */
	double per = GEOM_PI * C.track_m * cpm() / 400.0;
	struct pose2 q = pose_identity();
	for (int i = 0; i < 400; i++)
		robuter_odom_step(&C, &q, -per / cpm(), per / cpm());
	assert_true(fabs(geom_angle_diff(q.theta, 0)) < 1e-9);
}

static void test_arc(void **state)
{
	(void)state;
	/* Radius 1.5 m, quarter circle in 200 steps. */
	double R = 1.5, phi = GEOM_PI / 2;
	unsigned n = 200;
	double dphi = phi / n;
	double dl = (R - C.track_m / 2) * dphi, dr = (R + C.track_m / 2) * dphi;
	struct pose2 p = pose_identity();
	for (unsigned i = 0; i < n; i++)
		robuter_odom_step(&C, &p, dl, dr);
	assert_true(fabs(p.x - R * sin(phi)) < 1e-4);
	assert_true(fabs(p.y - R * (1 - cos(phi))) < 1e-4);
	assert_true(fabs(p.theta - phi) < 1e-12);
	/* Clockwise arc mirrors it. */
	p = pose_identity();
	for (unsigned i = 0; i < n; i++)
		robuter_odom_step(&C, &p, dr, dl);
	assert_true(fabs(p.y + R * (1 - cos(phi))) < 1e-4);
}

static void test_wheel_targets(void **state)
{
	(void)state;
	int32_t l, r;
	robuter_wheel_targets(&C, 0.5, 0, &l, &r);
	assert_int_equal(l, (int32_t)lround(0.5 * cpm()));
	assert_int_equal(r, -l);
	robuter_wheel_targets(&C, 0, 1.0, &l, &r); /* wheels at +-0.3 m/s */
	assert_int_equal(l, (int32_t)lround(-0.3 * cpm()));
	assert_int_equal(r, (int32_t)lround(-0.3 * cpm()));
	/* Speed limit keeps the curvature: 2 m/s + 2 rad/s -> wheels 1.4, 2.6 scaled to 1. */
	robuter_wheel_targets(&C, 2.0, 2.0, &l, &r);
	double vl = l / cpm(), vr = -r / cpm();
	assert_true(fabs(vr - 1.0) < 1e-3);
	assert_true(fabs(vl / vr - 1.4 / 2.6) < 1e-3);
	robuter_wheel_targets(&C, NAN, 0, &l, &r);
	assert_int_equal(l, 0);
	assert_int_equal(r, 0);
	robuter_wheel_targets(&C, INFINITY, 0, &l, &r);
	assert_int_equal(l, 0);
	/* Velocity unit: 10 counts/s per unit -> ten times smaller numbers. */
	C.vel_unit_cps = 10;
	robuter_wheel_targets(&C, 0.5, 0, &l, &r);
	assert_int_equal(l, (int32_t)lround(0.05 * cpm()));
	C.vel_unit_cps = 1;
	C.gear_ratio = 20;
	robuter_wheel_targets(&C, 0.1, 0, &l, &r);
	assert_int_equal(l, (int32_t)lround(0.1 * cpm()));
	assert_true(l > 20000); /* 0.1 m/s * 8024 * 20 / (2 pi 0.12) */
}

static void test_config_checks(void **state)
{
	(void)state;
	char why[128];
	assert_int_equal(robuter_check_config(&C, why, sizeof why), NBV_OK);
	struct robuter_config c = C;
	c.node_right = c.node_left;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	assert_non_null(strstr(why, "node_right"));
	c = C;
	c.sign_left = 0;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	c = C;
	c.track_m = -1;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	assert_non_null(strstr(why, "track_m"));
	c = C;
	c.sync_hz = 0;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	c = C;
	c.controller_node = 1;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	/* A heartbeat producer time must be shorter than the consumer time judging it. */
	c = C;
	c.controller_hb_ms = c.drive_consumer_ms;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	assert_non_null(strstr(why, "producer time"));
	c = C;
	c.drive_hb_ms = c.controller_consumer_ms;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	c = C;
	c.drive_hb_ms = 0;
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_EINVAL);
	c = C;
	c.controller_hb_ms = c.drive_hb_ms = 20; /* the wire rig's (every cycle) */
	assert_int_equal(robuter_check_config(&c, why, sizeof why), NBV_OK);
	/* Documented defaults. */
	assert_int_equal(C.node_left, 1);
	assert_int_equal(C.node_right, 2);
	assert_true(C.wheel_radius_m == 0.12 && C.track_m == 0.60 && C.sync_hz == 50);
	assert_true(C.controller_hb_ms == 100 && C.drive_hb_ms == 100);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup(test_straight, setup),
		cmocka_unit_test_setup(test_turn_in_place, setup),
		cmocka_unit_test_setup(test_arc, setup),
		cmocka_unit_test_setup(test_wheel_targets, setup),
		cmocka_unit_test_setup(test_config_checks, setup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
