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
static bool seg_blocked(const struct pmap *map, struct vec2 a, struct vec2 b, double r_m,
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
		if (seg_blocked(map, a, b, clear, p->sample_step_m))
			return REACH_PATH_BLOCKED;
	}
	if (ras && corridor_unknown(ras, a, b, p->free_halfwidth_m))
		return REACH_PATH_UNKNOWN;
	return REACH_OK;
}

/* ---- planner ------------------------------------------------------------------------ */

enum { PL_UNSEEN = 0, PL_BLOCKED = 1, PL_OPEN = 2, PL_CLOSED = 3 };

static bool heap_less(const struct reach_plan *pl, uint32_t a, uint32_t b)
{
	return pl->dist_m[pl->heap[a]] < pl->dist_m[pl->heap[b]];
}

static void heap_swap(struct reach_plan *pl, uint32_t a, uint32_t b)
{
	uint32_t t = pl->heap[a];
	pl->heap[a] = pl->heap[b];
	pl->heap[b] = t;
	pl->heap_pos[pl->heap[a]] = (int32_t)a;
	pl->heap_pos[pl->heap[b]] = (int32_t)b;
}

static void heap_up(struct reach_plan *pl, uint32_t i)
{
	while (i > 0) {
		uint32_t parent = (i - 1u) / 2u;
		if (!heap_less(pl, i, parent))
			break;
		heap_swap(pl, i, parent);
		i = parent;
	}
}

static void heap_down(struct reach_plan *pl, uint32_t i)
{
	for (;;) {
		uint32_t l = 2u * i + 1u, r = l + 1u, m = i;
		if (l < pl->heap_n && heap_less(pl, l, m))
			m = l;
		if (r < pl->heap_n && heap_less(pl, r, m))
			m = r;
		if (m == i)
			break;
		heap_swap(pl, i, m);
		i = m;
	}
}

static uint32_t heap_pop(struct reach_plan *pl)
{
	uint32_t top = pl->heap[0];
	pl->heap_n--;
	if (pl->heap_n > 0) {
		pl->heap[0] = pl->heap[pl->heap_n];
		pl->heap_pos[pl->heap[0]] = 0;
		heap_down(pl, 0);
	}
	pl->heap_pos[top] = -1;
	return top;
}

static struct vec2 plan_centre(const struct reach_plan *pl, int32_t cx, int32_t cy)
{
	struct vec2 c = {pl->origin.x + ((double)cx + 0.5) * pl->cell_m,
			 pl->origin.y + ((double)cy + 0.5) * pl->cell_m};
	return c;
}

/*
 * A coarse cell is traversable when its centre's raster cell is free and the robot disc
 * (radius + margin) centred there is clear of map points. The distance transform answers
 * for cells far from every occupied cell; its slack covers a map point anywhere in the
 * occupied coarse cell (half its diagonal) and one raster cell of drift (fusion moves a
 * point a little off the cell its beam marked).
 */
static bool plan_free(const struct reach_plan *pl, const struct pmap *map, const struct raster *ras,
		      const struct reach_params *p, uint32_t idx, struct vec2 c)
{
	if (ras && raster_at(ras, c.x, c.y) != RASTER_FREE)
		return false;
	if (ras && p->free_halfwidth_m > 0.0) {
		/* the same known-free corridor reach_segment() demands, around the cell centre,
		 * so that a path the search finds can be pulled into legs that pass it */
		int32_t cx, cy;
		raster_cell_of(ras, c.x, c.y, &cx, &cy);
		double rr = p->free_halfwidth_m * ras->inv_cell;
		int32_t k = (int32_t)ceil(rr);
		if (k > 16)
			k = 16; /* bound: a 1.6 m half-width at 0.1 m cells */
		for (int32_t dy = -k; dy <= k; dy++)
			for (int32_t dx = -k; dx <= k; dx++)
				if ((double)(dx * dx + dy * dy) <= rr * rr &&
				    raster_get(ras, cx + dx, cy + dy) == RASTER_UNKNOWN)
					return false;
	}
	double need = p->robot_radius_m + p->margin_m;
	if (ras) {
		double slack = 0.7072 * pl->cell_m + ras->cell_m;
		if ((double)pl->clear_m[idx] - slack >= need)
			return true;
	}
	return !map || reach_disc_clear(map, c, need);
}

/* Chamfer (1, sqrt 2) distance transform of the coarse cells holding an occupied raster
 * cell, in metres; INFINITY where none is in the window. Two passes, O(cells). */
static void plan_clearance(struct reach_plan *pl, const struct raster *ras)
{
	const uint32_t D = REACH_PLAN_DIM;
	for (uint32_t i = 0; i < REACH_PLAN_CELLS; i++)
		pl->clear_m[i] = INFINITY;
	if (!ras)
		return;
	/* occupied raster cells mark their coarse cell: walk the raster's known box only */
	for (int32_t ry = ras->bb_y0; ry <= ras->bb_y1; ry++) {
		for (int32_t rx = ras->bb_x0; rx <= ras->bb_x1; rx++) {
			if (raster_get(ras, rx, ry) != RASTER_OCCUPIED)
				continue;
			struct vec2 w = raster_cell_centre(ras, rx, ry);
			double gx = floor((w.x - pl->origin.x) / pl->cell_m);
			double gy = floor((w.y - pl->origin.y) / pl->cell_m);
			if (gx < 0 || gy < 0 || gx >= (double)D || gy >= (double)D)
				continue;
			pl->clear_m[(uint32_t)gy * D + (uint32_t)gx] = 0.0f;
		}
	}
	const float a = (float)pl->cell_m, b = (float)(pl->cell_m * 1.41421356);
	for (uint32_t y = 0; y < D; y++) {
		for (uint32_t x = 0; x < D; x++) {
			float *c = &pl->clear_m[y * D + x];
			if (x > 0 && pl->clear_m[y * D + x - 1] + a < *c)
				*c = pl->clear_m[y * D + x - 1] + a;
			if (y > 0) {
				const float *up = &pl->clear_m[(y - 1) * D + x];
				if (up[0] + a < *c)
					*c = up[0] + a;
				if (x > 0 && up[-1] + b < *c)
					*c = up[-1] + b;
				if (x + 1 < D && up[1] + b < *c)
					*c = up[1] + b;
			}
		}
	}
	for (uint32_t y = D; y-- > 0;) {
		for (uint32_t x = D; x-- > 0;) {
			float *c = &pl->clear_m[y * D + x];
			if (x + 1 < D && pl->clear_m[y * D + x + 1] + a < *c)
				*c = pl->clear_m[y * D + x + 1] + a;
			if (y + 1 < D) {
				const float *dn = &pl->clear_m[(y + 1) * D + x];
				if (dn[0] + a < *c)
					*c = dn[0] + a;
				if (x + 1 < D && dn[1] + b < *c)
					*c = dn[1] + b;
				if (x > 0 && dn[-1] + b < *c)
					*c = dn[-1] + b;
			}
		}
	}
}

int reach_plan_from(struct reach_plan *pl, const struct pmap *map, const struct raster *ras,
		    const struct reach_params *p, struct vec2 start, double plan_cell_m,
		    double max_dist_m)
{
	if (!pl || !p)
		return NBV_EINVAL;
	if (!(plan_cell_m > 0.0))
		plan_cell_m = ras ? 2.0 * ras->cell_m : 0.2;
	pl->cell_m = plan_cell_m;
	pl->origin.x = start.x - ((double)(REACH_PLAN_DIM / 2u) + 0.5) * plan_cell_m;
	pl->origin.y = start.y - ((double)(REACH_PLAN_DIM / 2u) + 0.5) * plan_cell_m;
	pl->start_cx = (int32_t)(REACH_PLAN_DIM / 2u);
	pl->start_cy = (int32_t)(REACH_PLAN_DIM / 2u);
	memset(pl->state, PL_UNSEEN, sizeof(pl->state));
	for (uint32_t i = 0; i < REACH_PLAN_CELLS; i++) {
		pl->dist_m[i] = INFINITY;
		pl->parent[i] = -1;
		pl->heap_pos[i] = -1;
	}
	pl->heap_n = 0;
	pl->expanded = 0;
	plan_clearance(pl, ras);
	uint32_t s = (uint32_t)pl->start_cy * REACH_PLAN_DIM + (uint32_t)pl->start_cx;
	pl->dist_m[s] = 0.0f;
	pl->state[s] = PL_OPEN;
	pl->heap[0] = s;
	pl->heap_pos[s] = 0;
	pl->heap_n = 1;
	static const int8_t ddx[8] = {1, -1, 0, 0, 1, 1, -1, -1};
	static const int8_t ddy[8] = {0, 0, 1, -1, 1, -1, 1, -1};
	const float diag = (float)(sqrt(2.0) * plan_cell_m), straight = (float)plan_cell_m;
	/* every cell is settled at most once: the loop is bounded by REACH_PLAN_CELLS */
	while (pl->heap_n > 0 && pl->expanded < REACH_PLAN_CELLS) {
		uint32_t u = heap_pop(pl);
		pl->state[u] = PL_CLOSED;
		pl->expanded++;
		if ((double)pl->dist_m[u] > max_dist_m)
			break;
		int32_t ux = (int32_t)(u % REACH_PLAN_DIM), uy = (int32_t)(u / REACH_PLAN_DIM);
		for (int k = 0; k < 8; k++) {
			int32_t vx = ux + ddx[k], vy = uy + ddy[k];
			if (vx < 0 || vy < 0 || vx >= (int32_t)REACH_PLAN_DIM ||
			    vy >= (int32_t)REACH_PLAN_DIM)
				continue;
			uint32_t v = (uint32_t)vy * REACH_PLAN_DIM + (uint32_t)vx;
			if (pl->state[v] == PL_UNSEEN) {
				bool ok = plan_free(pl, map, ras, p, v, plan_centre(pl, vx, vy));
				pl->state[v] = ok ? PL_OPEN : PL_BLOCKED;
				if (!ok)
					continue;
			} else if (pl->state[v] != PL_OPEN) {
				continue;
			}
			if (k >= 4) {
				/* no corner cutting: both side cells must be traversable */
				uint32_t s1 = (uint32_t)uy * REACH_PLAN_DIM + (uint32_t)vx;
				uint32_t s2 = (uint32_t)vy * REACH_PLAN_DIM + (uint32_t)ux;
				if (pl->state[s1] == PL_BLOCKED || pl->state[s2] == PL_BLOCKED)
					continue;
			}
			float nd = pl->dist_m[u] + (k >= 4 ? diag : straight);
			if (nd < pl->dist_m[v]) {
				pl->dist_m[v] = nd;
				pl->parent[v] = (int32_t)u;
				if (pl->heap_pos[v] < 0) {
					pl->heap[pl->heap_n] = v;
					pl->heap_pos[v] = (int32_t)pl->heap_n;
					pl->heap_n++;
				}
				heap_up(pl, (uint32_t)pl->heap_pos[v]);
			}
		}
	}
	return NBV_OK;
}

bool reach_plan_cell(const struct reach_plan *pl, struct vec2 p, int32_t *cx, int32_t *cy)
{
	double gx = floor((p.x - pl->origin.x) / pl->cell_m);
	double gy = floor((p.y - pl->origin.y) / pl->cell_m);
	if (!(gx >= 0 && gy >= 0 && gx < (double)REACH_PLAN_DIM && gy < (double)REACH_PLAN_DIM))
		return false;
	*cx = (int32_t)gx;
	*cy = (int32_t)gy;
	return true;
}

struct vec2 reach_plan_centre(const struct reach_plan *pl, int32_t cx, int32_t cy)
{
	return plan_centre(pl, cx, cy);
}

double reach_plan_cell_dist(const struct reach_plan *pl, int32_t cx, int32_t cy)
{
	if (cx < 0 || cy < 0 || cx >= (int32_t)REACH_PLAN_DIM || cy >= (int32_t)REACH_PLAN_DIM)
		return INFINITY;
	return (double)pl->dist_m[(uint32_t)cy * REACH_PLAN_DIM + (uint32_t)cx];
}

double reach_plan_dist(const struct reach_plan *pl, struct vec2 p)
{
	int32_t cx, cy;
	if (!reach_plan_cell(pl, p, &cx, &cy))
		return INFINITY;
	return reach_plan_cell_dist(pl, cx, cy);
}

/* Point j of the chain: the goal itself at 0, the start at n-1, cell centres between. */
static struct vec2 chain_pt(const struct reach_plan *pl, uint32_t j, uint32_t n, struct vec2 goal,
			    struct vec2 start)
{
	if (j == 0)
		return goal;
	if (j + 1u >= n)
		return start;
	int32_t c = (int32_t)pl->chain[j];
	return plan_centre(pl, c % (int32_t)REACH_PLAN_DIM, c / (int32_t)REACH_PLAN_DIM);
}

int reach_plan_path(struct reach_plan *pl, const struct pmap *map, const struct raster *ras,
		    const struct reach_params *p, struct vec2 goal, struct vec2 *legs,
		    double *len_m)
{
	double gx = floor((goal.x - pl->origin.x) / pl->cell_m);
	double gy = floor((goal.y - pl->origin.y) / pl->cell_m);
	if (gx < 0 || gy < 0 || gx >= (double)REACH_PLAN_DIM || gy >= (double)REACH_PLAN_DIM)
		return -(int)REACH_NO_PATH;
	uint32_t g = (uint32_t)gy * REACH_PLAN_DIM + (uint32_t)gx;
	if (!isfinite(pl->dist_m[g]))
		return -(int)REACH_NO_PATH;
	/* The search began at the start's cell centre; the robot stands there (the origin is
	 * placed so), so the path's first leg starts exactly at the robot. */
	struct vec2 start = plan_centre(pl, pl->start_cx, pl->start_cy);
	uint32_t s0 = (uint32_t)pl->start_cy * REACH_PLAN_DIM + (uint32_t)pl->start_cx;
	/* the cell chain goal -> start (parents), bounded by the cell count */
	uint32_t n = 0;
	for (int32_t c = (int32_t)g; c >= 0 && n < REACH_PLAN_CELLS; c = pl->parent[c]) {
		pl->chain[n++] = (uint32_t)c;
		if ((uint32_t)c == s0)
			break;
	}
	if (n == 0 || pl->chain[n - 1u] != s0)
		return -(int)REACH_NO_PATH;
	if (n == 1u)
		n = 2u; /* goal and start share a cell: one leg */
	/*
	 * String pulling from the goal end: from the anchor, find the farthest chain point
	 * towards the start still in straight reach (galloping then bisection: O(log n)
	 * exact segment checks per leg, not one per cell); it becomes the next waypoint.
	 */
	struct vec2 rev[REACH_MAX_LEGS];
	unsigned nrev = 0;
	uint32_t a = 0;
	rev[nrev++] = goal;
	for (unsigned leg = 0; leg <= REACH_MAX_LEGS; leg++) {
		struct vec2 pa = chain_pt(pl, a, n, goal, start);
		if (reach_segment(map, ras, p, start, pa) == REACH_OK) {
			double len = vec2_dist(start, rev[nrev - 1u]);
			for (unsigned i = nrev - 1u; i > 0; i--)
				len += vec2_dist(rev[i], rev[i - 1u]);
			for (unsigned i = 0; i < nrev; i++)
				legs[i] = rev[nrev - 1u - i];
			*len_m = len;
			return (int)nrev;
		}
		uint32_t ok = a, bad = n - 1u, step = 1;
		while (a + step < n - 1u) {
			struct vec2 pj = chain_pt(pl, a + step, n, goal, start);
			if (reach_segment(map, ras, p, pj, pa) != REACH_OK) {
				bad = a + step;
				break;
			}
			ok = a + step;
			step *= 2u;
		}
		while (bad > ok + 1u) {
			uint32_t mid = ok + (bad - ok) / 2u;
			struct vec2 pj = chain_pt(pl, mid, n, goal, start);
			if (reach_segment(map, ras, p, pj, pa) == REACH_OK)
				ok = mid;
			else
				bad = mid;
		}
		if (ok == a || nrev >= REACH_MAX_LEGS)
			return -(int)REACH_NO_PATH;
		a = ok;
		rev[nrev++] = chain_pt(pl, a, n, goal, start);
	}
	return -(int)REACH_NO_PATH;
}
