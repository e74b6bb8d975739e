/*
 * The point map: a fixed-capacity set of 2-D points (x, y, sigma, hit count) with a
 * spatial index for nearest-neighbour and radius queries. It is the global map M_k,
 * the partial map m_k and ICP's reference set alike.
 *
 * Index: a uniform grid of square cells (cell_m), hashed into PMAP_BUCKETS buckets;
 * each bucket is a doubly linked list threaded through per-point next/prev arrays, so
 * add, move and remove are O(1) and the index is always exact. Each point records its
 * cell, so two cells sharing a bucket never mix in a query.
 *
 * Indices are dense: pmap_remove() moves the last point into the freed slot (its
 * index changes from n-1 to the removed index). All memory is inside the struct
 * (about 48 bytes a point): place it statically or in caller-owned storage.
 */
#ifndef NBV_PMAP_H
#define NBV_PMAP_H

#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"

#ifndef PMAP_CAPACITY
#define PMAP_CAPACITY 65536u /* points; default global map capacity (issue 2: >= 65536) */
#endif
#ifndef PMAP_BUCKET_BITS
#define PMAP_BUCKET_BITS 17u /* 2^17 buckets: >= 2 per point at full capacity */
#endif
#define PMAP_BUCKETS        (1u << PMAP_BUCKET_BITS)
#define PMAP_NIL            UINT32_MAX
#define PMAP_DEFAULT_CELL_M 0.25 /* tuning: ~ICP pair distance, r_max/32 */
#define PMAP_MAX_RING       512u /* bound on grid rings a nearest query visits */

struct pmap_point {
	double x, y;   /* m, world frame of the map */
	double sigma;  /* m, standard deviation of the point's position */
	uint32_t hits; /* how many measurements were fused into it */
};

struct pmap {
	uint32_t n;      /* points in use: pts[0..n) */
	uint32_t cap;    /* usable capacity, <= PMAP_CAPACITY (tests may lower it) */
	double cell_m;   /* grid cell size */
	double inv_cell; /* 1 / cell_m */
	struct pmap_point pts[PMAP_CAPACITY];
	int32_t cx[PMAP_CAPACITY], cy[PMAP_CAPACITY]; /* grid cell of each point */
	uint32_t next[PMAP_CAPACITY], prev[PMAP_CAPACITY];
	uint32_t head[PMAP_BUCKETS];
};

/* Empty map with grid cell size cell_m (<= 0 selects PMAP_DEFAULT_CELL_M). */
void pmap_init(struct pmap *m, double cell_m);
/* Remove every point; keeps cell size and capacity. */
void pmap_clear(struct pmap *m);
/* Lower the usable capacity (for tests of the full case). NBV_EINVAL if cap < n. */
int pmap_set_capacity(struct pmap *m, uint32_t cap);

/* Add a point with one hit. Returns its index (>= 0) or NBV_EFULL (map unchanged). */
int32_t pmap_add(struct pmap *m, double x, double y, double sigma);
/* Move point idx to (x, y), keeping the index exact. NBV_OK or NBV_EINVAL. */
int pmap_move(struct pmap *m, uint32_t idx, double x, double y);
/* Remove point idx; the last point takes its index. NBV_OK or NBV_EINVAL. */
int pmap_remove(struct pmap *m, uint32_t idx);
/* Apply pose t to every point (re-indexes). */
void pmap_transform(struct pmap *m, struct pose2 t);

/*
 * Nearest point to (x, y) within max_dist_m, skipping index `exclude` (PMAP_NIL for
 * none). Returns its index, or -1 if there is none; *dist2 (if not NULL) gets the
 * squared distance.
 */
int32_t pmap_nearest(const struct pmap *m, double x, double y, double max_dist_m, uint32_t exclude,
		     double *dist2);

/* Called for each point within the radius; return non-zero to stop the walk. */
typedef int (*pmap_visit_fn)(void *ctx, uint32_t idx, const struct pmap_point *p);

/* Visit every point within r_m of (x, y). Returns the number visited. */
size_t pmap_visit_radius(const struct pmap *m, double x, double y, double r_m, pmap_visit_fn fn,
			 void *ctx);
/*
 * Indices of the points within r_m of (x, y): writes at most cap of them to out and
 * returns how many there are in all (a return > cap means out was truncated).
 */
size_t pmap_radius(const struct pmap *m, double x, double y, double r_m, uint32_t *out, size_t cap);
/* Number of points within r_m of (x, y). */
size_t pmap_count_radius(const struct pmap *m, double x, double y, double r_m);

#endif
