/* `nbvmap report DIR`: rebuild DIR/report.html from DIR/run.jsonl (firmware/report.h). */
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"
#include "firmware/atomic.h"
#include "firmware/cmd.h"
#include "firmware/report.h"

static void report_usage(FILE *fp)
{
	fprintf(fp, "usage: nbvmap report DIR\n"
		    "  Rebuilds DIR/report.html from DIR/run.jsonl: one self-contained page (no\n"
		    "  network) with the map and a step slider, the candidates of each step, the\n"
		    "  true and driven paths, coverage and map error against distance, the\n"
		    "  timings per phase and the end reason. explore writes it at the end of\n"
		    "  every mission; this rebuilds it, e.g. for a mission that was killed.\n"
		    "exit codes: 0 written, 1 cannot write, 2 usage or no run.jsonl in DIR\n");
}

int cmd_report(int argc, char **argv)
{
	if (cmd_wants_help(argc, argv)) {
		report_usage(stdout);
		return NBV_EXIT_OK;
	}
	if (argc != 2 || argv[1][0] == '-') {
		report_usage(stderr);
		return NBV_EXIT_USAGE;
	}
	static struct atomic_file af;
	int rc = report_write(&af, argv[1]);
	if (rc == NBV_ENOENT) {
		fprintf(stderr,
			"nbvmap report: %s/run.jsonl: no such file (not a run directory?)\n",
			argv[1]);
		return NBV_EXIT_USAGE;
	}
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap report: cannot write %s/report.html: %s\n", argv[1],
			nbv_strerror(rc));
		return rc == NBV_EFULL ? NBV_EXIT_USAGE : NBV_EXIT_ERROR;
	}
	printf("wrote %s/report.html\n", argv[1]);
	return NBV_EXIT_OK;
}
