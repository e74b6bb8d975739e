/*
 * Motion control against the in-process simulator's base (sim/sim.h), seen through a
 * recording shim: every command the controller sends is checked against the limits,
 * and faults are injected at a chosen cycle through the simulator's own fault hooks.
 * It checks the controller's contract: arrival within the tolerances and at rest,
 * commands within the limits, a quick stop on every error.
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
#include "sim/sim.h"
#include "sim/world.h"

/* A 12 x 8 m room with a wall stub at x = 8 (for the blocked-wheels case). */
static const char room_text[] = "name room\n"
				"start 2 4 0\n"
				"wall 0 0 12 0\nwall 12 0 12 8\nwall 12 8 0 8\nwall 0 8 0 0\n"
				"wall 8 3 8 5\n";

struct shim {
	struct base inner;
	struct sim *sim;
	int reads, commands, quick_stops;
	int fail_odom_at; /* > 0: the simulator's odometry fails from this read on */
	int fault_at;     /* > 0: a drive fault appears at this read */
	double last_v, last_w, max_v, max_w, max_dv, max_dw;
};

static int sh_enable(void *ctx)
{
	struct shim *s = ctx;
	return base_enable(&s->inner);
}

static int sh_set(void *ctx, double v, double w)
{
	struct shim *s = ctx;
	s->commands++;
	s->max_v = fmax(s->max_v, fabs(v));
	s->max_w = fmax(s->max_w, fabs(w));
	s->max_dv = fmax(s->max_dv, fabs(v - s->last_v));
	s->max_dw = fmax(s->max_dw, fabs(w - s->last_w));
	s->last_v = v;
	s->last_w = w;
	return base_set_velocity(&s->inner, v, w);
}

static int sh_read(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	struct shim *s = ctx;
	s->reads++;
	if (s->fail_odom_at > 0 && s->reads == s->fail_odom_at)
		sim_fail_odom(s->sim, 1000, NBV_ETIMEDOUT);
	if (s->fault_at > 0 && s->reads == s->fault_at)
		sim_base_fault(s->sim, 0x7300); /* CiA 402: sensor fault */
	return base_read_odom(&s->inner, out, timeout_ms);
}

static int sh_stop(void *ctx)
{
	struct shim *s = ctx;
	return base_stop(&s->inner);
}

static int sh_qstop(void *ctx)
{
	struct shim *s = ctx;
	s->quick_stops++;
	s->last_v = s->last_w = 0;
	return base_quick_stop(&s->inner);
}

static int sh_status(void *ctx, struct base_status *out)
{
	struct shim *s = ctx;
	return base_status(&s->inner, out);
}

static const struct base_ops shim_ops = {sh_enable, sh_set,    sh_read, sh_stop,
					 sh_qstop,  sh_status, NULL};

static struct sim_world *world;
static struct sim *sim;
static struct shim sh;
static struct base b = {&shim_ops, &sh};
static struct motion_limits lim;

static int make_sim_bias(bool exact, double bias_radpm)
{
	struct sim_diag d;
	if (!world &&
	    sim_world_parse_text(room_text, sizeof room_text - 1, "room", &world, &d) != NBV_OK)
		return -1;
	struct sim_config c;
	sim_config_default(&c);
	if (exact)
		sim_base_params_exact(&c.base);
	c.base.bias_turn_rad_per_m = bias_radpm;
	c.coverage = false;
	if (sim)
		sim_destroy(sim);
	if (sim_create(world, &c, &sim) != NBV_OK)
		return -1;
	memset(&sh, 0, sizeof sh);
	sh.inner = sim_base(sim);
	sh.sim = sim;
	motion_limits_default(&lim);
	lim.timeout_s = 60;
	return base_enable(&b) == NBV_OK ? 0 : -1;
}

static int make_sim(bool exact)
{
	return make_sim_bias(exact, exact ? 0.0 : 0.002);
}

static int setup_exact(void **state)
{
	(void)state;
	return make_sim(true);
}

static int setup_noisy(void **state)
{
	(void)state;
	return make_sim(false);
}

static int teardown_all(void **state)
{
	(void)state;
	sim_destroy(sim);
	sim = NULL;
	sim_world_free(world);
	world = NULL;
	return 0;
}

static void check_limits(void)
{
	double dt = SIM_BASE_DT_S;
	assert_true(sh.max_v <= lim.v_max_mps + 1e-12);
	assert_true(sh.max_w <= lim.omega_max_radps + 1e-12);
	assert_true(sh.max_dv <= lim.acc_max_mps2 * dt + 1e-9);
	assert_true(sh.max_dw <= lim.alpha_max_radps2 * dt + 1e-9);
}

static void check_rest(void)
{
	const struct sim_base_model *m = sim_base_model(sim);
	assert_true(fabs(m->v_mps) < MOTION_REST_MPS && fabs(m->omega_radps) < MOTION_REST_RADPS);
	assert_true(sh.last_v == 0.0 && sh.last_w == 0.0);
}

static void test_rotate(void **state)
{
	(void)state;
	struct motion_stats st;
	struct pose2 t0 = sim_true_pose(sim);
	assert_int_equal(motion_rotate_by(&b, &lim, GEOM_PI / 2, &st), NBV_OK);
	struct pose2 t1 = sim_true_pose(sim);
	assert_true(fabs(geom_angle_diff(t1.theta, t0.theta + GEOM_PI / 2)) <= lim.heading_tol_rad);
	assert_true(hypot(t1.x - t0.x, t1.y - t0.y) < 1e-9); /* in place */
	check_rest();
	assert_int_equal(sh.quick_stops, 0);
	assert_int_equal(st.stopped_by, NBV_OK);
	/* a 90 degree turn at 1 rad/s and 1.5 rad/s^2 takes about 2.2 s, not much more */
	assert_true(st.t_end_s - st.t_start_s > 1.5 && st.t_end_s - st.t_start_s < 4.0);
	check_limits();
	/* three quarter turns the long way round: 270 degrees, not -90 */
	t0 = sim_true_pose(sim);
	assert_int_equal(motion_rotate_by(&b, &lim, 1.5 * GEOM_PI, &st), NBV_OK);
	assert_true(fabs(st.turned_rad - 1.5 * GEOM_PI) < 0.05);
	t1 = sim_true_pose(sim);
	assert_true(fabs(geom_angle_diff(t1.theta, t0.theta - GEOM_PI / 2)) <= lim.heading_tol_rad);
	/* absolute heading, the short way */
	assert_int_equal(motion_rotate_to(&b, &lim, -3.0, &st), NBV_OK);
	assert_true(fabs(geom_angle_diff(sim_true_pose(sim).theta, -3.0)) <= lim.heading_tol_rad);
	assert_true(st.turned_rad < GEOM_PI + 0.05);
	check_limits();
}

static void test_drive(void **state)
{
	(void)state;
	struct motion_stats st;
	struct pose2 p0 = sim_true_pose(sim);
	assert_int_equal(motion_drive(&b, &lim, 3.0, &st), NBV_OK);
	struct pose2 p1 = sim_true_pose(sim);
	double dx = p1.x - p0.x, dy = p1.y - p0.y;
	assert_true(fabs(dx * cos(p0.theta) + dy * sin(p0.theta) - 3.0) <= lim.pos_tol_m);
	assert_true(fabs(-dx * sin(p0.theta) + dy * cos(p0.theta)) < 0.01);
	check_rest();
	check_limits();
	/* backwards */
	p0 = p1;
	assert_int_equal(motion_drive(&b, &lim, -0.5, &st), NBV_OK);
	p1 = sim_true_pose(sim);
	dx = p1.x - p0.x;
	dy = p1.y - p0.y;
	assert_true(fabs(dx * cos(p0.theta) + dy * sin(p0.theta) + 0.5) <= lim.pos_tol_m);
	check_limits();
	/* A base that curves (0.05 rad per metre in its odometry, 0.4 m off a 4 m line if
	 * left alone): the controller holds the line it sees. */
	assert_int_equal(make_sim_bias(true, 0.05), 0);
	struct pose2 o0 = sim_odom_pose(sim);
	assert_int_equal(motion_drive(&b, &lim, 4.0, &st), NBV_OK);
	struct pose2 o1 = sim_odom_pose(sim);
	dx = o1.x - o0.x;
	dy = o1.y - o0.y;
	assert_true(fabs(dx * cos(o0.theta) + dy * sin(o0.theta) - 4.0) <= lim.pos_tol_m);
	assert_true(fabs(-dx * sin(o0.theta) + dy * cos(o0.theta)) < 0.01);
	assert_true(fabs(geom_angle_diff(o1.theta, o0.theta)) < 0.02);
	check_limits();
}

/* With the default odometry error (drift, scale) the controller still ends where its
 * odometry says the goal is, on a straight line, and the truth is near. */
static void test_goto_noisy_odometry(void **state)
{
	(void)state;
	struct motion_stats st;
	struct vec2 goal = {-1.0, 1.5}; /* odometry frame: behind and to the left */
	assert_int_equal(motion_goto(&b, &lim, goal, &st), NBV_OK);
	struct pose2 od = sim_odom_pose(sim);
	assert_true(hypot(od.x - goal.x, od.y - goal.y) <= 2 * lim.pos_tol_m);
	assert_true(fabs(st.path_m - hypot(1.0, 1.5)) < 0.05);
	check_rest();
	const struct vec2 legs[] = {{0, 0}, {2, 0}, {2, 2}};
	assert_int_equal(motion_follow(&b, &lim, legs, 3, &st), NBV_OK);
	od = sim_odom_pose(sim);
	assert_true(hypot(od.x - 2.0, od.y - 2.0) <= 2 * lim.pos_tol_m);
	struct pose2 t = sim_true_pose(sim); /* start (2, 4): odometry (2, 2) is near (4, 6) */
	assert_true(hypot(t.x - 4.0, t.y - 6.0) < 0.3);
	check_limits();
	/* a goal already reached is no move at all */
	int before = sh.commands;
	assert_int_equal(motion_goto(&b, &lim, (struct vec2){od.x, od.y}, &st), NBV_OK);
	assert_int_equal(sh.commands, before);
	assert_int_equal(motion_follow(&b, &lim, legs, MOTION_MAX_LEGS + 1, &st), NBV_EINVAL);
}

static void test_odometry_lost(void **state)
{
	(void)state;
	struct motion_stats st;
	sh.fail_odom_at = 30; /* mid-acceleration */
	assert_int_equal(motion_drive(&b, &lim, 2.0, &st), NBV_ETIMEDOUT);
	assert_int_equal(st.why, MOTION_BASE_ERROR);
	assert_int_equal(sh.quick_stops, 1);
	assert_int_equal(st.stopped_by, NBV_ETIMEDOUT);
	struct base_status bs;
	assert_int_equal(base_status(&b, &bs), NBV_OK);
	assert_true(bs.quick_stopped);
}

static void test_drive_fault(void **state)
{
	(void)state;
	struct motion_stats st;
	sh.fault_at = 20;
	assert_int_equal(motion_rotate_by(&b, &lim, 1.0, &st), NBV_ESTATE);
	assert_int_equal(sh.quick_stops, 1);
}

static void test_blocked(void **state)
{
	(void)state;
	struct motion_stats st;
	/* The wall stub at x = 8 is 6 m ahead (5.65 m to contact); ask for 8 m. The wheels
	 * stop at the wall while the command still asks for 0.5 m/s: a stall, noticed after
	 * stall_s (contact after about 12 s). */
	lim.timeout_s = 25.0;
	assert_int_equal(motion_drive(&b, &lim, 8.0, &st), NBV_ESAFETY);
	assert_int_equal(st.why, MOTION_STALLED);
	assert_string_equal(motion_why_name(st.why), "stalled");
	assert_int_equal(sh.quick_stops, 1);
	assert_true(sim_collisions(sim) > 0);
	double d = st.t_end_s - st.t_start_s;
	assert_true(d > 12.0 + lim.stall_s - 0.5 && d < 12.0 + lim.stall_s + 1.5);
	assert_true(sim_true_pose(sim).x < 8.0 - 0.29); /* never through the wall */
	/* without the stall check the move timeout ends it, on the base's clock */
	make_sim(true);
	lim.timeout_s = 25.0;
	lim.stall_s = 0;
	assert_int_equal(motion_drive(&b, &lim, 8.0, &st), NBV_ESAFETY);
	assert_int_equal(st.why, MOTION_TIMEOUT);
	assert_int_equal(sh.quick_stops, 1);
	d = st.t_end_s - st.t_start_s;
	assert_true(d > 25.0 && d < 25.1);
}

static void test_stop_request(void **state)
{
	(void)state;
	struct motion_stats st;
	static volatile sig_atomic_t stop_flag = 1;
	lim.stop_request = &stop_flag;
	assert_int_equal(motion_rotate_by(&b, &lim, 1.0, &st), NBV_ESAFETY);
	assert_int_equal(st.why, MOTION_STOP_REQUEST);
	assert_int_equal(sh.quick_stops, 1);
	/* bad limits never move the base */
	make_sim(true);
	lim.v_max_mps = 0;
	assert_int_equal(motion_drive(&b, &lim, 1.0, &st), NBV_EINVAL);
	motion_limits_default(&lim);
	assert_int_equal(motion_drive(&b, &lim, NAN, &st), NBV_EINVAL);
	assert_int_equal(sh.commands, 0);
}

static void test_halt(void **state)
{
	(void)state;
	struct motion_stats st;
	/* get moving at 0.4 m/s, then halt */
	for (int k = 0; k < 60; k++) {
		double v = fmin(0.4, 0.01 * (k + 1));
		assert_int_equal(sh_set(&sh, v, 0), NBV_OK);
		struct base_odom od;
		assert_int_equal(sh_read(&sh, &od, 100), NBV_OK);
	}
	sh.max_dv = 0;
	assert_int_equal(motion_halt(&b, &lim, &st), NBV_OK);
	check_rest();
	assert_true(st.path_m > 0.1); /* it braked at the limit, no jump to zero */
	check_limits();
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup(test_rotate, setup_exact),
		cmocka_unit_test_setup(test_drive, setup_exact),
		cmocka_unit_test_setup(test_goto_noisy_odometry, setup_noisy),
		cmocka_unit_test_setup(test_odometry_lost, setup_noisy),
		cmocka_unit_test_setup(test_drive_fault, setup_noisy),
		cmocka_unit_test_setup(test_blocked, setup_exact),
		cmocka_unit_test_setup(test_stop_request, setup_exact),
		cmocka_unit_test_setup(test_halt, setup_exact),
	};
	return cmocka_run_group_tests(tests, NULL, teardown_all);
}
