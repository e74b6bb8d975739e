/*
 * Whole-mission checks shared by the mission tests: run the real mapper on the
 * in-process simulator (sim/mission.h) for one world and assert the bounds of a case.
 */
#ifndef NBV_TEST_MISSION_CHECK_H
#define NBV_TEST_MISSION_CHECK_H

#include <stdint.h>

#include "core/mapper.h"
#include "sim/mission.h"

struct mission_case {
	const char *world;
	enum explore_strategy strategy;
	enum mapper_motion_model motion;
	uint32_t step_limit;
	double min_coverage; /* of the reachable free area */
	double max_rms_m;    /* map error; <= 0: not asserted (known limit), printed */
	double max_pose_m;   /* final position error; <= 0: not asserted */
};

/* One mission with the case's settings (mapper defaults, robot_radius 0.30 m as the
 * simulated base, raster N model); prints its numbers. Asserts setup (cmocka). */
void mission_case_run(const struct mission_case *e, struct sim_mission_result *r);
/* mission_case_run, then the case's bounds (cmocka asserts). arg: a mission_case. */
void mission_case_check(const void *arg);
/* Fill cmocka tests (test name "world/strategy/motion") for n cases; names has room for
 * n names of 96 characters. */
struct CMUnitTest;
void mission_case_tests(const struct mission_case *cases, size_t n, struct CMUnitTest *tests,
			char (*names)[96]);

#endif
