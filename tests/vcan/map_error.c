/*
 * map_error WORLD MAP.TXT: the map error of a controller's map.txt against the true
 * world (sim_map_error: distance of every map point to the nearest true obstacle), for
 * the wire-level missions of tests/vcan/guest.sh, where the controller ran against
 * `nbvmap sim` in another process and so has no ground truth of its own. The map is in
 * the controller's frame, its odometry at the start: the world's start pose (the one
 * `nbvmap sim` starts at without --start). Prints "points N", "mean_m", "rms_m", "max_m"
 * lines; exit 0, 2 (usage, unreadable input).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "sim/metrics.h"
#include "sim/textio.h"
#include "sim/world.h"

#define MAP_TEXT_MAX (8u << 20) /* bytes: 65536 points of "x y sigma" fit many times */

static struct vec2 xy[PMAP_CAPACITY];
static char text[MAP_TEXT_MAX];

int main(int argc, char **argv)
{
	if (argc != 3) {
		fprintf(stderr, "usage: map_error WORLD MAP.TXT\n");
		return 2;
	}
	struct sim_world *w = NULL;
	struct sim_diag d;
	memset(&d, 0, sizeof d);
	char why[512];
	if (sim_world_load(argv[1], &w, &d) != NBV_OK) {
		fprintf(stderr, "map_error: %s\n", sim_diag_format(&d, why, sizeof why));
		return 2;
	}
	FILE *fp = fopen(argv[2], "r");
	size_t len = fp ? fread(text, 1, sizeof text, fp) : 0;
	if (!fp || ferror(fp) || len == sizeof text) {
		fprintf(stderr, "map_error: cannot read %s (or larger than %u bytes)\n", argv[2],
			MAP_TEXT_MAX);
		if (fp)
			fclose(fp);
		sim_world_free(w);
		return 2;
	}
	fclose(fp);
	size_t n = 0;
	memset(&d, 0, sizeof d);
	struct sim_map_error me;
	int rc = sim_points_parse(text, len, argv[2], xy, NULL, PMAP_CAPACITY, &n, &d);
	if (rc == NBV_OK) {
		for (size_t i = 0; i < n; i++)
			xy[i] = pose_apply(w->start, xy[i]);
		rc = sim_map_error(w, xy, n, &me);
	}
	sim_world_free(w);
	if (rc != NBV_OK || n == 0) {
		fprintf(stderr, "map_error: %s: %s\n", argv[2],
			rc ? sim_diag_format(&d, why, sizeof why) : "no points");
		return 2;
	}
	printf("points %zu\nmean_m %.6f\nrms_m %.6f\nmax_m %.6f\n", me.n, me.mean_m, me.rms_m,
	       me.max_m);
	return 0;
}
