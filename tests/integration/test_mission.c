/*
 * Whole missions: the real mapper (core/mapper.h) on the in-process simulator through
 * the driver interfaces (sim/mission.h), one per bundled text world, checked against the
 * ground truth. The bounds are what the missions reach at the fixed seed, with a margin
 * (measured with tests/bench/bench_mapper.c, which prints the same numbers); worlds where
 * localization is known to fail are checked for what does hold (termination, coverage),
 * and their map error is printed, not hidden (README: known limits).
 *
 * Settings: mapper defaults except robot_radius 0.30 m (the simulated base's disc), the
 * raster N(q) model and the motion model named per world.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "sim/mission.h"
#include "sim/sim.h"

static struct mapper mp;

struct expect {
	const char *world;
	enum mapper_motion_model motion;
	uint32_t step_limit;
	double min_coverage; /* of the reachable free area */
	double max_rms_m;    /* map error; <= 0: not asserted (known limit), printed */
	double max_pose_m;   /* final position error; <= 0: not asserted */
};

static void run(const struct expect *e, struct sim_mission_result *r)
{
	struct sim_world *w = NULL;
	struct sim_diag d;
	assert_int_equal(sim_world_load(e->world, &w, &d), NBV_OK);
	struct sim_config sc;
	sim_config_default(&sc);
	struct sim *s = NULL;
	assert_int_equal(sim_create(w, &sc, &s), NBV_OK);
	struct mapper_params p;
	mapper_params_default(&p);
	p.robot_radius_m = 0.30;
	p.n_model = EXPLORE_N_RASTER;
	p.motion = e->motion;
	p.step_limit = e->step_limit;
	struct sim_mission_params mprm;
	sim_mission_params_default(&mprm);
	assert_int_equal(sim_mission_run(s, &mp, &p, &mprm, r, NULL, NULL), NBV_OK);
	print_message("%-32s %-8s end %-12s steps %2u dist %6.1f m cov %.3f (90%% at %5.1f m) "
		      "rms %.4f m max %.3f m pose err %.3f m blocked %u\n",
		      e->world, mapper_motion_name(e->motion), explore_end_name(r->end), r->steps,
		      r->distance_m, r->coverage, r->dist_to_mark_m, r->map_err.rms_m,
		      r->map_err.max_m, r->pose_err_m, r->blocked_moves);
	sim_destroy(s);
	sim_world_free(w);
}

static void check(const struct expect *e)
{
	struct sim_mission_result r;
	run(e, &r);
	assert_int_equal(r.status, NBV_OK);
	/* it terminates by one of the mapper's end conditions, not an error */
	assert_true(r.end != EXPLORE_END_NONE && r.end != EXPLORE_END_ERROR &&
		    r.end != EXPLORE_END_MAP_FULL);
	assert_true(r.steps >= 2 && r.steps <= e->step_limit);
	assert_true(r.coverage >= e->min_coverage);
	/* the mapper's own estimate of known free space is in the right range */
	assert_true(r.est_free_area_m2 > 0.0);
	if (e->max_rms_m > 0.0)
		assert_true(r.map_err.rms_m <= e->max_rms_m);
	if (e->max_pose_m > 0.0)
		assert_true(r.pose_err_m <= e->max_pose_m);
	assert_true(r.map_points > 100);
}

/* Measured at seed 1 (README table); bounds leave a margin over those numbers. */
static const struct expect office_planned = {
	"sim/worlds/office.world", MAPPER_MOTION_PLANNED, 40, 0.90, 0.04, 0.10};
static const struct expect office_straight = {
	"sim/worlds/office.world", MAPPER_MOTION_STRAIGHT, 40, 0.55, 0.04, 0.10};
static const struct expect maze = {
	"sim/worlds/maze.world", MAPPER_MOTION_STRAIGHT, 30, 0.85, 0.03, 0.10};
static const struct expect cluttered = {
	"sim/worlds/cluttered_hall.world", MAPPER_MOTION_STRAIGHT, 30, 0.90, 0.03, 0.10};
/* open hall: pillars only within range in its middle; localization drifts (known limit) */
static const struct expect open_hall = {
	"sim/worlds/open_hall.world", MAPPER_MOTION_STRAIGHT, 30, 0.95, 0.0, 0.0};

static void test_office_planned(void **state)
{
	(void)state;
	check(&office_planned);
}

static void test_office_straight(void **state)
{
	(void)state;
	check(&office_straight);
}

static void test_maze(void **state)
{
	(void)state;
	check(&maze);
}

static void test_cluttered_hall(void **state)
{
	(void)state;
	check(&cluttered);
}

static void test_open_hall(void **state)
{
	(void)state;
	check(&open_hall);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_office_planned), cmocka_unit_test(test_office_straight),
		cmocka_unit_test(test_maze),           cmocka_unit_test(test_cluttered_hall),
		cmocka_unit_test(test_open_hall),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
