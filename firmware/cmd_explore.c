/*
 * `nbvmap explore`: configuration, then the mission (firmware/mission.c).
 */
#include <stdio.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "firmware/config.h"

int cmd_explore(int argc, char **argv)
{
	/* Static: the configuration is a few KiB and lives for the whole run. */
	static struct nbv_config cfg;
	struct cfg_cli cli;
	char err[CFG_ERR_MAX];
	int rc = cfg_parse_args(&cfg, &cli, argc, argv, err, sizeof err);
	if (cli.help) {
		cfg_print_help(stdout);
		return NBV_EXIT_OK;
	}
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap explore: %s\n", err);
		return NBV_EXIT_USAGE;
	}
	if (cli.print_config)
		return cfg_print(&cfg, stdout) == NBV_OK ? NBV_EXIT_OK : NBV_EXIT_ERROR;
	fprintf(stderr, "nbvmap explore: the mission loop is not wired yet (waiting for "
			"core/mapper.h and sim/)\n");
	return NBV_EXIT_ERROR;
}
