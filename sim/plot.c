#include "sim/plot.h"

#include <math.h>
#include <stdbool.h>

#include "core/nbv_err.h"

/* Layout (px): room for tick labels left and below, the title above, the legend right. */
#define PLOT_LEFT_PX   64.0
#define PLOT_RIGHT_PX  130.0
#define PLOT_TOP_PX    34.0
#define PLOT_BOTTOM_PX 50.0
#define PLOT_MAX_TICKS 64u /* bound on tick loops whatever the range */

void sim_plot_init(struct sim_plot *p, const char *title, const char *x_label, const char *y_label)
{
	if (!p)
		return;
	p->title = title;
	p->x_label = x_label;
	p->y_label = y_label;
	p->x_min = p->y_min = 0.0;
	p->x_max = p->y_max = -1.0; /* automatic */
	p->w_px = 720.0;
	p->h_px = 420.0;
	p->n_refs = 0;
	for (size_t i = 0; i < SIM_PLOT_MAX_REFS; i++)
		p->ref_y[i] = 0.0;
}

double sim_plot_nice_step(double range, unsigned ticks)
{
	if (!(range > 0.0) || !isfinite(range))
		return 1.0;
	double raw = range / (double)(ticks ? ticks : 1u);
	double mag = pow(10.0, floor(log10(raw)));
	double f = raw / mag;
	double m = f <= 1.0 ? 1.0 : f <= 2.0 ? 2.0 : f <= 5.0 ? 5.0 : 10.0;
	return m * mag;
}

static void put_escaped(FILE *f, const char *s)
{
	for (; s && *s; s++) {
		switch (*s) {
		case '<': fputs("&lt;", f); break;
		case '>': fputs("&gt;", f); break;
		case '&': fputs("&amp;", f); break;
		case '"': fputs("&quot;", f); break;
		case '\'': fputs("&apos;", f); break;
		default: fputc(*s, f);
		}
	}
}

static void text(FILE *f, double x, double y, const char *anchor, double size_px, const char *extra,
		 const char *s)
{
	fprintf(f, "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"%s\" font-size=\"%.0f\"%s>", x, y,
		anchor, size_px, extra);
	put_escaped(f, s);
	fputs("</text>\n", f);
}

/* Data range of one coordinate over all series (finite values only). */
static bool data_range(const struct sim_plot_series *s, size_t n, bool want_x, double *lo,
		       double *hi)
{
	bool any = false;
	for (size_t k = 0; k < n; k++) {
		const double *v = want_x ? s[k].x : s[k].y;
		for (size_t i = 0; i < s[k].n; i++) {
			if (!isfinite(s[k].x[i]) || !isfinite(s[k].y[i]))
				continue;
			if (!any || v[i] < *lo)
				*lo = v[i];
			if (!any || v[i] > *hi)
				*hi = v[i];
			any = true;
		}
	}
	return any;
}

/* Fixed range, or 0 (or the data minimum when negative) .. the data maximum rounded up. */
static void axis_range(double fix_lo, double fix_hi, bool any, double lo, double hi, unsigned ticks,
		       double *out_lo, double *out_hi)
{
	if (fix_hi > fix_lo) {
		*out_lo = fix_lo;
		*out_hi = fix_hi;
		return;
	}
	if (!any) {
		*out_lo = 0.0;
		*out_hi = 1.0;
		return;
	}
	double a = lo < 0.0 ? lo : 0.0, b = hi > a ? hi : a + 1.0;
	double st = sim_plot_nice_step(b - a, ticks);
	*out_lo = floor(a / st) * st;
	*out_hi = ceil(b / st) * st;
	if (!(*out_hi > *out_lo))
		*out_hi = *out_lo + st;
}

static int decimals(double step)
{
	int d = (int)-floor(log10(step) + 1e-9);
	return d < 0 ? 0 : d > 6 ? 6 : d;
}

static double clampd(double v, double lo, double hi)
{
	return v < lo ? lo : v > hi ? hi : v;
}

int sim_plot_svg(FILE *f, const struct sim_plot *p, const struct sim_plot_series *s, size_t n)
{
	if (!f || !p || (n > 0 && !s))
		return NBV_EINVAL;
	for (size_t k = 0; k < n; k++)
		if (s[k].n > 0 && (!s[k].x || !s[k].y))
			return NBV_EINVAL;
	if (!isfinite(p->x_min + p->x_max + p->y_min + p->y_max))
		return NBV_EINVAL;
	double W = p->w_px > 200.0 ? p->w_px : 720.0, H = p->h_px > 150.0 ? p->h_px : 420.0;
	double x0 = PLOT_LEFT_PX, x1 = W - PLOT_RIGHT_PX, y0 = PLOT_TOP_PX, y1 = H - PLOT_BOTTOM_PX;
	double dlo = 0, dhi = 0, xlo, xhi, ylo, yhi;
	bool any = data_range(s, n, true, &dlo, &dhi);
	axis_range(p->x_min, p->x_max, any, dlo, dhi, 8, &xlo, &xhi);
	any = data_range(s, n, false, &dlo, &dhi);
	axis_range(p->y_min, p->y_max, any, dlo, dhi, 5, &ylo, &yhi);
	double kx = (x1 - x0) / (xhi - xlo), ky = (y1 - y0) / (yhi - ylo);

	fprintf(f,
		"<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
		"<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" "
		"viewBox=\"0 0 %.0f %.0f\" font-family=\"DejaVu Sans, Arial, sans-serif\">\n"
		"<rect x=\"0\" y=\"0\" width=\"%.0f\" height=\"%.0f\" fill=\"white\"/>\n",
		W, H, W, H, W, H);
	if (p->title)
		text(f, 0.5 * (x0 + x1), 20.0, "middle", 14, " font-weight=\"bold\"", p->title);

	/* grid and ticks */
	double xs = sim_plot_nice_step(xhi - xlo, 8), ys = sim_plot_nice_step(yhi - ylo, 5);
	int xd = decimals(xs), yd = decimals(ys);
	fputs("<g stroke=\"#e0e0e0\" stroke-width=\"1\">\n", f);
	double t0 = ceil(xlo / xs - 1e-9) * xs;
	for (unsigned i = 0; i < PLOT_MAX_TICKS && t0 + i * xs <= xhi + 1e-9 * xs; i++) {
		double px = x0 + (t0 + i * xs - xlo) * kx;
		fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n", px, y0, px,
			y1);
	}
	double u0 = ceil(ylo / ys - 1e-9) * ys;
	for (unsigned i = 0; i < PLOT_MAX_TICKS && u0 + i * ys <= yhi + 1e-9 * ys; i++) {
		double py = y1 - (u0 + i * ys - ylo) * ky;
		fprintf(f, "<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n", x0, py, x1,
			py);
	}
	fputs("</g>\n<g font-size=\"11\" fill=\"#333333\">\n", f);
	char buf[64];
	for (unsigned i = 0; i < PLOT_MAX_TICKS && t0 + i * xs <= xhi + 1e-9 * xs; i++) {
		double v = t0 + i * xs, px = x0 + (v - xlo) * kx;
		snprintf(buf, sizeof(buf), "%.*f", xd, fabs(v) < 0.5 * xs ? 0.0 : v);
		text(f, px, y1 + 16.0, "middle", 11, "", buf);
	}
	for (unsigned i = 0; i < PLOT_MAX_TICKS && u0 + i * ys <= yhi + 1e-9 * ys; i++) {
		double v = u0 + i * ys, py = y1 - (v - ylo) * ky;
		snprintf(buf, sizeof(buf), "%.*f", yd, fabs(v) < 0.5 * ys ? 0.0 : v);
		text(f, x0 - 6.0, py + 4.0, "end", 11, "", buf);
	}
	fputs("</g>\n", f);
	fprintf(f,
		"<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" fill=\"none\" "
		"stroke=\"#333333\" stroke-width=\"1\"/>\n",
		x0, y0, x1 - x0, y1 - y0);
	if (p->x_label)
		text(f, 0.5 * (x0 + x1), H - 12.0, "middle", 12, "", p->x_label);
	if (p->y_label) {
		fprintf(f,
			"<text x=\"0\" y=\"0\" text-anchor=\"middle\" font-size=\"12\" "
			"transform=\"translate(16 %.1f) rotate(-90)\">",
			0.5 * (y0 + y1));
		put_escaped(f, p->y_label);
		fputs("</text>\n", f);
	}
	for (size_t i = 0; i < p->n_refs && i < SIM_PLOT_MAX_REFS; i++) {
		double v = p->ref_y[i];
		if (!isfinite(v) || v < ylo || v > yhi)
			continue;
		double py = y1 - (v - ylo) * ky;
		fprintf(f,
			"<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#888888\" "
			"stroke-width=\"1\" stroke-dasharray=\"5 4\"/>\n",
			x0, py, x1, py);
	}

	/* series, then the legend */
	for (size_t k = 0; k < n; k++) {
		const char *col = s[k].color ? s[k].color : "black";
		fprintf(f,
			"<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" "
			"stroke-linejoin=\"round\" stroke-opacity=\"0.9\" points=\"",
			col);
		double lx = 0, ly = 0;
		bool have = false;
		for (size_t i = 0; i < s[k].n; i++) {
			if (!isfinite(s[k].x[i]) || !isfinite(s[k].y[i]))
				continue;
			lx = x0 + (clampd(s[k].x[i], xlo, xhi) - xlo) * kx;
			ly = y1 - (clampd(s[k].y[i], ylo, yhi) - ylo) * ky;
			fprintf(f, "%s%.1f,%.1f", have ? " " : "", lx, ly);
			have = true;
		}
		fputs("\"/>\n", f);
		if (have)
			fprintf(f, "<circle cx=\"%.1f\" cy=\"%.1f\" r=\"3.5\" fill=\"%s\"/>\n", lx,
				ly, col);
	}
	for (size_t k = 0; k < n; k++) {
		double ly = y0 + 14.0 + 20.0 * (double)k, lx = x1 + 14.0;
		fprintf(f,
			"<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"%s\" "
			"stroke-width=\"2.5\"/>\n",
			lx, ly - 4.0, lx + 24.0, ly - 4.0, s[k].color ? s[k].color : "black");
		text(f, lx + 30.0, ly, "start", 12, "", s[k].label ? s[k].label : "");
	}
	fputs("</svg>\n", f);
	return ferror(f) ? NBV_EIO : NBV_OK;
}
