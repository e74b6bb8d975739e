#include "core/pmap.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

static int32_t cell_of(const struct pmap *m, double v)
{
	double c = floor(v * m->inv_cell);
	if (c > 1e9)
		c = 1e9;
	else if (c < -1e9)
		c = -1e9;
	return (int32_t)c;
}

static uint32_t bucket_of(int32_t cx, int32_t cy)
{
	uint32_t h = (uint32_t)cx * 73856093u ^ (uint32_t)cy * 19349663u;
	h ^= h >> 15;
	return h & (PMAP_BUCKETS - 1u);
}

static void link_point(struct pmap *m, uint32_t i)
{
	uint32_t b = bucket_of(m->cx[i], m->cy[i]);
	m->prev[i] = PMAP_NIL;
	m->next[i] = m->head[b];
	if (m->head[b] != PMAP_NIL)
		m->prev[m->head[b]] = i;
	m->head[b] = i;
}

static void unlink_point(struct pmap *m, uint32_t i)
{
	if (m->prev[i] != PMAP_NIL)
		m->next[m->prev[i]] = m->next[i];
	else
		m->head[bucket_of(m->cx[i], m->cy[i])] = m->next[i];
	if (m->next[i] != PMAP_NIL)
		m->prev[m->next[i]] = m->prev[i];
}

void pmap_init(struct pmap *m, double cell_m)
{
	m->cell_m = cell_m > 0.0 ? cell_m : PMAP_DEFAULT_CELL_M;
	m->inv_cell = 1.0 / m->cell_m;
	m->cap = PMAP_CAPACITY;
	m->n = 0;
	memset(m->head, 0xff, sizeof(m->head));
}

void pmap_clear(struct pmap *m)
{
	m->n = 0;
	memset(m->head, 0xff, sizeof(m->head));
}

int pmap_set_capacity(struct pmap *m, uint32_t cap)
{
	if (cap > PMAP_CAPACITY || cap < m->n)
		return NBV_EINVAL;
	m->cap = cap;
	return NBV_OK;
}

int32_t pmap_add(struct pmap *m, double x, double y, double sigma)
{
	if (m->n >= m->cap)
		return NBV_EFULL;
	uint32_t i = m->n++;
	m->pts[i].x = x;
	m->pts[i].y = y;
	m->pts[i].sigma = sigma;
	m->pts[i].hits = 1;
	m->cx[i] = cell_of(m, x);
	m->cy[i] = cell_of(m, y);
	link_point(m, i);
	return (int32_t)i;
}

int pmap_move(struct pmap *m, uint32_t idx, double x, double y)
{
	if (idx >= m->n)
		return NBV_EINVAL;
	int32_t cx = cell_of(m, x), cy = cell_of(m, y);
	m->pts[idx].x = x;
	m->pts[idx].y = y;
	if (cx != m->cx[idx] || cy != m->cy[idx]) {
		unlink_point(m, idx);
		m->cx[idx] = cx;
		m->cy[idx] = cy;
		link_point(m, idx);
	}
	return NBV_OK;
}

int pmap_remove(struct pmap *m, uint32_t idx)
{
	if (idx >= m->n)
		return NBV_EINVAL;
	uint32_t last = m->n - 1u;
	unlink_point(m, idx);
	if (idx != last) {
		unlink_point(m, last);
		m->pts[idx] = m->pts[last];
		m->cx[idx] = m->cx[last];
		m->cy[idx] = m->cy[last];
		link_point(m, idx);
	}
	m->n = last;
	return NBV_OK;
}

void pmap_transform(struct pmap *m, struct pose2 t)
{
	memset(m->head, 0xff, sizeof(m->head));
	for (uint32_t i = 0; i < m->n; i++) {
		struct vec2 p = {m->pts[i].x, m->pts[i].y};
		p = pose_apply(t, p);
		m->pts[i].x = p.x;
		m->pts[i].y = p.y;
		m->cx[i] = cell_of(m, p.x);
		m->cy[i] = cell_of(m, p.y);
		link_point(m, i);
	}
}

/* Best candidate in one cell's bucket. */
static void scan_cell(const struct pmap *m, int32_t cx, int32_t cy, double x, double y,
		      uint32_t exclude, double *best_d2, int32_t *best)
{
	for (uint32_t i = m->head[bucket_of(cx, cy)], guard = 0; i != PMAP_NIL && guard < m->n;
	     i = m->next[i], guard++) {
		if (m->cx[i] != cx || m->cy[i] != cy || i == exclude)
			continue;
		double dx = m->pts[i].x - x, dy = m->pts[i].y - y;
		double d2 = dx * dx + dy * dy;
		if (d2 < *best_d2) {
			*best_d2 = d2;
			*best = (int32_t)i;
		}
	}
}

int32_t pmap_nearest(const struct pmap *m, double x, double y, double max_dist_m, uint32_t exclude,
		     double *dist2)
{
	if (m->n == 0 || !(max_dist_m >= 0.0))
		return -1;
	int32_t qx = cell_of(m, x), qy = cell_of(m, y);
	double best_d2 = max_dist_m * max_dist_m;
	int32_t best = -1;
	double rings = ceil(max_dist_m * m->inv_cell) + 1.0;
	uint32_t max_ring = rings > (double)PMAP_MAX_RING ? PMAP_MAX_RING : (uint32_t)rings;
	for (uint32_t r = 0; r <= max_ring; r++) {
		/* Cells of ring r are at least (r - 1) cells away from the query point. */
		if (r >= 1) {
			double dmin = (double)(r - 1) * m->cell_m;
			if (dmin * dmin > best_d2)
				break;
		}
		int32_t ri = (int32_t)r;
		if (r == 0) {
			scan_cell(m, qx, qy, x, y, exclude, &best_d2, &best);
			continue;
		}
		for (int32_t d = -ri; d <= ri; d++) {
			scan_cell(m, qx + d, qy - ri, x, y, exclude, &best_d2, &best);
			scan_cell(m, qx + d, qy + ri, x, y, exclude, &best_d2, &best);
		}
		for (int32_t d = -ri + 1; d <= ri - 1; d++) {
			scan_cell(m, qx - ri, qy + d, x, y, exclude, &best_d2, &best);
			scan_cell(m, qx + ri, qy + d, x, y, exclude, &best_d2, &best);
		}
	}
	if (best >= 0 && dist2)
		*dist2 = best_d2;
	return best;
}

size_t pmap_visit_radius(const struct pmap *m, double x, double y, double r_m, pmap_visit_fn fn,
			 void *ctx)
{
	if (m->n == 0 || !(r_m >= 0.0))
		return 0;
	double r2 = r_m * r_m;
	int32_t x0 = cell_of(m, x - r_m), x1 = cell_of(m, x + r_m);
	int32_t y0 = cell_of(m, y - r_m), y1 = cell_of(m, y + r_m);
	size_t count = 0;
	double cells = ((double)x1 - x0 + 1.0) * ((double)y1 - y0 + 1.0);
	if (cells > (double)m->n) {
		/* A disc wider than the map holds: a linear pass is cheaper and bounded. */
		for (uint32_t i = 0; i < m->n; i++) {
			double dx = m->pts[i].x - x, dy = m->pts[i].y - y;
			if (dx * dx + dy * dy > r2)
				continue;
			count++;
			if (fn && fn(ctx, i, &m->pts[i]))
				return count;
		}
		return count;
	}
	for (int32_t cy = y0; cy <= y1; cy++) {
		for (int32_t cx = x0; cx <= x1; cx++) {
			for (uint32_t i = m->head[bucket_of(cx, cy)], guard = 0;
			     i != PMAP_NIL && guard < m->n; i = m->next[i], guard++) {
				if (m->cx[i] != cx || m->cy[i] != cy)
					continue;
				double dx = m->pts[i].x - x, dy = m->pts[i].y - y;
				if (dx * dx + dy * dy > r2)
					continue;
				count++;
				if (fn && fn(ctx, i, &m->pts[i]))
					return count;
			}
		}
	}
	return count;
}

struct collect_ctx {
	uint32_t *out;
	size_t cap, n;
};

static int collect(void *ctx, uint32_t idx, const struct pmap_point *p)
{
	struct collect_ctx *c = ctx;
	(void)p;
	if (c->n < c->cap)
		c->out[c->n] = idx;
	c->n++;
	return 0;
}

size_t pmap_radius(const struct pmap *m, double x, double y, double r_m, uint32_t *out, size_t cap)
{
	struct collect_ctx c = {out, cap, 0};
	pmap_visit_radius(m, x, y, r_m, collect, &c);
	return c.n;
}

size_t pmap_count_radius(const struct pmap *m, double x, double y, double r_m)
{
	return pmap_visit_radius(m, x, y, r_m, NULL, NULL);
}
