/*
 * The simulator end to end through the device interfaces only: drive a scripted tour of
 * the office, scan at stops, and measure the scans against the ground truth. Points
 * placed with the TRUE pose are as good as the range noise; placed with odometry they
 * are worse; coverage grows with every stop.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/base.h"
#include "drivers/scanner.h"
#include "sim/metrics.h"
#include "sim/sim.h"
#include "sim/world.h"

#define MAX_PTS 20000

/*
 * Turn in place to heading th, then drive dist_m straight, with a P loop on the TRUE pose
 * (a perfect localiser: dead reckoning alone would veer into the corridor walls after
 * 25 rad of turning with the default odometry error, which is the point of mapping).
 */
static void go(struct sim *sm, const struct base *b, struct base_odom *od, double th, double dist_m)
{
	for (int k = 0; k < 1000; k++) {
		double e = geom_angle_diff(th, sim_true_pose(sm).theta);
		if (fabs(e) < 0.01 && fabs(od->omega_radps) < 0.02)
			break;
		base_set_velocity(b, 0.0, fmax(-1.0, fmin(1.0, 2.0 * e)));
		assert_int_equal(base_read_odom(b, od, 20), NBV_OK);
	}
	struct pose2 s = sim_true_pose(sm);
	for (int k = 0; k < 3000; k++) {
		struct pose2 t = sim_true_pose(sm);
		double left = dist_m - hypot(t.x - s.x, t.y - s.y);
		if (left < 0.005)
			break;
		double e = geom_angle_diff(th, t.theta);
		base_set_velocity(b, fmin(0.5, 1.0 * left + 0.02), 1.5 * e);
		assert_int_equal(base_read_odom(b, od, 20), NBV_OK);
	}
	base_stop(b);
	for (int k = 0; k < 60; k++)
		assert_int_equal(base_read_odom(b, od, 20), NBV_OK);
}

static void test_office_tour(void **state)
{
	(void)state;
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_load("sim/worlds/office.world", &w, &d), NBV_OK);
	struct sim_config c;
	sim_config_default(&c);
	c.seed = 2024;
	struct sim *s;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	struct scanner sc = sim_scanner(s);
	struct base b = sim_base(s);
	assert_int_equal(scanner_start(&sc), NBV_OK);
	assert_int_equal(base_enable(&b), NBV_OK);
	static struct vec2 truth_pts[MAX_PTS], odom_pts[MAX_PTS];
	size_t nt = 0, no = 0;
	struct base_odom od;
	assert_int_equal(base_read_odom(&b, &od, 20), NBV_OK);
	struct pose2 start = sim_true_pose(s);
	/* along the corridor (start 1.5, 5) to x = 15.5, four stops */
	double last_cov = 0.0;
	for (int stop = 0; stop < 4; stop++) {
		if (stop)
			go(s, &b, &od, 0.0, 4.5);
		/* four scans 90 degrees apart (SPEC 2.2) */
		for (int q = 0; q < 4; q++) {
			go(s, &b, &od, q * GEOM_PI / 2.0, 0.0);
			static struct scan scan;
			assert_int_equal(scanner_read(&sc, &scan, 20), NBV_OK);
			struct pose2 t = sim_true_pose(s);
			struct pose2 o = pose_compose(start, od.pose); /* odometry in world frame */
			nt += scan_to_points(&scan, &t, truth_pts + nt, MAX_PTS - nt, NULL);
			no += scan_to_points(&scan, &o, odom_pts + no, MAX_PTS - no, NULL);
		}
		double cov = sim_coverage_fraction(s);
		assert_true(cov > last_cov);
		last_cov = cov;
	}
	if (sim_collisions(s))
		print_message("collisions %u at %g %g\n", sim_collisions(s), sim_true_pose(s).x,
			      sim_true_pose(s).y);
	assert_int_equal(sim_collisions(s), 0);
	/* the robot went 13.5 m east along the corridor */
	struct pose2 t = sim_true_pose(s);
	assert_true(fabs(t.x - 15.0) < 0.3 && fabs(t.y - 5.0) < 0.3);
	/* truth-placed points: the range error N(0, 0.01) seen across the wall, i.e. times
	 * the cosine of the incidence angle: rms a little under 0.01, mean under 0.008 */
	struct sim_map_error et, eo;
	assert_int_equal(sim_map_error(w, truth_pts, nt, &et), NBV_OK);
	assert_true(nt > 2000);
	assert_true(et.mean_m > 0.003 && et.mean_m < 0.008);
	assert_true(et.rms_m > 0.005 && et.rms_m < 0.010);
	assert_true(et.max_m < 0.06);
	/* odometry-placed points are worse */
	assert_int_equal(sim_map_error(w, odom_pts, no, &eo), NBV_OK);
	assert_true(eo.mean_m > 5.0 * et.mean_m);
	/* the corridor and the rooms seen through the doors */
	struct sim_completeness ct;
	assert_int_equal(
		sim_completeness(w, sim_coverage(s), truth_pts, nt, SIM_COMPLETENESS_TOL_M, &ct),
		NBV_OK);
	assert_true(ct.fraction > 0.2 && ct.fraction < 0.9);
	assert_true(last_cov > 0.15 && last_cov < 0.9);
	/* virtual time ran: every cycle 20 ms */
	assert_true(fabs(sim_time_s(s) - 0.02 * (double)sim_steps(s)) < 1e-9);
	struct sim_pose_error pe = sim_pose_error(pose_compose(start, od.pose), t);
	/* dead reckoning alone drifts (here ~25 rad of turning, all one way) */
	assert_true(pe.dist_m > 0.05 && pe.dtheta_rad > 0.01);
	sim_destroy(s);
	sim_world_free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_office_tour),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
