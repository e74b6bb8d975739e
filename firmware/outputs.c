/* map.txt and map.svg (formats in outputs.h). */
#include "firmware/outputs.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

#define SVG_TARGET_PX 1000.0 /* longer side of the picture's map area */
#define SVG_MIN_PPM   8.0    /* pixels per metre bounds: huge worlds stay legible ... */
#define SVG_MAX_PPM   160.0  /* ... and tiny ones are not blown up */
#define SVG_MARGIN_M  1.0    /* world margin around everything drawn */
#define SVG_LEGEND_PX 130.0  /* band above the map for the legend */
#define SVG_MERGE_MAX 4096u  /* positions checked for revisits (quadratic, so bounded) */
/* Two discs nearer than this overlap: the later number is listed beside the first. */
#define SVG_MERGE_PX          (2.0 * OUT_DISC_PX)
#define EXPLORE_MAX_CANDS_OUT 64u   /* labels placed without overlap (>= the mapper's K) */
#define SVG_LABEL_PLACES      8u    /* places tried around a candidate for its label */
#define SVG_BOXES_MAX         4096u /* label obstacles: discs, candidates, labels */

int out_map_txt(struct atomic_file *f, const char *path, const struct pmap *map,
		const struct nbv_config *cfg, uint32_t step)
{
	if (!f || !path || !map)
		return NBV_EINVAL;
	int rc = atomic_open(f, path);
	if (rc != NBV_OK)
		return rc;
	atomic_printf(f,
		      "# nbvmap map v1\n"
		      "# frame: world, units: x_m y_m sigma_m\n"
		      "# points: %u\n"
		      "# step: %u\n",
		      (unsigned)map->n, (unsigned)step);
	if (cfg) {
		for (size_t i = 0; i < cfg_table_len; i++) {
			char val[CFG_STR_MAX];
			cfg_format_value(cfg, &cfg_table[i], val, sizeof val);
			atomic_printf(f, "# param %s =%s%s\n", cfg_table[i].name, val[0] ? " " : "",
				      val);
		}
	}
	for (uint32_t i = 0; i < map->n; i++) {
		const struct pmap_point *p = &map->pts[i];
		atomic_printf(f, "%.6f %.6f %.6f\n", p->x, p->y, p->sigma);
	}
	return atomic_commit(f);
}

void out_xml_escape(const char *in, char *out, size_t out_len)
{
	size_t k = 0;
	if (out_len == 0)
		return;
	for (const char *p = in ? in : ""; *p; p++) {
		const char *rep = NULL;
		switch (*p) {
		case '&': rep = "&amp;"; break;
		case '<': rep = "&lt;"; break;
		case '>': rep = "&gt;"; break;
		case '"': rep = "&quot;"; break;
		case '\'': rep = "&apos;"; break;
		default: break;
		}
		/* Control characters are not allowed in XML 1.0 text: drop them. */
		if (!rep && (unsigned char)*p < 0x20 && *p != '\t' && *p != '\n')
			continue;
		size_t n = rep ? strlen(rep) : 1;
		if (k + n >= out_len)
			break;
		memcpy(out + k, rep ? rep : p, n);
		k += n;
	}
	out[k] = '\0';
}

/* World-to-picture transform. */
struct view {
	double xmin, ymax, ppm, top_px;
	double width_px; /* labels stay inside */
};

static double px(const struct view *v, double x)
{
	return (x - v->xmin) * v->ppm;
}

static double py(const struct view *v, double y)
{
	return v->top_px + (v->ymax - y) * v->ppm;
}

struct bounds {
	double x0, y0, x1, y1;
	bool any;
};

static void grow(struct bounds *b, double x, double y)
{
	if (!isfinite(x) || !isfinite(y))
		return;
	if (!b->any) {
		b->x0 = b->x1 = x;
		b->y0 = b->y1 = y;
		b->any = true;
		return;
	}
	b->x0 = fmin(b->x0, x);
	b->x1 = fmax(b->x1, x);
	b->y0 = fmin(b->y0, y);
	b->y1 = fmax(b->y1, y);
}

static void scene_bounds(const struct out_scene *sc, struct bounds *b)
{
	memset(b, 0, sizeof *b);
	if (sc->map)
		for (uint32_t i = 0; i < sc->map->n; i++)
			grow(b, sc->map->pts[i].x, sc->map->pts[i].y);
	for (size_t i = 0; i < sc->n_walls; i++) {
		grow(b, sc->wall_a[i].x, sc->wall_a[i].y);
		grow(b, sc->wall_b[i].x, sc->wall_b[i].y);
	}
	for (size_t i = 0; i < sc->n_path; i++)
		grow(b, sc->path[i].x, sc->path[i].y);
	for (size_t i = 0; i < sc->n_true_path; i++)
		grow(b, sc->true_path[i].x, sc->true_path[i].y);
	for (size_t i = 0; i < sc->n_cands; i++)
		grow(b, sc->cands[i].q.x, sc->cands[i].q.y);
	grow(b, sc->robot.x, sc->robot.y);
	if (!b->any) {
		b->x0 = b->y0 = 0;
		b->x1 = b->y1 = 1;
	}
	b->x0 -= SVG_MARGIN_M;
	b->y0 -= SVG_MARGIN_M;
	b->x1 += SVG_MARGIN_M;
	b->y1 += SVG_MARGIN_M;
}

static void polyline(struct atomic_file *f, const struct view *v, const struct vec2 *p, size_t n,
		     const char *style)
{
	if (n < 2)
		return;
	atomic_printf(f, "<polyline %s points=\"", style);
	for (size_t i = 0; i < n; i++)
		atomic_printf(f, "%s%.1f,%.1f", i ? " " : "", px(v, p[i].x), py(v, p[i].y));
	atomic_printf(f, "\"/>\n");
}

/* Label boxes placed so far (px); a label goes to the first place that overlaps none. */
struct boxes {
	double x[SVG_BOXES_MAX], y[SVG_BOXES_MAX], w[SVG_BOXES_MAX], h[SVG_BOXES_MAX];
	size_t n;
};

static bool box_free(const struct boxes *b, double x, double y, double w, double h)
{
	for (size_t i = 0; i < b->n; i++)
		if (x < b->x[i] + b->w[i] && b->x[i] < x + w && y < b->y[i] + b->h[i] &&
		    b->y[i] < y + h)
			return false;
	return true;
}

static void box_add(struct boxes *b, double x, double y, double w, double h)
{
	if (b->n >= SVG_BOXES_MAX)
		return;
	b->x[b->n] = x;
	b->y[b->n] = y;
	b->w[b->n] = w;
	b->h[b->n] = h;
	b->n++;
}

static void candidates(struct atomic_file *f, const struct view *v, const struct out_scene *sc)
{
	static struct boxes lab;
	lab.n = 0;
	/* the position discs and the candidates' circles are obstacles for the labels too */
	for (size_t i = 0; i < sc->n_obs && i < SVG_BOXES_MAX / 2; i++)
		box_add(&lab, px(v, sc->obs[i].x) - OUT_DISC_PX, py(v, sc->obs[i].y) - OUT_DISC_PX,
			2 * OUT_DISC_PX, 2 * OUT_DISC_PX);
	for (size_t i = 0; i < sc->n_cands && i < EXPLORE_MAX_CANDS_OUT; i++)
		box_add(&lab, px(v, sc->cands[i].q.x) - 6, py(v, sc->cands[i].q.y) - 6, 12, 12);
	atomic_printf(f, "<g id=\"candidates\" font-size=\"9\" font-family=\"sans-serif\">\n");
	/* Unreachable first so that the labelled ones are drawn on top. */
	for (int pass = 0; pass < 2; pass++) {
		for (size_t i = 0; i < sc->n_cands; i++) {
			const struct out_cand *c = &sc->cands[i];
			if ((pass == 0) == c->reachable || !isfinite(c->q.x) || !isfinite(c->q.y))
				continue;
			double x = px(v, c->q.x), y = py(v, c->q.y);
			char verdict[64];
			out_xml_escape(c->verdict ? c->verdict : "", verdict, sizeof verdict);
			const char *col = c->chosen      ? "#d62728"
					  : c->reachable ? "#1f77b4"
							 : "#aaaaaa";
			atomic_printf(
				f,
				"<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%.1f\" fill=\"white\" "
				"stroke=\"%s\" stroke-width=\"%s\"><title>step %u, candidate %zu "
				"(%.2f, %.2f) %s: A=%u N=%.1f C=%.2f m E[dH]=%.1f J=%.2f</title>"
				"</circle>\n",
				x, y, c->chosen ? 6.0 : 4.0, col, c->chosen ? "2.5" : "1.2",
				(unsigned)sc->cand_step, i, c->q.x, c->q.y, verdict,
				(unsigned)c->n_a, c->n_new, c->c_m, c->gain_nats, c->j);
			if (!c->reachable)
				continue;
			/* two lines, about 95 x 20 px: right, below-right, left, above-left,
			 * below, above, farther below and above */
			static const double off[SVG_LABEL_PLACES][2] = {
				{7, -10}, {7, 8},     {-102, -10}, {-102, -28},
				{-47, 9}, {-47, -29}, {-47, 24},   {-47, -44}};
			const double lw = 95.0, lh = 20.0;
			/* the first free place inside the picture, else the first inside */
			unsigned k = SVG_LABEL_PLACES, inside = SVG_LABEL_PLACES;
			for (unsigned o = 0; o < SVG_LABEL_PLACES && k == SVG_LABEL_PLACES; o++) {
				double ox = x + off[o][0];
				if (ox < 0 || ox + lw > v->width_px)
					continue;
				if (inside == SVG_LABEL_PLACES)
					inside = o;
				if (box_free(&lab, ox, y + off[o][1], lw, lh))
					k = o;
			}
			if (k == SVG_LABEL_PLACES)
				k = inside == SVG_LABEL_PLACES ? 0 : inside;
			double lx = x + off[k][0], ly = y + off[k][1];
			box_add(&lab, lx, ly, lw, lh);
			atomic_printf(
				f,
				"<text x=\"%.1f\" y=\"%.1f\" fill=\"%s\"%s>J %.1f</text>\n"
				"<text x=\"%.1f\" y=\"%.1f\" fill=\"#555555\">A %u N %.0f C %.1f "
				"E %.0f</text>\n",
				lx, ly + 8, col, c->chosen ? " font-weight=\"bold\"" : "", c->j, lx,
				ly + 18, (unsigned)c->n_a, c->n_new, c->c_m, c->gain_nats);
		}
	}
	atomic_printf(f, "</g>\n");
}

int out_svg(struct atomic_file *f, const char *path, const struct out_scene *sc)
{
	if (!f || !path || !sc)
		return NBV_EINVAL;
	struct bounds b;
	scene_bounds(sc, &b);
	double w_m = b.x1 - b.x0, h_m = b.y1 - b.y0;
	double ppm = SVG_TARGET_PX / fmax(w_m, h_m);
	ppm = ppm < SVG_MIN_PPM ? SVG_MIN_PPM : ppm > SVG_MAX_PPM ? SVG_MAX_PPM : ppm;
	double width = fmax(w_m * ppm, 420.0), height = h_m * ppm + SVG_LEGEND_PX;
	struct view v = {b.x0, b.y1, ppm, SVG_LEGEND_PX, width};

	int rc = atomic_open(f, path);
	if (rc != NBV_OK)
		return rc;
	atomic_printf(f,
		      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
		      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
		      "viewBox=\"0 0 %.0f %.0f\">\n"
		      "<title>nbvmap map</title>\n"
		      "<rect x=\"0\" y=\"0\" width=\"%.0f\" height=\"%.0f\" fill=\"white\"/>\n",
		      width, height, width, height, width, height);

	/* 1 m grid, faint: distances can be read off the picture. */
	atomic_printf(f, "<g id=\"grid\" stroke=\"#f0f0f0\" stroke-width=\"1\">\n");
	for (double gx = ceil(b.x0); gx <= b.x1 && w_m < 500; gx += 1.0)
		atomic_printf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n",
			      px(&v, gx), py(&v, b.y1), px(&v, gx), py(&v, b.y0));
	for (double gy = ceil(b.y0); gy <= b.y1 && h_m < 500; gy += 1.0)
		atomic_printf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n",
			      px(&v, b.x0), py(&v, gy), px(&v, b.x1), py(&v, gy));
	atomic_printf(f, "</g>\n");

	if (sc->n_walls) {
		atomic_printf(f,
			      "<g id=\"walls\" stroke=\"#c8c8c8\" stroke-width=\"%.1f\" "
			      "stroke-linecap=\"round\">\n",
			      fmax(2.0, 0.06 * ppm));
		for (size_t i = 0; i < sc->n_walls; i++)
			atomic_printf(f,
				      "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n",
				      px(&v, sc->wall_a[i].x), py(&v, sc->wall_a[i].y),
				      px(&v, sc->wall_b[i].x), py(&v, sc->wall_b[i].y));
		atomic_printf(f, "</g>\n");
	}

	/* Map points: one path of zero-length segments with round caps = dots. */
	if (sc->map && sc->map->n) {
		atomic_printf(
			f, "<path id=\"map\" fill=\"none\" stroke=\"black\" stroke-width=\"2.2\" "
			   "stroke-linecap=\"round\" d=\"");
		for (uint32_t i = 0; i < sc->map->n; i++)
			atomic_printf(f, "M%.1f %.1fh0", px(&v, sc->map->pts[i].x),
				      py(&v, sc->map->pts[i].y));
		atomic_printf(f, "\"/>\n");
	}

	polyline(f, &v, sc->true_path, sc->n_true_path,
		 "id=\"true_path\" fill=\"none\" stroke=\"#2ca02c\" stroke-width=\"1.5\" "
		 "stroke-dasharray=\"5,4\"");
	polyline(f, &v, sc->path, sc->n_path,
		 "id=\"path\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"2\"");

	if (sc->n_blocked) {
		atomic_printf(f, "<g id=\"blocked\" stroke=\"#ff7f0e\" stroke-width=\"3\">\n");
		for (size_t i = 0; i < sc->n_blocked; i++) {
			double x = px(&v, sc->blocked[i].x), y = py(&v, sc->blocked[i].y);
			atomic_printf(f,
				      "<path d=\"M%.1f %.1fl10 10M%.1f %.1fl10 -10\"><title>move "
				      "blocked, stopped here</title></path>\n",
				      x - 5, y - 5, x - 5, y + 5);
		}
		atomic_printf(f, "</g>\n");
	}
	candidates(f, &v, sc);

	atomic_printf(f, "<g id=\"positions\" font-size=\"11\" font-family=\"sans-serif\" "
			 "font-weight=\"bold\" text-anchor=\"middle\">\n");
	/* A position visited again gets no second disc: its later numbers are listed beside
	 * the first one ("3, 7"), so no label hides another. The search is bounded. */
	for (size_t i = 0; i < sc->n_obs; i++) {
		double x = px(&v, sc->obs[i].x), y = py(&v, sc->obs[i].y);
		bool again = false;
		for (size_t j = 0; j < i && i < SVG_MERGE_MAX && !again; j++)
			again = hypot(px(&v, sc->obs[j].x) - x, py(&v, sc->obs[j].y) - y) <
				SVG_MERGE_PX;
		if (again)
			continue;
		atomic_printf(f,
			      "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%.0f\" fill=\"#1f77b4\"/>"
			      "<text x=\"%.1f\" y=\"%.1f\" fill=\"white\">%zu</text>\n",
			      x, y, OUT_DISC_PX, x, y + 4, i + 1);
		char later[96];
		size_t used = 0;
		later[0] = '\0';
		for (size_t j = i + 1; j < sc->n_obs && j < SVG_MERGE_MAX; j++) {
			if (hypot(px(&v, sc->obs[j].x) - x, py(&v, sc->obs[j].y) - y) >=
			    SVG_MERGE_PX)
				continue;
			int n = snprintf(later + used, sizeof later - used, "%s%zu",
					 used ? ", " : "", j + 1);
			if (n < 0 || (size_t)n >= sizeof later - used)
				break;
			used += (size_t)n;
		}
		if (used)
			atomic_printf(f,
				      "<text x=\"%.1f\" y=\"%.1f\" fill=\"#1f77b4\" "
				      "text-anchor=\"start\">%s</text>\n",
				      x + 10, y - 8, later);
	}
	atomic_printf(f, "</g>\n");

	if (sc->robot_radius_m > 0 && isfinite(sc->robot.x) && isfinite(sc->robot.y)) {
		double x = px(&v, sc->robot.x), y = py(&v, sc->robot.y);
		double r = sc->robot_radius_m * ppm;
		atomic_printf(f,
			      "<g id=\"robot\" stroke=\"#9467bd\" stroke-width=\"2\" fill=\"none\">"
			      "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"%.1f\"/><line x1=\"%.1f\" "
			      "y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/></g>\n",
			      x, y, r, x, y, x + r * cos(sc->robot.theta),
			      y - r * sin(sc->robot.theta));
	}

	/* Legend and scale bar in the band above the map. */
	atomic_printf(f, "<g id=\"legend\" font-size=\"13\" font-family=\"sans-serif\">\n");
	for (size_t i = 0; i < sc->n_legend && i < OUT_LEGEND_LINES; i++) {
		char line[OUT_LEGEND_CHARS * 6];
		out_xml_escape(sc->legend[i], line, sizeof line);
		atomic_printf(f, "<text x=\"10\" y=\"%.0f\">%s</text>\n", 20.0 + 15.0 * (double)i,
			      line);
	}
	atomic_printf(f,
		      "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\" "
		      "stroke-width=\"3\"/><text x=\"%.1f\" y=\"%.1f\">1 m</text>\n",
		      width - 20 - ppm, 20.0, width - 20, 20.0, width - 20 - ppm, 36.0);
	atomic_printf(f,
		      "<text x=\"10\" y=\"%.0f\" font-size=\"10\" fill=\"#555555\">dots: map; "
		      "grey: true walls; blue: path as driven, numbered positions; green dashed: "
		      "true path (sampled); orange x: blocked move stopped; purple: robot</text>\n",
		      SVG_LEGEND_PX - 22.0);
	if (sc->cand_step)
		atomic_printf(
			f,
			"<text x=\"10\" y=\"%.0f\" font-size=\"10\" fill=\"#555555\">circles: "
			"candidates of step %u (red: chosen, blue: reachable, grey: "
			"unreachable)</text>\n",
			SVG_LEGEND_PX - 10.0, (unsigned)sc->cand_step);
	atomic_printf(f, "</g>\n</svg>\n");
	return atomic_commit(f);
}
