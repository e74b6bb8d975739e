/*
 * Line charts as SVG for the benchmarks (coverage against distance travelled, one
 * polyline per strategy): axes with "nice" ticks (1, 2 or 5 times a power of ten),
 * grid lines, axis labels, a title, a legend to the right of the plot area, optional
 * dashed horizontal reference lines (the 90 % coverage mark) and a dot at the end of
 * each series. Self-contained SVG 1.1 text, no scripts or external fonts.
 *
 *     struct sim_plot p;
 *     sim_plot_init(&p, "office: coverage vs distance", "distance travelled (m)",
 *                   "coverage");
 *     p.y_min = 0; p.y_max = 1;                  // fixed y range; x from the data
 *     struct sim_plot_series s = {xs, ys, n, "j", "#1f77b4"};
 *     sim_plot_svg(f, &p, &s, 1);                // NBV_OK, NBV_EINVAL or NBV_EIO
 */
#ifndef NBV_SIM_PLOT_H
#define NBV_SIM_PLOT_H

#include <stddef.h>
#include <stdio.h>

#define SIM_PLOT_MAX_REFS 4u /* horizontal reference lines */

struct sim_plot_series {
	const double *x, *y; /* n points, drawn as one polyline in order */
	size_t n;
	const char *label; /* legend text (escaped) */
	const char *color; /* SVG colour, e.g. "#1f77b4" */
};

struct sim_plot {
	const char *title, *x_label, *y_label; /* escaped; NULL: none */
	double x_min, x_max; /* axis range; x_max <= x_min: from the data (0 .. nice max) */
	double y_min, y_max; /* the same for y */
	double w_px, h_px;   /* whole image (default 720 x 420) */
	double ref_y[SIM_PLOT_MAX_REFS]; /* dashed horizontal lines at these y */
	size_t n_refs;
};

/* Defaults: no fixed ranges, 720 x 420 px, no reference lines. */
void sim_plot_init(struct sim_plot *p, const char *title, const char *x_label, const char *y_label);

/*
 * A tick step for a range: 1, 2 or 5 x 10^k giving about `ticks` intervals (>= 1).
 * Returns 1 for a non-positive or non-finite range.
 */
double sim_plot_nice_step(double range, unsigned ticks);

/*
 * Write the chart of n series (n may be 0: empty axes). Non-finite points are skipped;
 * points outside the range are clipped to it. NBV_OK, NBV_EINVAL (NULL f or p, a series
 * with n > 0 and NULL arrays, or a non-finite fixed range), NBV_EIO (a write failed).
 */
int sim_plot_svg(FILE *f, const struct sim_plot *p, const struct sim_plot_series *s, size_t n);

#endif
