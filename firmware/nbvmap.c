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
	{"match", cmd_match, "scan-match a recorded CARMEN log against its reference poses"},
	{"slam", cmd_slam, "pose-graph SLAM with loop closure over a recorded CARMEN log"},
	{"lms", cmd_lms, "SICK LMS 2xx: decode a hex capture; probe, info, stream, emulate"},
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
	fprintf(fp, "\n  --version  print the version\n");
}

static int cmd_help(int argc, char **argv)
{
	if (argc >= 2) {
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
