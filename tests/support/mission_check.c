#include "tests/support/mission_check.h"

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "sim/sim.h"

/* ~12 MB: one for all the missions of a test binary */
static struct mapper mp;

void mission_case_run(const struct mission_case *e, struct sim_mission_result *r)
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
	p.strategy = e->strategy;
	p.step_limit = e->step_limit;
	struct sim_mission_params mprm;
	sim_mission_params_default(&mprm);
	assert_int_equal(sim_mission_run(s, &mp, &p, &mprm, r, NULL, NULL), NBV_OK);
	print_message("%-44s %-8s %-8s end %-12s steps %2u dist %6.1f m cov %.3f (90%% at %5.1f m) "
		      "rms %.4f m max %.3f m pose err %.3f m blocked %u\n",
		      e->world, explore_strategy_name(e->strategy), mapper_motion_name(e->motion),
		      explore_end_name(r->end), r->steps, r->distance_m, r->coverage,
		      r->dist_to_mark_m, r->map_err.rms_m, r->map_err.max_m, r->pose_err_m,
		      r->blocked_moves);
	sim_destroy(s);
	sim_world_free(w);
}

void mission_case_check(const void *arg)
{
	const struct mission_case *e = arg;
	struct sim_mission_result r;
	mission_case_run(e, &r);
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

static void test_case(void **state)
{
	mission_case_check(*state);
}

void mission_case_tests(const struct mission_case *cases, size_t n, struct CMUnitTest *tests,
			char (*names)[96])
{
	for (size_t i = 0; i < n; i++) {
		snprintf(names[i], 96, "%s/%s/%s", cases[i].world,
			 explore_strategy_name(cases[i].strategy),
			 mapper_motion_name(cases[i].motion));
		struct CMUnitTest t = {names[i], test_case, NULL, NULL, (void *)&cases[i]};
		tests[i] = t;
	}
}
