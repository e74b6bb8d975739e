#include "sim/world.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <yaml.h>

#include "core/nbv_err.h"

#define BUCKET_ENTRIES_MAX (1u << 26)  /* segment references in the bucket index */
#define FILE_MAX_BYTES     (64L << 20) /* a world file larger than 64 MiB is refused */
#define MIN_U(a, b)        ((a) < (b) ? (a) : (b))
#define BUCKET_EXACT_CLEAR 8u   /* buckets: exact clearances this close to a segment */
#define SEG_EPS            1e-9 /* relative slack so rays cannot slip through joints */

/* ---- diagnostics --------------------------------------------------------------------- */

static void diag_set(struct sim_diag *d, const char *file, unsigned line, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));

static void diag_set(struct sim_diag *d, const char *file, unsigned line, const char *fmt, ...)
{
	if (!d)
		return;
	snprintf(d->file, sizeof(d->file), "%s", file ? file : "<buffer>");
	d->line = line;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(d->reason, sizeof(d->reason), fmt, ap);
	va_end(ap);
}

const char *sim_diag_format(const struct sim_diag *d, char *buf, size_t len)
{
	if (!buf || len == 0)
		return buf;
	if (!d) {
		buf[0] = '\0';
		return buf;
	}
	if (d->line)
		snprintf(buf, len, "%s:%u: %s", d->file, d->line, d->reason);
	else
		snprintf(buf, len, "%s: %s", d->file, d->reason);
	return buf;
}

/* ---- grid helpers -------------------------------------------------------------------- */

bool sim_grid_cell_of(const struct sim_grid *g, struct vec2 p, uint32_t *i, uint32_t *j)
{
	if (!g->cell)
		return false;
	double fx = (p.x - g->ox_m) / g->res_m, fy = (p.y - g->oy_m) / g->res_m;
	if (!(fx >= 0.0 && fy >= 0.0 && fx < (double)g->w && fy < (double)g->h))
		return false;
	*i = (uint32_t)fx;
	*j = (uint32_t)fy;
	return true;
}

struct vec2 sim_grid_centre(const struct sim_grid *g, uint32_t i, uint32_t j)
{
	struct vec2 c = {g->ox_m + ((double)i + 0.5) * g->res_m,
			 g->oy_m + ((double)j + 0.5) * g->res_m};
	return c;
}

enum sim_cell sim_world_cell_at(const struct sim_world *w, struct vec2 p)
{
	uint32_t i, j;
	if (!w || !sim_grid_cell_of(&w->grid, p, &i, &j))
		return SIM_CELL_SOLID;
	return (enum sim_cell)w->grid.cell[(size_t)j * w->grid.w + i];
}

/*
 * The cells of the square ring at Chebyshev distance k around (ci, cj) that lie in a
 * w x h grid, as up to four clipped sides (each a row or a column range). Walking rings
 * this way costs the number of cells actually in the grid, however far a ring reaches.
 */
struct ring {
	int n;
	int64_t i0[4], i1[4], j0[4], j1[4];
};

static void ring_sides(int64_t ci, int64_t cj, int64_t k, int64_t w, int64_t h, struct ring *r)
{
	int64_t ilo = ci - k < 0 ? 0 : ci - k, ihi = ci + k > w - 1 ? w - 1 : ci + k;
	int64_t jlo = cj - k + 1 < 0 ? 0 : cj - k + 1,
		jhi = cj + k - 1 > h - 1 ? h - 1 : cj + k - 1;
	r->n = 0;
#define SIDE(a, b, c, d)                                                                           \
	do {                                                                                       \
		if ((a) <= (b) && (c) <= (d)) {                                                    \
			r->i0[r->n] = (a);                                                         \
			r->i1[r->n] = (b);                                                         \
			r->j0[r->n] = (c);                                                         \
			r->j1[r->n] = (d);                                                         \
			r->n++;                                                                    \
		}                                                                                  \
	} while (0)
	if (k == 0) {
		SIDE(ci, ci, cj, cj);
		return;
	}
	if (cj - k >= 0)
		SIDE(ilo, ihi, cj - k, cj - k); /* bottom row */
	if (cj + k < h)
		SIDE(ilo, ihi, cj + k, cj + k); /* top row */
	if (ci - k >= 0)
		SIDE(ci - k, ci - k, jlo, jhi); /* left column */
	if (ci + k < w)
		SIDE(ci + k, ci + k, jlo, jhi); /* right column */
#undef SIDE
}

/* Rings beyond this around (ci, cj) hold no cell of the grid. */
static int64_t ring_max(int64_t ci, int64_t cj, int64_t w, int64_t h)
{
	int64_t a = ci > w - 1 - ci ? ci : w - 1 - ci, b = cj > h - 1 - cj ? cj : h - 1 - cj;
	return a > b ? a : b;
}

/*
 * Chessboard distance transform in place (two-pass chamfer, exact for this metric):
 * d[] holds 0 at seed cells and 255 elsewhere on entry; cells beyond the border count as
 * seeds when border_is_seed.
 */
static void chamfer(uint8_t *d, uint32_t w, uint32_t h, bool border_is_seed)
{
	unsigned edge = border_is_seed ? 0u : 255u;
	for (uint32_t j = 0; j < h; j++)
		for (uint32_t i = 0; i < w; i++) {
			size_t b = (size_t)j * w + i;
			unsigned v = d[b];
			if (!v)
				continue;
			unsigned l = i > 0 ? d[b - 1] : edge;
			unsigned dn = j > 0 ? d[b - w] : edge;
			unsigned dl = i > 0 && j > 0 ? d[b - w - 1] : edge;
			unsigned dr = i + 1 < w && j > 0 ? d[b - w + 1] : edge;
			v = MIN_U(v, l + 1u);
			v = MIN_U(v, dn + 1u);
			v = MIN_U(v, dl + 1u);
			v = MIN_U(v, dr + 1u);
			d[b] = (uint8_t)v;
		}
	for (uint32_t j = h; j-- > 0;)
		for (uint32_t i = w; i-- > 0;) {
			size_t b = (size_t)j * w + i;
			unsigned v = d[b];
			if (!v)
				continue;
			unsigned r = i + 1 < w ? d[b + 1] : edge;
			unsigned up = j + 1 < h ? d[b + w] : edge;
			unsigned ur = i + 1 < w && j + 1 < h ? d[b + w + 1] : edge;
			unsigned ul = i > 0 && j + 1 < h ? d[b + w - 1] : edge;
			v = MIN_U(v, r + 1u);
			v = MIN_U(v, up + 1u);
			v = MIN_U(v, ur + 1u);
			v = MIN_U(v, ul + 1u);
			d[b] = (uint8_t)v;
		}
}

/* ---- building ------------------------------------------------------------------------- */

/* Growing arrays used while parsing; the world keeps the segment array. */
struct builder {
	struct sim_seg *seg;
	size_t n_seg, cap_seg;
	struct vec2 *pv; /* polygon vertices, all polygons back to back */
	size_t n_pv, cap_pv;
	size_t *poly_start; /* first vertex of each polygon; poly k is [start[k], start[k+1]) */
	size_t n_poly, cap_poly;
};

static int grow(void **p, size_t *cap, size_t need, size_t elem)
{
	if (need <= *cap)
		return NBV_OK;
	size_t n = *cap ? *cap : 64;
	while (n < need)
		n *= 2;
	void *q = realloc(*p, n * elem);
	if (!q)
		return NBV_EIO;
	*p = q;
	*cap = n;
	return NBV_OK;
}

static int add_seg(struct builder *b, struct vec2 a, struct vec2 c)
{
	if (b->n_seg >= SIM_WORLD_MAX_SEGS)
		return NBV_EFULL;
	int rc = grow((void **)&b->seg, &b->cap_seg, b->n_seg + 1, sizeof(*b->seg));
	if (rc)
		return rc;
	b->seg[b->n_seg].a = a;
	b->seg[b->n_seg].b = c;
	b->n_seg++;
	return NBV_OK;
}

static void builder_free(struct builder *b)
{
	free(b->seg);
	free(b->pv);
	free(b->poly_start);
	memset(b, 0, sizeof(*b));
}

void sim_world_free(struct sim_world *w)
{
	if (!w)
		return;
	free(w->seg);
	free(w->grid.cell);
	free(w->cdist);
	free(w->bstart);
	free(w->bseg);
	free(w->bskip);
	free(w->bclear);
	free(w);
}

static void seg_bbox(struct sim_world *w)
{
	w->lo.x = w->lo.y = INFINITY;
	w->hi.x = w->hi.y = -INFINITY;
	for (size_t k = 0; k < w->n_seg; k++) {
		const struct sim_seg *s = &w->seg[k];
		w->lo.x = fmin(w->lo.x, fmin(s->a.x, s->b.x));
		w->lo.y = fmin(w->lo.y, fmin(s->a.y, s->b.y));
		w->hi.x = fmax(w->hi.x, fmax(s->a.x, s->b.x));
		w->hi.y = fmax(w->hi.y, fmax(s->a.y, s->b.y));
	}
}

/*
 * Bucket index: every segment is listed in each bucket whose square it may touch (its
 * distance to the bucket centre is within the half diagonal), so a ray walking the
 * buckets it crosses meets every segment it can hit.
 */
static int build_buckets(struct sim_world *w)
{
	double res = SIM_WORLD_BUCKET_M;
	for (int it = 0; it < 64; it++) {
		double bw = floor((w->hi.x - w->lo.x) / res) + 3.0;
		double bh = floor((w->hi.y - w->lo.y) / res) + 3.0;
		if (bw * bh <= (double)SIM_WORLD_MAX_BUCKETS)
			break;
		res *= 2.0;
	}
	w->bres_m = res;
	w->box_m = w->lo.x - res;
	w->boy_m = w->lo.y - res;
	w->bw = (uint32_t)(floor((w->hi.x - w->lo.x) / res) + 3.0);
	w->bh = (uint32_t)(floor((w->hi.y - w->lo.y) / res) + 3.0);
	size_t nb = (size_t)w->bw * w->bh;
	w->bstart = calloc(nb + 1, sizeof(*w->bstart));
	if (!w->bstart)
		return NBV_EIO;
	double half_diag2 = 0.5000001 * res * res; /* (res * sqrt(2) / 2)^2 */
	uint32_t *fill = NULL;
	/*
	 * A bucket lists a segment when its centre is within the half diagonal of it (the
	 * segment may touch the square). Such a bucket is a neighbour of the bucket of some
	 * sample taken every half bucket along the segment, so walking the samples and their
	 * 3 x 3 neighbourhoods finds them all in time linear in the segment's length; stamp[]
	 * (segment index + 1 per pass) keeps each bucket once per segment.
	 */
	uint32_t *stamp = calloc(nb, sizeof(*stamp));
	if (!stamp)
		return NBV_EIO;
	for (int pass = 0; pass < 2; pass++) {
		for (size_t k = 0; k < w->n_seg; k++) {
			const struct sim_seg *s = &w->seg[k];
			uint32_t mark = (uint32_t)((size_t)pass * w->n_seg + k + 1);
			double len = vec2_dist(s->a, s->b);
			size_t ns = (size_t)ceil(len / (0.5 * res)) + 1;
			for (size_t t = 0; t <= ns; t++) {
				double u = (double)t / (double)ns;
				double px = s->a.x + u * (s->b.x - s->a.x);
				double py = s->a.y + u * (s->b.y - s->a.y);
				int64_t ci = (int64_t)floor((px - w->box_m) / res);
				int64_t cj = (int64_t)floor((py - w->boy_m) / res);
				for (int64_t j = cj - 1; j <= cj + 1; j++) {
					if (j < 0 || j >= (int64_t)w->bh)
						continue;
					for (int64_t i = ci - 1; i <= ci + 1; i++) {
						if (i < 0 || i >= (int64_t)w->bw)
							continue;
						size_t bk = (size_t)j * w->bw + (size_t)i;
						if (stamp[bk] == mark)
							continue;
						struct vec2 c = {w->box_m + ((double)i + 0.5) * res,
								 w->boy_m +
									 ((double)j + 0.5) * res};
						if (geom_seg_dist2(c, s->a, s->b) > half_diag2)
							continue;
						stamp[bk] = mark;
						if (pass == 0)
							w->bstart[bk + 1]++;
						else
							w->bseg[fill[bk]++] = (uint32_t)k;
					}
				}
			}
		}
		if (pass == 0) {
			for (size_t b = 0; b < nb; b++) {
				if ((uint64_t)w->bstart[b] + w->bstart[b + 1] >
				    BUCKET_ENTRIES_MAX) {
					free(stamp);
					return NBV_EFULL;
				}
				w->bstart[b + 1] += w->bstart[b];
			}
			w->bseg = malloc(((size_t)w->bstart[nb] + 1) * sizeof(*w->bseg));
			fill = malloc(nb * sizeof(*fill));
			if (!w->bseg || !fill) {
				free(fill);
				free(stamp);
				return NBV_EIO;
			}
			memcpy(fill, w->bstart, nb * sizeof(*fill));
		}
	}
	free(fill);
	free(stamp);
	/* chessboard distance to the nearest non-empty bucket */
	w->bskip = malloc(nb);
	if (!w->bskip)
		return NBV_EIO;
	uint32_t bw = w->bw, bh = w->bh;
	for (size_t b = 0; b < nb; b++)
		w->bskip[b] = w->bstart[b + 1] > w->bstart[b] ? 0 : 255;
	chamfer(w->bskip, bw, bh, false);
	/*
	 * Clearance of each bucket square: every point in it is at least this far from every
	 * segment. Exact ring search (minus the half diagonal) near segments; far from them
	 * the chessboard bound (c - 1) buckets, which keeps loading linear in the buckets.
	 */
	w->bclear = malloc(nb * sizeof(*w->bclear));
	if (!w->bclear)
		return NBV_EIO;
	double hd = res * 0.70710678118654757;
	for (uint32_t j = 0; j < bh; j++)
		for (uint32_t i = 0; i < bw; i++) {
			size_t b = (size_t)j * bw + i;
			unsigned c = w->bskip[b];
			double cl = 0.0;
			if (c > BUCKET_EXACT_CLEAR) {
				cl = (double)(c - 1) * res;
			} else if (c > 0) {
				struct vec2 ctr = {w->box_m + (i + 0.5) * res,
						   w->boy_m + (j + 0.5) * res};
				double r = (double)(c + 1) * res;
				double dd = sim_world_obstacle_dist(w, ctr, r);
				cl = (isfinite(dd) ? dd : r) - hd;
				cl = cl > (double)(c - 1) * res ? cl : (double)(c - 1) * res;
			}
			w->bclear[b] = (float)(cl * (1.0 - 1e-6)); /* float rounding stays below */
		}
	return NBV_OK;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* Mark free cells 4-connected to the raster border as OUTSIDE. */
static int flood_outside(struct sim_grid *g)
{
	size_t n = (size_t)g->w * g->h;
	uint32_t *q = malloc(n * sizeof(*q));
	if (!q)
		return NBV_EIO;
	size_t head = 0, tail = 0;
	for (uint32_t j = 0; j < g->h; j++) {
		for (uint32_t i = 0; i < g->w; i++) {
			if (i != 0 && j != 0 && i != g->w - 1 && j != g->h - 1)
				continue;
			size_t k = (size_t)j * g->w + i;
			if (g->cell[k] == SIM_CELL_FREE) {
				g->cell[k] = SIM_CELL_OUTSIDE;
				q[tail++] = (uint32_t)k;
			}
		}
	}
	while (head < tail) {
		uint32_t k = q[head++];
		uint32_t i = k % g->w, j = k / g->w;
		uint32_t nbr[4];
		int m = 0;
		if (i > 0)
			nbr[m++] = k - 1;
		if (i + 1 < g->w)
			nbr[m++] = k + 1;
		if (j > 0)
			nbr[m++] = k - g->w;
		if (j + 1 < g->h)
			nbr[m++] = k + g->w;
		for (int t = 0; t < m; t++) {
			if (g->cell[nbr[t]] == SIM_CELL_FREE) {
				g->cell[nbr[t]] = SIM_CELL_OUTSIDE;
				q[tail++] = nbr[t];
			}
		}
	}
	free(q);
	return NBV_OK;
}

static int rasterise_text(struct sim_world *w, const struct builder *b)
{
	double res = SIM_WORLD_TEXT_RES_M;
	double ex = w->hi.x - w->lo.x, ey = w->hi.y - w->lo.y;
	for (int it = 0; it < 64; it++) {
		if ((ex / res + 5.0) * (ey / res + 5.0) <= (double)SIM_WORLD_MAX_CELLS)
			break;
		res *= 2.0;
	}
	struct sim_grid *g = &w->grid;
	g->res_m = res;
	g->ox_m = w->lo.x - 2.0 * res;
	g->oy_m = w->lo.y - 2.0 * res;
	g->w = (uint32_t)(ex / res) + 5u;
	g->h = (uint32_t)(ey / res) + 5u;
	g->cell = calloc((size_t)g->w * g->h, 1);
	if (!g->cell)
		return NBV_EIO;
	/*
	 * Polygon insides: cell centres inside by the even-odd rule, one scanline a row (the
	 * edge crossings of the row's centre line, sorted, fill [x_2k, x_2k+1)), so a large
	 * polygon costs rows x vertices rather than cells x vertices.
	 */
	double *xs = NULL;
	size_t cap_xs = 0;
	for (size_t k = 0; k < b->n_poly; k++) {
		const struct vec2 *v = b->pv + b->poly_start[k];
		size_t n = (k + 1 < b->n_poly ? b->poly_start[k + 1] : b->n_pv) - b->poly_start[k];
		if (grow((void **)&xs, &cap_xs, n, sizeof(*xs)) != NBV_OK) {
			free(xs);
			return NBV_EIO;
		}
		double ylo = v[0].y, yhi = v[0].y;
		for (size_t t = 1; t < n; t++) {
			ylo = fmin(ylo, v[t].y);
			yhi = fmax(yhi, v[t].y);
		}
		int64_t j0 = (int64_t)floor((ylo - g->oy_m) / res),
			j1 = (int64_t)((yhi - g->oy_m) / res);
		j0 = j0 < 0 ? 0 : j0;
		for (int64_t j = j0; j <= j1 && j < (int64_t)g->h; j++) {
			double y = g->oy_m + ((double)j + 0.5) * res;
			size_t m = 0;
			for (size_t a = 0, c = n - 1; a < n; c = a++)
				if ((v[a].y > y) != (v[c].y > y))
					xs[m++] = v[c].x + (y - v[c].y) * (v[a].x - v[c].x) /
								   (v[a].y - v[c].y);
			qsort(xs, m, sizeof(*xs), cmp_double);
			for (size_t q = 0; q + 1 < m; q += 2) {
				double i0 = ceil((xs[q] - g->ox_m) / res - 0.5);
				double i1 = ceil((xs[q + 1] - g->ox_m) / res - 0.5);
				i0 = i0 < 0.0 ? 0.0 : i0;
				i1 = i1 > (double)g->w ? (double)g->w : i1;
				for (double i = i0; i < i1; i += 1.0)
					g->cell[(size_t)j * g->w + (size_t)i] = SIM_CELL_SOLID;
			}
		}
	}
	free(xs);
	/* walls and edges: samples a third of a cell apart, so the line is 8-connected */
	for (size_t k = 0; k < w->n_seg; k++) {
		struct vec2 a = w->seg[k].a, c = w->seg[k].b;
		double len = vec2_dist(a, c);
		size_t n = (size_t)ceil(len / (res / 3.0)) + 1;
		for (size_t t = 0; t <= n; t++) {
			double u = (double)t / (double)n;
			struct vec2 p = {a.x + u * (c.x - a.x), a.y + u * (c.y - a.y)};
			uint32_t i, j;
			if (sim_grid_cell_of(g, p, &i, &j))
				g->cell[(size_t)j * g->w + i] = SIM_CELL_SOLID;
		}
	}
	return flood_outside(g);
}

/*
 * Default start: the free cell nearest (Euclidean) the raster centre, searched in square
 * rings, with
 * SIM_WORLD_START_CLEAR_M clearance; failing that any FREE cell, then any OUTSIDE cell.
 */
static int default_start(struct sim_world *w)
{
	const struct sim_grid *g = &w->grid;
	int64_t ci = g->w / 2, cj = g->h / 2;
	int64_t kmax = ring_max(ci, cj, g->w, g->h);
	struct vec2 centre = sim_grid_centre(g, (uint32_t)ci, (uint32_t)cj);
	for (int pass = 0; pass < 3; pass++) {
		double clear = pass == 0 ? SIM_WORLD_START_CLEAR_M : 0.0;
		uint8_t want = pass == 2 ? SIM_CELL_OUTSIDE : SIM_CELL_FREE;
		double best = INFINITY;
		struct vec2 bp = centre;
		for (int64_t k = 0; k <= kmax; k++) {
			/* ring k is at least (k - 1) cells from the centre: stop once past best */
			double ring = (double)(k - 1) * g->res_m;
			if (best < INFINITY && ring * ring > best)
				break;
			struct ring r;
			ring_sides(ci, cj, k, g->w, g->h, &r);
			for (int sd = 0; sd < r.n; sd++)
				for (int64_t j = r.j0[sd]; j <= r.j1[sd]; j++)
					for (int64_t i = r.i0[sd]; i <= r.i1[sd]; i++) {
						if (g->cell[(size_t)j * g->w + (size_t)i] != want)
							continue;
						struct vec2 p = sim_grid_centre(g, (uint32_t)i,
										(uint32_t)j);
						double d = vec2_dist2(p, centre);
						if (d >= best)
							continue;
						if (clear > 0.0 &&
						    sim_world_obstacle_dist(w, p, clear) < clear)
							continue;
						best = d;
						bp = p;
					}
		}
		if (best < INFINITY) {
			w->start = pose_make(bp.x, bp.y, 0.0);
			return NBV_OK;
		}
	}
	return NBV_EDEGEN;
}

/* ---- text parser --------------------------------------------------------------------- */

static int parse_num(const char *tok, double *v)
{
	char *end;
	errno = 0;
	double x = strtod(tok, &end);
	if (end == tok || *end != '\0' || errno == ERANGE || !isfinite(x))
		return -1;
	if (fabs(x) > SIM_WORLD_COORD_MAX_M)
		return -2;
	*v = x;
	return 0;
}

#define MAX_TOKENS (SIM_WORLD_LINE_MAX / 2u + 1u)

static int parse_text_line(char *line, unsigned lineno, const char *file, struct sim_world *w,
			   struct builder *b, bool *have_name, struct sim_diag *diag)
{
	static const char *const kw[] = {"name", "start", "wall", "poly"};
	char *tok[MAX_TOKENS];
	size_t nt = 0;
	char *hash = strchr(line, '#');
	if (hash)
		*hash = '\0';
	for (char *p = line; *p && nt < MAX_TOKENS;) {
		while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\f' || *p == '\v')
			*p++ = '\0';
		if (!*p)
			break;
		tok[nt++] = p;
		while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '\f' && *p != '\v')
			p++;
	}
	if (nt == 0)
		return NBV_OK;
	int which = -1;
	for (int k = 0; k < 4; k++)
		if (strcmp(tok[0], kw[k]) == 0)
			which = k;
	if (which < 0) {
		diag_set(diag, file, lineno, "unknown statement '%.32s'", tok[0]);
		return NBV_EPARSE;
	}
	size_t na = nt - 1;
	if (which == 0) {
		if (na != 1) {
			diag_set(diag, file, lineno, "name: expected 1 word, got %zu", na);
			return NBV_EPARSE;
		}
		if (*have_name) {
			diag_set(diag, file, lineno, "duplicate name");
			return NBV_EPARSE;
		}
		if (strlen(tok[1]) >= SIM_WORLD_NAME_MAX) {
			diag_set(diag, file, lineno, "name longer than %u characters",
				 SIM_WORLD_NAME_MAX - 1u);
			return NBV_EPARSE;
		}
		snprintf(w->name, sizeof(w->name), "%s", tok[1]);
		*have_name = true;
		return NBV_OK;
	}
	static const size_t want[] = {0, 3, 4, 0};
	if ((which == 1 || which == 2) && na != want[which]) {
		diag_set(diag, file, lineno, "%s: expected %zu numbers, got %zu", kw[which],
			 want[which], na);
		return NBV_EPARSE;
	}
	if (which == 3) {
		if (na % 2 != 0) {
			diag_set(diag, file, lineno, "poly: odd number of coordinates (%zu)", na);
			return NBV_EPARSE;
		}
		if (na < 6) {
			diag_set(diag, file, lineno, "poly: needs at least 3 vertices, got %zu",
				 na / 2);
			return NBV_EPARSE;
		}
	}
	double v[MAX_TOKENS];
	for (size_t k = 0; k < na; k++) {
		int e = parse_num(tok[k + 1], &v[k]);
		if (e == -1) {
			diag_set(diag, file, lineno, "%s: argument %zu '%.32s' is not a number",
				 kw[which], k + 1, tok[k + 1]);
			return NBV_EPARSE;
		}
		if (e == -2) {
			diag_set(diag, file, lineno, "%s: argument %zu out of range (|v| > %g m)",
				 kw[which], k + 1, SIM_WORLD_COORD_MAX_M);
			return NBV_EPARSE;
		}
	}
	if (which == 1) {
		if (w->has_start) {
			diag_set(diag, file, lineno, "duplicate start");
			return NBV_EPARSE;
		}
		w->has_start = true;
		w->start = pose_make(v[0], v[1], geom_angle_norm(geom_deg2rad(v[2])));
		return NBV_OK;
	}
	int rc;
	if (which == 2) {
		struct vec2 a = {v[0], v[1]}, c = {v[2], v[3]};
		if (a.x == c.x && a.y == c.y) {
			diag_set(diag, file, lineno, "wall: zero length");
			return NBV_EPARSE;
		}
		rc = add_seg(b, a, c);
	} else {
		size_t nv = na / 2;
		rc = grow((void **)&b->poly_start, &b->cap_poly, b->n_poly + 1,
			  sizeof(*b->poly_start));
		if (!rc)
			rc = grow((void **)&b->pv, &b->cap_pv, b->n_pv + nv, sizeof(*b->pv));
		if (!rc) {
			b->poly_start[b->n_poly++] = b->n_pv;
			for (size_t k = 0; k < nv; k++) {
				b->pv[b->n_pv + k].x = v[2 * k];
				b->pv[b->n_pv + k].y = v[2 * k + 1];
			}
			double area2 = 0.0;
			for (size_t k = 0; k < nv; k++) {
				struct vec2 p = b->pv[b->n_pv + k],
					    q = b->pv[b->n_pv + (k + 1) % nv];
				area2 += p.x * q.y - q.x * p.y;
			}
			if (area2 == 0.0) {
				diag_set(diag, file, lineno, "poly: zero area");
				return NBV_EPARSE;
			}
			for (size_t k = 0; k < nv && !rc; k++) {
				struct vec2 p = b->pv[b->n_pv + k],
					    q = b->pv[b->n_pv + (k + 1) % nv];
				if (p.x != q.x || p.y != q.y)
					rc = add_seg(b, p, q);
			}
			b->n_pv += nv;
		}
	}
	if (rc == NBV_EFULL)
		diag_set(diag, file, lineno, "more than %u segments", SIM_WORLD_MAX_SEGS);
	else if (rc)
		diag_set(diag, file, lineno, "out of memory");
	return rc;
}

/* Buckets, raster and start for a world whose segments are in place. */
static int finish_world(struct sim_world *w, const struct builder *b, const char *file,
			unsigned start_line, struct sim_diag *diag)
{
	seg_bbox(w);
	int rc = build_buckets(w);
	if (!rc && b)
		rc = rasterise_text(w, b);
	if (rc) {
		diag_set(diag, file, 0, rc == NBV_EFULL ? "world too complex" : "out of memory");
		return rc;
	}
	if (w->has_start) {
		struct vec2 p = {w->start.x, w->start.y};
		if (sim_world_cell_at(w, p) == SIM_CELL_SOLID) {
			diag_set(diag, file, start_line, "start (%g, %g) is inside an obstacle",
				 p.x, p.y);
			return NBV_EPARSE;
		}
	} else if (default_start(w) != NBV_OK) {
		diag_set(diag, file, 0, "no free cell for a start pose");
		return NBV_EPARSE;
	}
	return NBV_OK;
}

int sim_world_parse_text(const char *buf, size_t len, const char *file, struct sim_world **out,
			 struct sim_diag *diag)
{
	if (out)
		*out = NULL;
	if (!buf || !out) {
		diag_set(diag, file, 0, "no input");
		return NBV_EINVAL;
	}
	struct sim_world *w = calloc(1, sizeof(*w));
	char *line = malloc(SIM_WORLD_LINE_MAX + 1);
	struct builder b = {0};
	if (!w || !line) {
		free(w);
		free(line);
		diag_set(diag, file, 0, "out of memory");
		return NBV_EIO;
	}
	w->kind = SIM_WORLD_TEXT;
	snprintf(w->name, sizeof(w->name), "world");
	bool have_name = false;
	unsigned lineno = 0, start_line = 0;
	int rc = NBV_OK;
	size_t pos = 0;
	while (pos < len && rc == NBV_OK) {
		lineno++;
		size_t end = pos;
		while (end < len && buf[end] != '\n')
			end++;
		size_t n = end - pos;
		if (n > SIM_WORLD_LINE_MAX) {
			diag_set(diag, file, lineno, "line longer than %u bytes",
				 SIM_WORLD_LINE_MAX);
			rc = NBV_EPARSE;
			break;
		}
		if (memchr(buf + pos, '\0', n)) {
			diag_set(diag, file, lineno, "NUL byte in line");
			rc = NBV_EPARSE;
			break;
		}
		memcpy(line, buf + pos, n);
		line[n] = '\0';
		bool had_start = w->has_start;
		rc = parse_text_line(line, lineno, file, w, &b, &have_name, diag);
		if (!had_start && w->has_start)
			start_line = lineno;
		pos = end + 1;
	}
	free(line);
	if (rc == NBV_OK && b.n_seg == 0) {
		diag_set(diag, file, 0, "no wall or poly statement");
		rc = NBV_EPARSE;
	}
	if (rc == NBV_OK) {
		w->seg = b.seg;
		w->n_seg = b.n_seg;
		b.seg = NULL;
		rc = finish_world(w, &b, file, start_line, diag);
	}
	builder_free(&b);
	if (rc) {
		sim_world_free(w);
		return rc;
	}
	*out = w;
	return NBV_OK;
}

/* ---- map_server YAML + PGM ------------------------------------------------------------ */

struct map_meta {
	char image[256];
	double res_m;
	double origin[3];
	int negate;
	double occ_th, free_th;
	bool have_image, have_res, have_origin;
};

static int yaml_num(const char *s, double *v)
{
	char *end;
	errno = 0;
	double x = strtod(s, &end);
	if (end == s || errno == ERANGE || !isfinite(x))
		return -1;
	while (*end == ' ' || *end == '\t')
		end++;
	if (*end)
		return -1;
	*v = x;
	return 0;
}

/*
 * map_server's YAML, read with libyaml (any YAML 1.1 syntax: comments, quoted or plain
 * scalars, block or flow collections, a "---" document start). The grammar on top:
 *   file    := mapping of key: value
 *   image   := scalar (file name, relative to the YAML file)
 *   resolution, occupied_thresh, free_thresh := scalar number
 *   origin  := sequence of 3 scalar numbers [x, y, yaw]
 *   negate  := 0 | 1 | true | false;  mode := trinary | scale (raw: unsupported)
 * Other keys are skipped whatever their value (map_server tolerates extras). Lines in
 * messages are the key's line (libyaml marks count from 0).
 */
struct yrd {
	yaml_parser_t p;
	yaml_event_t ev;
	bool have_ev;
	const char *file;
	struct sim_diag *diag;
};

static int yrd_next(struct yrd *r)
{
	if (r->have_ev)
		yaml_event_delete(&r->ev);
	r->have_ev = false;
	if (!yaml_parser_parse(&r->p, &r->ev)) {
		/* a simple key without ':' is marked at the key, not where the scan gave up */
		const yaml_mark_t *mk = r->p.error == YAML_SCANNER_ERROR && r->p.context
						? &r->p.context_mark
						: &r->p.problem_mark;
		diag_set(r->diag, r->file, (unsigned)mk->line + 1, "YAML syntax: %s%s%s",
			 r->p.problem ? r->p.problem : "error", r->p.context ? " " : "",
			 r->p.context ? r->p.context : "");
		return NBV_EPARSE;
	}
	r->have_ev = true;
	return NBV_OK;
}

static unsigned yrd_line(const struct yrd *r)
{
	return (unsigned)r->ev.start_mark.line + 1;
}

static const char *yrd_text(const struct yrd *r)
{
	return (const char *)r->ev.data.scalar.value;
}

/* Skip the node whose first event is current (scalar, alias or a whole collection). */
static int yrd_skip(struct yrd *r)
{
	int depth = 0;
	for (unsigned guard = 0; guard < 1000000u; guard++) {
		yaml_event_type_t t = r->ev.type;
		if (t == YAML_SEQUENCE_START_EVENT || t == YAML_MAPPING_START_EVENT)
			depth++;
		else if (t == YAML_SEQUENCE_END_EVENT || t == YAML_MAPPING_END_EVENT)
			depth--;
		if (depth <= 0)
			return NBV_OK;
		int rc = yrd_next(r);
		if (rc)
			return rc;
	}
	diag_set(r->diag, r->file, yrd_line(r), "YAML nested too deeply");
	return NBV_EPARSE;
}

/* The value of key (current event: its first event) as a scalar's text, or NULL. */
static const char *yrd_scalar(struct yrd *r)
{
	return r->ev.type == YAML_SCALAR_EVENT ? yrd_text(r) : NULL;
}

static int yaml_origin(struct yrd *r, unsigned line, struct map_meta *m)
{
	if (r->ev.type != YAML_SEQUENCE_START_EVENT) {
		diag_set(r->diag, r->file, line, "origin: expected [x, y, yaw]");
		return NBV_EPARSE;
	}
	int k = 0, rc;
	for (;;) {
		if ((rc = yrd_next(r)) != NBV_OK)
			return rc;
		if (r->ev.type == YAML_SEQUENCE_END_EVENT)
			break;
		if (k >= 3) {
			diag_set(r->diag, r->file, line, "origin: expected 3 numbers");
			return NBV_EPARSE;
		}
		const char *t = yrd_scalar(r);
		if (!t || yaml_num(t, &m->origin[k]) ||
		    fabs(m->origin[k]) > SIM_WORLD_COORD_MAX_M) {
			diag_set(r->diag, r->file, line,
				 "origin: element %d is not a number in range", k + 1);
			return NBV_EPARSE;
		}
		k++;
	}
	if (k != 3) {
		diag_set(r->diag, r->file, line, "origin: expected 3 numbers");
		return NBV_EPARSE;
	}
	if (m->origin[2] != 0.0) {
		diag_set(r->diag, r->file, line, "origin: non-zero yaw is not supported");
		return NBV_EUNSUP;
	}
	m->have_origin = true;
	return NBV_OK;
}

/* One key's value (current event: the value's first event). */
static int yaml_value(struct yrd *r, const char *key, unsigned line, struct map_meta *m,
		      unsigned *seen)
{
	static const char *const keys[] = {"image",           "resolution",  "origin", "negate",
					   "occupied_thresh", "free_thresh", "mode"};
	unsigned ki = 0;
	while (ki < sizeof(keys) / sizeof(keys[0]) && strcmp(key, keys[ki]) != 0)
		ki++;
	if (ki == sizeof(keys) / sizeof(keys[0]))
		return yrd_skip(r); /* other keys are ignored */
	if (*seen & (1u << ki)) {
		diag_set(r->diag, r->file, line, "duplicate key '%s'", key);
		return NBV_EPARSE;
	}
	*seen |= 1u << ki;
	if (ki == 2)
		return yaml_origin(r, line, m);
	const char *v = yrd_scalar(r);
	switch (ki) {
	case 0:
		if (!v || !*v || strlen(v) >= sizeof(m->image)) {
			diag_set(r->diag, r->file, line, "image: empty or too long");
			return NBV_EPARSE;
		}
		snprintf(m->image, sizeof(m->image), "%s", v);
		m->have_image = true;
		return NBV_OK;
	case 1:
		if (!v || yaml_num(v, &m->res_m) || !(m->res_m > 0.0) || m->res_m > 100.0) {
			diag_set(r->diag, r->file, line,
				 "resolution: expected a number in (0, 100] m/px");
			return NBV_EPARSE;
		}
		m->have_res = true;
		return NBV_OK;
	case 3:
		if (v &&
		    (strcmp(v, "0") == 0 || strcmp(v, "false") == 0 || strcmp(v, "False") == 0)) {
			m->negate = 0;
		} else if (v && (strcmp(v, "1") == 0 || strcmp(v, "true") == 0 ||
				 strcmp(v, "True") == 0)) {
			m->negate = 1;
		} else {
			diag_set(r->diag, r->file, line, "negate: expected 0 or 1");
			return NBV_EPARSE;
		}
		return NBV_OK;
	case 4:
	case 5: {
		double *th = ki == 4 ? &m->occ_th : &m->free_th;
		if (!v || yaml_num(v, th) || *th < 0.0 || *th > 1.0) {
			diag_set(r->diag, r->file, line, "%s: expected a number in [0, 1]", key);
			return NBV_EPARSE;
		}
		return NBV_OK;
	}
	default: /* mode */
		if (v && strcmp(v, "raw") == 0) {
			diag_set(r->diag, r->file, line, "mode: raw is not supported");
			return NBV_EUNSUP;
		}
		if (!v || (strcmp(v, "trinary") != 0 && strcmp(v, "scale") != 0)) {
			diag_set(r->diag, r->file, line, "mode: expected trinary or scale");
			return NBV_EPARSE;
		}
		return NBV_OK;
	}
}

static int yaml_mapping(struct yrd *r, struct map_meta *m)
{
	int rc;
	do { /* stream start, document start, then the top node */
		if ((rc = yrd_next(r)) != NBV_OK)
			return rc;
	} while (r->ev.type == YAML_STREAM_START_EVENT || r->ev.type == YAML_DOCUMENT_START_EVENT);
	if (r->ev.type != YAML_MAPPING_START_EVENT) {
		diag_set(r->diag, r->file, r->ev.type == YAML_STREAM_END_EVENT ? 0 : yrd_line(r),
			 "expected 'key: value'");
		return NBV_EPARSE;
	}
	unsigned seen = 0;
	char key[64];
	for (unsigned guard = 0; guard < 100000u; guard++) {
		if ((rc = yrd_next(r)) != NBV_OK)
			return rc;
		if (r->ev.type == YAML_MAPPING_END_EVENT)
			return NBV_OK;
		unsigned line = yrd_line(r);
		if (r->ev.type != YAML_SCALAR_EVENT) {
			diag_set(r->diag, r->file, line, "expected 'key: value'");
			return NBV_EPARSE;
		}
		snprintf(key, sizeof key, "%s", yrd_text(r));
		if ((rc = yrd_next(r)) != NBV_OK ||
		    (rc = yaml_value(r, key, line, m, &seen)) != NBV_OK)
			return rc;
	}
	diag_set(r->diag, r->file, 0, "too many keys");
	return NBV_EPARSE;
}

static int parse_yaml(const char *buf, size_t len, const char *file, struct map_meta *m,
		      struct sim_diag *diag)
{
	memset(m, 0, sizeof(*m));
	m->occ_th = 0.65;
	m->free_th = 0.196;
	if (memchr(buf, '\0', len)) {
		const char *z = memchr(buf, '\0', len);
		unsigned line = 1;
		for (const char *q = buf; q < z; q++)
			line += *q == '\n';
		diag_set(diag, file, line, "NUL byte in line");
		return NBV_EPARSE;
	}
	struct yrd r;
	memset(&r, 0, sizeof r);
	r.file = file;
	r.diag = diag;
	if (!yaml_parser_initialize(&r.p)) {
		diag_set(diag, file, 0, "out of memory");
		return NBV_EIO;
	}
	yaml_parser_set_input_string(&r.p, (const unsigned char *)buf, len);
	int rc = yaml_mapping(&r, m);
	if (r.have_ev)
		yaml_event_delete(&r.ev);
	yaml_parser_delete(&r.p);
	if (rc)
		return rc;
	const char *missing = !m->have_image    ? "image"
			      : !m->have_res    ? "resolution"
			      : !m->have_origin ? "origin"
						: NULL;
	if (missing) {
		diag_set(diag, file, 0, "missing key '%s'", missing);
		return NBV_EPARSE;
	}
	if (m->free_th > m->occ_th) {
		diag_set(diag, file, 0, "free_thresh %g above occupied_thresh %g", m->free_th,
			 m->occ_th);
		return NBV_EPARSE;
	}
	return NBV_OK;
}

/* PGM header reader: whitespace and '#' comments between fields, tracking the line. */
struct pgm_rd {
	const uint8_t *p;
	size_t len, pos;
	unsigned line;
};

static void pgm_skip(struct pgm_rd *r)
{
	while (r->pos < r->len) {
		uint8_t c = r->p[r->pos];
		if (c == '#') {
			while (r->pos < r->len && r->p[r->pos] != '\n')
				r->pos++;
		} else if (c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' ||
			   c == '\v') {
			if (c == '\n')
				r->line++;
			r->pos++;
		} else {
			break;
		}
	}
}

static int pgm_uint(struct pgm_rd *r, uint32_t *v)
{
	pgm_skip(r);
	uint64_t x = 0;
	size_t start = r->pos;
	while (r->pos < r->len && r->p[r->pos] >= '0' && r->p[r->pos] <= '9' && x < 100000000u)
		x = x * 10u + (uint64_t)(r->p[r->pos++] - '0');
	if (r->pos == start || x >= 100000000u)
		return -1;
	if (r->pos < r->len && !isspace(r->p[r->pos]) && r->p[r->pos] != '#')
		return -1;
	*v = (uint32_t)x;
	return 0;
}

static int build_map(const struct map_meta *m, const uint8_t *pgm, size_t len, const char *file,
		     struct sim_world *w, struct sim_diag *diag)
{
	struct pgm_rd r = {pgm, len, 0, 1};
	if (len < 2 || pgm[0] != 'P' || (pgm[1] != '5' && pgm[1] != '2')) {
		diag_set(diag, file, 1, "not a PGM (expected P5 or P2)");
		return NBV_EPARSE;
	}
	bool ascii = pgm[1] == '2';
	r.pos = 2;
	uint32_t width, height, maxval;
	if (pgm_uint(&r, &width) || pgm_uint(&r, &height)) {
		diag_set(diag, file, r.line, "bad width or height");
		return NBV_EPARSE;
	}
	if (width == 0 || height == 0 || width > SIM_WORLD_PGM_MAX_SIDE ||
	    height > SIM_WORLD_PGM_MAX_SIDE) {
		diag_set(diag, file, r.line, "size %ux%u outside 1..%u", width, height,
			 SIM_WORLD_PGM_MAX_SIDE);
		return NBV_EPARSE;
	}
	if (pgm_uint(&r, &maxval) || maxval == 0 || maxval > 65535) {
		diag_set(diag, file, r.line, "bad maxval");
		return NBV_EPARSE;
	}
	if (maxval > 255) {
		diag_set(diag, file, r.line, "16-bit PGM (maxval %u) is not supported", maxval);
		return NBV_EUNSUP;
	}
	if (ascii && (len - r.pos) / 2 < (size_t)width * height - 1) {
		/* each ASCII pixel takes a digit and a separator: refuse before allocating */
		diag_set(diag, file, 0, "truncated pixel data: %zu bytes for %zu pixels",
			 len - r.pos, (size_t)width * height);
		return NBV_EPARSE;
	}
	if (!ascii) {
		if (r.pos >= len || !isspace(pgm[r.pos])) {
			diag_set(diag, file, r.line, "no whitespace after maxval");
			return NBV_EPARSE;
		}
		r.pos++;
		size_t need = (size_t)width * height;
		if (len - r.pos < need) {
			diag_set(diag, file, 0, "truncated pixel data: %zu of %zu bytes",
				 len - r.pos, need);
			return NBV_EPARSE;
		}
	}
	struct sim_grid *g = &w->grid;
	g->w = width;
	g->h = height;
	g->res_m = m->res_m;
	g->ox_m = m->origin[0];
	g->oy_m = m->origin[1];
	g->cell = malloc((size_t)width * height);
	if (!g->cell) {
		diag_set(diag, file, 0, "out of memory");
		return NBV_EIO;
	}
	for (uint32_t row = 0; row < height; row++) {
		for (uint32_t col = 0; col < width; col++) {
			uint32_t v;
			if (ascii) {
				if (pgm_uint(&r, &v) || v > maxval) {
					diag_set(diag, file, r.line, "bad pixel %u,%u", col, row);
					return NBV_EPARSE;
				}
			} else {
				v = pgm[r.pos++];
				if (v > maxval) {
					diag_set(diag, file, 0, "pixel %u,%u above maxval", col,
						 row);
					return NBV_EPARSE;
				}
			}
			double p = m->negate ? (double)v / maxval : (double)(maxval - v) / maxval;
			uint8_t c = p < m->free_th ? SIM_CELL_FREE : SIM_CELL_SOLID;
			g->cell[(size_t)(height - 1 - row) * width + col] = c;
		}
	}
	/*
	 * Obstacle boundary: every pixel edge between a free and a solid pixel (outside the
	 * image is solid), merged into maximal straight runs.
	 */
	struct builder b = {0};
	int rc = NBV_OK;
#define SOLID(i, j)                                                                                \
	((i) < 0 || (j) < 0 || (i) >= (int64_t)width || (j) >= (int64_t)height ||                  \
	 g->cell[(size_t)(j)*width + (size_t)(i)] != SIM_CELL_FREE)
	for (int64_t j = 0; j <= (int64_t)height && !rc; j++) {
		int64_t run = -1;
		for (int64_t i = 0; i <= (int64_t)width && !rc; i++) {
			bool e = i < (int64_t)width && SOLID(i, j - 1) != SOLID(i, j);
			if (e && run < 0)
				run = i;
			if (!e && run >= 0) {
				struct vec2 a = {g->ox_m + (double)run * g->res_m,
						 g->oy_m + (double)j * g->res_m};
				struct vec2 c = {g->ox_m + (double)i * g->res_m, a.y};
				rc = add_seg(&b, a, c);
				run = -1;
			}
		}
	}
	for (int64_t i = 0; i <= (int64_t)width && !rc; i++) {
		int64_t run = -1;
		for (int64_t j = 0; j <= (int64_t)height && !rc; j++) {
			bool e = j < (int64_t)height && SOLID(i - 1, j) != SOLID(i, j);
			if (e && run < 0)
				run = j;
			if (!e && run >= 0) {
				struct vec2 a = {g->ox_m + (double)i * g->res_m,
						 g->oy_m + (double)run * g->res_m};
				struct vec2 c = {a.x, g->oy_m + (double)j * g->res_m};
				rc = add_seg(&b, a, c);
				run = -1;
			}
		}
	}
#undef SOLID
	w->seg = b.seg;
	w->n_seg = b.n_seg;
	b.seg = NULL;
	builder_free(&b);
	if (rc) {
		diag_set(diag, file, 0,
			 rc == NBV_EFULL ? "more than %u boundary edges" : "out of memory",
			 SIM_WORLD_MAX_SEGS);
		return rc;
	}
	if (w->n_seg == 0) {
		diag_set(diag, file, 0, "no free pixel");
		return NBV_EPARSE;
	}
	/* chessboard distance of each pixel to a solid one (outside the image is solid) */
	w->cdist = malloc((size_t)width * height);
	if (!w->cdist) {
		diag_set(diag, file, 0, "out of memory");
		return NBV_EIO;
	}
	for (size_t k = 0; k < (size_t)width * height; k++)
		w->cdist[k] = g->cell[k] == SIM_CELL_FREE ? 255 : 0;
	chamfer(w->cdist, width, height, true);
	return finish_world(w, NULL, file, 0, diag);
}

static void name_from_path(char *name, size_t n, const char *path)
{
	const char *base = path ? strrchr(path, '/') : NULL;
	base = base ? base + 1 : (path ? path : "map");
	snprintf(name, n, "%s", base);
	char *dot = strrchr(name, '.');
	if (dot && dot != name)
		*dot = '\0';
}

int sim_world_parse_map(const char *yaml, size_t yaml_len, const char *yaml_file,
			const uint8_t *pgm, size_t pgm_len, const char *pgm_file,
			struct sim_world **out, struct sim_diag *diag)
{
	if (out)
		*out = NULL;
	if (!yaml || !pgm || !out) {
		diag_set(diag, yaml_file, 0, "no input");
		return NBV_EINVAL;
	}
	struct map_meta m;
	int rc = parse_yaml(yaml, yaml_len, yaml_file, &m, diag);
	if (rc)
		return rc;
	struct sim_world *w = calloc(1, sizeof(*w));
	if (!w) {
		diag_set(diag, yaml_file, 0, "out of memory");
		return NBV_EIO;
	}
	w->kind = SIM_WORLD_MAP;
	name_from_path(w->name, sizeof(w->name), yaml_file);
	rc = build_map(&m, pgm, pgm_len, pgm_file ? pgm_file : m.image, w, diag);
	if (rc) {
		sim_world_free(w);
		return rc;
	}
	*out = w;
	return NBV_OK;
}

/* Whole file into a new buffer (NUL-terminated for convenience). */
static int read_file(const char *path, char **buf, size_t *len, struct sim_diag *diag)
{
	FILE *f = fopen(path, "rb");
	if (!f) {
		diag_set(diag, path, 0, "cannot open: %s", strerror(errno));
		return NBV_ENOENT;
	}
	int rc = NBV_OK;
	char *b = NULL;
	long n = -1;
	if (fseek(f, 0, SEEK_END) == 0)
		n = ftell(f);
	if (n < 0 || n > FILE_MAX_BYTES || fseek(f, 0, SEEK_SET) != 0) {
		diag_set(diag, path, 0, n > FILE_MAX_BYTES ? "file too large" : "cannot read");
		rc = n > FILE_MAX_BYTES ? NBV_EFULL : NBV_ENOENT;
	} else if (!(b = malloc((size_t)n + 1))) {
		diag_set(diag, path, 0, "out of memory");
		rc = NBV_EIO;
	} else if (fread(b, 1, (size_t)n, f) != (size_t)n) {
		diag_set(diag, path, 0, "read error");
		rc = NBV_ENOENT;
	}
	fclose(f);
	if (rc) {
		free(b);
		return rc;
	}
	b[n] = '\0';
	*buf = b;
	*len = (size_t)n;
	return NBV_OK;
}

static bool ends_with(const char *s, const char *suf)
{
	size_t a = strlen(s), b = strlen(suf);
	return a >= b && strcmp(s + a - b, suf) == 0;
}

int sim_world_load(const char *path, struct sim_world **out, struct sim_diag *diag)
{
	if (out)
		*out = NULL;
	if (!path || !out) {
		diag_set(diag, path, 0, "no file name");
		return NBV_EINVAL;
	}
	char *buf;
	size_t len;
	int rc = read_file(path, &buf, &len, diag);
	if (rc)
		return rc;
	if (!ends_with(path, ".yaml") && !ends_with(path, ".yml")) {
		rc = sim_world_parse_text(buf, len, path, out, diag);
		free(buf);
		return rc;
	}
	struct map_meta m;
	rc = parse_yaml(buf, len, path, &m, diag);
	free(buf);
	if (rc)
		return rc;
	char img[512];
	const char *slash = strrchr(path, '/');
	if (m.image[0] == '/' || !slash)
		snprintf(img, sizeof(img), "%s", m.image);
	else
		snprintf(img, sizeof(img), "%.*s/%s", (int)(slash - path), path, m.image);
	char *pgm;
	size_t pgm_len;
	rc = read_file(img, &pgm, &pgm_len, diag);
	if (rc)
		return rc;
	struct sim_world *w = calloc(1, sizeof(*w));
	if (!w) {
		free(pgm);
		diag_set(diag, path, 0, "out of memory");
		return NBV_EIO;
	}
	w->kind = SIM_WORLD_MAP;
	name_from_path(w->name, sizeof(w->name), path);
	rc = build_map(&m, (const uint8_t *)pgm, pgm_len, img, w, diag);
	free(pgm);
	if (rc) {
		sim_world_free(w);
		return rc;
	}
	*out = w;
	return NBV_OK;
}

/* ---- queries ------------------------------------------------------------------------- */

/* fmin/fmax without the NaN rules (operands here are never NaN), so they inline */
static inline double dmin(double a, double b)
{
	return a < b ? a : b;
}

static inline double dmax(double a, double b)
{
	return a > b ? a : b;
}

/*
 * Ray o + t d against a segment: t if the ray crosses it at 0 <= t < best, else
 * INFINITY. The tests are done on the numerators (signs fixed by the denominator), so
 * the one division is paid only for a real, nearer hit.
 */
static inline double ray_hit(struct vec2 o, struct vec2 d, const struct sim_seg *s, double best)
{
	double ex = s->b.x - s->a.x, ey = s->b.y - s->a.y;
	double den = d.x * ey - d.y * ex;
	double wx = s->a.x - o.x, wy = s->a.y - o.y;
	double nt = wx * ey - wy * ex;   /* t * den */
	double nu = wx * d.y - wy * d.x; /* u * den */
	if (den < 0.0) {
		den = -den;
		nt = -nt;
		nu = -nu;
	} else if (!(den > 0.0)) {
		return INFINITY; /* parallel */
	}
	if (nt < 0.0 || nu < -SEG_EPS * den || nu > (1.0 + SEG_EPS) * den || !(nt < best * den))
		return INFINITY;
	return nt / den;
}

/*
 * Maps: the obstacle boundary is exactly the edges between free and solid pixels, so a
 * DDA walk over the pixels meets the same first crossing as the segments do. Free pixels
 * at chessboard distance c >= 3 from any solid one let the ray jump (c - 1) pixels at
 * once (every pixel within c - 1 is free). Returns false when the walk does not apply
 * (the ray starts outside the image or in a solid pixel).
 */
static bool grid_ray(const struct sim_world *w, struct vec2 o, struct vec2 d, double max_m,
		     double *hit)
{
	const struct sim_grid *g = &w->grid;
	uint32_t ui, uj;
	if (!sim_grid_cell_of(g, o, &ui, &uj) || g->cell[(size_t)uj * g->w + ui] != SIM_CELL_FREE)
		return false;
	double res = g->res_m, ires = 1.0 / res;
	int si = d.x > 0.0 ? 1 : -1, sj = d.y > 0.0 ? 1 : -1;
	double idx = d.x != 0.0 ? 1.0 / d.x : 0.0, idy = d.y != 0.0 ? 1.0 / d.y : 0.0;
	double tdx = d.x != 0.0 ? res * fabs(idx) : INFINITY;
	double tdy = d.y != 0.0 ? res * fabs(idy) : INFINITY;
	int64_t i = ui, j = uj;
	double tcur = 0.0, tmx = 0.0, tmy = 0.0;
	bool locate = true;
	uint64_t steps = (uint64_t)g->w + g->h + 2u;
	for (uint64_t it = 0; it < steps; it++) {
		if (locate) {
			double px = (o.x + tcur * d.x - g->ox_m) * ires;
			double py = (o.y + tcur * d.y - g->oy_m) * ires;
			i = (int64_t)px;
			j = (int64_t)py;
			i = i < 0 ? 0 : (i >= (int64_t)g->w ? (int64_t)g->w - 1 : i);
			j = j < 0 ? 0 : (j >= (int64_t)g->h ? (int64_t)g->h - 1 : j);
			tmx = d.x != 0.0 ? (g->ox_m + (double)(i + (si > 0)) * res - o.x) * idx
					 : INFINITY;
			tmy = d.y != 0.0 ? (g->oy_m + (double)(j + (sj > 0)) * res - o.y) * idy
					 : INFINITY;
			locate = false;
		}
		unsigned c = w->cdist[(size_t)j * g->w + (size_t)i];
		if (c == 0) {
			/* only reachable through rounding right after a jump: count it as the hit
			 */
			*hit = tcur;
			return true;
		}
		if (c >= 3) {
			/* a hair short of c - 1 pixels, so rounding cannot carry it into a solid
			 * one */
			tcur += ((double)(c - 1) - 1e-6) * res;
			if (tcur > max_m)
				break;
			locate = true;
			continue;
		}
		/* step to the next pixel; entering a solid one (or leaving the image) is the hit */
		double tenter;
		if (tmx < tmy) {
			tenter = tmx;
			tmx += tdx;
			i += si;
		} else {
			tenter = tmy;
			tmy += tdy;
			j += sj;
		}
		if (tenter > max_m)
			break;
		if (i < 0 || j < 0 || i >= (int64_t)g->w || j >= (int64_t)g->h ||
		    g->cell[(size_t)j * g->w + (size_t)i] != SIM_CELL_FREE) {
			*hit = tenter;
			return true;
		}
		tcur = tenter;
	}
	*hit = INFINITY;
	return true;
}

double sim_world_raycast(const struct sim_world *w, struct vec2 o, double angle_rad, double max_m)
{
	struct vec2 d = {cos(angle_rad), sin(angle_rad)};
	return sim_world_raycast_dir(w, o, d, max_m);
}

/*
 * Amanatides-Woo walk over the buckets with empty-space skipping: every point of an
 * empty bucket is at least its clearance from every segment, so the ray can jump that
 * far at once (sphere tracing on the bucket grid) and the walk restarts from there.
 */
double sim_world_raycast_dir(const struct sim_world *w, struct vec2 o, struct vec2 d, double max_m)
{
	if (!w || !w->bstart || !(max_m > 0.0))
		return INFINITY;
	double hit;
	if (w->cdist && grid_ray(w, o, d, max_m, &hit))
		return hit;
	double res = w->bres_m;
	double x0 = w->box_m, y0 = w->boy_m;
	double x1 = x0 + res * w->bw, y1 = y0 + res * w->bh;
	/* clip [0, max] to the bucket grid (slabs) */
	double t0 = 0.0, t1 = max_m;
	if (d.x != 0.0) {
		double a = (x0 - o.x) / d.x, b = (x1 - o.x) / d.x;
		t0 = dmax(t0, dmin(a, b));
		t1 = dmin(t1, dmax(a, b));
	} else if (o.x < x0 || o.x >= x1) {
		return INFINITY;
	}
	if (d.y != 0.0) {
		double a = (y0 - o.y) / d.y, b = (y1 - o.y) / d.y;
		t0 = dmax(t0, dmin(a, b));
		t1 = dmin(t1, dmax(a, b));
	} else if (o.y < y0 || o.y >= y1) {
		return INFINITY;
	}
	if (t0 > t1)
		return INFINITY;
	int si = d.x > 0.0 ? 1 : -1, sj = d.y > 0.0 ? 1 : -1;
	/* reciprocals once per ray: the walk below multiplies instead of dividing */
	double ires = 1.0 / res;
	double idx = d.x != 0.0 ? 1.0 / d.x : 0.0, idy = d.y != 0.0 ? 1.0 / d.y : 0.0;
	double tdx = d.x != 0.0 ? res / fabs(d.x) : INFINITY;
	double tdy = d.y != 0.0 ? res / fabs(d.y) : INFINITY;
	double tcur = t0, best = INFINITY;
	int64_t i = 0, j = 0;
	double tmx = INFINITY, tmy = INFINITY;
	bool locate = true;
	uint32_t steps = w->bw + w->bh + 2u;
	for (uint32_t it = 0; it < steps; it++) {
		if (locate) {
			double px = (o.x + tcur * d.x - x0) * ires,
			       py = (o.y + tcur * d.y - y0) * ires;
			/* px, py >= -rounding after the clip: truncation then clamping is floor */
			i = (int64_t)px;
			j = (int64_t)py;
			i = i < 0 ? 0 : (i >= (int64_t)w->bw ? (int64_t)w->bw - 1 : i);
			j = j < 0 ? 0 : (j >= (int64_t)w->bh ? (int64_t)w->bh - 1 : j);
			tmx = d.x != 0.0 ? (x0 + (double)(i + (si > 0)) * res - o.x) * idx
					 : INFINITY;
			tmy = d.y != 0.0 ? (y0 + (double)(j + (sj > 0)) * res - o.y) * idy
					 : INFINITY;
			locate = false;
		}
		size_t b = (size_t)j * w->bw + (size_t)i;
		double cl = w->bclear[b];
		if (cl > 1.5 * res) { /* shorter jumps cost more than the DDA steps they save */
			tcur += cl;
			if (tcur > t1)
				break;
			locate = true;
			continue;
		}
		for (uint32_t k = w->bstart[b]; k < w->bstart[b + 1]; k++) {
			double t = ray_hit(o, d, &w->seg[w->bseg[k]], best);
			if (t < best)
				best = t;
		}
		double texit = dmin(tmx, tmy);
		if (best <= texit || texit > t1)
			break;
		tcur = texit;
		if (tmx < tmy) {
			tmx += tdx;
			i += si;
			if (i < 0 || i >= (int64_t)w->bw)
				break;
		} else {
			tmy += tdy;
			j += sj;
			if (j < 0 || j >= (int64_t)w->bh)
				break;
		}
	}
	return best <= max_m ? best : INFINITY;
}

double sim_world_obstacle_dist(const struct sim_world *w, struct vec2 p, double max_m)
{
	if (!w || !w->bstart)
		return INFINITY;
	double res = w->bres_m;
	double fx = (p.x - w->box_m) / res, fy = (p.y - w->boy_m) / res;
	double best2 = INFINITY;
	if (!(fx >= 0.0 && fy >= 0.0 && fx < (double)w->bw && fy < (double)w->bh)) {
		for (size_t k = 0; k < w->n_seg; k++)
			best2 = fmin(best2, geom_seg_dist2(p, w->seg[k].a, w->seg[k].b));
	} else {
		int64_t ci = (int64_t)fx, cj = (int64_t)fy;
		int64_t kmax = ring_max(ci, cj, w->bw, w->bh);
		for (int64_t k = 0; k <= kmax; k++) {
			struct ring r;
			ring_sides(ci, cj, k, w->bw, w->bh, &r);
			for (int sd = 0; sd < r.n; sd++)
				for (int64_t j = r.j0[sd]; j <= r.j1[sd]; j++)
					for (int64_t i = r.i0[sd]; i <= r.i1[sd]; i++) {
						size_t b = (size_t)j * w->bw + (size_t)i;
						for (uint32_t e = w->bstart[b];
						     e < w->bstart[b + 1]; e++) {
							const struct sim_seg *sg =
								&w->seg[w->bseg[e]];
							best2 = fmin(best2, geom_seg_dist2(p, sg->a,
											   sg->b));
						}
					}
			double reach = (double)k * res; /* ring k+1 is at least this far */
			if (best2 <= reach * reach || reach > max_m)
				break;
		}
	}
	double d = sqrt(best2);
	return d <= max_m ? d : INFINITY;
}

bool sim_world_is_free(const struct sim_world *w, struct vec2 p, double clear_m)
{
	if (sim_world_cell_at(w, p) == SIM_CELL_SOLID)
		return false;
	if (clear_m <= 0.0)
		return true;
	return sim_world_obstacle_dist(w, p, clear_m) >= clear_m;
}
