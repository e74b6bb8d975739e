/*
 * The mission's output files, written through firmware/atomic.h:
 *
 * map.txt — the global map, one point a line:
 *
 *     # nbvmap map v1
 *     # frame: world, units: x_m y_m sigma_m
 *     # points: 1234
 *     # step: 12
 *     # param r_max_m = 8          (every configuration key, file syntax)
 *     # ...
 *     1.234567 -0.500000 0.010000
 *
 *   Lines starting with '#' are the header; every other line is "x y sigma" in metres
 *   (%.6f). The header's point count equals the number of data lines.
 *
 * map.svg — a picture in the manner of Amigoni & Caglioti's figures: map points as
 *   dots, the true walls (grey, simulated runs), the robot's path (estimated as driven:
 *   blue, a blocked move ends where it stopped, marked by an orange cross; true: the
 *   sampled trajectory, dashed green), observation positions as numbered discs (from 1;
 *   a place visited again lists its later numbers beside the first disc), the
 *   candidates of the last step that scored any (also when the mission then ended
 *   cannot_turn or step_limit) as small circles labelled with J and A/N/C/E[dH] (the
 *   chosen one red, unreachable ones grey; labels placed where they overlap no other),
 *   the robot (purple), a legend and a 1 m scale bar. Every candidate carries a <title>
 *   with all its terms (hover in a browser).
 */
#ifndef NBV_OUTPUTS_H
#define NBV_OUTPUTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "firmware/atomic.h"
#include "firmware/config.h"

#define OUT_LEGEND_LINES 6u   /* lines of the SVG legend (they fill its band) */
#define OUT_LEGEND_CHARS 120u /* characters a legend line */
#define OUT_DISC_PX      8.0  /* radius of an observation position's disc */

/* A candidate as the picture shows it. */
struct out_cand {
	struct vec2 q;       /* position (m, world) */
	bool reachable;      /* drawn blue and labelled; grey otherwise */
	bool chosen;         /* the selected one (red) */
	uint32_t n_a;        /* |A(q)| */
	double n_new;        /* N(q) */
	double c_m;          /* C, path length (m) */
	double gain_nats;    /* E[dH] */
	double j;            /* J (or the strategy's score) */
	const char *verdict; /* reachability verdict name ("ok", "path_blocked", ...) */
};

/* Everything map.svg shows; any list may be empty. */
struct out_scene {
	const struct pmap *map;
	const struct vec2 *wall_a, *wall_b; /* true wall segments a[i]-b[i] */
	size_t n_walls;
	const struct vec2 *path; /* estimated trajectory (m) */
	size_t n_path;
	const struct vec2 *true_path; /* true trajectory, simulated runs */
	size_t n_true_path;
	const struct vec2 *obs; /* observation positions, numbered from 1 */
	size_t n_obs;
	const struct out_cand *cands; /* the candidates of the last step that scored any */
	size_t n_cands;
	uint32_t cand_step;         /* that step (from 1), 0: none */
	const struct vec2 *blocked; /* where blocked moves stopped (estimated, m) */
	size_t n_blocked;
	struct pose2 robot;    /* current estimated pose */
	double robot_radius_m; /* drawn as a circle, 0: not drawn */
	char legend[OUT_LEGEND_LINES][OUT_LEGEND_CHARS];
	size_t n_legend;
};

/*
 * Write map.txt for map to path (atomically). cfg (may be NULL) fills the parameter
 * header. Returns NBV_OK or the atomic layer's error.
 */
int out_map_txt(struct atomic_file *f, const char *path, const struct pmap *map,
		const struct nbv_config *cfg, uint32_t step);

/* Write map.svg (atomically). NBV_OK or the atomic layer's error. */
int out_svg(struct atomic_file *f, const char *path, const struct out_scene *sc);

/* Escape text for XML (&, <, >, ", '): writes at most out_len - 1 chars plus NUL. */
void out_xml_escape(const char *in, char *out, size_t out_len);

#endif
