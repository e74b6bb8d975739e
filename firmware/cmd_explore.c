/*
 * `nbvmap explore`: configuration, devices, the mission, the summary.
 */
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

#include "core/explore.h"
#include "core/nbv_err.h"
#include "firmware/checkpoint.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "firmware/mission.h"
#include "firmware/rundir.h"

int cmd_explore(int argc, char **argv)
{
	/* Static: the configuration and the devices live for the whole run. */
	static struct nbv_config cfg;
	static struct nbv_devices dev;
	static struct mission_summary sum;
	struct cfg_cli cli;
	char err[CFG_ERR_MAX];
	int rc = cfg_parse_args(&cfg, &cli, argc, argv, err, sizeof err);
	if (cli.help) {
		cfg_print_help(stdout);
		return NBV_EXIT_OK;
	}
	if (cli.help_markdown) {
		cfg_print_markdown(stdout);
		return NBV_EXIT_OK;
	}
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap explore: %s\n", err);
		return NBV_EXIT_USAGE;
	}
	if (strcmp(cli.resume, "last") == 0 && cfg.state_dir[0] && !rundir_holds_mission("last")) {
		/* the robot: continue the newest unfinished mission under state_dir */
		char dir[CFG_STR_MAX];
		if (rundir_last_unfinished(cfg.state_dir, dir, sizeof dir, err, sizeof err) !=
		    NBV_OK) {
			fprintf(stderr, "nbvmap explore: cannot resume: %s\n", err);
			return NBV_EXIT_USAGE;
		}
		memcpy(cli.resume, dir, sizeof dir);
	}
	if (cli.resume[0]) {
		rc = ckpt_resume_config(cli.resume, &cfg, err, sizeof err);
		if (rc != NBV_OK) {
			fprintf(stderr, "nbvmap explore: cannot resume: %s\n", err);
			return NBV_EXIT_USAGE;
		}
	}
	if (cli.print_config)
		return cfg_print(&cfg, stdout) == NBV_OK ? NBV_EXIT_OK : NBV_EXIT_ERROR;
	if (!cli.resume[0] && cfg.outputs && cfg.state_dir[0]) {
		/* a new run directory per mission: a restart never replaces a checkpoint */
		if (rundir_new(cfg.state_dir, cfg.out, sizeof cfg.out, err, sizeof err) != NBV_OK) {
			fprintf(stderr, "nbvmap explore: %s\n", err);
			return NBV_EXIT_ERROR;
		}
	} else if (!cli.resume[0] && cfg.outputs && !cli.overwrite &&
		   rundir_holds_mission(cfg.out)) {
		fprintf(stderr,
			"nbvmap explore: %s already holds a mission (run.jsonl, summary.json or "
			"checkpoint); refusing to overwrite it.\n"
			"  continue it:      nbvmap explore --resume %s\n"
			"  start a new one:  --out ANOTHER_DIR (or state_dir = DIR: one directory "
			"per mission)\n"
			"  replace it:       --overwrite\n",
			cfg.out, cfg.out);
		return NBV_EXIT_USAGE;
	}

	rc = dev_open(&cfg, &dev, err, sizeof err);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap explore: %s\n", err);
		dev_close(&dev);
		/* The simulator fails on its configuration (world not found or malformed,
		 * start in a wall); real devices fail as devices. */
		bool real = cfg.lms[0] || cfg.can[0];
		if (real)
			return rc == NBV_EINVAL || rc == NBV_EPARSE ? NBV_EXIT_USAGE
								    : NBV_EXIT_DEVICE;
		return rc == NBV_EIO ? NBV_EXIT_ERROR : NBV_EXIT_USAGE;
	}
	if (!cfg.quiet)
		fprintf(stderr,
			"nbvmap explore: %s, strategy %s, up to %ld steps, outputs in %s/\n",
			dev.desc, explore_strategy_name((enum explore_strategy)cfg.strategy),
			cfg.step_limit, cfg.out);
	mission_install_signals();
	int code = mission_run(&cfg, &dev, &sum);
	/* The summary's last lines, always (also with --quiet: they say how it ended). */
	fprintf(stderr, "nbvmap explore: %s after %u steps: %.1f m travelled, %u map points",
		sum.end, sum.steps, sum.distance_m, sum.map_points);
	if (sum.truth && sum.map_points > 0)
		fprintf(stderr, ", coverage %.1f %%, map error rms %.1f mm",
			100.0 * sum.tm.coverage, 1000.0 * sum.tm.map_err_rms_m);
	fprintf(stderr, ", %.2f s\nnbvmap explore: %s (exit %d)\n", sum.wall_s, sum.message, code);
	if (sum.points_dropped || sum.raster_dropped)
		fprintf(stderr,
			"nbvmap explore: warning: capacity reached: %u map points dropped (point "
			"map full), %u raster writes beyond its extent (summary.json: capacity)\n",
			sum.points_dropped, sum.raster_dropped);
	dev_close(&dev);
	return code;
}
