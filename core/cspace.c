#include "core/cspace.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

enum { CS_UNSEEN = 0, CS_BLOCKED = 1, CS_OPEN = 2, CS_CLOSED = 3 };
#define CS_NO_DIR    255u
#define CS_STATE(st) ((uint8_t)((st)&3u))
#define CS_GOAL      4u  /* a goal cell (cspace_mark_goal) */
#define CS_SOFT      8u  /* blocked only by the clearance to map points */
#define CS_ESCAPE    16u /* entered by the escape from the start */
#define CS_TIGHT     32u /* clear by tight_need_m only (cspace_params.tight_share) */

static const int8_t ddx[8] = {1, -1, 0, 0, 1, 1, -1, -1};
static const int8_t ddy[8] = {0, 0, 1, -1, 1, -1, 1, -1};
/* the same steps as cell index offsets */
#define CS_D ((int32_t)CSPACE_DIM)
static const int32_t doff[8] = {1, -1, CS_D, -CS_D, CS_D + 1, 1 - CS_D, CS_D - 1, -1 - CS_D};

void cspace_params_default(struct cspace_params *p)
{
	p->cell_m = 0.05;
	p->clear_weight = 2.0;
	p->clear_decay_m = 0.3;
	p->tight_share = 1.0;
}

int cspace_params_check(const struct cspace_params *p)
{
	if (!p || !(p->cell_m >= 0.01 && p->cell_m <= 1.0) ||
	    !(p->clear_weight >= 0.0 && p->clear_weight <= 100.0) ||
	    !(p->clear_decay_m >= 0.01 && p->clear_decay_m <= 10.0) ||
	    !(p->tight_share >= 0.0 && p->tight_share <= 1.0))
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
static void edt_1d(struct cspace *cs, const float *restrict f, float *restrict d, int32_t n)
{
	int32_t *restrict v = cs->env_v;
	float *restrict z = cs->env_z;
	float *restrict g = cs->row_d; /* f[v[k]] + v[k]^2 of the envelope's parabolas */
	int32_t k = -1;
	for (int32_t q = 0; q < n; q++) {
		if (!isfinite(f[q]))
			continue;
		float fq = f[q] + (float)q * (float)q;
		float s = -INFINITY;
		while (k >= 0) {
			s = (fq - g[k]) / (2.0f * (float)(q - v[k]));
			if (s > z[k])
				break;
			k--;
		}
		k++;
		v[k] = q;
		g[k] = fq;
		z[k] = k == 0 ? -INFINITY : s;
		z[k + 1] = INFINITY;
	}
	if (k < 0) {
		for (int32_t q = 0; q < n; q++)
			d[q] = INFINITY;
		return;
	}
	/* z[k + 1] is INFINITY: the walk along the envelope stops at its last parabola */
	int32_t j = 0;
	float zn = z[1], fv = f[v[0]];
	int32_t vj = v[0];
	for (int32_t q = 0; q < n; q++) {
		float fq = (float)q;
		while (zn < fq) {
			j++;
			zn = z[j + 1];
			vj = v[j];
			fv = f[vj];
		}
		float dq = (float)(q - vj);
		d[q] = dq * dq + fv;
	}
}

/*
 * In place: g holds 0 at obstacle cells and INFINITY elsewhere over the box; afterwards
 * the squared distance (cells^2) from each cell centre to the nearest obstacle centre,
 * exact below cap2 and at least cap2 (or INFINITY) beyond. Columns first: for a binary
 * image the nearest obstacle in the column is two sweeps, done row by row (all columns at
 * once, in memory order); then the rows' lower envelopes, of the columns nearer than
 * sqrt(cap2) only: a farther column adds at least cap2 to any distance through it, so
 * the result is unchanged below cap2 and the envelopes of open space stay short.
 */
static void edt_2d(struct cspace *cs, float *g, float cap2)
{
	const int32_t D = (int32_t)CSPACE_DIM;
	int32_t w = cs->bx1 - cs->bx0 + 1;
	for (int32_t y = cs->by0 + 1; y <= cs->by1; y++) {
		float *row = &g[y * D + cs->bx0];
		const float *up = row - D;
		for (int32_t x = 0; x < w; x++)
			row[x] = up[x] + 1.0f < row[x] ? up[x] + 1.0f : row[x];
	}
	for (int32_t y = cs->by1 - 1; y >= cs->by0; y--) {
		float *row = &g[y * D + cs->bx0];
		const float *dn = row + D;
		for (int32_t x = 0; x < w; x++)
			row[x] = dn[x] + 1.0f < row[x] ? dn[x] + 1.0f : row[x];
	}
	for (int32_t y = cs->by0; y <= cs->by1; y++) {
		float *row = &g[y * D + cs->bx0];
		bool any = false;
		for (int32_t x = 0; x < w; x++) {
			float f2 = row[x] * row[x];
			cs->row_f[x] = f2 < cap2 ? f2 : INFINITY;
			any = any || f2 < cap2;
		}
		if (any) {
			edt_1d(cs, cs->row_f, row, w);
		} else {
			for (int32_t x = 0; x < w; x++)
				row[x] = INFINITY;
		}
	}
}

/* ---- building the configuration space ------------------------------------------------ */

static struct vec2 centre_of(const struct cspace *cs, int32_t cx, int32_t cy)
{
	struct vec2 c = {cs->origin.x + ((double)cx + 0.5) * cs->cell_m,
			 cs->origin.y + ((double)cy + 0.5) * cs->cell_m};
	return c;
}

static struct vec2 idx_centre(const struct cspace *cs, uint32_t idx)
{
	return centre_of(cs, (int32_t)(idx % CSPACE_DIM), (int32_t)(idx / CSPACE_DIM));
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

/* State of raster cell (rx, ry) without the call (the raster's layout is public). */
static enum raster_cell ras_cell(const struct raster *r, int32_t rx, int32_t ry)
{
	if (rx < 0 || ry < 0 || rx >= (int32_t)RASTER_DIM || ry >= (int32_t)RASTER_DIM)
		return RASTER_UNKNOWN;
	uint32_t i = (uint32_t)ry * RASTER_DIM + (uint32_t)rx;
	return (enum raster_cell)(((unsigned)r->bits[i >> 2] >> ((i & 3u) * 2u)) & 3u);
}

static void mark_obstacles(struct cspace *cs, const struct pmap *map, const struct raster *ras)
{
	const uint32_t D = CSPACE_DIM;
	/* the raster column of every cell column (env_v is free until the transforms) */
	for (int32_t x = cs->bx0; x <= cs->bx1; x++) {
		double wx = cs->origin.x + ((double)x + 0.5) * cs->cell_m;
		cs->env_v[x] = (int32_t)floor((wx - ras->origin_x) * ras->inv_cell);
	}
	for (int32_t y = cs->by0; y <= cs->by1; y++) {
		float *o = &cs->obs_d2[(uint32_t)y * D];
		float *u = &cs->unk_d2[(uint32_t)y * D];
		uint8_t *st = &cs->state[(uint32_t)y * D];
		double wy = cs->origin.y + ((double)y + 0.5) * cs->cell_m;
		int32_t ry = (int32_t)floor((wy - ras->origin_y) * ras->inv_cell);
		for (int32_t x = cs->bx0; x <= cs->bx1; x++) {
			enum raster_cell rc = ras_cell(ras, cs->env_v[x], ry);
			o[x] = INFINITY;
			u[x] = rc == RASTER_UNKNOWN ? 0.0f : INFINITY;
			/* only free cells may be entered: the rest are decided now */
			st[x] = rc == RASTER_FREE ? CS_UNSEEN : CS_BLOCKED;
		}
	}
	for (uint32_t i = 0; map && i < map->n; i++) {
		double gx = floor((map->pts[i].x - cs->origin.x) / cs->cell_m);
		double gy = floor((map->pts[i].y - cs->origin.y) / cs->cell_m);
		if (!(gx >= (double)cs->bx0 && gx <= (double)cs->bx1 && gy >= (double)cs->by0 &&
		      gy <= (double)cs->by1))
			continue;
		cs->obs_d2[(uint32_t)gy * D + (uint32_t)gx] = 0.0f;
	}
}

/* Clearance classes of a squared distance to the nearest point cell (cspace.obs_cls) */
#define CLS_CLEAR  1u /* d + h >= need (+ s): not surely blocked */
#define CLS_BAND   2u /* d - h < need (+ s): not surely clear (the point map decides) */
#define CLS_TCLEAR 4u /* the same at the tight clearance */
#define CLS_TBAND  8u

/* The classes of a distance d (m) to the nearest point cell, h half a cell diagonal. */
static uint8_t clear_class(const struct cspace *cs, double d)
{
	const double diag = cs->cell_m * 1.4142135623730951, h = 0.5 * diag;
	double need = cs->need_m + diag * diag / (8.0 * cs->need_m);
	double tn = cs->tight_need_m + diag * diag / (8.0 * cs->tight_need_m);
	unsigned c = 0;
	c |= d + h >= need ? CLS_CLEAR : 0u;
	c |= d - h < need ? CLS_BAND : 0u;
	c |= d + h >= tn ? CLS_TCLEAR : 0u;
	c |= d - h < tn ? CLS_TBAND : 0u;
	return (uint8_t)c;
}

/* Is cell idx a place the robot may stand? Sets its penalty when it is. */
static bool cell_free(struct cspace *cs, uint32_t idx)
{
	if (cs->unk_need2 > 0.0 && (double)cs->unk_d2[idx] < cs->unk_need2)
		return false; /* too near unknown space: the known-free corridor (cspace_begin) */
	float d2 = cs->obs_d2[idx];
	/* the squared distances are integers (cells^2): classes tabled below the penalty
	 * table's end, computed beyond */
	unsigned cls = d2 < (float)CSPACE_PEN_TABLE && d2 == (float)(uint32_t)d2
			       ? cs->obs_cls[(uint32_t)d2]
			       : clear_class(cs, sqrt((double)d2) * cs->cell_m);
	bool clear = (cls & CLS_CLEAR) != 0;
	if (clear && (cls & CLS_BAND)) {
		cs->exact_checks++;
		const double diag = cs->cell_m * 1.4142135623730951;
		double need = cs->need_m + diag * diag / (8.0 * cs->need_m);
		clear = reach_disc_clear(cs->map, idx_centre(cs, idx), need);
	}
	if (!clear && cs->tight_need_m < cs->need_m) {
		/* the same exact test at the tight clearance: a way through, at a price */
		bool tight = (cls & CLS_TCLEAR) != 0;
		if (tight && (cls & CLS_TBAND)) {
			cs->exact_checks++;
			const double diag = cs->cell_m * 1.4142135623730951;
			double tn = cs->tight_need_m + diag * diag / (8.0 * cs->tight_need_m);
			tight = reach_disc_clear(cs->map, idx_centre(cs, idx), tn);
		}
		if (tight) {
			cs->pen[idx] = (float)(cs->cp.clear_weight + CSPACE_TIGHT_PEN);
			cs->state[idx] |= CS_TIGHT;
			return true;
		}
	}
	if (!clear) {
		/* too near a map point, otherwise fine: a robot that stands this near may
		 * still back out through such cells (the flood's escape) */
		cs->pen[idx] = (float)cs->cp.clear_weight;
		cs->state[idx] |= CS_SOFT;
		return false;
	}
	/* the penalty by the squared distance (an integer in cells^2): a table up to where
	 * it has fallen below 1e-3 of w, 0 beyond */
	cs->pen[idx] = d2 < (float)CSPACE_PEN_TABLE ? cs->pen_tab[(uint32_t)d2] : 0.0f;
	return true;
}

/* ---- the flood ------------------------------------------------------------------------ */

static uint32_t bucket_of(const struct cspace *cs, float cost)
{
	return (uint32_t)((double)cost / cs->cell_m);
}

/* q_prev of a bucket's first cell is -1 - (its bucket in the ring) */
static void q_unlink(struct cspace *cs, uint32_t v)
{
	int32_t nx = cs->q_next[v], pv = cs->q_prev[v];
	if (pv >= 0)
		cs->q_next[pv] = nx;
	else
		cs->q_head[-1 - pv] = nx;
	if (nx >= 0)
		cs->q_prev[nx] = pv;
	cs->q_n--;
}

static void q_insert(struct cspace *cs, uint32_t v)
{
	uint32_t b = bucket_of(cs, cs->cost[v]);
	if (b < cs->q_cur)
		b = cs->q_cur; /* rounding: never behind the bucket being emptied */
	b %= CSPACE_BUCKETS;
	cs->q_prev[v] = -1 - (int32_t)b;
	cs->q_next[v] = cs->q_head[b];
	if (cs->q_head[b] >= 0)
		cs->q_prev[cs->q_head[b]] = (int32_t)v;
	cs->q_head[b] = (int32_t)v;
	cs->q_n++;
}

/* The open cell of least cost (bucket order), left queued; -1 when none. */
static int32_t q_peek(struct cspace *cs)
{
	for (uint32_t k = 0; cs->q_n > 0 && k < CSPACE_BUCKETS; k++) {
		int32_t h = cs->q_head[cs->q_cur % CSPACE_BUCKETS];
		if (h >= 0)
			return h;
		cs->q_cur++;
	}
	return -1;
}

/* State of cell v, deciding it on first sight. */
static inline uint8_t touch(struct cspace *cs, uint32_t v)
{
	uint8_t st = cs->state[v];
	if (CS_STATE(st) == CS_UNSEEN) {
		bool ok = cell_free(cs, v); /* may set CS_SOFT */
		st = (uint8_t)((cs->state[v] & ~3u) | (ok ? CS_OPEN : CS_BLOCKED));
		cs->state[v] = st;
	}
	return CS_STATE(st);
}

int cspace_begin(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		 const struct reach_params *rp, const struct cspace_params *cp, struct vec2 start)
{
	if (!cs || !map || !ras || !rp || cspace_params_check(cp) != NBV_OK ||
	    !(rp->robot_radius_m + rp->margin_m > 0.0))
		return NBV_EINVAL;
	const uint32_t D = CSPACE_DIM;
	cs->map = map;
	cs->ras = ras;
	cs->rp = *rp;
	cs->cp = *cp;
	cs->cell_m = cp->cell_m;
	cs->need_m = rp->robot_radius_m + rp->margin_m;
	cs->tight_need_m = rp->robot_radius_m + cp->tight_share * rp->margin_m;
	if (!(cs->tight_need_m > 0.0))
		cs->tight_need_m = cs->need_m;
	cs->keep_m = cp->clear_decay_m;
	/* the robot stands on its cell's centre, so the first leg starts exactly at it */
	cs->origin.x = start.x - ((double)(D / 2u) + 0.5) * cs->cell_m;
	cs->origin.y = start.y - ((double)(D / 2u) + 0.5) * cs->cell_m;
	cs->start_cx = cs->start_cy = (int32_t)(D / 2u);
	memset(cs->state, CS_BLOCKED, sizeof(cs->state));
	for (uint32_t b = 0; b < CSPACE_BUCKETS; b++)
		cs->q_head[b] = -1;
	cs->q_n = 0;
	cs->q_cur = 0;
	cs->n_goals = 0;
	cs->n_goal_cells = 0;
	cs->goal_sep_m = 0.0;
	cs->expanded = 0;
	cs->exact_checks = 0;
	for (uint32_t k = 0; k < CSPACE_PEN_TABLE; k++) {
		double over = fmax(sqrt((double)k) * cs->cell_m - cs->need_m, 0.0);
		double pen = cp->clear_weight * exp(-over / cp->clear_decay_m);
		cs->pen_tab[k] = pen < 1e-3 * cp->clear_weight ? 0.0f : (float)pen;
		cs->obs_cls[k] = clear_class(cs, sqrt((double)k) * cs->cell_m);
	}
	/* reach_segment wants no unknown raster cell touching the band of half-width w: a
	 * raster cell's edge lies within h (half a diagonal) of a marked centre here, and an
	 * edge of length L between two cells each R from a point keeps sqrt(R^2 - L^2 / 4)
	 * from it: R^2 = (w + h)^2 + L^2 / 4 (cells^2; 0: no corridor) */
	cs->unk_need2 = 0.0;
	if (rp->free_halfwidth_m > 0.0) {
		double diag = cs->cell_m * 1.4142135623730951;
		double wn = rp->free_halfwidth_m + 0.5 * diag;
		cs->unk_need2 = (wn * wn + 0.25 * diag * diag) / (cs->cell_m * cs->cell_m);
	}
	/* rim: the clearance and the unknown corridor, in cells, plus one */
	double reach_m = fmax(cs->need_m, rp->free_halfwidth_m) + cs->cell_m;
	int32_t rim = (int32_t)ceil(reach_m / cs->cell_m) + 1;
	if (rim > (int32_t)(D / 4u))
		rim = (int32_t)(D / 4u);
	set_box(cs, ras, rim);
	uint32_t s = (uint32_t)cs->start_cy * D + (uint32_t)cs->start_cx;
	if (cs->bx0 > cs->bx1 || cs->by0 > cs->by1 || cs->start_cx < cs->bx0 ||
	    cs->start_cx > cs->bx1 || cs->start_cy < cs->by0 || cs->start_cy > cs->by1)
		return NBV_OK; /* nothing known around the start: nothing reachable */
	mark_obstacles(cs, map, ras);
	/* exact as far as anything reads them: the penalty table (beyond it the penalty is
	 * 0 and the cell clear) and the known-free corridor's test in cell_free */
	edt_2d(cs, cs->obs_d2, (float)CSPACE_PEN_TABLE);
	if (rp->free_halfwidth_m > 0.0) {
		double diag = cs->cell_m * 1.4142135623730951;
		double wn = rp->free_halfwidth_m + 0.5 * diag;
		edt_2d(cs, cs->unk_d2,
		       (float)((wn * wn + 0.25 * diag * diag) / (cs->cell_m * cs->cell_m) + 1.0));
	}
	/* only cells of the box are ever read: initialise those */
	for (int32_t y = cs->by0; y <= cs->by1; y++) {
		uint32_t row = (uint32_t)y * D;
		for (int32_t x = cs->bx0; x <= cs->bx1; x++) {
			cs->cost[row + (uint32_t)x] = INFINITY;
			cs->dir[row + (uint32_t)x] = CS_NO_DIR;
		}
	}
	/* the start is always entered: a robot that drifted near a wall must get away */
	cs->cost[s] = 0.0f;
	cs->state[s] = (uint8_t)((cs->state[s] & ~3u) | CS_OPEN | CS_ESCAPE);
	cs->pen[s] = (float)cp->clear_weight;
	q_insert(cs, s);
	return NBV_OK;
}

void cspace_mark_goal(struct cspace *cs, struct vec2 p, double radius_m, int32_t stride)
{
	int32_t cx, cy;
	if (!cs || !cspace_cell(cs, p, &cx, &cy))
		return;
	if (stride < 1)
		stride = 1;
	int32_t r = (int32_t)ceil(radius_m / cs->cell_m);
	if (r > (int32_t)(CSPACE_DIM / 8u))
		r = (int32_t)(CSPACE_DIM / 8u); /* bound: 3.2 m at 0.05 m */
	for (int32_t dy = -r; dy <= r; dy += stride) {
		int32_t y = cy + dy;
		if (y < cs->by0 || y > cs->by1)
			continue;
		for (int32_t dx = -r; dx <= r; dx += stride) {
			int32_t x = cx + dx;
			if (x < cs->bx0 || x > cs->bx1 || dx * dx + dy * dy > r * r)
				continue;
			cs->state[(uint32_t)y * CSPACE_DIM + (uint32_t)x] |= CS_GOAL;
			cs->n_goal_cells++;
		}
	}
}

static void collect_goal(struct cspace *cs, uint32_t u, double sep_m)
{
	if (cs->n_goals >= CSPACE_MAX_GOALS)
		return;
	int32_t ux = (int32_t)(u % CSPACE_DIM), uy = (int32_t)(u / CSPACE_DIM);
	double sep_c2 = sep_m * sep_m / (cs->cell_m * cs->cell_m);
	for (uint32_t i = 0; i < cs->n_goals; i++) {
		double dx = (double)(cs->goals[i].cx - ux), dy = (double)(cs->goals[i].cy - uy);
		if (dx * dx + dy * dy < sep_c2)
			return;
	}
	cs->goals[cs->n_goals++] = (struct cspace_goal){ux, uy, cs->cost[u]};
}

uint32_t cspace_flood(struct cspace *cs, double max_cost_m, uint32_t want_goals, double sep_m)
{
	cs->goal_sep_m = sep_m;
	const uint32_t D = CSPACE_DIM;
	const float straight = (float)cs->cell_m, diag = (float)(cs->cell_m * 1.4142135623730951);
	/* every cell is settled at most once: the loop is bounded by CSPACE_CELLS */
	while (cs->expanded < CSPACE_CELLS && (want_goals == 0 || cs->n_goals < want_goals)) {
		int32_t top = q_peek(cs);
		if (top < 0 || (double)cs->cost[top] > max_cost_m)
			break;
		uint32_t u = (uint32_t)top;
		q_unlink(cs, u);
		cs->state[u] = (uint8_t)((cs->state[u] & ~3u) | CS_CLOSED);
		cs->expanded++;
		if ((cs->state[u] & (CS_GOAL | CS_TIGHT)) == CS_GOAL)
			collect_goal(cs, u, sep_m);
		/* the box's edge cells are blocked (the rim), so neighbours stay inside; the
		 * straight ones first: they are the side cells of the diagonal steps */
		uint8_t sts[4];
		for (int k = 0; k < 4; k++)
			sts[k] = touch(cs, (uint32_t)((int32_t)u + doff[k]));
		bool esc = (cs->state[u] & CS_ESCAPE) != 0;
		const float cu = cs->cost[u], pu = cs->pen[u], du = cs->obs_d2[u];
		for (int k = 0; k < 8; k++) {
			uint32_t v = (uint32_t)((int32_t)u + doff[k]);
			uint8_t sv = k < 4 ? sts[k] : touch(cs, v);
			/* Escape: from the start, and from cells entered so, a cell too near a map
			 * point may be entered when it is farther from the points than the cell
			 * before (the robot backs away, as reach_segment allows); a diagonal step
			 * still needs its side cells not hard-blocked. */
			if (sv == CS_BLOCKED && esc && (cs->state[v] & CS_SOFT) &&
			    cs->obs_d2[v] > du && !isfinite(cs->cost[v])) {
				if (k >= 4 &&
				    (!(cs->state[(uint32_t)((int32_t)u + ddx[k])] &
				       (CS_SOFT | 2u)) ||
				     !(cs->state[(uint32_t)((int32_t)u + ddy[k] * (int32_t)D)] &
				       (CS_SOFT | 2u))))
					continue;
				cs->state[v] =
					(uint8_t)((cs->state[v] & ~3u) | CS_OPEN | CS_ESCAPE);
				sv = CS_OPEN;
			}
			if (sv != CS_OPEN)
				continue;
			/* Diagonal steps need no free side cells: both ends keep need + s, so the
			 * step itself keeps need from every point (and the corridor, likewise). A
			 * diagonal door's strip of free centres is a diagonal chain of cells. */
			float len = k >= 4 ? diag : straight;
			float nd = cu + len * (1.0f + 0.5f * (pu + cs->pen[v]));
			if (nd < cs->cost[v]) {
				if (isfinite(cs->cost[v]))
					q_unlink(cs, v);
				cs->cost[v] = nd;
				cs->dir[v] = (uint8_t)k;
				q_insert(cs, v);
			}
		}
	}
	return cs->n_goals;
}

bool cspace_settle(struct cspace *cs, struct vec2 p, double max_cost_m)
{
	int32_t cx, cy;
	if (!cs || !cspace_cell(cs, p, &cx, &cy))
		return false;
	uint32_t i = (uint32_t)cy * CSPACE_DIM + (uint32_t)cx;
	/* blocked cells are never settled; the rest settle in cost order */
	while (CS_STATE(cs->state[i]) != CS_CLOSED && CS_STATE(cs->state[i]) != CS_BLOCKED) {
		uint32_t before = cs->expanded;
		int32_t top = q_peek(cs);
		if (top < 0 || (double)cs->cost[top] > max_cost_m)
			return false;
		/* settle this cost bucket (goals collected as ever) */
		(void)cspace_flood(cs, (double)cs->cost[top], 0, cs->goal_sep_m);
		if (cs->expanded == before)
			return false;
	}
	return CS_STATE(cs->state[i]) == CS_CLOSED;
}

int cspace_plan(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		const struct reach_params *rp, const struct cspace_params *cp, struct vec2 start,
		double max_cost_m)
{
	int rc = cspace_begin(cs, map, ras, rp, cp, start);
	if (rc == NBV_OK)
		(void)cspace_flood(cs, max_cost_m, 0, 0.0);
	return rc;
}

double cspace_cell_cost(const struct cspace *cs, int32_t cx, int32_t cy)
{
	if (cx < 0 || cy < 0 || cx >= (int32_t)CSPACE_DIM || cy >= (int32_t)CSPACE_DIM)
		return INFINITY;
	uint32_t i = (uint32_t)cy * CSPACE_DIM + (uint32_t)cx;
	/* only settled cells carry their final cost; tight cells are no place to stop */
	return CS_STATE(cs->state[i]) == CS_CLOSED && !(cs->state[i] & CS_TIGHT)
		       ? (double)cs->cost[i]
		       : INFINITY;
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

/* Exact clearance of chain point i (m): the nearest map point, computed once a chain. */
static double chain_exact(struct cspace *cs, uint32_t i, struct vec2 p)
{
	if (!isnan(cs->chain_exact[i]))
		return (double)cs->chain_exact[i];
	double d2 = INFINITY, lim = cs->need_m + cs->keep_m + cs->cell_m;
	if (pmap_nearest(cs->map, p.x, p.y, lim, PMAP_NIL, &d2) < 0)
		d2 = INFINITY;
	cs->chain_exact[i] = (float)sqrt(d2);
	return (double)cs->chain_exact[i];
}

/*
 * Lower bounds from the transforms for the segment a-b (a leg between two points of the
 * box): *pts_m, of its distance to every map point, and *unk_m, of the distance of its
 * points to every unknown raster cell (cell_m side or more), or -INFINITY when nothing is
 * known (a corridor width of 0 leaves unk_d2 unset; finer raster cells may hold no marked
 * centre). Samples every half cell: each point of the segment lies within e = cell / 4 of
 * one, and that sample within h (half a cell diagonal) of its cell's centre c. A map point
 * is within h of the centre of a marked cell, so it is at least d(c) - 2h - e away, d(c)
 * from obs_d2 (exact or a lower bound); only points inside the box are marked, so the box's
 * edge, e(c) from c, bounds it too. An unknown raster cell has a marked fine centre within
 * a fine diagonal (2h) of each of its points when it lies inside the box, which it does
 * when a raster diagonal nearer than the box's edge: unknown space is at least d_u(c) - h -
 * e - 2h away, or e(c) - h - e - the raster diagonal.
 */
static void seg_bounds(const struct cspace *cs, const struct raster *ras, struct vec2 a,
		       struct vec2 b, double *pts_m, double *unk_m)
{
	const double cell = cs->cell_m, h = 0.5 * cell * 1.4142135623730951;
	double len = vec2_dist(a, b);
	double ns = ceil(len / (0.5 * cell));
	if (ns > 4.0 * (double)CSPACE_DIM)
		ns = 4.0 * (double)CSPACE_DIM; /* bound: the window's diagonal twice over */
	uint32_t n = (uint32_t)ns;
	double e = n > 0 ? 0.5 * len / (double)n : 0.0;
	float lo_o = INFINITY, lo_u = INFINITY;
	int32_t lo_edge = INT32_MAX;
	for (uint32_t i = 0; i <= n; i++) {
		double t = n > 0 ? (double)i / (double)n : 0.0;
		double gx = floor((a.x + t * (b.x - a.x) - cs->origin.x) / cell);
		double gy = floor((a.y + t * (b.y - a.y) - cs->origin.y) / cell);
		if (!(gx >= (double)cs->bx0 && gx <= (double)cs->bx1 && gy >= (double)cs->by0 &&
		      gy <= (double)cs->by1)) {
			*pts_m = *unk_m = -INFINITY; /* outside the box: nothing known */
			return;
		}
		int32_t x = (int32_t)gx, y = (int32_t)gy;
		uint32_t idx = (uint32_t)y * CSPACE_DIM + (uint32_t)x;
		lo_o = cs->obs_d2[idx] < lo_o ? cs->obs_d2[idx] : lo_o;
		lo_u = cs->unk_d2[idx] < lo_u ? cs->unk_d2[idx] : lo_u;
		int32_t ed = x - cs->bx0;
		ed = cs->bx1 - x < ed ? cs->bx1 - x : ed;
		ed = y - cs->by0 < ed ? y - cs->by0 : ed;
		ed = cs->by1 - y < ed ? cs->by1 - y : ed;
		lo_edge = ed < lo_edge ? ed : lo_edge;
	}
	/* the centre of a cell k cells inside the box's edge cell is (k + 0.5) cells from it */
	double edge = ((double)lo_edge + 0.5) * cell - h - e;
	*pts_m = fmin(sqrt((double)lo_o) * cell - 2.0 * h - e, edge) - 1e-6;
	*unk_m = -INFINITY;
	if (cs->rp.free_halfwidth_m > 0.0 && ras->cell_m >= cell)
		*unk_m = fmin(sqrt((double)lo_u) * cell - 3.0 * h - e,
			      edge - ras->cell_m * 1.4142135623730951) -
			 1e-6;
}

/*
 * May the robot drive straight from chain point j to the anchor a? The leg must pass
 * reach_segment (exact: map points, known-free corridor, target) and keep the clearance
 * the chain between them keeps at its tightest point (exactly, less what a straight step
 * between two cells can lose), capped at need + keep_m: smoothing never moves the path
 * off the middle of a door.
 */
static bool leg_ok(struct cspace *cs, const struct pmap *map, const struct raster *ras,
		   const struct reach_params *rp, struct vec2 pj, struct vec2 pa, uint32_t a,
		   uint32_t j, uint32_t n, struct vec2 goal, struct vec2 start)
{
	/* reach_segment, with its map point and corridor tests skipped where the transforms'
	 * bounds already decide them (they would pass: same verdict, less work) */
	double lb_pts, lb_unk;
	seg_bounds(cs, ras, pj, pa, &lb_pts, &lb_unk);
	double clear = rp->robot_radius_m + rp->margin_m;
	if (lb_pts > clear && lb_unk > rp->free_halfwidth_m) {
		int32_t rx, ry;
		if (!raster_cell_of(ras, pa.x, pa.y, &rx, &ry) ||
		    raster_get(ras, rx, ry) != RASTER_FREE)
			return false;
	} else if (reach_segment(map, ras, rp, pj, pa) != REACH_OK) {
		return false;
	}
	uint32_t lo_i = a;
	for (uint32_t i = a; i <= j; i++)
		if (cs->chain_clear[i] < cs->chain_clear[lo_i])
			lo_i = i;
	/* the tightest chain point by the transform, and both ends (the transform is within
	 * half a diagonal: the exact order may differ) */
	double e = fmin(chain_exact(cs, lo_i, chain_pt(cs, lo_i, n, goal, start)),
			fmin(chain_exact(cs, a, pa), chain_exact(cs, j, pj)));
	double diag = cs->cell_m * 1.4142135623730951;
	double want = fmin(e - diag * diag / (8.0 * cs->need_m) - 1e-3, cs->need_m + cs->keep_m);
	if (!(want > cs->need_m))
		return true;
	if (lb_pts > want)
		return true; /* no map point within want of the leg at all */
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
	if (CS_STATE(cs->state[g]) != CS_CLOSED || (cs->state[g] & CS_TIGHT))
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
		n = 2u;
		cs->chain_exact[1] = NAN; /* goal and start share a cell: one leg */
	}
	for (uint32_t i = 0; i < n; i++)
		cs->chain_exact[i] = NAN;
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
		if (leg_ok(cs, map, ras, rp, start, pa, a, n - 1u, n, goal, start)) {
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
			if (!leg_ok(cs, map, ras, rp, pj, pa, a, a + step, n, goal, start)) {
				bad = a + step;
				break;
			}
			ok = a + step;
			step *= 2u;
		}
		while (bad > ok + 1u) {
			uint32_t mid = ok + (bad - ok) / 2u;
			struct vec2 pj = chain_pt(cs, mid, n, goal, start);
			if (leg_ok(cs, map, ras, rp, pj, pa, a, mid, n, goal, start))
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
