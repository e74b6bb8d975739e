/*
 * nbvsim: the simulator's command line.
 *
 *   nbvsim scan --world FILE --pose X Y THETA_DEG [--beams 181|361|401] [--seed N]
 *               [--noise-free] [--cm]
 *       one simulated LMS scan from the pose, as a CARMEN FLASER line on stdout
 *       (181 and 361 beams: 180-degree variants; 401: 100 degrees at 0.25 degree).
 *   nbvsim render --world FILE --out FILE.svg [--map map.txt] [--traj traj.txt]
 *                 [--scale PX_PER_M]
 *       the world as SVG, optionally with map points (x y sigma) and a trajectory
 *       (x y theta) overlaid.
 *
 * Exit codes: 0 success, 2 bad usage or input, 3 I/O failure.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "drivers/carmen.h"
#include "firmware/cmd.h"
#include "firmware/devices.h"
#include "sim/lms_model.h"
#include "sim/svg.h"
#include "sim/textio.h"
#include "sim/world.h"

#define EXIT_USAGE NBV_EXIT_USAGE /* firmware/cmd.h: the same codes as nbvmap */
#define EXIT_IO    NBV_EXIT_ERROR /* an output that cannot be written */
#define POINTS_MAX 1048576u       /* rows of a map or trajectory file */

static void usage(FILE *f)
{
	fprintf(f, "usage:\n"
		   "  nbvsim scan --world NAME|FILE --pose X Y THETA_DEG [--beams 181|361|401]\n"
		   "              [--seed N] [--noise-free] [--cm]\n"
		   "  nbvsim render --world NAME|FILE --out FILE.svg [--map map.txt] [--traj "
		   "traj.txt]\n"
		   "                [--scale PX_PER_M]\n");
}

static int parse_double(const char *s, double *v)
{
	char *end;
	errno = 0;
	double x = strtod(s, &end);
	if (end == s || *end || errno == ERANGE || x != x)
		return -1;
	*v = x;
	return 0;
}

/* A world NAME or FILE, resolved as `nbvmap explore --world` does (devices.h). */
static struct sim_world *load_world(const char *name)
{
	struct sim_world *w;
	struct sim_diag d;
	char path[DEV_PATH_MAX], err[600];
	if (dev_resolve_world(name, path, sizeof path, err, sizeof err) != NBV_OK) {
		fprintf(stderr, "nbvsim: %s\n", err);
		return NULL;
	}
	if (sim_world_load(path, &w, &d) != NBV_OK) {
		char buf[400];
		fprintf(stderr, "nbvsim: %s\n", sim_diag_format(&d, buf, sizeof(buf)));
		return NULL;
	}
	return w;
}

static int cmd_scan(int argc, char **argv)
{
	const char *world = NULL;
	double pose[3] = {0, 0, 0};
	int have_pose = 0;
	unsigned beams = 181;
	unsigned long long seed = 1;
	struct sim_lms_params p;
	sim_lms_params_default(&p);
	for (int i = 0; i < argc; i++) {
		if (strcmp(argv[i], "--world") == 0 && i + 1 < argc) {
			world = argv[++i];
		} else if (strcmp(argv[i], "--pose") == 0 && i + 3 < argc) {
			for (int k = 0; k < 3; k++)
				if (parse_double(argv[++i], &pose[k])) {
					fprintf(stderr, "nbvsim: --pose: '%s' is not a number\n",
						argv[i]);
					return EXIT_USAGE;
				}
			have_pose = 1;
		} else if (strcmp(argv[i], "--beams") == 0 && i + 1 < argc) {
			beams = (unsigned)strtoul(argv[++i], NULL, 10);
		} else if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc) {
			char *end;
			seed = strtoull(argv[++i], &end, 10);
			if (*end) {
				fprintf(stderr, "nbvsim: --seed: '%s' is not a number\n", argv[i]);
				return EXIT_USAGE;
			}
		} else if (strcmp(argv[i], "--noise-free") == 0) {
			p.noise_free = true;
		} else if (strcmp(argv[i], "--cm") == 0) {
			p.unit_cm = true;
		} else {
			fprintf(stderr, "nbvsim scan: unknown or incomplete option '%s'\n",
				argv[i]);
			usage(stderr);
			return EXIT_USAGE;
		}
	}
	if (!world || !have_pose) {
		fprintf(stderr, "nbvsim scan: --world and --pose are required\n");
		usage(stderr);
		return EXIT_USAGE;
	}
	if (beams == 181 || beams == 361) {
		p.fov_deg = 180;
		p.res_deg = beams == 181 ? 1.0 : 0.5;
	} else if (beams == 401) {
		p.fov_deg = 100;
		p.res_deg = 0.25;
	} else {
		fprintf(stderr, "nbvsim scan: --beams must be 181, 361 or 401\n");
		return EXIT_USAGE;
	}
	struct sim_world *w = load_world(world);
	if (!w)
		return EXIT_USAGE;
	struct rng r;
	rng_seed(&r, seed);
	struct pose2 at = pose_make(pose[0], pose[1], geom_angle_norm(geom_deg2rad(pose[2])));
	static struct scan s;
	int rc = sim_lms_scan(w, at, &p, &r, 0.0, &s);
	sim_world_free(w);
	if (rc) {
		fprintf(stderr, "nbvsim scan: %s\n", nbv_strerror(rc));
		return EXIT_USAGE;
	}
	static char line[CARMEN_LINE_MAX + 1];
	int n = carmen_format_flaser(&s, at, at, 0.0, sim_lms_device_max_m(&p), "nbvsim", line,
				     sizeof(line));
	if (n < 0 || fputs(line, stdout) == EOF || fflush(stdout) != 0) {
		fprintf(stderr, "nbvsim scan: write failed\n");
		return EXIT_IO;
	}
	return 0;
}

/* Read a whole point file; returns a malloc'ed array (start-up allocation) or NULL. */
static struct vec2 *read_points(const char *path, double **third, size_t *n)
{
	FILE *f = fopen(path, "rb");
	if (!f) {
		fprintf(stderr, "nbvsim: %s: %s\n", path, strerror(errno));
		return NULL;
	}
	size_t cap = 1 << 16, len = 0;
	char *buf = malloc(cap);
	for (;;) {
		if (!buf)
			break;
		size_t got = fread(buf + len, 1, cap - len, f);
		len += got;
		if (len < cap)
			break;
		char *nb = realloc(buf, cap * 2);
		if (!nb) {
			free(buf);
			buf = NULL;
			break;
		}
		buf = nb;
		cap *= 2;
	}
	fclose(f);
	if (!buf) {
		fprintf(stderr, "nbvsim: %s: out of memory\n", path);
		return NULL;
	}
	/* one row needs at least 4 bytes ("0 0\n"), so len / 4 + 1 rows are enough */
	size_t rows = len / 4 + 1;
	rows = rows < POINTS_MAX ? rows : POINTS_MAX;
	struct vec2 *xy = malloc(rows * sizeof(*xy));
	double *z = malloc(rows * sizeof(*z));
	struct sim_diag d;
	int rc = xy && z ? sim_points_parse(buf, len, path, xy, z, rows, n, &d) : NBV_EIO;
	free(buf);
	if (rc) {
		char msg[400];
		if (rc == NBV_EIO)
			fprintf(stderr, "nbvsim: %s: out of memory\n", path);
		else
			fprintf(stderr, "nbvsim: %s\n", sim_diag_format(&d, msg, sizeof(msg)));
		free(xy);
		free(z);
		return NULL;
	}
	*third = z;
	return xy;
}

static int cmd_render(int argc, char **argv)
{
	const char *world = NULL, *out = NULL, *map = NULL, *traj = NULL;
	double scale = 40.0;
	for (int i = 0; i < argc; i++) {
		if (strcmp(argv[i], "--world") == 0 && i + 1 < argc)
			world = argv[++i];
		else if (strcmp(argv[i], "--out") == 0 && i + 1 < argc)
			out = argv[++i];
		else if (strcmp(argv[i], "--map") == 0 && i + 1 < argc)
			map = argv[++i];
		else if (strcmp(argv[i], "--traj") == 0 && i + 1 < argc)
			traj = argv[++i];
		else if (strcmp(argv[i], "--scale") == 0 && i + 1 < argc &&
			 parse_double(argv[i + 1], &scale) == 0 && scale > 0.0)
			i++;
		else {
			fprintf(stderr, "nbvsim render: unknown or incomplete option '%s'\n",
				argv[i]);
			usage(stderr);
			return EXIT_USAGE;
		}
	}
	if (!world || !out) {
		fprintf(stderr, "nbvsim render: --world and --out are required\n");
		usage(stderr);
		return EXIT_USAGE;
	}
	struct sim_world *w = load_world(world);
	if (!w)
		return EXIT_USAGE;
	struct vec2 *mp = NULL, *tp = NULL;
	double *ms = NULL, *tt = NULL;
	size_t mn = 0, tn = 0;
	int status = 0;
	if (map && !(mp = read_points(map, &ms, &mn)))
		status = EXIT_USAGE;
	if (!status && traj && !(tp = read_points(traj, &tt, &tn)))
		status = EXIT_USAGE;
	FILE *f = status ? NULL : fopen(out, "w");
	if (!status && !f) {
		fprintf(stderr, "nbvsim: %s: %s\n", out, strerror(errno));
		status = EXIT_IO;
	}
	if (!status) {
		struct vec2 lo = w->lo, hi = w->hi;
		if (w->kind == SIM_WORLD_MAP) {
			lo = (struct vec2){w->grid.ox_m, w->grid.oy_m};
			hi = (struct vec2){lo.x + w->grid.w * w->grid.res_m,
					   lo.y + w->grid.h * w->grid.res_m};
		}
		struct sim_svg g;
		sim_svg_begin(&g, f, lo, hi, scale);
		sim_svg_world(&g, w);
		sim_svg_points(&g, mp, mn, 1.5, "#d62728");
		sim_svg_path(&g, tp, tn, "#1f77b4", 1.5);
		if (tn)
			sim_svg_pose(&g, pose_make(tp[tn - 1].x, tp[tn - 1].y, tt[tn - 1]), 0.4,
				     "#1f77b4");
		sim_svg_text(&g, (struct vec2){lo.x, hi.y}, 12.0, "#555555", w->name);
		if (sim_svg_end(&g) != NBV_OK || fclose(f) != 0) {
			fprintf(stderr, "nbvsim: %s: write failed\n", out);
			status = EXIT_IO;
		}
	}
	free(mp);
	free(ms);
	free(tp);
	free(tt);
	sim_world_free(w);
	return status;
}

int main(int argc, char **argv)
{
	if (argc < 2) {
		usage(stderr);
		return EXIT_USAGE;
	}
	if (cmd_wants_help(argc, argv)) { /* nbvsim --help, nbvsim render --help */
		usage(stdout);
		return 0;
	}
	if (strcmp(argv[1], "scan") == 0)
		return cmd_scan(argc - 2, argv + 2);
	if (strcmp(argv[1], "render") == 0)
		return cmd_render(argc - 2, argv + 2);
	if (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0) {
		usage(stdout);
		return 0;
	}
	fprintf(stderr, "nbvsim: unknown command '%s'\n", argv[1]);
	usage(stderr);
	return EXIT_USAGE;
}
