#include "sim/svg.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

#define SVG_MAX_SIDE_PX 20000.0

int sim_svg_begin(struct sim_svg *g, FILE *f, struct vec2 lo, struct vec2 hi, double px_per_m)
{
	if (!g || !f || !(px_per_m > 0.0) || !(hi.x >= lo.x) || !(hi.y >= lo.y) ||
	    !isfinite(lo.x + lo.y + hi.x + hi.y))
		return NBV_EINVAL;
	double ex = fmax(hi.x - lo.x, 1e-3), ey = fmax(hi.y - lo.y, 1e-3);
	double k = px_per_m;
	if (ex * k > SVG_MAX_SIDE_PX)
		k = SVG_MAX_SIDE_PX / ex;
	if (ey * k > SVG_MAX_SIDE_PX)
		k = SVG_MAX_SIDE_PX / ey;
	g->f = f;
	g->px_per_m = k;
	g->x0_m = lo.x;
	g->y1_m = hi.y;
	g->w_px = ex * k + 2.0 * SIM_SVG_MARGIN_PX;
	g->h_px = ey * k + 2.0 * SIM_SVG_MARGIN_PX;
	fprintf(f,
		"<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
		"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
		"viewBox=\"0 0 %.1f %.1f\">\n"
		"<!-- world box [%.3f, %.3f] x [%.3f, %.3f] m at %.3f px/m -->\n"
		"<rect x=\"0\" y=\"0\" width=\"%.1f\" height=\"%.1f\" fill=\"white\"/>\n",
		ceil(g->w_px), ceil(g->h_px), g->w_px, g->h_px, lo.x, hi.x, lo.y, hi.y, k, g->w_px,
		g->h_px);
	return NBV_OK;
}

struct vec2 sim_svg_px(const struct sim_svg *g, struct vec2 p)
{
	struct vec2 q = {(p.x - g->x0_m) * g->px_per_m + SIM_SVG_MARGIN_PX,
			 (g->y1_m - p.y) * g->px_per_m + SIM_SVG_MARGIN_PX};
	return q;
}

void sim_svg_line(struct sim_svg *g, struct vec2 a, struct vec2 b, const char *color,
		  double width_px)
{
	struct vec2 pa = sim_svg_px(g, a), pb = sim_svg_px(g, b);
	fprintf(g->f,
		"<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\" stroke=\"%s\" "
		"stroke-width=\"%.2f\" stroke-linecap=\"round\"/>\n",
		pa.x, pa.y, pb.x, pb.y, color, width_px);
}

void sim_svg_world(struct sim_svg *g, const struct sim_world *w)
{
	if (!g || !w)
		return;
	if (w->kind == SIM_WORLD_MAP && w->grid.cell) {
		/* solid pixels as horizontal runs: one rect per run keeps the file small */
		const struct sim_grid *gr = &w->grid;
		fprintf(g->f, "<g fill=\"#d9d9d9\" stroke=\"none\">\n");
		for (uint32_t j = 0; j < gr->h; j++) {
			uint32_t i = 0;
			while (i < gr->w) {
				if (gr->cell[(size_t)j * gr->w + i] != SIM_CELL_SOLID) {
					i++;
					continue;
				}
				uint32_t i0 = i;
				while (i < gr->w &&
				       gr->cell[(size_t)j * gr->w + i] == SIM_CELL_SOLID)
					i++;
				struct vec2 tl = {gr->ox_m + i0 * gr->res_m,
						  gr->oy_m + (j + 1) * gr->res_m};
				struct vec2 p = sim_svg_px(g, tl);
				fprintf(g->f,
					"<rect x=\"%.2f\" y=\"%.2f\" width=\"%.2f\" "
					"height=\"%.2f\"/>\n",
					p.x, p.y, (i - i0) * gr->res_m * g->px_per_m,
					gr->res_m * g->px_per_m);
			}
		}
		fprintf(g->f, "</g>\n");
	}
	fprintf(g->f, "<g stroke=\"black\" stroke-width=\"1.5\" stroke-linecap=\"round\">\n");
	for (size_t k = 0; k < w->n_seg; k++) {
		struct vec2 a = sim_svg_px(g, w->seg[k].a), b = sim_svg_px(g, w->seg[k].b);
		fprintf(g->f, "<line x1=\"%.2f\" y1=\"%.2f\" x2=\"%.2f\" y2=\"%.2f\"/>\n", a.x, a.y,
			b.x, b.y);
	}
	fprintf(g->f, "</g>\n");
	sim_svg_pose(g, w->start, 0.5, "#2ca02c");
}

void sim_svg_points(struct sim_svg *g, const struct vec2 *p, size_t n, double r_px,
		    const char *color)
{
	if (!g || (!p && n))
		return;
	fprintf(g->f, "<g fill=\"%s\" stroke=\"none\">\n", color);
	for (size_t k = 0; k < n; k++) {
		struct vec2 q = sim_svg_px(g, p[k]);
		fprintf(g->f, "<circle cx=\"%.2f\" cy=\"%.2f\" r=\"%.2f\"/>\n", q.x, q.y, r_px);
	}
	fprintf(g->f, "</g>\n");
}

void sim_svg_path(struct sim_svg *g, const struct vec2 *p, size_t n, const char *color,
		  double width_px)
{
	if (!g || !p || n == 0)
		return;
	fprintf(g->f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"%.2f\" points=\"",
		color, width_px);
	for (size_t k = 0; k < n; k++) {
		struct vec2 q = sim_svg_px(g, p[k]);
		fprintf(g->f, "%s%.2f,%.2f", k ? " " : "", q.x, q.y);
	}
	fprintf(g->f, "\"/>\n");
}

void sim_svg_pose(struct sim_svg *g, struct pose2 pose, double len_m, const char *color)
{
	if (!g)
		return;
	struct vec2 a = {pose.x, pose.y};
	struct vec2 b = {pose.x + len_m * cos(pose.theta), pose.y + len_m * sin(pose.theta)};
	double h = 0.35 * len_m;
	struct vec2 l = {b.x - h * cos(pose.theta - 0.5), b.y - h * sin(pose.theta - 0.5)};
	struct vec2 r = {b.x - h * cos(pose.theta + 0.5), b.y - h * sin(pose.theta + 0.5)};
	sim_svg_line(g, a, b, color, 2.0);
	sim_svg_line(g, b, l, color, 2.0);
	sim_svg_line(g, b, r, color, 2.0);
}

void sim_svg_text(struct sim_svg *g, struct vec2 p, double size_px, const char *color,
		  const char *text)
{
	if (!g || !text)
		return;
	struct vec2 q = sim_svg_px(g, p);
	fprintf(g->f,
		"<text x=\"%.2f\" y=\"%.2f\" font-family=\"sans-serif\" font-size=\"%.1f\" "
		"fill=\"%s\">",
		q.x, q.y, size_px, color);
	for (const char *c = text; *c; c++) {
		switch (*c) {
		case '<': fputs("&lt;", g->f); break;
		case '>': fputs("&gt;", g->f); break;
		case '&': fputs("&amp;", g->f); break;
		case '"': fputs("&quot;", g->f); break;
		default: fputc(*c, g->f);
		}
	}
	fputs("</text>\n", g->f);
}

int sim_svg_end(struct sim_svg *g)
{
	if (!g || !g->f)
		return NBV_EINVAL;
	fputs("</svg>\n", g->f);
	if (fflush(g->f) != 0 || ferror(g->f))
		return NBV_EIO;
	return NBV_OK;
}

int sim_world_svg(FILE *f, const struct sim_world *w, double px_per_m)
{
	if (!f || !w)
		return NBV_EINVAL;
	struct sim_svg g;
	struct vec2 lo = w->lo, hi = w->hi;
	if (w->kind == SIM_WORLD_MAP) {
		lo.x = w->grid.ox_m;
		lo.y = w->grid.oy_m;
		hi.x = lo.x + w->grid.w * w->grid.res_m;
		hi.y = lo.y + w->grid.h * w->grid.res_m;
	}
	int rc = sim_svg_begin(&g, f, lo, hi, px_per_m);
	if (rc)
		return rc;
	sim_svg_world(&g, w);
	sim_svg_text(&g, (struct vec2){lo.x, hi.y}, 12.0, "#555555", w->name);
	return sim_svg_end(&g);
}
