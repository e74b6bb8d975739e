#include "core/reach.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

static const char *const verdict_names[REACH_VERDICTS] = {
	"ok",           "target_outside", "target_unknown", "target_blocked",
	"path_blocked", "path_unknown",   "no_path"};

const char *reach_verdict_name(enum reach_verdict v)
{
	return (unsigned)v < REACH_VERDICTS ? verdict_names[v] : "?";
}

void reach_params_default(struct reach_params *p)
{
	p->robot_radius_m = 0.35;
	p->margin_m = 0.10;
	p->free_halfwidth_m = 0.20;
	p->sample_step_m = 0.25;
}

static int stop_cb(void *ctx, uint32_t idx, const struct pmap_point *pt)
{
	(void)ctx;
	(void)idx;
	(void)pt;
	return 1;
}

bool reach_disc_clear(const struct pmap *map, struct vec2 p, double radius_m)
{
	return pmap_visit_radius(map, p.x, p.y, radius_m, stop_cb, NULL) == 0;
}

struct seg_ctx {
	struct vec2 a, b;
	double r2;
	bool hit;
};

static int seg_cb(void *ctx, uint32_t idx, const struct pmap_point *pt)
{
	struct seg_ctx *c = ctx;
	(void)idx;
	struct vec2 q = {pt->x, pt->y};
	double d2 = geom_seg_dist2(q, c->a, c->b);
	/* A point already inside the clearance at the start only blocks a move that brings
	 * the robot closer to it: a robot that ended up near a wall may back away from it. */
	if (d2 < c->r2 && d2 < vec2_dist2(q, c->a) - 1e-12) {
		c->hit = true;
		return 1;
	}
	return 0;
}

/* Any map point closer than r_m to segment a-b? */
bool reach_seg_blocked(const struct pmap *map, struct vec2 a, struct vec2 b, double r_m,
		       double step_m)
{
	double len = vec2_dist(a, b);
	if (!(step_m > 0.0))
		step_m = 0.25;
	/* samples every <= step_m; a point within r of the segment is within rq of a sample */
	double ns = ceil(len / step_m);
	if (ns > 4096.0)
		ns = 4096.0; /* bound: 1 km at 0.25 m */
	unsigned n = (unsigned)ns;
	double h = n > 0 ? len / (double)n : 0.0;
	double rq = sqrt(r_m * r_m + 0.25 * h * h);
	struct seg_ctx c = {a, b, r_m * r_m, false};
	for (unsigned i = 0; i <= n; i++) {
		double t = n > 0 ? (double)i / (double)n : 0.0;
		double x = a.x + t * (b.x - a.x), y = a.y + t * (b.y - a.y);
		pmap_visit_radius(map, x, y, rq, seg_cb, &c);
		if (c.hit)
			return true;
	}
	return false;
}

static int unknown_cb(void *ctx, int32_t cx, int32_t cy)
{
	const struct raster *r = ctx;
	return raster_get(r, cx, cy) == RASTER_UNKNOWN;
}

/* Any unknown cell on the segment a-b (its last cell included)? */
static bool line_unknown(const struct raster *r, struct vec2 a, struct vec2 b)
{
	size_t n = raster_walk(r, a, b, NULL, NULL);
	/* the walk stops early on an unknown cell; the last cell visited may be it */
	if (raster_walk(r, a, b, unknown_cb, (void *)(uintptr_t)r) < n)
		return true;
	int32_t cx, cy;
	raster_cell_of(r, b.x, b.y, &cx, &cy);
	return raster_get(r, cx, cy) == RASTER_UNKNOWN;
}

/*
 * Does the corridor of half-width w around a-b contain an unknown cell? The centre line
 * and lines parallel to it every half cell out to +-w are walked cell by cell: every
 * cell the band crosses lies on one of them, at a cost proportional to the length (a
 * bounding-box scan of a long diagonal move would visit its whole square).
 */
static bool corridor_unknown(const struct raster *r, struct vec2 a, struct vec2 b, double w)
{
	if (line_unknown(r, a, b))
		return true;
	double len = vec2_dist(a, b);
	if (!(w > 0.0) || !(len > 0.0))
		return false;
	double nx = -(b.y - a.y) / len, ny = (b.x - a.x) / len;
	double ns = ceil(w / (0.5 * r->cell_m));
	if (ns > 64.0)
		ns = 64.0; /* bound: a corridor of 64 half cells each side */
	unsigned n = (unsigned)ns;
	for (unsigned k = 1; k <= n; k++) {
		double o = w * (double)k / (double)n;
		for (int sgn = -1; sgn <= 1; sgn += 2) {
			struct vec2 a2 = {a.x + sgn * o * nx, a.y + sgn * o * ny};
			struct vec2 b2 = {b.x + sgn * o * nx, b.y + sgn * o * ny};
			if (line_unknown(r, a2, b2))
				return true;
		}
	}
	return false;
}

enum reach_verdict reach_segment(const struct pmap *map, const struct raster *ras,
				 const struct reach_params *p, struct vec2 a, struct vec2 b)
{
	double clear = p->robot_radius_m + p->margin_m;
	if (ras) {
		int32_t cx, cy;
		if (!raster_cell_of(ras, b.x, b.y, &cx, &cy))
			return REACH_TARGET_OUTSIDE;
		if (raster_get(ras, cx, cy) != RASTER_FREE)
			return REACH_TARGET_UNKNOWN;
	}
	if (map) {
		if (!reach_disc_clear(map, b, clear))
			return REACH_TARGET_BLOCKED;
		if (reach_seg_blocked(map, a, b, clear, p->sample_step_m))
			return REACH_PATH_BLOCKED;
	}
	if (ras && corridor_unknown(ras, a, b, p->free_halfwidth_m))
		return REACH_PATH_UNKNOWN;
	return REACH_OK;
}
