/*
 * ROS bags end to end with the built program and the real rosbag (python3-rosbag; the
 * tests that need it skip with the reason when it cannot be imported):
 * - a mission with --bag: rosbag.Bag reads every message, with the counts and poses
 *   run.jsonl implies (tests/ros/check_bag.py), `rosbag info` accepts it, and map.yaml
 *   read the way map_server reads it is the last /map message;
 * - the intel CARMEN log converted to bags by Python's rosbag (tests/ros/carmen_to_bag.py;
 *   plain, bz2 and lz4 chunks): `nbvmap match --bag` gives the numbers `--carmen` gives;
 * - a bag whose recorder died (unindexed), a truncated one, a missing topic: clear errors.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "tests/support/cmdrun.h"

static char dir[64], prog[256];
static const char *python;

static int setup(void **state)
{
	(void)state;
	python = cmdrun_python();
	return cmdrun_tmpdir(dir, sizeof dir, "rosbag") == 0 && cmdrun_prog(prog, sizeof prog) ? 0
											       : -1;
}

static int teardown(void **state)
{
	(void)state;
	return cmdrun_rmdir(dir);
}

#define run cmdrun

static void skip_without_rosbag(void)
{
	if (!cmdrun_have_rosbag())
		skip();
}

static void test_mission_bag(void **state)
{
	(void)state;
	assert_int_equal(run("%s explore --world office --out %s/m --bag %s/m.bag --quiet "
			     "2>/dev/null",
			     prog, dir, dir),
			 0);
	skip_without_rosbag();
	/* ... and map.yaml + map.pgm, loaded as map_server does, are the last /map */
	assert_int_equal(run("%s tests/ros/check_bag.py %s/m.bag --run %s/m/run.jsonl --defs "
			     "drivers/rosmsg_defs.c --map-yaml %s/m/map.yaml",
			     python, dir, dir, dir),
			 0);
	/* rosbag info, the CLI when installed, else its code through python */
	if (access("/usr/bin/rosbag", X_OK) == 0)
		assert_int_equal(run("/usr/bin/rosbag info %s/m.bag > %s/info.txt 2>&1", dir, dir),
				 0);
	else
		assert_int_equal(run("%s -c 'import sys, rosbag.rosbag_main as m; sys.argv = "
				     "[\"rosbag\", \"info\", \"%s/m.bag\"]; m.rosbagmain()' > "
				     "%s/info.txt 2>&1",
				     python, dir, dir),
				 0);
	assert_int_equal(run("grep -q 'sensor_msgs/LaserScan' %s/info.txt && ! grep -qi "
			     "'warn\\|error' %s/info.txt",
			     dir, dir),
			 0);
	/* a bag is an output: an unwritable path fails the start, with the reason */
	assert_int_equal(run("%s explore --world office --out %s/m2 --bag %s/no/such/dir/x.bag "
			     "--quiet 2>%s/err.txt",
			     prog, dir, dir, dir),
			 1);
	assert_int_equal(run("grep -q 'x.bag: cannot create' %s/err.txt", dir), 0);
}

/* --resume records a new bag and keeps the one recorded before it, byte for byte. */
static void test_resume_keeps_bag(void **state)
{
	(void)state;
	assert_int_equal(run("%s explore --world office --step_limit 2 --out %s/r --bag %s/r.bag "
			     "--quiet 2>/dev/null && cp %s/r.bag %s/first.bag",
			     prog, dir, dir, dir, dir),
			 0);
	assert_int_equal(run("%s explore --resume %s/r --quiet 2>%s/resume.txt", prog, dir, dir),
			 0);
	assert_int_equal(run("cmp %s/first.bag %s/r.1.bag", dir, dir), 0);
	assert_int_equal(run("grep -q 'kept as %s/r.1.bag' %s/resume.txt", dir, dir), 0);
	assert_int_equal(run("test -s %s/r.bag", dir), 0);
	/* a second resume keeps the second bag as r.2.bag; r.1.bag stays */
	assert_int_equal(run("%s explore --resume %s/r --quiet 2>/dev/null && test -s %s/r.2.bag "
			     "&& cmp %s/first.bag %s/r.1.bag",
			     prog, dir, dir, dir, dir),
			 0);
	skip_without_rosbag();
	assert_int_equal(run("%s match --bag %s/r.1.bag --quiet >/dev/null 2>&1 || %s -c 'import "
			     "rosbag; rosbag.Bag(\"%s/r.1.bag\").close()'",
			     prog, dir, python, dir),
			 0);
}

/* A mission killed with SIGKILL while recording: whatever its bag holds is whole steps,
 * readable after `rosbag reindex` (when the kill came before the end). */
static void test_killed_mission(void **state)
{
	(void)state;
	skip_without_rosbag();
	int rc = run("timeout -s KILL 1 %s explore --world maze --out %s/k --bag %s/k.bag --quiet "
		     "2>/dev/null",
		     prog, dir, dir);
	if (rc == 137 || rc == 128) { /* killed: the bag has no index */
		assert_int_equal(
			run("%s match --bag %s/k.bag 2>&1 | grep -q 'unindexed bag'", prog, dir),
			0);
		assert_int_equal(run("%s -c 'import rosbag; b = rosbag.Bag(\"%s/k.bag\", \"a\", "
				     "allow_unindexed=True); [0 for _ in b.reindex()]; b.close()' "
				     ">/dev/null 2>&1",
				     python, dir),
				 0);
		fprintf(stderr, "killed mission: bag reindexed\n");
	} else {
		assert_int_equal(rc, 0); /* finished first on a fast machine: a closed bag */
	}
	/* every step in the bag is whole: 4 scans a map, and at most one step behind the log */
	assert_int_equal(
		run("%s -c 'import json, rosbag; b = rosbag.Bag(\"%s/k.bag\"); "
		    "n = {t: 0 for t in (\"/scan\", \"/map\")}; "
		    "[n.__setitem__(t, n[t] + 1) for t, m, _ in b.read_messages() if t in n]; "
		    "s = sum(1 for l in open(\"%s/k/run.jsonl\") if "
		    "json.loads(l).get(\"type\") == \"step\"); print(\"bag steps\", "
		    "n[\"/map\"], \"log steps\", s); "
		    "exit(0 if n[\"/scan\"] == 4 * n[\"/map\"] and s - 1 <= n[\"/map\"] "
		    "<= s else 1)' >&2",
		    python, dir, dir),
		0);
}

/* The summary lines (without the timing line) and the trajectory of two match runs. */
static void same_match(const char *a, const char *b)
{
	assert_int_equal(run("bash -c 'diff <(sed -n 2,4p %s/%s.txt) <(sed -n 2,4p %s/%s.txt)' >&2",
			     dir, a, dir, b),
			 0);
	assert_int_equal(run("cmp %s/%s/traj.txt %s/%s/traj.txt", dir, a, dir, b), 0);
	/* per pair: the ICP result and its error columns (odometry theta may differ in the
	 * 6th decimal: a quaternion round trip) */
	assert_int_equal(run("bash -c 'diff <(cut -d\" \" -f1-5,10-12,16,17 %s/%s/pairs.txt) "
			     "<(cut -d\" \" -f1-5,10-12,16,17 %s/%s/pairs.txt)' >&2",
			     dir, a, dir, b),
			 0);
}

static void test_carmen_bag_match(void **state)
{
	(void)state;
	skip_without_rosbag();
	const char *log = "tests/data/carmen/intel-corrected.log.gz";
	assert_int_equal(run("%s match --carmen %s --out %s/c > %s/c.txt", prog, log, dir, dir), 0);
	static const char *const comp[] = {"none", "bz2", "lz4"};
	for (int i = 0; i < 3; i++) {
		assert_int_equal(run("%s tests/ros/carmen_to_bag.py %s %s/intel_%s.bag "
				     "--compression %s >/dev/null",
				     python, log, dir, comp[i], comp[i]),
				 0);
		char name[16];
		snprintf(name, sizeof name, "b_%s", comp[i]);
		assert_int_equal(run("%s match --bag %s/intel_%s.bag --out %s/%s > %s/%s.txt", prog,
				     dir, comp[i], dir, name, dir, name),
				 0);
		same_match("c", name);
	}
	assert_int_equal(run("grep -q '910 scans, 909 pairs' %s/b_lz4.txt", dir), 0);
	/* odometry as odom -> base_link on /tf instead of an Odometry topic */
	assert_int_equal(run("%s tests/ros/carmen_to_bag.py %s %s/intel_tf.bag --compression lz4 "
			     "--odom tf >/dev/null",
			     python, log, dir),
			 0);
	assert_int_equal(run("%s match --bag %s/intel_tf.bag --out %s/b_tf > %s/b_tf.txt", prog,
			     dir, dir, dir),
			 0);
	same_match("c", "b_tf");
	/* without the reference topic: errors against the odometry (ICP still runs) */
	assert_int_equal(
		run("%s match --bag %s/intel_none.bag --ref-topic /none --quiet >/dev/null", prog,
		    dir),
		0);
}

static void test_bad_bags(void **state)
{
	(void)state;
	skip_without_rosbag();
	/* a recorder that died before closing: the index is missing */
	assert_int_equal(run("%s -c 'import os, rosbag, genpy; from sensor_msgs.msg import "
			     "LaserScan; b = rosbag.Bag(\"%s/dead.bag\", \"w\"); "
			     "[b.write(\"/scan\", LaserScan(ranges=[1.0, 2.0, 3.0]), "
			     "genpy.Time(k + 1)) for k in range(5)]; b.flush(); os._exit(0)'",
			     python, dir),
			 0);
	assert_int_equal(run("%s match --bag %s/dead.bag 2>%s/e1.txt", prog, dir, dir), 2);
	assert_int_equal(run("grep -q 'unindexed bag.*rosbag reindex' %s/e1.txt", dir), 0);
	/* truncated in the middle */
	assert_int_equal(
		run("%s tests/ros/carmen_to_bag.py tests/data/carmen/intel-corrected.log.gz "
		    "%s/small.bag --limit 40 >/dev/null && head -c 30000 %s/small.bag > "
		    "%s/cut.bag",
		    python, dir, dir, dir),
		0);
	assert_int_equal(run("%s match --bag %s/cut.bag 2>%s/e2.txt", prog, dir, dir), 2);
	assert_int_equal(run("grep -q 'truncated' %s/e2.txt", dir), 0);
	/* the whole small bag reads; a topic that is not there is named */
	assert_int_equal(run("%s match --bag %s/small.bag --quiet >/dev/null", prog, dir), 0);
	assert_int_equal(
		run("%s match --bag %s/small.bag --scan-topic /nope 2>%s/e3.txt", prog, dir, dir),
		2);
	assert_int_equal(run("grep -q 'no sensor_msgs/LaserScan on /nope' %s/e3.txt", dir), 0);
	assert_int_equal(run("%s match --bag %s/none.bag 2>/dev/null", prog, dir), 2);
	assert_int_equal(run("%s match --bag %s/small.bag --carmen x 2>/dev/null", prog, dir), 2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_mission_bag),      cmocka_unit_test(test_resume_keeps_bag),
		cmocka_unit_test(test_carmen_bag_match), cmocka_unit_test(test_bad_bags),
		cmocka_unit_test(test_killed_mission),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
