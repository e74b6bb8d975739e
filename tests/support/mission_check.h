/*
 * Whole-mission checks shared by the mission tests: run THE mission (firmware/mission.h,
 * the loop `nbvmap explore` runs) on the in-process simulator for one world, with the
 * outputs off, and assert the bounds of a case.
 */
#ifndef NBV_TEST_MISSION_CHECK_H
#define NBV_TEST_MISSION_CHECK_H

#include <stddef.h>
#include <stdint.h>

#include "core/mapper.h"
#include "firmware/config.h"
#include "firmware/mission.h"

struct mission_case {
	const char *world;
	enum explore_strategy strategy;
	enum mapper_motion_model motion;
	uint32_t step_limit;
	double min_coverage; /* of the reachable free area */
	double max_rms_m;    /* map error; <= 0: not asserted (known limit), printed */
	double max_pose_m;   /* final position error; <= 0: not asserted */
};

/*
 * The configuration of a case: every parameter at its default (as `nbvmap explore`),
 * then the world, strategy, motion model, step limit and seed given, quiet, and
 * outputs off unless out is non-NULL (then the files go there). Asserts (cmocka).
 */
void mission_case_config(const struct mission_case *e, uint64_t seed, const char *out,
			 struct nbv_config *c);
/* Open the simulated devices of c, run the mission, close them; the summary in *s.
 * Returns the mission's exit code. Asserts that the devices open (cmocka). */
int mission_case_run_config(const struct nbv_config *c, struct mission_summary *s);
/* One mission with the case's settings at seed 1; prints its numbers. */
void mission_case_run(const struct mission_case *e, struct mission_summary *s);
/* mission_case_run, then the case's bounds (cmocka asserts). arg: a mission_case. */
void mission_case_check(const void *arg);
/* Fill cmocka tests (test name "world/strategy/motion") for n cases; names has room for
 * n names of 96 characters. */
struct CMUnitTest;
void mission_case_tests(const struct mission_case *cases, size_t n, struct CMUnitTest *tests,
			char (*names)[96]);

#endif
