/*
 * Whole missions: the real mapper (core/mapper.h) on the in-process simulator through
 * the mission loop of `nbvmap explore` (firmware/mission.h), one per bundled text world and the
 * baseline strategies on one of them (test_mission_maps.c: the map_server worlds), checked against
 * the ground truth. The bounds are what the missions reach at the fixed seed, with a margin
 * (measured with tests/bench/bench_mapper.c, which prints the same numbers); worlds where
 * localization is known to fail are checked for what does hold (termination, coverage),
 * and their map error is printed, not hidden (README: known limits).
 *
 * Settings (tests/support/mission_check.c): mapper defaults except robot_radius 0.30 m
 * (the simulated base's disc), the raster N(q) model, and the strategy and motion model
 * named per case.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/mapper.h"
#include "firmware/cmd.h"
#include "tests/support/json_check.h"
#include "tests/support/mission_check.h"

/*
 * The test runs seed 1; the bounds are seed 1's numbers (in the comments, as `nbvmap
 * explore --world W --strategy S --motion M --step_limit N` prints them: the same loop)
 * with a margin. make bench (bench_explore) has the spread over seeds. 0 = not asserted
 * (known limit, printed).
 */
#define J        EXPLORE_STRAT_J
#define STRAIGHT MAPPER_MOTION_STRAIGHT
#define PLANNED  MAPPER_MOTION_PLANNED
static const struct mission_case cases[] = {
	/* office: 0.973, rms 52 mm (27 mm before the estimated localization: its heading drifts
	 * along the corridor, README), no blocked move */
	/* 41 steps with the end-of-mission survey of issue 13 (it drives on to the frontiers
	 * left when the mapper is done) */
	{"sim/worlds/office.world", J, STRAIGHT, 50, 0.90, 0.065, 0.10},
	/* maze: 0.976, rms 13 mm, final pose error 0.02 m */
	{"sim/worlds/maze.world", J, STRAIGHT, 30, 0.80, 0.03, 0.10},
	/* 0.998, rms 6 mm */
	{"sim/worlds/cluttered_hall.world", J, PLANNED, 30, 0.95, 0.015, 0.03},
	/* 1.000, rms 9 mm */
	{"sim/worlds/cluttered_hall.world", J, STRAIGHT, 30, 0.95, 0.02, 0.04},
	/* open hall: only pillars within range in its middle; localization drifts (limit):
	 * rms 0.20 m */
	{"sim/worlds/open_hall.world", J, STRAIGHT, 30, 0.95, 0.0, 0.0},
	/* the baselines behind the same interface: gb 1.000, rms 11 mm; frontier 1.000 (30
	 * steps), rms 6 mm; random 1.000, rms 6 mm */
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_GB, STRAIGHT, 30, 0.95, 0.02, 0.06},
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_FRONTIER, STRAIGHT, 45, 0.95, 0.015,
	 0.03},
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_RANDOM, STRAIGHT, 60, 0.65, 0.02, 0.03},
};

static char jbuf[1 << 16];

/* The number at key in the JSON object text s[0..n) (a nested object: "truth.coverage"). */
static double jnum(const char *s, size_t n, const char *key)
{
	char k[64];
	snprintf(k, sizeof k, "%s", key);
	char *dot = strchr(k, '.');
	size_t vl;
	if (dot) {
		*dot = '\0';
		const char *o = json_find_key(s, n, k, &vl);
		if (!o)
			fail_msg("summary.json: no %s", k);
		return jnum(o, vl, dot + 1);
	}
	const char *v = json_find_key(s, n, k, &vl);
	if (!v)
		fail_msg("summary.json: no %s", key);
	return strncmp(v, "null", 4) == 0 ? -1.0 : strtod(v, NULL);
}

/*
 * One code path: the program users run (`nbvmap explore`, with its outputs) and the
 * in-process mission the tests and `make bench` run (outputs off) give the same summary
 * for a world and seed, to the printed precision.
 */
static void test_same_loop_as_explore(void **state)
{
	(void)state;
	char dir[] = "/tmp/nbv_test_mission_XXXXXX";
	assert_non_null(mkdtemp(dir));
	const char *b = getenv("NBV_BUILD");
	char cmd[512];
	snprintf(cmd, sizeof cmd,
		 "'%s/nbvmap' explore --world sim/worlds/cluttered_hall.world --strategy gb "
		 "--seed 2 --step_limit 30 --quiet --out '%s/run' 2>/dev/null",
		 b && b[0] ? b : "build", dir);
	int st = system(cmd);
	assert_true(WIFEXITED(st));
	assert_int_equal(WEXITSTATUS(st), 0);
	char path[128];
	snprintf(path, sizeof path, "%s/run/summary.json", dir);
	FILE *f = fopen(path, "rb");
	assert_non_null(f);
	size_t n = fread(jbuf, 1, sizeof jbuf - 1, f);
	fclose(f);
	jbuf[n] = '\0';
	assert_true(json_check(jbuf, n));

	const struct mission_case e = {"sim/worlds/cluttered_hall.world",
				       EXPLORE_STRAT_GB,
				       MAPPER_MOTION_STRAIGHT,
				       30,
				       0,
				       0,
				       0};
	static struct nbv_config c;
	static struct mission_summary s;
	mission_case_config(&e, 2, NULL, &c);
	assert_int_equal(mission_case_run_config(&c, &s), NBV_EXIT_OK);
	assert_int_equal((long)jnum(jbuf, n, "steps"), (long)s.steps);
	assert_int_equal((long)jnum(jbuf, n, "map_points"), (long)s.map_points);
	assert_int_equal((long)jnum(jbuf, n, "blocked_moves"), (long)s.blocked_moves);
	assert_true(fabs(jnum(jbuf, n, "distance_m") - s.distance_m) < 1e-6);
	assert_true(fabs(jnum(jbuf, n, "truth.coverage") - s.tm.coverage) < 1e-9);
	assert_true(fabs(jnum(jbuf, n, "truth.distance_m") - s.true_distance_m) < 1e-6);
	assert_true(fabs(jnum(jbuf, n, "truth.dist_to_90_m") - s.dist_to_cov_m[0]) < 1e-6);
	assert_true(fabs(jnum(jbuf, n, "truth.map_err_rms_m") - s.tm.map_err_rms_m) < 1e-9);
	assert_int_equal((long)jnum(jbuf, n, "truth.collisions"), (long)s.tm.collisions);
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	assert_int_equal(system(cmd), 0);
}

/*
 * A big hall at r_max 4 m: from its middle the scanner sees no wall at all. That is an
 * observation (free space up to noecho_free_m, the alignment falls back to odometry), not
 * an internal error: the mission goes on, seeds 1-3.
 */
static void test_empty_hall_short_range(void **state)
{
	(void)state;
	const struct mission_case e = {"sim/worlds/open_hall.world", J, STRAIGHT, 30, 0, 0, 0};
	static struct nbv_config c;
	static struct mission_summary s;
	for (uint64_t seed = 1; seed <= 3; seed++) {
		mission_case_config(&e, seed, NULL, &c);
		c.r_max_m = 4.0;
		assert_int_equal(mission_case_run_config(&c, &s), NBV_EXIT_OK);
		assert_string_not_equal(s.end, "error");
		assert_true(s.steps > 2);
	}
}

int main(void)
{
	enum { N = sizeof(cases) / sizeof(cases[0]) };
	static char names[N][96];
	struct CMUnitTest tests[N + 2];
	mission_case_tests(cases, N, tests, names);
	tests[N] = (struct CMUnitTest){"same_loop_as_explore", test_same_loop_as_explore, NULL,
				       NULL, NULL};
	tests[N + 1] = (struct CMUnitTest){"empty_hall_short_range", test_empty_hall_short_range,
					   NULL, NULL, NULL};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
