#include "sim/metrics.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"

/* ---- coverage ------------------------------------------------------------------------ */

int sim_cov_init(struct sim_coverage *c, const struct sim_world *w, struct pose2 start)
{
	if (!c || !w || !w->grid.cell)
		return NBV_EINVAL;
	memset(c, 0, sizeof(*c));
	const struct sim_grid *g = &w->grid;
	size_t n = (size_t)g->w * g->h;
	c->world = w;
	c->cell_area_m2 = g->res_m * g->res_m;
	c->reach = calloc(n, 1);
	c->seen = calloc(n, 1);
	uint32_t *q = malloc(n * sizeof(*q));
	if (!c->reach || !c->seen || !q) {
		free(q);
		sim_cov_free(c);
		return NBV_EIO;
	}
	uint32_t si, sj;
	struct vec2 sp = {start.x, start.y};
	if (!sim_grid_cell_of(g, sp, &si, &sj) ||
	    g->cell[(size_t)sj * g->w + si] == SIM_CELL_SOLID) {
		free(q);
		return NBV_EDEGEN;
	}
	size_t k0 = (size_t)sj * g->w + si;
	uint8_t cls = g->cell[k0];
	size_t head = 0, tail = 0;
	c->reach[k0] = 1;
	q[tail++] = (uint32_t)k0;
	while (head < tail) {
		uint32_t k = q[head++];
		uint32_t i = k % g->w, j = k / g->w;
		uint32_t nb[4];
		int m = 0;
		if (i > 0)
			nb[m++] = k - 1;
		if (i + 1 < g->w)
			nb[m++] = k + 1;
		if (j > 0)
			nb[m++] = k - g->w;
		if (j + 1 < g->h)
			nb[m++] = k + g->w;
		for (int t = 0; t < m; t++) {
			if (!c->reach[nb[t]] && g->cell[nb[t]] == cls) {
				c->reach[nb[t]] = 1;
				q[tail++] = nb[t];
			}
		}
	}
	c->n_reach = tail;
	free(q);
	return NBV_OK;
}

void sim_cov_free(struct sim_coverage *c)
{
	if (!c)
		return;
	free(c->reach);
	free(c->seen);
	memset(c, 0, sizeof(*c));
}

void sim_cov_reset(struct sim_coverage *c)
{
	if (!c || !c->seen)
		return;
	memset(c->seen, 0, (size_t)c->world->grid.w * c->world->grid.h);
	c->n_seen = 0;
}

void sim_cov_add_ray(struct sim_coverage *c, struct vec2 o, double angle_rad, double len_m)
{
	if (!c || !c->seen || !(len_m > 0.0) || !isfinite(len_m))
		return;
	const struct sim_grid *g = &c->world->grid;
	uint32_t ui, uj;
	if (!sim_grid_cell_of(g, o, &ui, &uj))
		return;
	double dx = cos(angle_rad), dy = sin(angle_rad), res = g->res_m;
	int64_t i = ui, j = uj;
	int si = dx > 0.0 ? 1 : -1, sj = dy > 0.0 ? 1 : -1;
	double tdx = dx != 0.0 ? res / fabs(dx) : INFINITY;
	double tdy = dy != 0.0 ? res / fabs(dy) : INFINITY;
	double tmx = dx != 0.0 ? (g->ox_m + (double)(i + (si > 0)) * res - o.x) / dx : INFINITY;
	double tmy = dy != 0.0 ? (g->oy_m + (double)(j + (sj > 0)) * res - o.y) / dy : INFINITY;
	uint32_t steps = g->w + g->h + 2u;
	for (uint32_t it = 0; it < steps; it++) {
		size_t k = (size_t)j * g->w + (size_t)i;
		if (g->cell[k] == SIM_CELL_SOLID)
			break;
		if (!c->seen[k]) {
			c->seen[k] = 1;
			if (c->reach[k])
				c->n_seen++;
		}
		if (fmin(tmx, tmy) >= len_m)
			break;
		if (tmx < tmy) {
			tmx += tdx;
			i += si;
			if (i < 0 || i >= (int64_t)g->w)
				break;
		} else {
			tmy += tdy;
			j += sj;
			if (j < 0 || j >= (int64_t)g->h)
				break;
		}
	}
}

void sim_cov_add_rays(struct sim_coverage *c, struct pose2 pose, double start_rad, double step_rad,
		      const double *len_m, unsigned n, double cap_m)
{
	if (!c || !len_m)
		return;
	struct vec2 o = {pose.x, pose.y};
	for (unsigned k = 0; k < n; k++) {
		double l = fmin(len_m[k], cap_m);
		sim_cov_add_ray(c, o, pose.theta + start_rad + (double)k * step_rad, l);
	}
}

double sim_cov_fraction(const struct sim_coverage *c)
{
	if (!c || c->n_reach == 0)
		return 0.0;
	return (double)c->n_seen / (double)c->n_reach;
}

double sim_cov_area_m2(const struct sim_coverage *c)
{
	return c ? (double)c->n_reach * c->cell_area_m2 : 0.0;
}

/* ---- map error ----------------------------------------------------------------------- */

static double far_bound(const struct sim_world *w)
{
	/* no point can be farther from every segment than from the bounding box plus this */
	return 1e7 + (w->hi.x - w->lo.x) + (w->hi.y - w->lo.y);
}

typedef struct vec2 (*point_at_fn)(const void *src, size_t k);

static struct vec2 arr_at(const void *src, size_t k)
{
	return ((const struct vec2 *)src)[k];
}

static struct vec2 pmap_at(const void *src, size_t k)
{
	const struct pmap_point *p = &((const struct pmap *)src)->pts[k];
	struct vec2 v = {p->x, p->y};
	return v;
}

static int map_error(const struct sim_world *w, const void *src, point_at_fn at, size_t n,
		     struct sim_map_error *out)
{
	if (!w || !out || (n && !src))
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	double sum = 0.0, sum2 = 0.0, mx = 0.0, far = far_bound(w);
	for (size_t k = 0; k < n; k++) {
		double d = sim_world_obstacle_dist(w, at(src, k), far);
		if (!isfinite(d))
			d = far;
		sum += d;
		sum2 += d * d;
		mx = fmax(mx, d);
	}
	out->n = n;
	if (n) {
		out->mean_m = sum / (double)n;
		out->rms_m = sqrt(sum2 / (double)n);
		out->max_m = mx;
	}
	return NBV_OK;
}

int sim_map_error(const struct sim_world *w, const struct vec2 *pts, size_t n,
		  struct sim_map_error *out)
{
	return map_error(w, pts, arr_at, n, out);
}

int sim_map_error_pmap(const struct sim_world *w, const struct pmap *m, struct sim_map_error *out)
{
	if (!m)
		return NBV_EINVAL;
	return map_error(w, m, pmap_at, m->n, out);
}

/* ---- completeness -------------------------------------------------------------------- */

/* Points binned into square cells of side >= tol over the world's box (CSR). */
struct pgrid {
	double ox, oy, cell;
	uint32_t w, h;
	uint32_t *start; /* w*h + 1 */
	struct vec2 *pts;
};

static int pgrid_build(struct pgrid *g, const struct sim_world *w, const void *src, point_at_fn at,
		       size_t n, double tol)
{
	memset(g, 0, sizeof(*g));
	double ex = w->hi.x - w->lo.x + 2.0 * tol, ey = w->hi.y - w->lo.y + 2.0 * tol;
	g->cell = tol;
	while ((ex / g->cell + 1.0) * (ey / g->cell + 1.0) > 4194304.0)
		g->cell *= 2.0;
	g->ox = w->lo.x - tol;
	g->oy = w->lo.y - tol;
	g->w = (uint32_t)(ex / g->cell) + 1u;
	g->h = (uint32_t)(ey / g->cell) + 1u;
	size_t nc = (size_t)g->w * g->h;
	g->start = calloc(nc + 1, sizeof(*g->start));
	uint32_t *cellof = malloc((n ? n : 1) * sizeof(*cellof));
	if (!g->start || !cellof) {
		free(cellof);
		return NBV_EIO;
	}
	size_t kept = 0;
	for (size_t k = 0; k < n; k++) {
		struct vec2 p = at(src, k);
		double fx = (p.x - g->ox) / g->cell, fy = (p.y - g->oy) / g->cell;
		if (!(fx >= 0.0 && fy >= 0.0 && fx < (double)g->w && fy < (double)g->h)) {
			cellof[k] = UINT32_MAX; /* farther than tol from every boundary */
			continue;
		}
		cellof[k] = (uint32_t)fy * g->w + (uint32_t)fx;
		g->start[cellof[k] + 1]++;
		kept++;
	}
	for (size_t c = 0; c < nc; c++)
		g->start[c + 1] += g->start[c];
	g->pts = malloc((kept ? kept : 1) * sizeof(*g->pts));
	uint32_t *fill = malloc(nc * sizeof(*fill));
	if (!g->pts || !fill) {
		free(fill);
		free(cellof);
		return NBV_EIO;
	}
	memcpy(fill, g->start, nc * sizeof(*fill));
	for (size_t k = 0; k < n; k++)
		if (cellof[k] != UINT32_MAX)
			g->pts[fill[cellof[k]]++] = at(src, k);
	free(fill);
	free(cellof);
	return NBV_OK;
}

static void pgrid_free(struct pgrid *g)
{
	free(g->start);
	free(g->pts);
}

static bool pgrid_near(const struct pgrid *g, struct vec2 p, double tol)
{
	int64_t ci = (int64_t)floor((p.x - g->ox) / g->cell);
	int64_t cj = (int64_t)floor((p.y - g->oy) / g->cell);
	double tol2 = tol * tol;
	for (int64_t j = cj - 1; j <= cj + 1; j++) {
		if (j < 0 || j >= (int64_t)g->h)
			continue;
		for (int64_t i = ci - 1; i <= ci + 1; i++) {
			if (i < 0 || i >= (int64_t)g->w)
				continue;
			size_t c = (size_t)j * g->w + (size_t)i;
			for (uint32_t k = g->start[c]; k < g->start[c + 1]; k++)
				if (vec2_dist2(g->pts[k], p) <= tol2)
					return true;
		}
	}
	return false;
}

static bool near_reachable(const struct sim_coverage *cov, struct vec2 p)
{
	const struct sim_grid *g = &cov->world->grid;
	int64_t ci = (int64_t)floor((p.x - g->ox_m) / g->res_m);
	int64_t cj = (int64_t)floor((p.y - g->oy_m) / g->res_m);
	for (int64_t j = cj - 2; j <= cj + 2; j++) {
		if (j < 0 || j >= (int64_t)g->h)
			continue;
		for (int64_t i = ci - 2; i <= ci + 2; i++)
			if (i >= 0 && i < (int64_t)g->w && cov->reach[(size_t)j * g->w + (size_t)i])
				return true;
	}
	return false;
}

static int completeness(const struct sim_world *w, const struct sim_coverage *cov, const void *src,
			point_at_fn at, size_t n, double tol, struct sim_completeness *out)
{
	if (!w || !out || (n && !src) || !(tol > 0.0) || !isfinite(tol))
		return NBV_EINVAL;
	if (cov && (!cov->reach || cov->world != w))
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	struct pgrid g;
	int rc = pgrid_build(&g, w, src, at, n, tol);
	if (rc) {
		pgrid_free(&g);
		return rc;
	}
	double step = tol / 4.0;
	for (size_t s = 0; s < w->n_seg; s++) {
		struct vec2 a = w->seg[s].a, b = w->seg[s].b;
		double len = vec2_dist(a, b);
		size_t m = (size_t)ceil(len / step);
		m = m ? m : 1;
		double piece = len / (double)m;
		for (size_t k = 0; k < m; k++) {
			double u = ((double)k + 0.5) / (double)m;
			struct vec2 p = {a.x + u * (b.x - a.x), a.y + u * (b.y - a.y)};
			if (cov && !near_reachable(cov, p))
				continue;
			out->total_m += piece;
			if (n && pgrid_near(&g, p, tol))
				out->covered_m += piece;
		}
	}
	pgrid_free(&g);
	out->fraction = out->total_m > 0.0 ? out->covered_m / out->total_m : 0.0;
	return NBV_OK;
}

int sim_completeness(const struct sim_world *w, const struct sim_coverage *cov,
		     const struct vec2 *pts, size_t n, double tol_m, struct sim_completeness *out)
{
	return completeness(w, cov, pts, arr_at, n, tol_m, out);
}

int sim_completeness_pmap(const struct sim_world *w, const struct sim_coverage *cov,
			  const struct pmap *m, double tol_m, struct sim_completeness *out)
{
	if (!m)
		return NBV_EINVAL;
	return completeness(w, cov, m, pmap_at, m->n, tol_m, out);
}

struct sim_pose_error sim_pose_error(struct pose2 est, struct pose2 truth)
{
	struct sim_pose_error e;
	e.dist_m = hypot(est.x - truth.x, est.y - truth.y);
	e.dtheta_rad = fabs(geom_angle_diff(est.theta, truth.theta));
	return e;
}
