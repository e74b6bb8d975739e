/*
 * Whole missions on the bundled map_server (PGM) worlds: the real mapper on the
 * in-process simulator (see test_mission.c for the text worlds), checked against the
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
 * The test runs seed 1; the bounds are seed 1's numbers (in the comments, as `nbvmap
 * explore` prints them: the same loop) with a margin. 0 = not asserted (known limit,
 * printed).
 */
#define J        EXPLORE_STRAT_J
#define STRAIGHT MAPPER_MOTION_STRAIGHT
#define PLANNED  MAPPER_MOTION_PLANNED
static const struct mission_case cases[] = {
	/* the cave: 1.000 coverage, rms 7 .. 15 mm over the strategies */
	{"sim/worlds/stage_cave.yaml", J, STRAIGHT, 30, 0.98, 0.015, 0.03},
	{"sim/worlds/stage_cave.yaml", J, PLANNED, 30, 0.98, 0.015, 0.03},
	{"sim/worlds/stage_cave.yaml", EXPLORE_STRAT_GB, STRAIGHT, 30, 0.98, 0.015, 0.03},
	{"sim/worlds/stage_cave.yaml", EXPLORE_STRAT_FRONTIER, STRAIGHT, 30, 0.98, 0.015, 0.03},
	{"sim/worlds/stage_cave.yaml", EXPLORE_STRAT_RANDOM, STRAIGHT, 30, 0.98, 0.02, 0.03},
	/* autolab: 0.993, rms 65 mm, pose error 6 mm */
	{"sim/worlds/stage_autolab.yaml", J, STRAIGHT, 30, 0.90, 0.10, 0.05},
	/* corridor: 0.994, rms 12 mm, pose error 20 mm (35 / 65 mm before the estimated
	 * localization) */
	{"sim/worlds/explorebench_corridor.yaml", J, STRAIGHT, 30, 0.95, 0.03, 0.05},
	/* the loop's long featureless corridors: rms 0.17 m, drift (limit; 0.35 m before) */
	{"sim/worlds/explorebench_loop.yaml", J, STRAIGHT, 30, 0.95, 0.25, 0.0},
	/* the room's long bare walls: 0.990 (47 steps), rms 153 mm */
	{"sim/worlds/explorebench_room_with_corner.yaml", J, STRAIGHT, 60, 0.85, 0.30, 0.0},
	/* the hospital's doors are narrower than robot + margin: the start wing only */
	{"sim/worlds/stage_hospital_section.yaml", J, STRAIGHT, 30, 0.04, 0.035, 0.05},
};
int main(void)
{
	enum { N = sizeof(cases) / sizeof(cases[0]) };
	static char names[N][96];
	struct CMUnitTest tests[N];
	mission_case_tests(cases, N, tests, names);
	return cmocka_run_group_tests(tests, NULL, NULL);
}
