/*
 * Whole missions: the real mapper (core/mapper.h) on the in-process simulator through
 * the driver interfaces (sim/mission.h), one per bundled text world and the baseline
 * strategies on one of them (test_mission_maps.c: the map_server worlds), checked
 * against the
 * ground truth. The bounds are what the missions reach at the fixed seed, with a margin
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

#include "core/mapper.h"
#include "tests/support/mission_check.h"

/*
 * The test runs seed 1; every bound holds for seeds 1, 2 and 3 (measured: README), so it
 * states what the mapper reaches, not one lucky trajectory. 0 = not asserted (known
 * limit, printed).
 */
#define J        EXPLORE_STRAT_J
#define STRAIGHT MAPPER_MOTION_STRAIGHT
#define PLANNED  MAPPER_MOTION_PLANNED
static const struct mission_case cases[] = {
	/* office: 0.95 / 0.97 / 0.48 over the seeds (the third ends in a room it cannot
	 * leave by straight moves and pullable paths) */
	{"sim/worlds/office.world", J, STRAIGHT, 40, 0.45, 0.05, 0.10},
	/* maze: 0.99 / 0.09 / 0.71: the straight model's dead ends; map and pose asserted */
	{"sim/worlds/maze.world", J, STRAIGHT, 30, 0.05, 0.025, 0.05},
	{"sim/worlds/cluttered_hall.world", J, PLANNED, 30, 0.90, 0.025, 0.06},
	{"sim/worlds/cluttered_hall.world", J, STRAIGHT, 30, 0.95, 0.03, 0.05},
	/* open hall: only pillars within range in its middle; localization drifts (limit) */
	{"sim/worlds/open_hall.world", J, STRAIGHT, 30, 0.95, 0.0, 0.0},
	/* the baselines behind the same interface */
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_GB, STRAIGHT, 30, 0.95, 0.02, 0.05},
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_FRONTIER, STRAIGHT, 30, 0.95, 0.025,
	 0.05},
	{"sim/worlds/cluttered_hall.world", EXPLORE_STRAT_RANDOM, STRAIGHT, 30, 0.65, 0.03, 0.05},
};

int main(void)
{
	enum { N = sizeof(cases) / sizeof(cases[0]) };
	static char names[N][96];
	struct CMUnitTest tests[N];
	mission_case_tests(cases, N, tests, names);
	return cmocka_run_group_tests(tests, NULL, NULL);
}
