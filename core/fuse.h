/*
 * Fusion of redundant points (SPEC 2.4, 2.5): points of the same object seen several
 * times are merged so that the map holds one point per surface patch, with a sigma that
 * shrinks as measurements accumulate.
 *
 * Two points a, b merge into their inverse-variance weighted mean (equal sigmas give the
 * midpoint) with 1/sigma^2 = 1/sigma_a^2 + 1/sigma_b^2, floored at sigma_min so that
 * repeated fusion cannot drive it to zero; their hit counts add.
 *
 * Clustering (fuse_map, fuse_list): repeatedly find pairs of points that are mutual
 * nearest neighbours nearer than d_fuse and merge them, for at most max_passes passes
 * or until a pass merges nothing.
 *
 * Cost: fuse_map() is a pass over the whole map (one nearest query per point); use it
 * for the partial map m_k (a few thousand points). The global update uses fuse_insert(),
 * whose cost is one nearest query per new point plus a clustering pass restricted to
 * the points it touched, independent of the map size: a mission step at 50 000 map
 * points does no full-map pass.
 */
#ifndef NBV_FUSE_H
#define NBV_FUSE_H

#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"

/*
 * Touched indices fuse_insert() tracks per batch: a partial map of four unfused
 * 401-beam scans is 1604 points; 8192 matches ICP_MAX_POINTS. Larger inputs are
 * processed in batches of this size.
 */
#define FUSE_MAX_BATCH 8192u

struct fuse_params {
	double d_fuse_m;     /* merge distance (default r_max/100) */
	double sigma_min_m;  /* floor of a fused sigma (default 0.002 m) */
	double sigma_m;      /* sigma of a new point when fuse_insert() gets no sigma array */
	unsigned max_passes; /* bound on clustering passes (default 8) */
};

/* Counters of one call (zeroed by the call). */
struct fuse_stats {
	uint32_t merged; /* pairs merged by clustering */
	uint32_t fused;  /* new points fused into an existing map point (fuse_insert) */
	uint32_t added;  /* new points added as new map points (fuse_insert) */
	uint32_t full;   /* new points dropped because the map was full (fuse_insert) */
	unsigned passes; /* clustering passes run */
};

/* Caller-owned scratch of fuse_insert() (32 KB). */
struct fuse_workspace {
	uint32_t idx[FUSE_MAX_BATCH]; /* map indices touched by the current batch */
};

/* Defaults for range cap r_max_m (> 0, else 8 m) and sensor sigma_m (> 0, else 0.01). */
void fuse_params_default(struct fuse_params *p, double r_max_m, double sigma_m);

/*
 * The fusion of two point estimates: weighted mean position, combined sigma (floored at
 * sigma_min_m), hits summed (saturating).
 */
struct pmap_point fuse_combine(struct pmap_point a, struct pmap_point b, double sigma_min_m);

/*
 * Mutual-nearest clustering over the whole map, in place. Returns the number of merges
 * (>= 0; each removes one point) or NBV_EINVAL. Indices of the map change (pmap_remove).
 */
int fuse_map(struct pmap *m, const struct fuse_params *p, struct fuse_stats *st);

/*
 * Mutual-nearest clustering restricted to the points idx[0..n) (their partners may be
 * any map point). idx is updated in place as points are removed and renumbered: an
 * entry whose point was merged away then names the point it merged into. Each merge
 * rewrites the list (O(n)), which is cheap because after fuse_insert() merges in the
 * list are rare. Returns the merges or NBV_EINVAL.
 */
int fuse_list(struct pmap *m, uint32_t *idx, size_t n, const struct fuse_params *p,
	      struct fuse_stats *st);

/*
 * Fuse n new points (map frame) into the map: a point with a map point nearer than
 * d_fuse is fused with the nearest one, the others are added; then the touched points
 * are clustered (fuse_list). sigma[i] is the sigma of point i (NULL: all p->sigma_m).
 * Returns NBV_OK; NBV_EFULL if some points found no room (counted in st->full, the map
 * is never written past its capacity; the other points are still processed);
 * NBV_EINVAL on bad arguments.
 */
int fuse_insert(struct pmap *m, const struct vec2 *pts, const double *sigma, size_t n,
		const struct fuse_params *p, struct fuse_workspace *ws, struct fuse_stats *st);

#endif
