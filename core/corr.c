#include "core/corr.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void corr_params_default(struct corr_params *p)
{
	p->res_m = 0.03;
	p->kernel_sigma_m = 0.05;
	p->win_xy_m = 0.5;
	p->win_theta_rad = 15.0 * GEOM_PI / 180.0;
	p->block = 8;
	p->max_points = 400;
	p->sep_xy_m = 0.2;
	p->sep_theta_rad = 5.0 * GEOM_PI / 180.0;
	p->ambiguous_ratio = 0.9;
	p->cov_points = 30.0;
}

/* Search geometry derived from the parameters (the same for reference and match). */
struct geo {
	int nw; /* translation half window, fine cells */
	int k;  /* block size (power of two) */
	int nb; /* blocks per axis */
	int kr; /* kernel half width, cells */
	unsigned pad;
};

static int geometry(const struct corr_params *p, struct geo *g)
{
	if (!(p->res_m > 0.0) || !(p->kernel_sigma_m > 0.0) || !(p->win_xy_m >= 0.0) ||
	    !(p->win_theta_rad >= 0.0) || p->win_theta_rad > GEOM_PI || p->block == 0 ||
	    p->max_points == 0 || p->max_points > CORR_MAX_POINTS ||
	    !(p->ambiguous_ratio > 0.0 && p->ambiguous_ratio <= 1.0) || !(p->sep_xy_m >= 0.0) ||
	    !(p->sep_theta_rad >= 0.0) || !(p->cov_points > 0.0))
		return NBV_EINVAL;
	double nwd = ceil(p->win_xy_m / p->res_m);
	double krd = ceil(3.0 * p->kernel_sigma_m / p->res_m);
	if (nwd > (double)CORR_GRID_DIM / 8.0 || krd > (double)CORR_MAX_KERNEL)
		return NBV_EINVAL;
	g->nw = (int)nwd;
	g->kr = (int)krd;
	int span = 2 * g->nw + 1;
	int k = 1;
	while (k < (int)p->block || k * (int)CORR_MAX_BLOCKS < span)
		k *= 2;
	g->k = k;
	g->nb = (span + k - 1) / k;
	g->pad = (unsigned)(g->kr + 2 * (g->nw + 2 * g->k) + 1);
	if (2 * g->pad + 2 > CORR_GRID_DIM)
		return NBV_EINVAL;
	return NBV_OK;
}

static inline uint8_t max_u8(uint8_t a, uint8_t b)
{
	return a > b ? a : b;
}

/* coarse = max of fine over [x, x + k) x [y, y + k) (k a power of two), by doubling. */
static void build_coarse(struct corr_workspace *ws, int k)
{
	unsigned w = ws->w, h = ws->h;
	uint8_t *c = ws->coarse;
	memcpy(c, ws->fine, (size_t)w * h);
	for (unsigned s = 1; s < (unsigned)k; s *= 2) {
		for (unsigned y = 0; y < h; y++) {
			uint8_t *row = c + (size_t)y * w;
			for (unsigned x = 0; x + s < w; x++)
				row[x] = max_u8(row[x], row[x + s]);
		}
		for (unsigned y = 0; y + s < h; y++) {
			uint8_t *row = c + (size_t)y * w;
			const uint8_t *below = row + (size_t)s * w;
			for (unsigned x = 0; x < w; x++)
				row[x] = max_u8(row[x], below[x]);
		}
	}
}

int corr_set_reference(struct corr_workspace *ws, const struct vec2 *ref, size_t n,
		       const struct corr_params *p)
{
	struct geo g;
	if (!ws || !p || (!ref && n > 0))
		return NBV_EINVAL;
	ws->ready = false;
	if (geometry(p, &g) != NBV_OK)
		return NBV_EINVAL;
	if (n == 0)
		return NBV_EDEGEN;
	double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY, mx = 0, my = 0;
	size_t nf = 0;
	for (size_t i = 0; i < n; i++) {
		if (!isfinite(ref[i].x) || !isfinite(ref[i].y))
			continue;
		x0 = fmin(x0, ref[i].x);
		x1 = fmax(x1, ref[i].x);
		y0 = fmin(y0, ref[i].y);
		y1 = fmax(y1, ref[i].y);
		mx += ref[i].x;
		my += ref[i].y;
		nf++;
	}
	if (nf == 0)
		return NBV_EDEGEN;
	mx /= (double)nf;
	my /= (double)nf;
	double res = p->res_m;
	double half = ((double)CORR_GRID_DIM / 2.0 - (double)g.pad - 1.0) * res;
	ws->clipped = false;
	if (x1 - x0 > 2.0 * half || y1 - y0 > 2.0 * half) {
		ws->clipped = true;
		x0 = fmax(x0, mx - half);
		x1 = fmin(x1, mx + half);
		y0 = fmax(y0, my - half);
		y1 = fmin(y1, my + half);
	}
	ws->res_m = res;
	ws->block = p->block;
	ws->pad = g.pad;
	ws->ox = x0 - (double)g.pad * res;
	ws->oy = y0 - (double)g.pad * res;
	ws->w = (unsigned)ceil((x1 - x0) / res) + 2 * g.pad + 1;
	ws->h = (unsigned)ceil((y1 - y0) / res) + 2 * g.pad + 1;
	if (ws->w > CORR_GRID_DIM)
		ws->w = CORR_GRID_DIM;
	if (ws->h > CORR_GRID_DIM)
		ws->h = CORR_GRID_DIM;
	memset(ws->fine, 0, (size_t)ws->w * ws->h);
	/* Kernel by squared distance: index q = 255 d^2 / (kr res)^2. */
	double r2 = (double)g.kr * res * (double)g.kr * res;
	double inv2s2 = 1.0 / (2.0 * p->kernel_sigma_m * p->kernel_sigma_m);
	for (unsigned q = 0; q < 256; q++) {
		double d2 = (double)q / 255.0 * r2;
		ws->lut[q] = (uint8_t)lround(255.0 * exp(-d2 * inv2s2));
	}
	double q_scale = 255.0 / r2;
	unsigned used = 0;
	for (size_t i = 0; i < n; i++) {
		double x = ref[i].x, y = ref[i].y;
		if (!(x >= x0 && x <= x1 && y >= y0 && y <= y1)) {
			if (isfinite(x) && isfinite(y))
				ws->clipped = true;
			continue;
		}
		int cx = (int)floor((x - ws->ox) / res), cy = (int)floor((y - ws->oy) / res);
		for (int dy = -g.kr; dy <= g.kr; dy++) {
			int yy = cy + dy;
			if (yy < 0 || yy >= (int)ws->h)
				continue;
			double ey = ws->oy + ((double)yy + 0.5) * res - y;
			uint8_t *row = ws->fine + (size_t)yy * ws->w;
			for (int dx = -g.kr; dx <= g.kr; dx++) {
				int xx = cx + dx;
				if (xx < 0 || xx >= (int)ws->w)
					continue;
				double ex = ws->ox + ((double)xx + 0.5) * res - x;
				double qd = (ex * ex + ey * ey) * q_scale;
				if (qd > 255.0)
					continue;
				row[xx] = max_u8(row[xx], ws->lut[(unsigned)qd]);
			}
		}
		used++;
	}
	ws->n_ref = used;
	build_coarse(ws, g.k);
	ws->ready = true;
	return used > 0 ? NBV_OK : NBV_EDEGEN;
}

/* State of one search. */
struct search {
	struct corr_workspace *ws;
	struct geo g;
	struct pose2 guess;
	double dth;     /* rotation step */
	int na;         /* rotations per side */
	unsigned np;    /* data points kept */
	int cached;     /* rotation whose cells are in ws->cell (-1: none) */
	unsigned ncell; /* cells of that rotation */
	uint32_t best;  /* best exact score (sum of cell values) */
	int ba, bx, by; /* its rotation index and translation (fine cells) */
};

/* Cells of the data points at rotation ai (points whose window leaves the grid are
 * dropped: the margin guarantees they score 0 everywhere in it). */
static void rotate(struct search *s, int ai)
{
	if (s->cached == ai)
		return;
	struct corr_workspace *ws = s->ws;
	double th = s->guess.theta + (double)(ai - s->na) * s->dth;
	double c = cos(th), sn = sin(th), inv = 1.0 / ws->res_m;
	int lo = s->g.nw, hi_x = (int)ws->w - 1 - s->g.nw - 2 * s->g.k;
	int hi_y = (int)ws->h - 1 - s->g.nw - 2 * s->g.k;
	unsigned m = 0;
	for (unsigned i = 0; i < s->np; i++) {
		double qx = c * ws->px[i] - sn * ws->py[i] + s->guess.x;
		double qy = sn * ws->px[i] + c * ws->py[i] + s->guess.y;
		double fx = floor((qx - ws->ox) * inv), fy = floor((qy - ws->oy) * inv);
		if (!(fx >= (double)lo && fx <= (double)hi_x && fy >= (double)lo &&
		      fy <= (double)hi_y))
			continue;
		ws->cell[m++] = (int32_t)fy * (int32_t)ws->w + (int32_t)fx;
	}
	s->ncell = m;
	s->cached = ai;
}

static uint32_t score_at(const struct search *s, const uint8_t *grid, int dx, int dy)
{
	const struct corr_workspace *ws = s->ws;
	int32_t off = (int32_t)dy * (int32_t)ws->w + dx;
	uint32_t sum = 0;
	for (unsigned i = 0; i < s->ncell; i++)
		sum += grid[ws->cell[i] + off];
	return sum;
}

static uint32_t *bound_at(struct search *s, int ai, int bx, int by)
{
	size_t nb = (size_t)s->g.nb;
	return &s->ws->bound[((size_t)ai * nb + (size_t)by) * nb + (size_t)bx];
}

static bool distinct(const struct search *s, const struct corr_params *p, int ai, int dx, int dy)
{
	double dxy = hypot((double)(dx - s->bx), (double)(dy - s->by)) * s->ws->res_m;
	double dt = fabs((double)(ai - s->ba)) * s->dth;
	return dxy > p->sep_xy_m || dt > p->sep_theta_rad;
}

/*
 * Exact scores of block (ai, bx, by). Mode 0: improve the best. Mode 1: the best distinct
 * pose, into *sec (stops at target).
 */
static void expand(struct search *s, const struct corr_params *p, int ai, int bx, int by, int mode,
		   uint32_t *sec, int *sa, int *sx, int *sy)
{
	rotate(s, ai);
	int k = s->g.k, nw = s->g.nw;
	int y0 = by * k - nw, x0 = bx * k - nw;
	for (int dy = y0; dy < y0 + k && dy <= nw; dy++) {
		for (int dx = x0; dx < x0 + k && dx <= nw; dx++) {
			if (mode == 1 && !distinct(s, p, ai, dx, dy))
				continue;
			uint32_t v = score_at(s, s->ws->fine, dx, dy);
			if (mode == 0 && v > s->best) {
				s->best = v;
				s->ba = ai;
				s->bx = dx;
				s->by = dy;
			} else if (mode == 1 && v > *sec) {
				*sec = v;
				*sa = ai;
				*sx = dx;
				*sy = dy;
			}
		}
	}
}

static struct pose2 pose_of(const struct search *s, int ai, int dx, int dy)
{
	return pose_make(s->guess.x + (double)dx * s->ws->res_m,
			 s->guess.y + (double)dy * s->ws->res_m,
			 geom_angle_norm(s->guess.theta + (double)(ai - s->na) * s->dth));
}

/* Weighted covariance of the exact score over the lattice around the best pose (steps of
 * CORR_COV_STEP cells and one rotation step). */
static void surface_cov(struct search *s, double cov[3][3], double spread[3][3], double cov_points)
{
	double scale = cov_points / (double)s->best;
	double sw = 0, m[3] = {0, 0, 0}, mm[3][3] = {{0}};
	double res = s->ws->res_m;
	const int st = CORR_COV_STEP, h = CORR_COV_HALF;
	for (int da = -h; da <= h; da++) {
		int ai = s->ba + da;
		if (ai < 0 || ai > 2 * s->na)
			continue;
		rotate(s, ai);
		for (int iy = -h; iy <= h; iy++) {
			int dy = s->by + st * iy;
			if (dy < -s->g.nw || dy > s->g.nw)
				continue;
			for (int ix = -h; ix <= h; ix++) {
				int dx = s->bx + st * ix;
				if (dx < -s->g.nw || dx > s->g.nw)
					continue;
				double v = (double)score_at(s, s->ws->fine, dx, dy);
				double wgt = exp((v - (double)s->best) * scale);
				double e[3] = {(double)(dx - s->bx) * res,
					       (double)(dy - s->by) * res, (double)da * s->dth};
				sw += wgt;
				for (int i = 0; i < 3; i++) {
					m[i] += wgt * e[i];
					for (int j = 0; j < 3; j++)
						mm[i][j] += wgt * e[i] * e[j];
				}
			}
		}
	}
	double q = (double)st * res;
	double floor_v[3] = {q * q / 12.0, q * q / 12.0, s->dth * s->dth / 12.0};
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++) {
			double c = sw > 0 ? mm[i][j] / sw - (m[i] / sw) * (m[j] / sw) : 0.0;
			spread[i][j] = c;
			cov[i][j] = c + (i == j ? floor_v[i] : 0.0);
		}
}

int corr_match(struct corr_workspace *ws, const struct vec2 *pts, size_t n, struct pose2 guess,
	       const struct corr_params *p, struct corr_result *out)
{
	if (!out)
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	out->valid = false;
	out->reason = NBV_EINVAL;
	struct search s;
	if (!ws || !p || (!pts && n > 0) || !ws->ready || geometry(p, &s.g) != NBV_OK ||
	    p->res_m != ws->res_m || p->block != ws->block || s.g.pad > ws->pad ||
	    !isfinite(guess.x) || !isfinite(guess.y) || !isfinite(guess.theta))
		return NBV_EINVAL;
	out->clipped = ws->clipped;
	out->reason = NBV_EDEGEN;
	size_t stride = (n + p->max_points - 1) / p->max_points;
	stride = stride ? stride : 1;
	unsigned np = 0;
	double r_far = 0.0;
	for (size_t i = 0; i < n && np < p->max_points; i += stride) {
		if (!isfinite(pts[i].x) || !isfinite(pts[i].y))
			continue;
		ws->px[np] = pts[i].x;
		ws->py[np] = pts[i].y;
		r_far = fmax(r_far, hypot(pts[i].x, pts[i].y));
		np++;
	}
	if (np == 0)
		return NBV_EDEGEN;
	s.ws = ws;
	s.guess = guess;
	s.np = np;
	s.cached = -1;
	/* Olson's step: the farthest point moves by about one cell per rotation step. */
	s.dth = r_far > p->res_m ? p->res_m / r_far : p->win_theta_rad;
	s.na = s.dth > 0.0 ? (int)ceil(p->win_theta_rad / s.dth) : 0;
	if (s.na > (int)CORR_MAX_HALF_ANGLES)
		s.na = (int)CORR_MAX_HALF_ANGLES;
	s.dth = s.na > 0 ? p->win_theta_rad / (double)s.na : 0.0;
	s.best = 0;
	s.ba = s.na;
	s.bx = 0;
	s.by = 0;
	int nb = s.g.nb, k = s.g.k, nw = s.g.nw;
	/* Bounds of every block; the exact score at the guess starts the best. */
	uint32_t top = 0;
	int ta = s.na, tx = 0, ty = 0;
	unsigned any = 0;
	for (int ai = 0; ai <= 2 * s.na; ai++) {
		rotate(&s, ai);
		any += s.ncell;
		for (int by = 0; by < nb; by++)
			for (int bx = 0; bx < nb; bx++) {
				uint32_t b = score_at(&s, ws->coarse, bx * k - nw, by * k - nw);
				*bound_at(&s, ai, bx, by) = b;
				if (b > top) {
					top = b;
					ta = ai;
					tx = bx;
					ty = by;
				}
			}
	}
	if (any == 0 || top == 0)
		return NBV_EDEGEN;
	rotate(&s, s.na);
	s.best = score_at(&s, ws->fine, 0, 0);
	unsigned expanded = 0;
	expand(&s, p, ta, tx, ty, 0, NULL, NULL, NULL, NULL);
	expanded++;
	for (int ai = 0; ai <= 2 * s.na; ai++)
		for (int by = 0; by < nb; by++)
			for (int bx = 0; bx < nb; bx++)
				if (*bound_at(&s, ai, bx, by) > s.best) {
					expand(&s, p, ai, bx, by, 0, NULL, NULL, NULL, NULL);
					expanded++;
				}
	/* Second, distinct peak: stop at the first that reaches the ambiguity ratio. */
	uint32_t target = (uint32_t)ceil(p->ambiguous_ratio * (double)s.best);
	uint32_t sec = 0;
	int sa = s.na, sx = 0, sy = 0;
	for (int ai = 0; ai <= 2 * s.na && sec < target; ai++)
		for (int by = 0; by < nb && sec < target; by++)
			for (int bx = 0; bx < nb && sec < target; bx++) {
				uint32_t b = *bound_at(&s, ai, bx, by);
				if (b >= target && b > sec) {
					expand(&s, p, ai, bx, by, 1, &sec, &sa, &sx, &sy);
					expanded++;
				}
			}
	double norm = 255.0 * (double)np;
	out->t = pose_of(&s, s.ba, s.bx, s.by);
	out->score = (double)s.best / norm;
	out->second = (double)sec / norm;
	out->t_second = pose_of(&s, sa, sx, sy);
	out->ambiguous = sec >= target && s.best > 0;
	surface_cov(&s, out->cov, out->spread, p->cov_points);
	out->points = np;
	out->angles = (unsigned)(2 * s.na + 1);
	out->expanded = expanded;
	out->valid = s.best > 0;
	out->reason = out->valid ? NBV_OK : NBV_EDEGEN;
	return out->reason;
}

double corr_score_at(const struct corr_workspace *ws, const struct vec2 *pts, size_t n,
		     struct pose2 t, const struct corr_params *p)
{
	if (!ws || !p || !pts || n == 0 || !ws->ready || p->max_points == 0 ||
	    p->max_points > CORR_MAX_POINTS || p->res_m != ws->res_m || !isfinite(t.x) ||
	    !isfinite(t.y) || !isfinite(t.theta))
		return -1.0;
	size_t stride = (n + p->max_points - 1) / p->max_points;
	stride = stride ? stride : 1;
	double c = cos(t.theta), sn = sin(t.theta), inv = 1.0 / ws->res_m;
	uint32_t sum = 0;
	unsigned np = 0;
	for (size_t i = 0; i < n && np < p->max_points; i += stride) {
		if (!isfinite(pts[i].x) || !isfinite(pts[i].y))
			continue;
		np++;
		double qx = c * pts[i].x - sn * pts[i].y + t.x;
		double qy = sn * pts[i].x + c * pts[i].y + t.y;
		double fx = floor((qx - ws->ox) * inv), fy = floor((qy - ws->oy) * inv);
		if (!(fx >= 0.0 && fx < (double)ws->w && fy >= 0.0 && fy < (double)ws->h))
			continue;
		sum += ws->fine[(size_t)fy * ws->w + (size_t)fx];
	}
	return np > 0 ? (double)sum / (255.0 * (double)np) : -1.0;
}
