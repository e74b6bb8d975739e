/*
 * Motion control against a scripted differential-drive base (first-order velocity
 * tracking at the base's own acceleration limits, exact odometry, optional curvature
 * bias, faults on demand). It checks the controller's contract: arrival within the
 * tolerances and at rest, commands within the limits, and a quick stop on every error.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "drivers/base.h"
#include "firmware/motion.h"

struct fake {
	struct pose2 pose;
	double v, w;         /* actual */
	double v_cmd, w_cmd; /* commanded */
	double t_s, dt_s;
	double bias_radpm;   /* curvature bias: drifts off a straight line */
	bool stuck;          /* wheels blocked */
	int odom_fail_after; /* > 0: read_odom times out after this many samples */
	int vel_fail_after;  /* > 0: set_velocity fails after this many commands */
	int samples, commands, quick_stops;
	double max_abs_v, max_abs_w, max_dv, max_dw; /* command extremes */
	double last_cmd_v, last_cmd_w;
};

static int f_enable(void *ctx)
{
	(void)ctx;
	return NBV_OK;
}

static int f_set(void *ctx, double v, double w)
{
	struct fake *f = ctx;
	f->commands++;
	if (f->vel_fail_after > 0 && f->commands > f->vel_fail_after)
		return NBV_EIO;
	f->max_abs_v = fmax(f->max_abs_v, fabs(v));
	f->max_abs_w = fmax(f->max_abs_w, fabs(w));
	f->max_dv = fmax(f->max_dv, fabs(v - f->last_cmd_v));
	f->max_dw = fmax(f->max_dw, fabs(w - f->last_cmd_w));
	f->last_cmd_v = f->v_cmd = v;
	f->last_cmd_w = f->w_cmd = w;
	return NBV_OK;
}

static double toward(double x, double target, double step)
{
	return x < target ? fmin(target, x + step) : fmax(target, x - step);
}

static int f_read(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	(void)timeout_ms;
	struct fake *f = ctx;
	f->samples++;
	if (f->odom_fail_after > 0 && f->samples > f->odom_fail_after)
		return NBV_ETIMEDOUT;
	if (f->stuck) {
		f->v = f->w = 0;
	} else {
		f->v = toward(f->v, f->v_cmd, 1.0 * f->dt_s);
		f->w = toward(f->w, f->w_cmd, 3.0 * f->dt_s);
		double w = f->w + f->bias_radpm * f->v;
		f->pose.x += f->v * cos(f->pose.theta) * f->dt_s;
		f->pose.y += f->v * sin(f->pose.theta) * f->dt_s;
		f->pose.theta = geom_angle_norm(f->pose.theta + w * f->dt_s);
	}
	f->t_s += f->dt_s;
	out->pose = f->pose;
	out->t_s = f->t_s;
	out->v_mps = f->v;
	out->omega_radps = f->w;
	return NBV_OK;
}

static int f_stop(void *ctx)
{
	struct fake *f = ctx;
	f->v_cmd = f->w_cmd = 0;
	return NBV_OK;
}

static int f_qstop(void *ctx)
{
	struct fake *f = ctx;
	f->quick_stops++;
	f->v_cmd = f->w_cmd = f->v = f->w = 0;
	return NBV_OK;
}

static int f_status(void *ctx, struct base_status *out)
{
	(void)ctx;
	memset(out, 0, sizeof *out);
	out->enabled = true;
	return NBV_OK;
}

static const struct base_ops fake_ops = {f_enable, f_set, f_read, f_stop, f_qstop, f_status, NULL};

static struct fake fk;
static struct base fb = {&fake_ops, &fk};
static struct motion_limits lim;

static int setup(void **state)
{
	(void)state;
	memset(&fk, 0, sizeof fk);
	fk.dt_s = 0.02;
	fk.pose = pose_make(1.0, 2.0, 0.3);
	motion_limits_default(&lim);
	lim.timeout_s = 60;
	return 0;
}

static void check_limits(void)
{
	double dt = fk.dt_s;
	assert_true(fk.max_abs_v <= lim.v_max_mps + 1e-12);
	assert_true(fk.max_abs_w <= lim.omega_max_radps + 1e-12);
	assert_true(fk.max_dv <= lim.acc_max_mps2 * dt + 1e-9);
	assert_true(fk.max_dw <= lim.alpha_max_radps2 * dt + 1e-9);
}

static void test_rotate(void **state)
{
	(void)state;
	struct motion_stats st;
	double th0 = fk.pose.theta;
	assert_int_equal(motion_rotate_by(&fb, &lim, GEOM_PI / 2, &st), NBV_OK);
	assert_true(fabs(geom_angle_diff(fk.pose.theta, th0 + GEOM_PI / 2)) <= lim.heading_tol_rad);
	assert_true(fabs(fk.w) < MOTION_REST_RADPS && fk.w_cmd == 0.0);
	assert_true(hypot(fk.pose.x - 1.0, fk.pose.y - 2.0) < 1e-9); /* in place */
	assert_int_equal(fk.quick_stops, 0);
	assert_int_equal(st.stopped_by, NBV_OK);
	assert_true(st.t_end_s > st.t_start_s);
	check_limits();
	/* three quarter turns the long way round: 270 degrees, not -90 */
	th0 = fk.pose.theta;
	assert_int_equal(motion_rotate_by(&fb, &lim, 1.5 * GEOM_PI, &st), NBV_OK);
	assert_true(fabs(st.turned_rad - 1.5 * GEOM_PI) < 0.05);
	assert_true(fabs(geom_angle_diff(fk.pose.theta, th0 - GEOM_PI / 2)) <= lim.heading_tol_rad);
	/* absolute heading, the short way */
	assert_int_equal(motion_rotate_to(&fb, &lim, -3.0, &st), NBV_OK);
	assert_true(fabs(geom_angle_diff(fk.pose.theta, -3.0)) <= lim.heading_tol_rad);
	assert_true(st.turned_rad < GEOM_PI + 0.05);
	check_limits();
}

static void test_drive_holds_line(void **state)
{
	(void)state;
	struct motion_stats st;
	fk.bias_radpm = 0.05; /* the base curves 0.05 rad per metre on its own */
	struct pose2 p0 = fk.pose;
	assert_int_equal(motion_drive(&fb, &lim, 3.0, &st), NBV_OK);
	double dx = fk.pose.x - p0.x, dy = fk.pose.y - p0.y;
	double along = dx * cos(p0.theta) + dy * sin(p0.theta);
	double lat = -dx * sin(p0.theta) + dy * cos(p0.theta);
	assert_true(fabs(along - 3.0) <= lim.pos_tol_m);
	assert_true(fabs(lat) < 0.03);
	assert_true(fabs(fk.v) < MOTION_REST_MPS && fk.v_cmd == 0.0);
	check_limits();
	/* backwards */
	p0 = fk.pose;
	assert_int_equal(motion_drive(&fb, &lim, -0.5, &st), NBV_OK);
	dx = fk.pose.x - p0.x;
	dy = fk.pose.y - p0.y;
	assert_true(fabs(dx * cos(p0.theta) + dy * sin(p0.theta) + 0.5) <= lim.pos_tol_m);
	check_limits();
}

static void test_goto_and_follow(void **state)
{
	(void)state;
	struct motion_stats st;
	struct vec2 goal = {-1.0, 0.5}; /* behind the robot */
	assert_int_equal(motion_goto(&fb, &lim, goal, &st), NBV_OK);
	assert_true(hypot(fk.pose.x - goal.x, fk.pose.y - goal.y) <= 2 * lim.pos_tol_m);
	assert_true(fabs(st.path_m - hypot(2.0, 1.5)) < 0.05);
	const struct vec2 legs[] = {{0, 0}, {2, 0}, {2, 2}};
	assert_int_equal(motion_follow(&fb, &lim, legs, 3, &st), NBV_OK);
	assert_true(hypot(fk.pose.x - 2.0, fk.pose.y - 2.0) <= 2 * lim.pos_tol_m);
	assert_true(st.path_m > 4.0 + hypot(1.0, 0.5) - 0.1);
	check_limits();
	/* a goal already reached is no move at all */
	int before = fk.commands;
	assert_int_equal(motion_goto(&fb, &lim, (struct vec2){fk.pose.x, fk.pose.y}, &st), NBV_OK);
	assert_int_equal(fk.commands, before);
	assert_int_equal(motion_follow(&fb, &lim, legs, MOTION_MAX_LEGS + 1, &st), NBV_EINVAL);
}

static void test_errors_quick_stop(void **state)
{
	(void)state;
	struct motion_stats st;
	/* odometry stops arriving mid-move */
	fk.odom_fail_after = 20;
	assert_int_equal(motion_drive(&fb, &lim, 2.0, &st), NBV_ETIMEDOUT);
	assert_int_equal(fk.quick_stops, 1);
	assert_int_equal(st.stopped_by, NBV_ETIMEDOUT);
	assert_true(fk.v == 0.0 && fk.v_cmd == 0.0);
	/* the command path fails */
	setup(NULL);
	fk.vel_fail_after = 5;
	assert_int_equal(motion_rotate_by(&fb, &lim, 1.0, &st), NBV_EIO);
	assert_int_equal(fk.quick_stops, 1);
	/* blocked wheels: the move times out on the base's clock */
	setup(NULL);
	fk.stuck = true;
	lim.timeout_s = 3.0;
	assert_int_equal(motion_drive(&fb, &lim, 1.0, &st), NBV_ESAFETY);
	assert_int_equal(fk.quick_stops, 1);
	assert_true(st.t_end_s - st.t_start_s > 3.0 && st.t_end_s - st.t_start_s < 3.1);
	/* an external stop request (SIGINT) */
	setup(NULL);
	static volatile sig_atomic_t stop_flag = 1;
	lim.stop_request = &stop_flag;
	assert_int_equal(motion_rotate_by(&fb, &lim, 1.0, &st), NBV_ESAFETY);
	assert_int_equal(fk.quick_stops, 1);
	/* bad limits never move the base */
	setup(NULL);
	lim.v_max_mps = 0;
	assert_int_equal(motion_drive(&fb, &lim, 1.0, &st), NBV_EINVAL);
	assert_int_equal(fk.commands, 0);
	motion_limits_default(&lim);
	assert_int_equal(motion_drive(&fb, &lim, NAN, &st), NBV_EINVAL);
	assert_int_equal(fk.commands, 0);
}

static void test_halt(void **state)
{
	(void)state;
	struct motion_stats st;
	fk.v = fk.v_cmd = 0.4; /* moving when halt is called */
	fk.last_cmd_v = 0.4;
	assert_int_equal(motion_halt(&fb, &lim, &st), NBV_OK);
	assert_true(fabs(fk.v) < MOTION_REST_MPS);
	assert_true(st.path_m > 0.05); /* it braked, no jump to zero */
	check_limits();
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup(test_rotate, setup),
		cmocka_unit_test_setup(test_drive_holds_line, setup),
		cmocka_unit_test_setup(test_goto_and_follow, setup),
		cmocka_unit_test_setup(test_errors_quick_stop, setup),
		cmocka_unit_test_setup(test_halt, setup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
