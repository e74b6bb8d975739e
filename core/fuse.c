#include "core/fuse.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void fuse_params_default(struct fuse_params *p, double r_max_m, double sigma_m)
{
	if (!(r_max_m > 0.0))
		r_max_m = 8.0;
	if (!(sigma_m > 0.0))
		sigma_m = 0.01;
	p->d_fuse_m = r_max_m / 100.0;
	p->sigma_min_m = 0.002;
	p->sigma_m = sigma_m;
	p->max_passes = 8;
}

static bool params_ok(const struct fuse_params *p)
{
	return p && p->d_fuse_m > 0.0 && isfinite(p->d_fuse_m) && p->sigma_min_m > 0.0 &&
	       p->sigma_m > 0.0 && p->max_passes >= 1;
}

struct pmap_point fuse_combine(struct pmap_point a, struct pmap_point b, double sigma_min_m)
{
	/* a zero or invalid sigma would take all the weight: weigh it as sigma_min */
	double sa = a.sigma > sigma_min_m ? a.sigma : sigma_min_m;
	double sb = b.sigma > sigma_min_m ? b.sigma : sigma_min_m;
	double wa = 1.0 / (sa * sa), wb = 1.0 / (sb * sb), w = wa + wb;
	struct pmap_point r;
	r.x = (wa * a.x + wb * b.x) / w;
	r.y = (wa * a.y + wb * b.y) / w;
	r.sigma = sqrt(1.0 / w);
	if (r.sigma < sigma_min_m)
		r.sigma = sigma_min_m;
	r.hits = a.hits > UINT32_MAX - b.hits ? UINT32_MAX : a.hits + b.hits;
	return r;
}

/* Store the fusion of points keep and gone in keep and remove gone (gone > keep). */
static void merge(struct pmap *m, uint32_t keep, uint32_t gone, double sigma_min_m)
{
	struct pmap_point f = fuse_combine(m->pts[keep], m->pts[gone], sigma_min_m);
	pmap_move(m, keep, f.x, f.y);
	m->pts[keep].sigma = f.sigma;
	m->pts[keep].hits = f.hits;
	pmap_remove(m, gone);
}

/*
 * The mutual nearest partner of i nearer than d (or -1): j is i's nearest and nothing is
 * strictly nearer to j than i. Ties count as mutual, else three points at equal
 * distances (each one's nearest the next) would never merge.
 */
static int32_t mutual(const struct pmap *m, uint32_t i, double d)
{
	double dij2, djk2;
	int32_t j = pmap_nearest(m, m->pts[i].x, m->pts[i].y, d, i, &dij2);
	if (j < 0)
		return -1;
	int32_t k = pmap_nearest(m, m->pts[j].x, m->pts[j].y, d, (uint32_t)j, &djk2);
	return k == (int32_t)i || (k >= 0 && djk2 >= dij2) ? j : -1;
}

static void stats_zero(struct fuse_stats *st)
{
	memset(st, 0, sizeof(*st));
}

int fuse_map(struct pmap *m, const struct fuse_params *p, struct fuse_stats *st)
{
	struct fuse_stats local;
	if (!st)
		st = &local;
	stats_zero(st);
	if (!m || !params_ok(p))
		return NBV_EINVAL;
	uint32_t total = 0;
	for (unsigned pass = 0; pass < p->max_passes; pass++) {
		uint32_t merges = 0, n0 = m->n;
		st->passes++;
		/* Each step either advances i or merges (removing a point): 2 n0 bounds it. */
		uint32_t i = 0;
		for (uint32_t guard = 0; i < m->n && guard <= 2u * n0; guard++) {
			int32_t j = mutual(m, i, p->d_fuse_m);
			if (j < 0) {
				i++;
				continue;
			}
			uint32_t keep = i < (uint32_t)j ? i : (uint32_t)j;
			uint32_t gone = i < (uint32_t)j ? (uint32_t)j : i;
			merge(m, keep, gone, p->sigma_min_m);
			merges++;
			/* i itself was removed: the last point now sits at i, look at it next */
			if (gone != i)
				i++;
		}
		total += merges;
		if (merges == 0)
			break;
	}
	st->merged = total;
	return (int)total;
}

static uint32_t list_pass(struct pmap *m, uint32_t *idx, size_t n, const struct fuse_params *p)
{
	uint32_t merges = 0;
	for (size_t e = 0; e < n; e++) {
		uint32_t i = idx[e];
		if (i >= m->n)
			continue;
		int32_t j = mutual(m, i, p->d_fuse_m);
		if (j < 0)
			continue;
		uint32_t keep = i < (uint32_t)j ? i : (uint32_t)j;
		uint32_t gone = i < (uint32_t)j ? (uint32_t)j : i;
		uint32_t last = m->n - 1u;
		merge(m, keep, gone, p->sigma_min_m);
		merges++;
		/* renumber as pmap_remove did: gone -> keep (merged into), last -> gone */
		for (size_t f = 0; f < n; f++) {
			if (idx[f] == gone)
				idx[f] = keep;
			else if (idx[f] == last)
				idx[f] = gone;
		}
	}
	return merges;
}

int fuse_list(struct pmap *m, uint32_t *idx, size_t n, const struct fuse_params *p,
	      struct fuse_stats *st)
{
	struct fuse_stats local;
	if (!st)
		st = &local;
	stats_zero(st);
	if (!m || (!idx && n > 0) || !params_ok(p))
		return NBV_EINVAL;
	uint32_t total = 0;
	for (unsigned pass = 0; pass < p->max_passes; pass++) {
		st->passes++;
		uint32_t merges = list_pass(m, idx, n, p);
		total += merges;
		if (merges == 0)
			break;
	}
	st->merged = total;
	return (int)total;
}

int fuse_insert(struct pmap *m, const struct vec2 *pts, const double *sigma, size_t n,
		const struct fuse_params *p, struct fuse_workspace *ws, struct fuse_stats *st)
{
	struct fuse_stats local;
	if (!st)
		st = &local;
	stats_zero(st);
	if (!m || !ws || (!pts && n > 0) || !params_ok(p))
		return NBV_EINVAL;
	/* validate everything first: a bad argument leaves the map untouched */
	for (size_t i = 0; i < n; i++) {
		if (!isfinite(pts[i].x) || !isfinite(pts[i].y))
			return NBV_EINVAL;
		if (sigma && !(sigma[i] > 0.0 && isfinite(sigma[i])))
			return NBV_EINVAL;
	}
	for (size_t b0 = 0; b0 < n; b0 += FUSE_MAX_BATCH) {
		size_t b1 = n - b0 > FUSE_MAX_BATCH ? b0 + FUSE_MAX_BATCH : n;
		size_t nt = 0;
		for (size_t i = b0; i < b1; i++) {
			struct pmap_point q = {pts[i].x, pts[i].y, sigma ? sigma[i] : p->sigma_m,
					       1u};
			int32_t j = pmap_nearest(m, q.x, q.y, p->d_fuse_m, PMAP_NIL, NULL);
			if (j >= 0) {
				struct pmap_point f = fuse_combine(m->pts[j], q, p->sigma_min_m);
				pmap_move(m, (uint32_t)j, f.x, f.y);
				m->pts[j].sigma = f.sigma;
				m->pts[j].hits = f.hits;
				ws->idx[nt++] = (uint32_t)j;
				st->fused++;
				continue;
			}
			int32_t k = pmap_add(m, q.x, q.y, q.sigma);
			if (k < 0) {
				st->full++;
				continue;
			}
			ws->idx[nt++] = (uint32_t)k;
			st->added++;
		}
		struct fuse_stats ls;
		fuse_list(m, ws->idx, nt, p, &ls);
		st->merged += ls.merged;
		st->passes += ls.passes;
	}
	return st->full ? NBV_EFULL : NBV_OK;
}
