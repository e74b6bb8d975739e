/*
 * nbvmap: the controller program. main() only dispatches to a subcommand; each lives in
 * its own firmware/cmd_*.c (add one row to the table below for a new one).
 */
#include <stdio.h>
#include <string.h>

#include "firmware/cmd.h"
#include "firmware/cmd_base.h"
#include "firmware/cmd_lms.h"
#include "firmware/cmd_sim.h"
#include "firmware/config.h"

#ifndef NBV_VERSION
#define NBV_VERSION "0.1"
#endif

static int cmd_help(int argc, char **argv);

static const struct nbv_cmd {
	const char *name;
	int (*run)(int argc, char **argv); /* argv[0] is the subcommand name */
	const char *summary;
} cmds[] = {
	{"explore", cmd_explore, "run the mapping mission (simulator or robot)"},
	{"base", cmd_base, "CAN base: status, guarded test drive, replay a candump log"},
	{"match", cmd_match, "scan-match a CARMEN log or ROS bag against its reference poses"},
	{"export", cmd_export, "map_server map.pgm + map.yaml of a run (its checkpoint)"},
	{"slam", cmd_slam, "pose-graph SLAM with loop closure over a recorded CARMEN log"},
	{"lms", cmd_lms, "SICK LMS 2xx: decode a hex capture; probe, info, stream, emulate"},
	{"report", cmd_report, "rebuild DIR/report.html (the mission report) from DIR/run.jsonl"},
	{"sim", cmd_sim, "serve a simulated LMS (pty) and CAN base (slcan pty) for a world"},
	{"help", cmd_help, "list the subcommands, or `help CMD` for one"},
};
#define N_CMDS (sizeof cmds / sizeof cmds[0])

static const struct nbv_cmd *find_cmd(const char *name)
{
	for (size_t i = 0; i < N_CMDS; i++)
		if (strcmp(cmds[i].name, name) == 0)
			return &cmds[i];
	return NULL;
}

static void usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap COMMAND [OPTIONS]   (nbvmap COMMAND --help for its options)\n\n");
	for (size_t i = 0; i < N_CMDS; i++)
		fprintf(fp, "  %-10s %s\n", cmds[i].name, cmds[i].summary);
	fprintf(fp, "\n  --version  print the version\n  --man      print the man page (troff)\n");
}

static int cmd_help(int argc, char **argv)
{
	if (argc >= 2 && !cmd_wants_help(argc, argv)) {
		const struct nbv_cmd *c = find_cmd(argv[1]);
		if (!c || c->run == cmd_help) {
			if (!c)
				fprintf(stderr, "nbvmap: unknown command '%s'\n", argv[1]);
			usage(c ? stdout : stderr);
			return c ? NBV_EXIT_OK : NBV_EXIT_USAGE;
		}
		char *sub[] = {argv[1], (char *)"--help", NULL};
		return c->run(2, sub);
	}
	usage(stdout);
	return NBV_EXIT_OK;
}

/*
 * nbvmap.1, generated from the same tables as --help (this command table and the
 * configuration's parameter table), so the two never disagree. make builds it into
 * build/nbvmap.1; make install puts it in PREFIX/share/man/man1.
 */
static void print_man(FILE *fp)
{
	fprintf(fp,
		".TH NBVMAP 1 \"\" \"nbvmap %s\" \"User Commands\"\n"
		".SH NAME\nnbvmap \\- autonomous robot mapping with a SICK LMS 2xx and a CiA 402 "
		"base\n"
		".SH SYNOPSIS\n.B nbvmap\n.I COMMAND\n[\\fIOPTIONS\\fR]\n.br\n"
		".B nbvmap\n.I COMMAND\n.B \\-\\-help\n"
		".SH DESCRIPTION\nnbvmap maps an unknown indoor environment: it takes four laser "
		"scans at each observation position, aligns and fuses them into a point map, and "
		"chooses the next position by relative entropy (the criterion J). It drives the "
		"real scanner and base, or a software-in-the-loop simulator. Every command takes "
		"\\fB\\-\\-help\\fR. Options are spelled as the configuration keys "
		"(\\fB\\-\\-lms_baud\\fR); dashes and underscores are alike, and older short "
		"spellings are accepted as aliases.\n"
		".SH COMMANDS\n",
		NBV_VERSION);
	for (size_t i = 0; i < N_CMDS; i++)
		fprintf(fp, ".TP\n.B %s\n%s (\\fBnbvmap %s \\-\\-help\\fR).\n", cmds[i].name,
			cmds[i].summary, cmds[i].name);
	fprintf(fp, ".SH EXPLORE OPTIONS\nEvery option is also a key of the configuration file "
		    "(\\fB\\-\\-config\\fR \\fIFILE\\fR, INI style, the same name).\n"
		    ".TP\n.B \\-\\-config \\fIFILE\\fR\nread parameters from FILE; options given "
		    "override it.\n"
		    ".TP\n.B \\-\\-print\\-config\nprint the effective configuration and exit.\n"
		    ".TP\n.B \\-\\-resume \\fIDIR\\fR|last\ncontinue the mission in DIR from its "
		    "checkpoint; with state_dir set, \\fBlast\\fR is the newest unfinished one.\n"
		    ".TP\n.B \\-\\-overwrite\nreplace the mission already in the output directory "
		    "(else a directory that holds one is refused, exit 2).\n");
	cfg_print_man_options(fp);
	fprintf(fp, ".SH FILES\nIn the run directory (\\fBout\\fR, or a new "
		    "\\fISTATE_DIR\\fR/\\fIYYYYmmddTHHMMSSZ\\fR with \\fBstate_dir\\fR): "
		    "\\fBrun.jsonl\\fR (one record a step), \\fBmap.txt\\fR, \\fBmap.svg\\fR, "
		    "\\fBreport.html\\fR (the mission report, \\fBnbvmap report\\fR rebuilds it), "
		    "\\fBsummary.json\\fR and \\fBcheckpoint\\fR.\n"
		    ".SH EXIT STATUS\n.TP\n0\ndone (the mission ended by a mission rule).\n"
		    ".TP\n1\noutputs could not be written, internal error.\n"
		    ".TP\n2\nusage, configuration or corrupt input.\n"
		    ".TP\n3\nscanner or base failure.\n"
		    ".TP\n4\naborted for safety (base stopped).\n"
		    ".TP\n5\nstopped by SIGINT or SIGTERM (base stopped, outputs written).\n"
		    ".SH SIGNALS\nSIGINT and SIGTERM stop the base, write the outputs and the "
		    "checkpoint, and exit 5 (the systemd unit counts that as success, a safety "
		    "abort, 4, as a failure).\n"
		    ".SH SEE ALSO\n/usr/share/doc/nbvmap/README.md\n");
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		usage(stderr);
		return NBV_EXIT_USAGE;
	}
	if (strcmp(argv[1], "--version") == 0 || strcmp(argv[1], "version") == 0) {
		printf("nbvmap %s\n", NBV_VERSION);
		return NBV_EXIT_OK;
	}
	if (strcmp(argv[1], "--man") == 0) {
		print_man(stdout);
		return NBV_EXIT_OK;
	}
	if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)
		return cmd_help(1, argv + 1);
	const struct nbv_cmd *c = find_cmd(argv[1]);
	if (!c) {
		fprintf(stderr, "nbvmap: unknown command '%s'\n", argv[1]);
		usage(stderr);
		return NBV_EXIT_USAGE;
	}
	return c->run(argc - 1, argv + 1);
}
