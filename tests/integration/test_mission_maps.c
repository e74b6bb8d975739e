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

/* Measured at seed 1 (README table); bounds leave a margin over those numbers. */
#define J        EXPLORE_STRAT_J
#define STRAIGHT MAPPER_MOTION_STRAIGHT
static const struct mission_case cases[] = {
	/* map_server worlds */
	{"sim/worlds/stage_cave.yaml", J, STRAIGHT, 30, 0.95, 0.02, 0.05},
	{"sim/worlds/stage_autolab.yaml", J, STRAIGHT, 30, 0.95, 0.10, 0.10},
	{"sim/worlds/explorebench_corridor.yaml", J, STRAIGHT, 30, 0.95, 0.06, 0.10},
	/* the loop's long featureless corridors and the room's long walls: drift (limit) */
	{"sim/worlds/explorebench_loop.yaml", J, STRAIGHT, 30, 0.95, 0.0, 0.0},
	{"sim/worlds/explorebench_room_with_corner.yaml", J, STRAIGHT, 30, 0.90, 0.0, 0.0},
	/* the hospital's doors are narrower than robot + margin: the start wing only */
	{"sim/worlds/stage_hospital_section.yaml", J, STRAIGHT, 30, 0.03, 0.03, 0.10},
};
int main(void)
{
	enum { N = sizeof(cases) / sizeof(cases[0]) };
	static char names[N][96];
	struct CMUnitTest tests[N];
	mission_case_tests(cases, N, tests, names);
	return cmocka_run_group_tests(tests, NULL, NULL);
}
