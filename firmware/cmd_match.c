/*
 * nbvmap match: scan-match a recorded CARMEN log and report the relative pose error
 * against the log's reference poses (firmware/match.h).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <zlib.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "firmware/match.h"

static struct match_run run; /* ~2 MB: static, not on the stack */

static void match_usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap match --carmen FILE[.gz] | --bag FILE [options]\n"
		"  Aligns consecutive scans of a CARMEN log (FLASER/ODOM) or a ROS bag by ICP\n"
		"  from the raw odometry guess; prints the relative pose error against the\n"
		"  log's poses (a bag's reference topic).\n"
		"  --carmen FILE       log to read (plain or gzip)\n"
		"  --bag FILE          ROS bag (format 2.0; chunks plain, bz2 or lz4)\n"
		"  --scan-topic T      sensor_msgs/LaserScan topic of the bag (default /scan)\n"
		"  --odom-topic T      nav_msgs/Odometry topic (default /odom; without it the\n"
		"                      odom -> base_link transforms of /tf)\n"
		"  --ref-topic T       reference poses, Odometry or PoseStamped (default\n"
		"                      /base_pose_ground_truth; without them the odometry)\n"
		"  --out DIR         write DIR/traj.txt and DIR/pairs.txt (default: none)\n"
		"  --icp_metric pl|pp  point-to-line (default) or point-to-point ICP\n"
		"                      (alias --metric)\n"
		"  --r_max_m M         ignore ranges above M metres (default 40; alias --r-max)\n"
		"  --max_range_m M     ranges >= M are 'no echo' (default 80; alias --max-range)\n"
		"  --icp_d_max_m M     initial correspondence distance (default 0.8;\n"
		"                      alias --d-max)\n"
		"  --icp_max_iter N    ICP iteration cap (default 50; alias --iter)\n"
		"  --icp_max_fit_m M   reject matches whose RMS line distance exceeds M metres\n"
		"                      (default 0.05; noisy logs such as Acapulco need ~0.15;\n"
		"                      alias --max-fit)\n"
		"  --limit N           match only the first N pairs\n"
		"  --reps N            time each match as the fastest of N runs (default 1)\n"
		"  --quiet             print only the summary line\n"
		"exit codes: 0 done, 1 outputs not written, 2 usage or corrupt input (no\n"
		"  scan, a bad line, a broken or cut gzip stream, a truncated or unindexed bag)\n");
}

/*
 * Corrupt input is never a success: a gzip stream must decompress to its end with its
 * trailer (CRC and length) intact. Plain files pass (the parser judges them). Returns 1
 * if intact, 0 with the reason on stderr.
 */
static int gzip_intact(const char *path)
{
	FILE *f = fopen(path, "rb");
	if (!f)
		return 1; /* match_log reports the missing file */
	int c0 = fgetc(f), c1 = fgetc(f);
	fclose(f);
	if (c0 != 0x1f || c1 != 0x8b)
		return 1;
	gzFile gz = gzopen(path, "rb");
	if (!gz)
		return 1;
	static char buf[65536];
	int n, err = Z_OK;
	for (unsigned long k = 0; k < (1ul << 26) && (n = gzread(gz, buf, sizeof buf)) > 0; k++)
		;
	const char *msg = gzerror(gz, &err);
	int ok = err == Z_OK || err == Z_STREAM_END;
	if (!ok)
		fprintf(stderr, "nbvmap match: corrupt gzip stream: %s\n",
			msg && msg[0] ? msg : path); /* zlib's text names the file */
	gzclose(gz);
	return ok;
}

int cmd_match(int argc, char **argv)
{
	const char *log = NULL, *out = NULL, *bag = NULL, *metric = "pl";
	struct match_topics tp = {"/scan", "/odom", "/base_pose_ground_truth"};
	bool quiet = false;
	match_params_default(&run.p);
	const struct cmd_optdef opts[] = {
		{"quiet", NULL, CMD_SET, &quiet, 0, 0},
		{"carmen", NULL, CMD_STR, &log, 0, 0},
		{"bag", NULL, CMD_STR, &bag, 0, 0},
		{"scan_topic", NULL, CMD_STR, &tp.scan, 0, 0},
		{"odom_topic", NULL, CMD_STR, &tp.odom, 0, 0},
		{"ref_topic", NULL, CMD_STR, &tp.ref, 0, 0},
		{"out", NULL, CMD_STR, &out, 0, 0},
		{"icp_metric", "metric", CMD_STR, &metric, 0, 0},
		{"r_max_m", "r_max", CMD_NUM, &run.p.r_max_m, 0.1, 1000},
		{"max_range_m", "max_range", CMD_NUM, &run.p.max_range_m, 0.1, 1000},
		{"icp_d_max_m", "d_max", CMD_NUM, &run.p.icp.d_max_m, 0.01, 100},
		{"icp_max_fit_m", "max_fit", CMD_NUM, &run.p.icp.max_fit_m, 0.001, 10},
		{"icp_max_iter", "iter", CMD_UINT, &run.p.icp.max_iter, 1, 1000},
		{"limit", NULL, CMD_UINT, &run.p.limit, 0, 1e9},
		{"reps", NULL, CMD_UINT, &run.p.reps, 1, 1000},
	};
	int pr = cmd_parse("match", argc, argv, opts, sizeof opts / sizeof opts[0], NULL,
			   match_usage);
	if (pr >= 0)
		return pr;
	if (strcmp(metric, "pl") == 0) {
		run.p.icp.metric = ICP_POINT_TO_LINE;
	} else if (strcmp(metric, "pp") == 0) {
		run.p.icp.metric = ICP_POINT_TO_POINT;
	} else {
		fprintf(stderr, "nbvmap match: --metric is pl or pp, got '%s'\n", metric);
		return NBV_EXIT_USAGE;
	}
	if (!log == !bag) {
		fprintf(stderr, "nbvmap match: one of --carmen FILE and --bag FILE is required\n");
		match_usage(stderr);
		return NBV_EXIT_USAGE;
	}
	if (log && !gzip_intact(log))
		return NBV_EXIT_USAGE;
	int rc = log ? match_log(&run, log) : match_bag(&run, bag, &tp);
	if (!log)
		log = bag;
	if (rc == NBV_ENOENT || rc == NBV_EPARSE) {
		fprintf(stderr, "nbvmap match: %s\n", run.err);
		return NBV_EXIT_USAGE; /* missing or corrupt input alike */
	}
	if (run.n_scans == 0) {
		fprintf(stderr, "nbvmap match: %s: no FLASER scan (not a CARMEN log?)\n", log);
		return NBV_EXIT_USAGE;
	}
	if (rc == NBV_EFULL)
		fprintf(stderr, "nbvmap match: warning: %s\n", run.err);
	struct match_stats st;
	match_stats(&run, &st);
	if (!quiet) {
		printf("log %s: %u scans, %u pairs, %u valid ICP results\n", log, run.n_scans,
		       st.n_pairs, st.n_valid);
		printf("             median err     p95 err        > 0.1 m\n");
		printf("ICP (%s)    %.4f m %.3f deg  %.4f m %.3f deg  %.1f %%\n",
		       run.p.icp.metric == ICP_POINT_TO_LINE ? "pl" : "pp", st.icp_med_m,
		       st.icp_med_deg, st.icp_p95_m, st.icp_p95_deg, 100.0 * st.icp_over_10cm);
		printf("odometry    %.4f m %.3f deg  %.4f m %.3f deg  %.1f %%\n", st.odo_med_m,
		       st.odo_med_deg, st.odo_p95_m, st.odo_p95_deg, 100.0 * st.odo_over_10cm);
		printf("time per match: median %.1f us, mean %.1f us, p95 %.1f us\n",
		       st.time_med_us, st.time_mean_us, st.time_p95_us);
	} else {
		printf("%u pairs: median %.4f m %.3f deg, %.1f us per match\n", st.n_pairs,
		       st.icp_med_m, st.icp_med_deg, st.time_med_us);
	}
	if (out) {
		if (mkdir(out, 0755) != 0 && errno != EEXIST) {
			fprintf(stderr, "nbvmap match: cannot create %s: %s\n", out,
				strerror(errno));
			return NBV_EXIT_ERROR;
		}
		rc = match_write_outputs(&run, out);
		if (rc != NBV_OK) {
			fprintf(stderr, "nbvmap match: writing %s: %s\n", out, nbv_strerror(rc));
			return NBV_EXIT_ERROR;
		}
		if (!quiet)
			printf("wrote %s/traj.txt and %s/pairs.txt\n", out, out);
	}
	return NBV_EXIT_OK;
}
