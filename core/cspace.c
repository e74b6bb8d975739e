#include "core/cspace.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

enum { CS_UNSEEN = 0, CS_BLOCKED = 1, CS_OPEN = 2, CS_CLOSED = 3 };
#define CS_NO_DIR 255u

static const int8_t ddx[8] = {1, -1, 0, 0, 1, 1, -1, -1};
static const int8_t ddy[8] = {0, 0, 1, -1, 1, -1, 1, -1};

void cspace_params_default(struct cspace_params *p)
{
	p->cell_m = 0.05;
	p->clear_weight = 2.0;
	p->clear_decay_m = 0.3;
}

int cspace_params_check(const struct cspace_params *p)
{
	if (!p || !(p->cell_m >= 0.01 && p->cell_m <= 1.0) ||
	    !(p->clear_weight >= 0.0 && p->clear_weight <= 100.0) ||
	    !(p->clear_decay_m >= 0.01 && p->clear_decay_m <= 10.0))
		return NBV_EINVAL;
	return NBV_OK;
}

/* ---- exact Euclidean distance transform --------------------------------------------- */

/*
 * 1-D squared distance transform of f[0..n) into d (Felzenszwalb and Huttenlocher, "Distance
 * Transforms of Sampled Functions", 2012): the lower envelope of the parabolas
 * (q - i)^2 + f[i]. Samples at INFINITY take no part (they would make the intersections
 * NaN); with none finite, d is INFINITY everywhere.
 */
static void edt_1d(struct cspace *cs, const float *f, float *d, int32_t n)
{
	int32_t *v = cs->env_v;
	float *z = cs->env_z;
	int32_t k = -1;
	for (int32_t q = 0; q < n; q++) {
		if (!isfinite(f[q]))
			continue;
		float fq = f[q] + (float)q * (float)q;
		float s = -INFINITY;
		while (k >= 0) {
			int32_t p = v[k];
			s = (fq - (f[p] + (float)p * (float)p)) / (2.0f * (float)(q - p));
			if (s > z[k])
				break;
			k--;
		}
		k++;
		v[k] = q;
		z[k] = k == 0 ? -INFINITY : s;
		z[k + 1] = INFINITY;
	}
	if (k < 0) {
		for (int32_t q = 0; q < n; q++)
			d[q] = INFINITY;
		return;
	}
	int32_t j = 0;
	for (int32_t q = 0; q < n; q++) {
		while (j < k && z[j + 1] < (float)q)
			j++;
		float dq = (float)(q - v[j]);
		d[q] = dq * dq + f[v[j]];
	}
}

/*
 * In place: g holds 0 at obstacle cells and INFINITY elsewhere over the box; afterwards
 * the squared distance (cells^2) from each cell centre to the nearest obstacle centre.
 * Columns first, then rows.
 */
static void edt_2d(struct cspace *cs, float *g)
{
	const int32_t D = (int32_t)CSPACE_DIM;
	int32_t w = cs->bx1 - cs->bx0 + 1, h = cs->by1 - cs->by0 + 1;
	for (int32_t x = cs->bx0; x <= cs->bx1; x++) {
		for (int32_t y = 0; y < h; y++)
			cs->row_f[y] = g[(cs->by0 + y) * D + x];
		edt_1d(cs, cs->row_f, cs->row_d, h);
		for (int32_t y = 0; y < h; y++)
			g[(cs->by0 + y) * D + x] = cs->row_d[y];
	}
	for (int32_t y = cs->by0; y <= cs->by1; y++) {
		float *row = &g[y * D + cs->bx0];
		memcpy(cs->row_f, row, (size_t)w * sizeof(float));
		edt_1d(cs, cs->row_f, row, w);
	}
}

/* ---- building the configuration space ------------------------------------------------ */

static struct vec2 centre_of(const struct cspace *cs, int32_t cx, int32_t cy)
{
	struct vec2 c = {cs->origin.x + ((double)cx + 0.5) * cs->cell_m,
			 cs->origin.y + ((double)cy + 0.5) * cs->cell_m};
	return c;
}

bool cspace_cell(const struct cspace *cs, struct vec2 p, int32_t *cx, int32_t *cy)
{
	double gx = floor((p.x - cs->origin.x) / cs->cell_m);
	double gy = floor((p.y - cs->origin.y) / cs->cell_m);
	if (!(gx >= 0 && gy >= 0 && gx < (double)CSPACE_DIM && gy < (double)CSPACE_DIM))
		return false;
	*cx = (int32_t)gx;
	*cy = (int32_t)gy;
	return true;
}

struct vec2 cspace_centre(const struct cspace *cs, int32_t cx, int32_t cy)
{
	return centre_of(cs, cx, cy);
}

/*
 * The box the transforms cover: the raster's known box (nothing outside it can be
 * entered) widened by the distances that matter, clipped to the window less a rim as wide
 * as the clearance (map points beyond the window are not marked, so a cell that near the
 * edge could not be judged; the rim is never entered).
 */
static void set_box(struct cspace *cs, const struct raster *ras, int32_t rim)
{
	struct vec2 lo = {ras->origin_x + (double)ras->bb_x0 * ras->cell_m,
			  ras->origin_y + (double)ras->bb_y0 * ras->cell_m};
	struct vec2 hi = {ras->origin_x + (double)(ras->bb_x1 + 1) * ras->cell_m,
			  ras->origin_y + (double)(ras->bb_y1 + 1) * ras->cell_m};
	double pad = (double)rim * cs->cell_m;
	double fx0 = floor((lo.x - pad - cs->origin.x) / cs->cell_m);
	double fy0 = floor((lo.y - pad - cs->origin.y) / cs->cell_m);
	double fx1 = floor((hi.x + pad - cs->origin.x) / cs->cell_m);
	double fy1 = floor((hi.y + pad - cs->origin.y) / cs->cell_m);
	double lim0 = (double)rim, lim1 = (double)CSPACE_DIM - 1.0 - (double)rim;
	cs->bx0 = (int32_t)fmax(fx0, lim0);
	cs->by0 = (int32_t)fmax(fy0, lim0);
	cs->bx1 = (int32_t)fmin(fx1, lim1);
	cs->by1 = (int32_t)fmin(fy1, lim1);
	if (ras->bb_x0 > ras->bb_x1)
		cs->bx0 = cs->bx1 + 1; /* nothing known */
}

static void mark_obstacles(struct cspace *cs, const struct pmap *map, const struct raster *ras)
{
	const uint32_t D = CSPACE_DIM;
	for (int32_t y = cs->by0; y <= cs->by1; y++) {
		float *o = &cs->obs_d2[(uint32_t)y * D];
		float *u = &cs->unk_d2[(uint32_t)y * D];
		double wy = cs->origin.y + ((double)y + 0.5) * cs->cell_m;
		for (int32_t x = cs->bx0; x <= cs->bx1; x++) {
			double wx = cs->origin.x + ((double)x + 0.5) * cs->cell_m;
			o[x] = INFINITY;
			u[x] = raster_at(ras, wx, wy) == RASTER_UNKNOWN ? 0.0f : INFINITY;
		}
	}
	for (uint32_t i = 0; map && i < map->n; i++) {
		int32_t cx, cy;
		if (!cspace_cell(cs, (struct vec2){map->pts[i].x, map->pts[i].y}, &cx, &cy))
			continue;
		if (cx < cs->bx0 || cx > cs->bx1 || cy < cs->by0 || cy > cs->by1)
			continue;
		cs->obs_d2[(uint32_t)cy * D + (uint32_t)cx] = 0.0f;
	}
}

/* Is cell idx (centre c) a place the robot may stand? Sets its penalty when it is. */
static bool cell_free(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		      const struct reach_params *rp, const struct cspace_params *cp, uint32_t idx,
		      struct vec2 c)
{
	int32_t cx = (int32_t)(idx % CSPACE_DIM), cy = (int32_t)(idx / CSPACE_DIM);
	if (cx < cs->bx0 || cx > cs->bx1 || cy < cs->by0 || cy > cs->by1)
		return false;
	if (raster_at(ras, c.x, c.y) != RASTER_FREE)
		return false;
	const double cell = cs->cell_m, diag = cell * 1.4142135623730951;
	if (rp->free_halfwidth_m > 0.0) {
		/* an edge of length L between two cells each this far from an unknown centre
		 * stays free_halfwidth from it: sqrt(w^2 + L^2 / 4) */
		double wn = rp->free_halfwidth_m;
		double need_u2 = (wn * wn + 0.25 * diag * diag) / (cell * cell);
		if ((double)cs->unk_d2[idx] < need_u2)
			return false;
	}
	double need = cs->need_m + diag * diag / (8.0 * cs->need_m);
	double d = sqrt((double)cs->obs_d2[idx]) * cell, h = 0.5 * diag;
	if (d + h < need)
		return false;
	if (d - h < need) {
		cs->exact_checks++;
		if (!reach_disc_clear(map, c, need))
			return false;
	}
	double over = isfinite(d) ? fmax(d - cs->need_m, 0.0) : INFINITY;
	cs->pen[idx] = (float)(cp->clear_weight * exp(-over / cp->clear_decay_m));
	return true;
}

/* ---- the flood ------------------------------------------------------------------------ */

static bool heap_less(const struct cspace *cs, uint32_t a, uint32_t b)
{
	return cs->cost[cs->heap[a]] < cs->cost[cs->heap[b]];
}

static void heap_swap(struct cspace *cs, uint32_t a, uint32_t b)
{
	uint32_t t = cs->heap[a];
	cs->heap[a] = cs->heap[b];
	cs->heap[b] = t;
	cs->heap_pos[cs->heap[a]] = (int32_t)a;
	cs->heap_pos[cs->heap[b]] = (int32_t)b;
}

static void heap_up(struct cspace *cs, uint32_t i)
{
	while (i > 0) {
		uint32_t parent = (i - 1u) / 2u;
		if (!heap_less(cs, i, parent))
			break;
		heap_swap(cs, i, parent);
		i = parent;
	}
}

static void heap_down(struct cspace *cs, uint32_t i)
{
	for (;;) {
		uint32_t l = 2u * i + 1u, r = l + 1u, m = i;
		if (l < cs->heap_n && heap_less(cs, l, m))
			m = l;
		if (r < cs->heap_n && heap_less(cs, r, m))
			m = r;
		if (m == i)
			break;
		heap_swap(cs, i, m);
		i = m;
	}
}

static uint32_t heap_pop(struct cspace *cs)
{
	uint32_t top = cs->heap[0];
	cs->heap_n--;
	if (cs->heap_n > 0) {
		cs->heap[0] = cs->heap[cs->heap_n];
		cs->heap_pos[cs->heap[0]] = 0;
		heap_down(cs, 0);
	}
	cs->heap_pos[top] = -1;
	return top;
}

static void heap_push_or_decrease(struct cspace *cs, uint32_t v)
{
	if (cs->heap_pos[v] < 0) {
		cs->heap[cs->heap_n] = v;
		cs->heap_pos[v] = (int32_t)cs->heap_n;
		cs->heap_n++;
	}
	heap_up(cs, (uint32_t)cs->heap_pos[v]);
}

/* State of neighbour v, deciding it on first sight. */
static uint8_t touch(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		     const struct reach_params *rp, const struct cspace_params *cp, int32_t vx,
		     int32_t vy)
{
	uint32_t v = (uint32_t)vy * CSPACE_DIM + (uint32_t)vx;
	if (cs->state[v] == CS_UNSEEN)
		cs->state[v] = cell_free(cs, map, ras, rp, cp, v, centre_of(cs, vx, vy)) ? CS_OPEN
											 : CS_BLOCKED;
	return cs->state[v];
}

int cspace_plan(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		const struct reach_params *rp, const struct cspace_params *cp, struct vec2 start,
		double max_cost_m)
{
	if (!cs || !map || !ras || !rp || cspace_params_check(cp) != NBV_OK ||
	    !(rp->robot_radius_m + rp->margin_m > 0.0))
		return NBV_EINVAL;
	const uint32_t D = CSPACE_DIM;
	cs->cell_m = cp->cell_m;
	cs->need_m = rp->robot_radius_m + rp->margin_m;
	cs->keep_m = cp->clear_decay_m;
	/* the robot stands on its cell's centre, so the first leg starts exactly at it */
	cs->origin.x = start.x - ((double)(D / 2u) + 0.5) * cs->cell_m;
	cs->origin.y = start.y - ((double)(D / 2u) + 0.5) * cs->cell_m;
	cs->start_cx = cs->start_cy = (int32_t)(D / 2u);
	memset(cs->state, CS_UNSEEN, sizeof(cs->state));
	memset(cs->dir, CS_NO_DIR, sizeof(cs->dir));
	for (uint32_t i = 0; i < CSPACE_CELLS; i++) {
		cs->cost[i] = INFINITY;
		cs->heap_pos[i] = -1;
	}
	cs->heap_n = 0;
	cs->expanded = 0;
	cs->exact_checks = 0;
	/* rim: the clearance and the unknown corridor, in cells, plus one */
	double reach_m = fmax(cs->need_m, rp->free_halfwidth_m) + cs->cell_m;
	int32_t rim = (int32_t)ceil(reach_m / cs->cell_m) + 1;
	if (rim > (int32_t)(D / 4u))
		rim = (int32_t)(D / 4u);
	set_box(cs, ras, rim);
	if (cs->bx0 > cs->bx1 || cs->by0 > cs->by1)
		return NBV_OK; /* nothing known: nothing reachable */
	mark_obstacles(cs, map, ras);
	edt_2d(cs, cs->obs_d2);
	edt_2d(cs, cs->unk_d2);
	uint32_t s = (uint32_t)cs->start_cy * D + (uint32_t)cs->start_cx;
	/* the start is always entered: a robot that drifted near a wall must get away */
	cs->cost[s] = 0.0f;
	cs->state[s] = CS_OPEN;
	cs->pen[s] = (float)cp->clear_weight;
	heap_push_or_decrease(cs, s);
	const float straight = (float)cs->cell_m, diag = (float)(cs->cell_m * 1.4142135623730951);
	/* every cell is settled at most once: the loop is bounded by CSPACE_CELLS */
	while (cs->heap_n > 0 && cs->expanded < CSPACE_CELLS) {
		uint32_t u = heap_pop(cs);
		cs->state[u] = CS_CLOSED;
		cs->expanded++;
		if ((double)cs->cost[u] > max_cost_m)
			break;
		int32_t ux = (int32_t)(u % D), uy = (int32_t)(u / D);
		for (int k = 0; k < 8; k++) {
			int32_t vx = ux + ddx[k], vy = uy + ddy[k];
			if (vx < cs->bx0 || vy < cs->by0 || vx > cs->bx1 || vy > cs->by1)
				continue;
			uint8_t st = touch(cs, map, ras, rp, cp, vx, vy);
			if (st != CS_OPEN)
				continue;
			/* no corner cutting: both side cells must be free too */
			if (k >= 4 && (touch(cs, map, ras, rp, cp, vx, uy) == CS_BLOCKED ||
				       touch(cs, map, ras, rp, cp, ux, vy) == CS_BLOCKED))
				continue;
			uint32_t v = (uint32_t)vy * D + (uint32_t)vx;
			float len = k >= 4 ? diag : straight;
			float nd = cs->cost[u] + len * (1.0f + 0.5f * (cs->pen[u] + cs->pen[v]));
			if (nd < cs->cost[v]) {
				cs->cost[v] = nd;
				cs->dir[v] = (uint8_t)k;
				heap_push_or_decrease(cs, v);
			}
		}
	}
	return NBV_OK;
}

double cspace_cell_cost(const struct cspace *cs, int32_t cx, int32_t cy)
{
	if (cx < 0 || cy < 0 || cx >= (int32_t)CSPACE_DIM || cy >= (int32_t)CSPACE_DIM)
		return INFINITY;
	uint32_t i = (uint32_t)cy * CSPACE_DIM + (uint32_t)cx;
	/* only settled cells carry their final cost */
	return cs->state[i] == CS_CLOSED ? (double)cs->cost[i] : INFINITY;
}

double cspace_cost(const struct cspace *cs, struct vec2 p)
{
	int32_t cx, cy;
	if (!cspace_cell(cs, p, &cx, &cy))
		return INFINITY;
	return cspace_cell_cost(cs, cx, cy);
}

double cspace_clearance(const struct cspace *cs, struct vec2 p)
{
	int32_t cx, cy;
	if (!cspace_cell(cs, p, &cx, &cy) || cx < cs->bx0 || cx > cs->bx1 || cy < cs->by0 ||
	    cy > cs->by1)
		return INFINITY;
	return sqrt((double)cs->obs_d2[(uint32_t)cy * CSPACE_DIM + (uint32_t)cx]) * cs->cell_m;
}

/* ---- legs ------------------------------------------------------------------------------ */

/* Point j of the chain: the goal itself at 0, the start at n-1, cell centres between. */
static struct vec2 chain_pt(const struct cspace *cs, uint32_t j, uint32_t n, struct vec2 goal,
			    struct vec2 start)
{
	if (j == 0)
		return goal;
	if (j + 1u >= n)
		return start;
	uint32_t c = cs->chain[j];
	return centre_of(cs, (int32_t)(c % CSPACE_DIM), (int32_t)(c / CSPACE_DIM));
}

/*
 * May the robot drive straight from chain point j to the anchor a? The leg must pass
 * reach_segment (exact: map points, known-free corridor, target) and keep the clearance
 * the chain between them keeps, capped at need + keep_m (the chain's clearance comes from
 * the transform: less the half diagonal to be sure of it).
 */
static bool leg_ok(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		   const struct reach_params *rp, struct vec2 pj, struct vec2 pa, uint32_t a,
		   uint32_t j, double keep_m)
{
	if (reach_segment(map, ras, rp, pj, pa) != REACH_OK)
		return false;
	float lo = INFINITY;
	for (uint32_t i = a; i <= j; i++)
		if (cs->chain_clear[i] < lo)
			lo = cs->chain_clear[i];
	double want = fmin((double)lo - 0.7072 * cs->cell_m, cs->need_m + keep_m);
	if (!(want > cs->need_m))
		return true;
	return !reach_seg_blocked(map, pj, pa, want, rp->sample_step_m);
}

int cspace_path(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		const struct reach_params *rp, struct vec2 goal, struct vec2 *legs,
		unsigned max_legs, double *len_m)
{
	const uint32_t D = CSPACE_DIM;
	int32_t gx, gy;
	if (!cs || !legs || !len_m || max_legs == 0 || !cspace_cell(cs, goal, &gx, &gy))
		return -(int)REACH_NO_PATH;
	if (max_legs > REACH_MAX_LEGS)
		max_legs = REACH_MAX_LEGS;
	uint32_t g = (uint32_t)gy * D + (uint32_t)gx;
	if (cs->state[g] != CS_CLOSED)
		return -(int)REACH_NO_PATH;
	struct vec2 start = centre_of(cs, cs->start_cx, cs->start_cy);
	uint32_t s0 = (uint32_t)cs->start_cy * D + (uint32_t)cs->start_cx;
	/* the cell chain goal -> start, following the parents' directions */
	uint32_t n = 0;
	int32_t cx = gx, cy = gy;
	for (;;) {
		if (n >= CSPACE_MAX_CHAIN)
			return -(int)REACH_NO_PATH;
		uint32_t c = (uint32_t)cy * D + (uint32_t)cx;
		cs->chain[n] = c;
		cs->chain_clear[n] = (float)(sqrt((double)cs->obs_d2[c]) * cs->cell_m);
		n++;
		if (c == s0)
			break;
		uint8_t k = cs->dir[c];
		if (k >= 8u)
			return -(int)REACH_NO_PATH;
		cx -= ddx[k];
		cy -= ddy[k];
	}
	if (n == 1u) {
		cs->chain[1] = s0;
		cs->chain_clear[1] = cs->chain_clear[0];
		n = 2u; /* goal and start share a cell: one leg */
	}
	double keep_m = cs->keep_m;
	/*
	 * String pulling from the goal end: from the anchor, the farthest chain point
	 * towards the start still in safe straight reach (galloping, then bisection: O(log n)
	 * leg checks a leg) becomes the next waypoint.
	 */
	struct vec2 rev[REACH_MAX_LEGS];
	unsigned nrev = 0;
	uint32_t a = 0;
	rev[nrev++] = goal;
	for (unsigned leg = 0; leg <= max_legs; leg++) {
		struct vec2 pa = chain_pt(cs, a, n, goal, start);
		if (leg_ok(cs, map, ras, rp, start, pa, a, n - 1u, keep_m)) {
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
			struct vec2 pj = chain_pt(cs, a + step, n, goal, start);
			if (!leg_ok(cs, map, ras, rp, pj, pa, a, a + step, keep_m)) {
				bad = a + step;
				break;
			}
			ok = a + step;
			step *= 2u;
		}
		while (bad > ok + 1u) {
			uint32_t mid = ok + (bad - ok) / 2u;
			struct vec2 pj = chain_pt(cs, mid, n, goal, start);
			if (leg_ok(cs, map, ras, rp, pj, pa, a, mid, keep_m))
				ok = mid;
			else
				bad = mid;
		}
		if (ok == a || nrev >= max_legs)
			return -(int)REACH_NO_PATH;
		a = ok;
		rev[nrev++] = chain_pt(cs, a, n, goal, start);
	}
	return -(int)REACH_NO_PATH;
}

enum reach_verdict cspace_check_legs(const struct pmap *map, const struct raster *ras,
				     const struct reach_params *rp, struct vec2 from,
				     const struct vec2 *legs, unsigned n, unsigned *bad_leg)
{
	struct vec2 a = from;
	for (unsigned i = 0; i < n && i < REACH_MAX_LEGS; i++) {
		enum reach_verdict v = reach_segment(map, ras, rp, a, legs[i]);
		if (v != REACH_OK) {
			if (bad_leg)
				*bad_leg = i;
			return v;
		}
		a = legs[i];
	}
	return REACH_OK;
}
