/*
 * nbvmap slam: the pose graph with loop closure over a recorded CARMEN log
 * (firmware/slam.h); with --truth, trajectory errors against the log's poses.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "firmware/slam.h"

static struct slam_run run; /* ~30 MB: static, not on the stack */

static void slam_usage(FILE *fp)
{
	fprintf(fp, "usage: nbvmap slam --carmen FILE[.gz] [--out DIR] [--truth] [options]\n"
		    "  Builds a pose graph over a CARMEN log (FLASER/ODOM): a node every 0.5 m or\n"
		    "  15 deg of travel, odometry and scan-matching edges, loop closures\n"
		    "  (correlative search, then ICP; robust kernel), optimized.\n"
		    "  --carmen FILE     log to read (plain or gzip)\n"
		    "  --out DIR         write map.txt, map.svg, traj.txt, summary.json\n"
		    "  --truth           compare with the log's (corrected) poses: ATE, RPE\n"
		    "  --no_loops        odometry and scan matching only\n"
		    "  --node_dist_m M   travel between nodes (default 0.5)\n"
		    "  --local_nodes N   nodes of the local map a scan is matched to (default 10)\n"
		    "  --loop_radius_m M loop candidates within M metres (default 4)\n"
		    "  --r_max_m M       ignore ranges above M metres (default 40)\n"
		    "  --max_range_m M   ranges >= M are 'no echo' (default 80)\n"
		    "  (dashes and underscores alike; --r-max, --max-range, --node-dist,\n"
		    "  --loop-radius are accepted too)\n"
		    "  --limit N         only the first N scans\n"
		    "  --quiet           print only the summary line\n"
		    "exit codes: 0 done, 1 outputs not written, 2 usage or missing / corrupt\n"
		    "  input (a bad line, a broken or cut gzip stream)\n");
}

int cmd_slam(int argc, char **argv)
{
	const char *log = NULL, *out = NULL;
	bool quiet = false, truth = false;
	slam_params_default(&run.p);
	const struct cmd_optdef opts[] = {
		{"quiet", NULL, CMD_SET, &quiet, 0, 0},
		{"truth", NULL, CMD_SET, &truth, 0, 0},
		{"no_loops", NULL, CMD_CLEAR, &run.p.loops, 0, 0},
		{"carmen", NULL, CMD_STR, &log, 0, 0},
		{"out", NULL, CMD_STR, &out, 0, 0},
		{"node_dist_m", "node_dist", CMD_NUM, &run.p.node_dist_m, 0.01, 100},
		{"local_nodes", NULL, CMD_UINT, &run.p.local_nodes, 1, 64},
		{"loop_radius_m", "loop_radius", CMD_NUM, &run.p.loop_radius_m, 0.1, 100},
		{"r_max_m", "r_max", CMD_NUM, &run.p.r_max_m, 0.1, 1000},
		{"max_range_m", "max_range", CMD_NUM, &run.p.max_range_m, 0.1, 1000},
		{"limit", NULL, CMD_UINT, &run.p.limit, 0, 1e9},
	};
	int pr =
		cmd_parse("slam", argc, argv, opts, sizeof opts / sizeof opts[0], NULL, slam_usage);
	if (pr >= 0)
		return pr;
	if (!log) {
		fprintf(stderr, "nbvmap slam: --carmen FILE is required\n");
		slam_usage(stderr);
		return NBV_EXIT_USAGE;
	}
	int rc = slam_log(&run, log);
	if (rc == NBV_ENOENT || rc == NBV_EPARSE) {
		fprintf(stderr, "nbvmap slam: %s\n", run.err);
		return NBV_EXIT_USAGE; /* missing or corrupt input */
	}
	if (rc == NBV_EFULL)
		fprintf(stderr, "nbvmap slam: warning: %s\n", run.err);
	if (truth)
		slam_truth(&run);
	const struct slam_stats *st = &run.st;
	if (!quiet) {
		printf("log %s: %u scans, %u nodes, %u edges\n", log, st->scans, st->nodes,
		       st->edges);
		printf("localization: %u ICP, %u correlative + ICP, %u odometry only (%u failed "
		       "the chi-square gate)\n",
		       st->icp_ok, st->corr_ok, st->odo_only, st->gate_fail);
		printf("loop closures: %u tried, %u ambiguous, %u added, %u down-weighted (and %u "
		       "odometry edges); %u optimizations, max %.1f ms, total %.1f ms; run %.2f "
		       "s\n",
		       st->loops_tried, st->loops_ambiguous, st->loops_added,
		       st->loops_downweighted, st->odo_downweighted, st->optimizations,
		       st->opt_ms_max, st->opt_ms_total, st->run_s);
		if (truth)
			printf("ATE %.4f m (max %.4f m; raw odometry %.4f m)  RPE 1 m: %.4f m %.3f "
			       "deg (odometry %.4f m)  RPE 10 m: %.4f m %.3f deg (odometry %.4f "
			       "m)\n",
			       st->ate_m, st->ate_max_m, st->ate_odo_m, st->rpe1_m, st->rpe1_deg,
			       st->rpe1_odo_m, st->rpe10_m, st->rpe10_deg, st->rpe10_odo_m);
	} else if (truth) {
		printf("%u nodes, %u loops: ATE %.4f m, RPE 1 m %.4f m, RPE 10 m %.4f m\n",
		       st->nodes, st->loops_added, st->ate_m, st->rpe1_m, st->rpe10_m);
	} else {
		printf("%u nodes, %u edges, %u loops\n", st->nodes, st->edges, st->loops_added);
	}
	if (out) {
		if (mkdir(out, 0755) != 0 && errno != EEXIST) {
			fprintf(stderr, "nbvmap slam: cannot create %s: %s\n", out,
				strerror(errno));
			return NBV_EXIT_ERROR;
		}
		rc = slam_write_outputs(&run, out, truth);
		if (rc != NBV_OK) {
			fprintf(stderr, "nbvmap slam: writing %s: %s\n", out, nbv_strerror(rc));
			return NBV_EXIT_ERROR;
		}
		if (!quiet)
			printf("wrote %s/map.txt, map.svg, traj.txt, summary.json\n", out);
	}
	return NBV_EXIT_OK;
}
