#include "core/raster.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

void raster_init(struct raster *r, double cell_m, double centre_x, double centre_y)
{
	r->cell_m = cell_m > 0.0 ? cell_m : RASTER_DEFAULT_CELL_M;
	r->inv_cell = 1.0 / r->cell_m;
	/* centre at the middle of cell DIM/2 */
	r->origin_x = centre_x - ((double)(RASTER_DIM / 2u) + 0.5) * r->cell_m;
	r->origin_y = centre_y - ((double)(RASTER_DIM / 2u) + 0.5) * r->cell_m;
	r->n_free = 0;
	r->n_occ = 0;
	r->n_dropped = 0;
	r->bb_x0 = (int32_t)RASTER_DIM;
	r->bb_y0 = (int32_t)RASTER_DIM;
	r->bb_x1 = -1;
	r->bb_y1 = -1;
	memset(r->bits, 0, sizeof(r->bits));
}

static int32_t coord(double v)
{
	double c = floor(v);
	if (c > 1e9)
		c = 1e9;
	else if (c < -1e9)
		c = -1e9;
	return (int32_t)c;
}

static bool inside(int32_t cx, int32_t cy)
{
	return cx >= 0 && cy >= 0 && cx < (int32_t)RASTER_DIM && cy < (int32_t)RASTER_DIM;
}

bool raster_cell_of(const struct raster *r, double x, double y, int32_t *cx, int32_t *cy)
{
	*cx = coord((x - r->origin_x) * r->inv_cell);
	*cy = coord((y - r->origin_y) * r->inv_cell);
	return inside(*cx, *cy);
}

struct vec2 raster_cell_centre(const struct raster *r, int32_t cx, int32_t cy)
{
	struct vec2 p = {r->origin_x + ((double)cx + 0.5) * r->cell_m,
			 r->origin_y + ((double)cy + 0.5) * r->cell_m};
	return p;
}

enum raster_cell raster_get(const struct raster *r, int32_t cx, int32_t cy)
{
	if (!inside(cx, cy))
		return RASTER_UNKNOWN;
	uint32_t i = (uint32_t)cy * RASTER_DIM + (uint32_t)cx;
	return (enum raster_cell)(((unsigned)r->bits[i >> 2] >> ((i & 3u) * 2u)) & 3u);
}

enum raster_cell raster_at(const struct raster *r, double x, double y)
{
	int32_t cx, cy;
	raster_cell_of(r, x, y, &cx, &cy);
	return raster_get(r, cx, cy);
}

/* A write beyond the extent: lost, but counted (the mission reports it). */
static void dropped(struct raster *r)
{
	if (r->n_dropped < UINT32_MAX)
		r->n_dropped++;
}

void raster_set(struct raster *r, int32_t cx, int32_t cy, enum raster_cell v)
{
	if (!inside(cx, cy)) {
		if (v != RASTER_UNKNOWN)
			dropped(r);
		return;
	}
	uint32_t i = (uint32_t)cy * RASTER_DIM + (uint32_t)cx;
	unsigned sh = (i & 3u) * 2u;
	enum raster_cell old = (enum raster_cell)(((unsigned)r->bits[i >> 2] >> sh) & 3u);
	if (old == v)
		return;
	r->bits[i >> 2] = (uint8_t)((r->bits[i >> 2] & ~(3u << sh)) | ((unsigned)v << sh));
	if (old == RASTER_FREE)
		r->n_free--;
	else if (old == RASTER_OCCUPIED)
		r->n_occ--;
	if (v == RASTER_FREE)
		r->n_free++;
	else if (v == RASTER_OCCUPIED)
		r->n_occ++;
	if (v != RASTER_UNKNOWN) {
		if (cx < r->bb_x0)
			r->bb_x0 = cx;
		if (cx > r->bb_x1)
			r->bb_x1 = cx;
		if (cy < r->bb_y0)
			r->bb_y0 = cy;
		if (cy > r->bb_y1)
			r->bb_y1 = cy;
	}
}

/*
 * Amanatides-Woo traversal of a -> b in cell units. Calls fn(ctx, cx, cy, t0, t1) with
 * the parameter interval [t0, t1] of the segment inside the cell (t in [0, 1]).
 */
typedef int (*dda_fn)(void *ctx, int32_t cx, int32_t cy, double t0, double t1);

static size_t dda(const struct raster *r, struct vec2 a, struct vec2 b, dda_fn fn, void *ctx)
{
	double ax = (a.x - r->origin_x) * r->inv_cell, ay = (a.y - r->origin_y) * r->inv_cell;
	double bx = (b.x - r->origin_x) * r->inv_cell, by = (b.y - r->origin_y) * r->inv_cell;
	int32_t cx = coord(ax), cy = coord(ay);
	int32_t ex = coord(bx), ey = coord(by);
	double dx = bx - ax, dy = by - ay;
	int32_t sx = dx > 0 ? 1 : -1, sy = dy > 0 ? 1 : -1;
	/* t at which the segment crosses the next vertical / horizontal cell border */
	double tdx = dx != 0.0 ? fabs(1.0 / dx) : INFINITY;
	double tdy = dy != 0.0 ? fabs(1.0 / dy) : INFINITY;
	double tmx = dx > 0   ? ((double)cx + 1.0 - ax) * tdx
		     : dx < 0 ? (ax - (double)cx) * tdx
			      : INFINITY;
	double tmy = dy > 0   ? ((double)cy + 1.0 - ay) * tdy
		     : dy < 0 ? (ay - (double)cy) * tdy
			      : INFINITY;
	double t = 0.0;
	size_t n = 0;
	/* |ex-cx| + |ey-cy| + 1 cells at most; RASTER_MAX_TRACE bounds it for any input */
	while (n < RASTER_MAX_TRACE) {
		bool last = cx == ex && cy == ey;
		/* fmin(fmin(tmx, tmy), 1.0) without the calls (NaN as fmin treats it) */
		double m = isnan(tmy) || tmx < tmy ? tmx : tmy;
		double tn = last || !(m < 1.0) ? 1.0 : m;
		/* an end point on the border to a neighbouring cell: rounding may put the
		 * crossing at t >= 1; the end point's cell still comes last (it holds the echo) */
		bool border = !last && tn >= 1.0 && abs(ex - cx) + abs(ey - cy) == 1;
		if (border)
			tn = nextafter(1.0, 0.0);
		n++;
		if (fn && fn(ctx, cx, cy, t, tn))
			break;
		if (border) {
			t = tn;
			cx = ex;
			cy = ey;
			continue;
		}
		if (last || tn >= 1.0)
			break;
		t = tn;
		if (tmx < tmy) {
			cx += sx;
			tmx += tdx;
		} else {
			cy += sy;
			tmy += tdy;
		}
	}
	return n;
}

struct walk_ctx {
	raster_cell_fn fn;
	void *ctx;
};

static int walk_cb(void *ctx, int32_t cx, int32_t cy, double t0, double t1)
{
	struct walk_ctx *w = ctx;
	(void)t0;
	(void)t1;
	return w->fn ? w->fn(w->ctx, cx, cy) : 0;
}

size_t raster_walk(const struct raster *r, struct vec2 a, struct vec2 b, raster_cell_fn fn,
		   void *ctx)
{
	struct walk_ctx w = {fn, ctx};
	return dda(r, a, b, walk_cb, &w);
}

struct trace_ctx {
	struct raster *r;
	bool hit;
	size_t changed;
};

static int trace_cb(void *ctx, int32_t cx, int32_t cy, double t0, double t1)
{
	struct trace_ctx *c = ctx;
	(void)t0;
	enum raster_cell old = raster_get(c->r, cx, cy);
	enum raster_cell v;
	/* the last cell visited (t1 == 1) holds the end point, even on a cell border */
	if (t1 >= 1.0 && c->hit)
		v = RASTER_OCCUPIED;
	else
		v = old == RASTER_OCCUPIED ? RASTER_OCCUPIED : RASTER_FREE;
	if (v != old && inside(cx, cy)) {
		raster_set(c->r, cx, cy, v);
		c->changed++;
	} else if (!inside(cx, cy)) {
		dropped(c->r);
	}
	return 0;
}

size_t raster_trace(struct raster *r, struct vec2 from, struct vec2 to, bool hit)
{
	struct trace_ctx c = {r, hit, 0};
	dda(r, from, to, trace_cb, &c);
	return c.changed;
}

size_t raster_add_scan(struct raster *r, const struct scan *s, struct pose2 sensor, double noecho_m)
{
	size_t changed = 0;
	struct vec2 o = {sensor.x, sensor.y};
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS; i++) {
		double a = sensor.theta + scan_beam_angle(s, i);
		double range;
		bool hit;
		if (scan_beam_valid(s, i)) {
			range = s->range_m[i];
			hit = true;
		} else if ((s->status[i] == SCAN_BEAM_NO_ECHO ||
			    s->status[i] == SCAN_BEAM_OUT_OF_RANGE) &&
			   noecho_m > 0.0) {
			range = noecho_m;
			hit = false;
		} else {
			continue;
		}
		struct vec2 e = {o.x + range * cos(a), o.y + range * sin(a)};
		changed += raster_trace(r, o, e, hit);
	}
	return changed;
}

bool raster_is_frontier(const struct raster *r, int32_t cx, int32_t cy)
{
	if (raster_get(r, cx, cy) != RASTER_FREE)
		return false;
	/* a neighbour beyond the extent is not unknown space that could be explored */
	return (cx + 1 < (int32_t)RASTER_DIM && raster_get(r, cx + 1, cy) == RASTER_UNKNOWN) ||
	       (cx > 0 && raster_get(r, cx - 1, cy) == RASTER_UNKNOWN) ||
	       (cy + 1 < (int32_t)RASTER_DIM && raster_get(r, cx, cy + 1) == RASTER_UNKNOWN) ||
	       (cy > 0 && raster_get(r, cx, cy - 1) == RASTER_UNKNOWN);
}

size_t raster_frontiers(const struct raster *r, int32_t *out_cx, int32_t *out_cy, size_t cap)
{
	return raster_frontiers_in(r, r->bb_x0, r->bb_y0, r->bb_x1, r->bb_y1, out_cx, out_cy, cap);
}

size_t raster_frontiers_in(const struct raster *r, int32_t cx0, int32_t cy0, int32_t cx1,
			   int32_t cy1, int32_t *out_cx, int32_t *out_cy, size_t cap)
{
	size_t n = 0;
	if (cx0 < r->bb_x0)
		cx0 = r->bb_x0;
	if (cy0 < r->bb_y0)
		cy0 = r->bb_y0;
	if (cx1 > r->bb_x1)
		cx1 = r->bb_x1;
	if (cy1 > r->bb_y1)
		cy1 = r->bb_y1;
	for (int32_t cy = cy0; cy <= cy1; cy++) {
		for (int32_t cx = cx0; cx <= cx1; cx++) {
			if (!raster_is_frontier(r, cx, cy))
				continue;
			if (n < cap) {
				if (out_cx)
					out_cx[n] = cx;
				if (out_cy)
					out_cy[n] = cy;
			}
			n++;
		}
	}
	return n;
}

double raster_free_area_m2(const struct raster *r)
{
	return (double)r->n_free * r->cell_m * r->cell_m;
}

struct view_ctx {
	const struct raster *r;
	double len_m;          /* ray length */
	double unknown_m2;     /* accumulated polar area / dtheta */
	double unknown_len_m;  /* length of the ray's path through unknown cells */
	double reach_m;        /* where the ray ends: the first occupied cell, or len_m */
	enum raster_cell prev; /* state of the previous cell */
	bool first, unknown, frontier, hit;
};

static int view_cb(void *ctx, int32_t cx, int32_t cy, double t0, double t1)
{
	struct view_ctx *v = ctx;
	if (!inside(cx, cy))
		return 1; /* beyond the extent nothing can be mapped: no gain */
	enum raster_cell s = raster_get(v->r, cx, cy);
	if (s == RASTER_OCCUPIED) {
		v->reach_m = t0 * v->len_m;
		v->hit = true;
		return 1;
	}
	if (s == RASTER_UNKNOWN) {
		double r0 = t0 * v->len_m, r1 = t1 * v->len_m;
		v->unknown_m2 += 0.5 * (r1 * r1 - r0 * r0);
		v->unknown_len_m += r1 - r0;
		v->unknown = true;
		if (!v->first && v->prev == RASTER_FREE)
			v->frontier = true;
	}
	v->prev = s;
	v->first = false;
	return 0;
}

void raster_view(const struct raster *r, struct vec2 p, double range_m, uint32_t n_rays,
		 double free_path_m, struct raster_view *out)
{
	memset(out, 0, sizeof(*out));
	if (n_rays == 0 || !(range_m > 0.0))
		return;
	double dth = 2.0 * GEOM_PI / (double)n_rays;
	for (uint32_t k = 0; k < n_rays; k++) {
		double a = (double)k * dth;
		struct vec2 e = {p.x + range_m * cos(a), p.y + range_m * sin(a)};
		struct view_ctx v = {r,    range_m, 0.0,   0.0,  range_m, RASTER_UNKNOWN,
				     true, false,   false, false};
		dda(r, p, e, view_cb, &v);
		out->unknown_m2 += v.unknown_m2 * dth;
		out->rays++;
		out->rays_unknown += v.unknown ? 1u : 0u;
		out->rays_frontier += v.frontier ? 1u : 0u;
		out->rays_hit += v.hit ? 1u : 0u;
		out->reach_sum_m += v.reach_m;
		if (free_path_m > 0.0)
			out->unknown_hits += -expm1(-v.unknown_len_m / free_path_m);
	}
}
