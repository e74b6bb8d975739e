/*
 * Loop closure in the mission (core/obsgraph.h through the mapper): the ring corridor at
 * r_max 8 m, seed 1, the program's defaults with --loop true (off by default). The simulated
 * odometry alone is metres off by the time the robot is back at the start (its heading drift,
 * sim_odom_*); the mapper's localization against the map keeps the estimate within 2 cm, and
 * the graph closes the loop (a correlative + ICP closure to node 0, 7.5 mm off the truth).
 * Asserted: a closure is added; the map with the graph is within 2 cm RMS of the true walls
 * and no worse than without it (1 mm: the closure agrees with the estimates, the graph must
 * not bend a chain the localization had right, which the first designs did: 36 mm); a wrong
 * closure injected at step 15 (1 m / 10 deg off, as confident as a real one) leaves the map
 * within 1 cm RMS of the run without it; the same seed gives the same map.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "firmware/config.h"
#include "firmware/mission.h"
#include "tests/support/mission_check.h"

static const struct mission_case ring = {
	"ring_corridor", EXPLORE_STRAT_J, MAPPER_MOTION_STRAIGHT, 40, 0.95, 0.0, 0.0};

static struct pmap map_on;

static void run(const char *loop, const char *inject, struct mission_summary *s)
{
	struct nbv_config c;
	char err[CFG_ERR_MAX];
	mission_case_config(&ring, 1, NULL, &c);
	assert_int_equal(cfg_set(&c, "loop", loop, "test", CFG_FROM_FILE, 0, err, sizeof err),
			 NBV_OK);
	assert_int_equal(cfg_set(&c, "r_max_m", "8", "test", CFG_FROM_FILE, 0, err, sizeof err),
			 NBV_OK);
	assert_int_equal(
		cfg_set(&c, "loop_inject", inject, "test", CFG_FROM_FILE, 0, err, sizeof err),
		NBV_OK);
	(void)mission_case_run_config(&c, s);
	printf("loop %s, inject %s: %s, %u steps, map rms %.1f mm, pose error %.1f mm, %u "
	       "closures\n",
	       loop, inject, s->message, s->steps, s->tm.map_err_rms_m * 1e3, s->pose_err_m * 1e3,
	       mission_mapper()->og.loops);
}

/* RMS distance of a's points to their nearest in b (capped at 1 m). */
static double map_diff(const struct pmap *a, const struct pmap *b)
{
	double s = 0.0;
	for (uint32_t i = 0; i < a->n; i++) {
		double d2 = 1.0;
		if (pmap_nearest(b, a->pts[i].x, a->pts[i].y, 1.0, PMAP_NIL, &d2) < 0)
			d2 = 1.0;
		s += d2;
	}
	return a->n ? sqrt(s / a->n) : 1.0;
}

static void copy_map(struct pmap *dst, const struct pmap *src)
{
	pmap_init(dst, src->cell_m);
	for (uint32_t i = 0; i < src->n; i++)
		(void)pmap_add(dst, src->pts[i].x, src->pts[i].y, src->pts[i].sigma);
}

static void test_ring_loop(void **state)
{
	(void)state;
	static struct mission_summary on, off, again, wrong;
	run("false", "0", &off);
	run("true", "0", &on);
	uint32_t loops = mission_mapper()->og.loops;
	copy_map(&map_on, &mission_mapper()->global);
	run("true", "0", &again);
	run("true", "15", &wrong);
	double d = map_diff(&mission_mapper()->global, &map_on);
	printf("wrong closure at step 15: map %.1f mm RMS from the run without it\n", d * 1e3);
	assert_true(on.tm.coverage >= 0.95);
	assert_true(loops >= 1);
	assert_true(on.tm.map_err_rms_m <= 0.02);
	assert_true(on.tm.map_err_rms_m <= off.tm.map_err_rms_m + 0.001);
	assert_true(d <= 0.01);
	assert_true(wrong.tm.map_err_rms_m <= on.tm.map_err_rms_m + 0.01);
	/* determinism per seed */
	assert_int_equal(on.steps, again.steps);
	assert_int_equal(on.map_points, again.map_points);
	assert_true(on.tm.map_err_rms_m == again.tm.map_err_rms_m);
	assert_true(on.pose_err_m == again.pose_err_m);
}

int main(void)
{
	const struct CMUnitTest tests[] = {cmocka_unit_test(test_ring_loop)};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
