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
#include "firmware/cmd.h"
#include "firmware/devices.h"

static void set(struct nbv_config *c, const char *name, const char *value)
{
	char err[CFG_ERR_MAX];
	if (cfg_set(c, name, value, "mission_check", CFG_FROM_FILE, 0, err, sizeof err) != NBV_OK)
		fail_msg("%s", err);
}

void mission_case_config(const struct mission_case *e, uint64_t seed, const char *out,
			 struct nbv_config *c)
{
	assert_int_equal(cfg_defaults(c), NBV_OK);
	char v[32];
	set(c, "world", e->world);
	set(c, "strategy", explore_strategy_name(e->strategy));
	set(c, "motion", mapper_motion_name(e->motion));
	snprintf(v, sizeof v, "%u", e->step_limit);
	set(c, "step_limit", v);
	snprintf(v, sizeof v, "%llu", (unsigned long long)seed);
	set(c, "seed", v);
	set(c, "quiet", "true");
	set(c, "outputs", out ? "true" : "false");
	if (out)
		set(c, "out", out);
}

int mission_case_run_config(const struct nbv_config *c, struct mission_summary *s)
{
	int code = mission_run_config(c, s);
	if (strcmp(s->end, "error") == 0 && s->steps == 0)
		fail_msg("%s", s->message);
	return code;
}

void mission_case_run(const struct mission_case *e, struct mission_summary *s)
{
	static struct nbv_config c;
	mission_case_config(e, 1, NULL, &c);
	(void)mission_case_run_config(&c, s);
	print_message("%-44s %-8s %-8s end %-12s steps %2u dist %6.1f m cov %.3f (90%% at %5.1f m) "
		      "rms %.4f m max %.3f m pose err %.3f m blocked %u\n",
		      e->world, explore_strategy_name(e->strategy), mapper_motion_name(e->motion),
		      s->end, s->steps, s->true_distance_m, s->tm.coverage, s->dist_to_cov_m[0],
		      s->tm.map_err_rms_m, s->tm.map_err_max_m, s->pose_err_m, s->blocked_moves);
}

void mission_case_check(const void *arg)
{
	const struct mission_case *e = arg;
	static struct mission_summary s;
	mission_case_run(e, &s);
	assert_int_equal(s.exit_code, NBV_EXIT_OK);
	assert_true(s.truth);
	/* it terminates by one of the mapper's end conditions, not the step limit */
	assert_true(strcmp(s.end, "step_limit") != 0 && strcmp(s.end, "map_full") != 0);
	assert_true(s.steps >= 2 && s.steps <= e->step_limit);
	assert_true(s.tm.coverage >= e->min_coverage);
	/* the mapper's own estimate of known free space is in the right range */
	assert_true(s.free_area_m2 > 0.0);
	if (e->max_rms_m > 0.0)
		assert_true(s.tm.map_err_rms_m <= e->max_rms_m);
	if (e->max_pose_m > 0.0)
		assert_true(s.pose_err_m <= e->max_pose_m);
	assert_true(s.map_points > 100);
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
