/*
 * nbvmap slam on a real CARMEN log (ACES, 440 scans, loops): the graph with loop closures
 * against the log's corrected poses, the same run without closures, determinism, and
 * the error path.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/slam.h"

#define LOG "tests/data/carmen/aces-corrected.log.gz"
/* Measured 0.116 m (README); the target is 0.05 m, not reached yet. */
#define ATE_MAX_M 0.15

static struct slam_run run;
static struct pose2 first[GRAPH_MAX_NODES];

static void test_aces_loops_close(void **state)
{
	(void)state;
	slam_params_default(&run.p);
	run.p.loops = false;
	assert_int_equal(slam_log(&run, LOG), NBV_OK);
	slam_truth(&run);
	double ate_open = run.st.ate_m;
	slam_params_default(&run.p);
	assert_int_equal(slam_log(&run, LOG), NBV_OK);
	slam_truth(&run);
	const struct slam_stats *st = &run.st;
	printf("aces: %u nodes, %u loops (%u tried, %u ambiguous), ATE %.4f m (open loop %.4f m, "
	       "odometry %.4f m), RPE 1 m %.4f m, 10 m %.4f m\n",
	       st->nodes, st->loops_added, st->loops_tried, st->loops_ambiguous, st->ate_m,
	       ate_open, st->ate_odo_m, st->rpe1_m, st->rpe10_m);
	assert_int_equal(st->scans, 440);
	assert_true(st->nodes > 300);
	assert_true(st->loops_added > 20);
	/* the reference is itself a SLAM estimate (~2 cm): loose bounds, but the closures
	 * must pull the open-loop drift back */
	assert_true(st->ate_m < ATE_MAX_M);
	assert_true(st->ate_m < ate_open / 3.0);
	assert_true(st->rpe10_m < 0.25);
	for (uint32_t k = 0; k < run.g.n_nodes; k++)
		first[k] = run.g.node[k].pose;
	/* determinism: the same log gives the same graph */
	assert_int_equal(slam_log(&run, LOG), NBV_OK);
	for (uint32_t k = 0; k < run.g.n_nodes; k++)
		assert_memory_equal(&first[k], &run.g.node[k].pose, sizeof(struct pose2));
}

static void test_missing_log(void **state)
{
	(void)state;
	slam_params_default(&run.p);
	assert_int_equal(slam_log(&run, "tests/data/carmen/no-such.log"), NBV_ENOENT);
	assert_non_null(strstr(run.err, "no-such.log"));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_aces_loops_close),
		cmocka_unit_test(test_missing_log),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
