/*
 * A small SVG writer for worlds, maps and trajectories, shared by `nbvsim render` and the
 * controller's map.svg. World coordinates (m, y up) are mapped to pixels (y down) by
 * one scale; the caller opens a document over a box, draws layers, and closes it.
 *
 *     struct sim_svg g;
 *     sim_svg_begin(&g, f, lo, hi, 40.0);        // 40 px per metre
 *     sim_svg_world(&g, world);                  // walls (and the start)
 *     sim_svg_points(&g, pts, n, 1.5, "#d62728");
 *     sim_svg_path(&g, traj, m, "#1f77b4", 1.5);
 *     sim_svg_end(&g);                           // NBV_OK or NBV_EIO (write failed)
 *
 * Colours and text are written as given; text is XML-escaped.
 */
#ifndef NBV_SIM_SVG_H
#define NBV_SIM_SVG_H

#include <stddef.h>
#include <stdio.h>

#include "core/geom.h"
#include "sim/world.h"

#define SIM_SVG_MARGIN_PX 10.0

struct sim_svg {
	FILE *f;
	double px_per_m;
	double x0_m, y1_m; /* world x of the left edge, world y of the top edge */
	double w_px, h_px;
};

/*
 * Start a document showing the box [lo, hi] at px_per_m (> 0; the image is capped at
 * 20000 px a side by lowering the scale). NBV_OK or NBV_EINVAL.
 */
int sim_svg_begin(struct sim_svg *g, FILE *f, struct vec2 lo, struct vec2 hi, double px_per_m);

/* Pixel coordinates of a world point. */
struct vec2 sim_svg_px(const struct sim_svg *g, struct vec2 p);

/*
 * The world: solid raster cells in light grey for maps (merged into row runs), the
 * obstacle segments in black, and the start pose as a small green arrow.
 */
void sim_svg_world(struct sim_svg *g, const struct sim_world *w);

/* Filled circles of radius r_px. */
void sim_svg_points(struct sim_svg *g, const struct vec2 *p, size_t n, double r_px,
		    const char *color);
/* An open polyline. */
void sim_svg_path(struct sim_svg *g, const struct vec2 *p, size_t n, const char *color,
		  double width_px);
/* A pose as an arrow of length len_m. */
void sim_svg_pose(struct sim_svg *g, struct pose2 pose, double len_m, const char *color);
/* A line segment. */
void sim_svg_line(struct sim_svg *g, struct vec2 a, struct vec2 b, const char *color,
		  double width_px);
/* Text at a world point, size in px (escaped). */
void sim_svg_text(struct sim_svg *g, struct vec2 p, double size_px, const char *color,
		  const char *text);

/* Close the document. NBV_OK, or NBV_EIO if any write failed. */
int sim_svg_end(struct sim_svg *g);

/* Convenience: a whole document for a world (box = world bounds). NBV_OK or NBV_EIO. */
int sim_world_svg(FILE *f, const struct sim_world *w, double px_per_m);

#endif
