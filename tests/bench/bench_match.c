/*
 * Scan matching on the real CARMEN logs in tests/data/carmen (issue 9): consecutive
 * scans from the raw-odometry guess, relative pose error against the corrected poses,
 * time per match. Prints the CSM PL-ICP reference numbers beside ours.
 */
#include <stdio.h>

#include "core/nbv_err.h"
#include "firmware/match.h"

static struct match_run run;

struct ref {
	const char *log;
	const char *csm; /* CSM PL-ICP reference (tests/data/carmen/README.md) */
};

int main(void)
{
	static const struct ref logs[] = {
		{"intel", "0.45 ms  0.0235 m 0.33 deg  1.7 %"},
		{"aces", "1.40 ms  0.0307 m 0.24 deg  6.8 %"},
		{"orebro", "(no raw odometry in log)"},
	};
	printf("scan matching on real logs (consecutive scans, odometry guess)\n");
	printf("%-7s %-6s %6s %10s %10s %9s %9s %7s %8s   %s\n", "log", "metric", "pairs", "med m",
	       "med deg", "p95 m", "p95 deg", ">0.1m", "us/match", "CSM PL-ICP");
	for (unsigned k = 0; k < sizeof(logs) / sizeof(logs[0]); k++) {
		for (int metric = 1; metric >= 0; metric--) {
			char path[128];
			snprintf(path, sizeof(path), "tests/data/carmen/%s-corrected.log.gz",
				 logs[k].log);
			match_params_default(&run.p);
			run.p.icp.metric = metric ? ICP_POINT_TO_LINE : ICP_POINT_TO_POINT;
			if (match_log(&run, path) != NBV_OK) {
				printf("%s: %s\n", logs[k].log, run.err);
				return 1;
			}
			struct match_stats st;
			match_stats(&run, &st);
			printf("%-7s %-6s %6u %10.4f %10.3f %9.4f %9.3f %6.1f%% %8.1f   %s\n",
			       logs[k].log, metric ? "pl" : "pp", st.n_pairs, st.icp_med_m,
			       st.icp_med_deg, st.icp_p95_m, st.icp_p95_deg, 100 * st.icp_over_10cm,
			       st.time_med_us, metric ? logs[k].csm : "");
			if (metric)
				printf("%-7s %-6s %6u %10.4f %10.3f %9.4f %9.3f %6.1f%%\n", "",
				       "odom", st.n_pairs, st.odo_med_m, st.odo_med_deg,
				       st.odo_p95_m, st.odo_p95_deg, 100 * st.odo_over_10cm);
		}
	}
	return 0;
}
