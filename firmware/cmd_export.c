/*
 * nbvmap export: the occupancy grid (map.pgm + map.yaml, firmware/gridmap.h) of an
 * existing run, from its checkpoint (the mapper state: point map and free-space raster).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "firmware/checkpoint.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/gridmap.h"

static struct mapper mp;     /* ~10 MB: static */
static struct ckpt_state st; /* config text and bookkeeping */
static struct nbv_config cfg;
static struct gridmap grid; /* 4 MiB */
static struct atomic_file af;
static uint8_t seen[CKPT_SEEN_BYTES];
static struct vec2 paths[3][16384];

static void export_usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap export DIR|CHECKPOINT [--out DIR] [--res M]\n"
		"  Writes the occupancy grid of a run as map_server's map.pgm + map.yaml, from\n"
		"  the run directory's checkpoint (or the checkpoint file given).\n"
		"  --out DIR   where to write (default: the run directory)\n"
		"  --res M     cell side in metres (default %.2f)\n",
		GRIDMAP_DEFAULT_RES_M);
}

int cmd_export(int argc, char **argv)
{
	const char *src = NULL, *out = NULL;
	double res_m = GRIDMAP_DEFAULT_RES_M;
	const struct cmd_optdef opts[] = {
		{"out", NULL, CMD_STR, &out, 0, 0},
		{"res", "res_m", CMD_NUM, &res_m, 0.005, 10.0},
	};
	int pr = cmd_parse("export", argc, argv, opts, sizeof opts / sizeof opts[0], &src,
			   export_usage);
	if (pr >= 0)
		return pr;
	if (!src) {
		export_usage(stderr);
		return NBV_EXIT_USAGE;
	}
	static char path[ATOMIC_PATH_MAX], dir[ATOMIC_PATH_MAX], err[ATOMIC_PATH_MAX + 256];
	struct stat sb;
	if (stat(src, &sb) != 0) {
		fprintf(stderr, "nbvmap export: %s: %s\n", src, strerror(errno));
		return NBV_EXIT_USAGE;
	}
	if (S_ISDIR(sb.st_mode)) {
		snprintf(dir, sizeof dir, "%s", src);
		snprintf(path, sizeof path, "%.4000s/%s", src, CKPT_NAME);
	} else {
		snprintf(path, sizeof path, "%s", src);
		const char *slash = strrchr(src, '/');
		snprintf(dir, sizeof dir, "%.*s", slash ? (int)(slash - src) : 1,
			 slash ? src : ".");
	}
	/* pass 1: the configuration, to set the mapper up as the run had it */
	int rc = ckpt_load(path, &st, err, sizeof err);
	struct mapper_params prm;
	if (rc == NBV_OK && (rc = cfg_defaults(&cfg)) == NBV_OK &&
	    (rc = cfg_parse_buffer(&cfg, path, st.config, st.config_len, err, sizeof err)) ==
		    NBV_OK &&
	    (rc = cfg_validate(&cfg, err, sizeof err)) == NBV_OK)
		rc = cfg_mapper_params(&cfg, &prm, err, sizeof err);
	if (rc == NBV_OK && mapper_init(&mp, &prm, pose_identity()) != NBV_OK) {
		snprintf(err, sizeof err, "%s: the saved configuration does not set up a mapper",
			 path);
		rc = NBV_EINVAL;
	}
	if (rc == NBV_OK) { /* pass 2: the mapper state */
		st.mp = &mp;
		st.est = paths[0];
		st.tru = paths[1];
		st.obs = paths[2];
		st.path_cap = sizeof paths[0] / sizeof paths[0][0];
		st.seen = seen;
		rc = ckpt_load(path, &st, err, sizeof err);
	}
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap export: %s\n", err);
		return rc == NBV_ENOENT ? NBV_EXIT_USAGE : NBV_EXIT_ERROR;
	}
	if (!out)
		out = dir;
	if (mkdir(out, 0755) != 0 && errno != EEXIST) {
		fprintf(stderr, "nbvmap export: cannot create %s: %s\n", out, strerror(errno));
		return NBV_EXIT_ERROR;
	}
	if ((rc = gridmap_build(&grid, &mp.ras, &mp.global, res_m)) == NBV_OK)
		rc = gridmap_write(&af, out, &grid);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap export: writing %s/map.pgm, map.yaml: %s\n", out,
			nbv_strerror(rc));
		return NBV_EXIT_ERROR;
	}
	printf("%s/map.yaml + map.pgm: %u x %u cells of %g m, origin (%g, %g), %u map points, "
	       "step %u\n",
	       out, grid.w, grid.h, grid.res_m, grid.ox_m, grid.oy_m, mp.global.n, st.steps);
	return NBV_EXIT_OK;
}
