/*
 * The free-space raster (SPEC 2.6). The point map says where the walls are; it cannot
 * say where the space is known to be empty. Every beam does: the cells it crosses are
 * free, the cell of its echo is occupied. The raster keeps that knowledge in a fixed
 * square grid of two-bit cells (unknown / free / occupied) for candidate validity, path
 * checks, frontiers (free next to unknown), visibility of unexplored area and the
 * coverage estimate.
 *
 * Geometry: RASTER_DIM x RASTER_DIM cells of cell_m metres; raster_init() places the
 * origin so that the given centre (the start pose) falls in the middle cell, so the map
 * can grow RASTER_DIM / 2 cells (102.4 m at the default 0.1 m) in every direction: a
 * floor of up to 102.4 m a side fits from any start inside it (issue 18). The extent is
 * fixed (no growing, no scrolling: the memory is set at compile time).
 *
 * At the extent (a capacity, never silent): cells outside read as unknown and are never
 * written; every write that falls outside (raster_set(), a traced beam's cells beyond
 * the edge) is counted in n_dropped, which the mission reports (summary.json, stderr).
 * Nothing beyond the extent can be learnt, so a free cell on the edge is no frontier and
 * raster_view() rays stop at the edge: exploration ends inside the extent instead of
 * chasing space it cannot map.
 *
 * Update rule (documented choices):
 * - A beam with an echo marks every cell it crosses free and its end cell occupied.
 * - Occupied is sticky: a later beam crossing an occupied cell does not clear it. A
 *   grazing beam at a shallow angle crosses the cells of the wall it runs along; if it
 *   cleared them the raster would grow holes in the walls, and holes become frontiers
 *   and paths. The price is that a cell wrongly marked occupied (a badly localised
 *   scan) stays occupied; the point map, not the raster, is the collision model, so
 *   that only hides a little free area.
 * - A beam without echo (no echo, or an echo beyond the mission's r_max) marks the
 *   cells free up to a caller-chosen distance (raster_add_scan's noecho_m): r_max in
 *   the simulator and in rooms with reflective walls (nothing there within r_max is
 *   certain), 0 on real hardware facing dark or glass surfaces that swallow the beam.
 *   Dazzle, overflow and error beams tell nothing and are skipped.
 *
 * Memory: RASTER_DIM^2 / 4 bytes (1 MiB at 2048 x 2048), inside the struct.
 */
#ifndef NBV_RASTER_H
#define NBV_RASTER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/scan.h"

#ifndef RASTER_DIM_BITS
#define RASTER_DIM_BITS 11u /* 2048 cells a side: 204.8 m at 0.1 m, +-102 m around the start */
#endif
#define RASTER_DIM            (1u << RASTER_DIM_BITS)
#define RASTER_CELLS          (RASTER_DIM * RASTER_DIM)
#define RASTER_BYTES          (RASTER_CELLS / 4u) /* two bits a cell */
#define RASTER_DEFAULT_CELL_M 0.1                 /* SPEC 2.6 default */
/* Bound on the cells one traced segment visits: a diagonal across the whole raster. */
#define RASTER_MAX_TRACE (2u * RASTER_DIM + 2u)

enum raster_cell {
	RASTER_UNKNOWN = 0,
	RASTER_FREE = 1,
	RASTER_OCCUPIED = 2,
};

struct raster {
	double cell_m;             /* cell side (m) */
	double inv_cell;           /* 1 / cell_m */
	double origin_x, origin_y; /* world position of the lower-left corner of cell (0,0) (m) */
	uint32_t n_free, n_occ;    /* cells in each known state */
	uint32_t n_dropped;        /* writes that fell outside the extent (saturates) */
	int32_t bb_x0, bb_y0;      /* bounding box of known cells (inclusive); */
	int32_t bb_x1, bb_y1;      /* empty while bb_x0 > bb_x1 */
	uint8_t bits[RASTER_BYTES];
};

/*
 * All cells unknown; cell side cell_m (<= 0 selects RASTER_DEFAULT_CELL_M); the world
 * point (centre_x, centre_y) lies in cell (RASTER_DIM/2, RASTER_DIM/2).
 */
void raster_init(struct raster *r, double cell_m, double centre_x, double centre_y);

/* Cell of a world point; returns true when it lies inside the raster. */
bool raster_cell_of(const struct raster *r, double x, double y, int32_t *cx, int32_t *cy);
/* World position of the centre of cell (cx, cy). */
struct vec2 raster_cell_centre(const struct raster *r, int32_t cx, int32_t cy);
/* State of a cell; cells outside the raster are RASTER_UNKNOWN. */
enum raster_cell raster_get(const struct raster *r, int32_t cx, int32_t cy);
/* State of the cell holding world point (x, y). */
enum raster_cell raster_at(const struct raster *r, double x, double y);
/* Set one cell, keeping the counts and the bounding box (outside: counted in n_dropped). */
void raster_set(struct raster *r, int32_t cx, int32_t cy, enum raster_cell v);

/*
 * Visit the cells the segment a -> b crosses, in order from a's cell to b's cell
 * (Amanatides-Woo traversal: every cell the segment touches, no gaps at diagonals).
 * fn returns non-zero to stop. Cells outside the raster are visited too (the caller
 * sees raster_get() == RASTER_UNKNOWN). Returns the number of cells visited, at most
 * RASTER_MAX_TRACE.
 */
typedef int (*raster_cell_fn)(void *ctx, int32_t cx, int32_t cy);
size_t raster_walk(const struct raster *r, struct vec2 a, struct vec2 b, raster_cell_fn fn,
		   void *ctx);

/*
 * Trace one beam from the sensor at `from` to `to`: the cells before to's cell become
 * free unless occupied; to's cell becomes occupied when hit is true, free otherwise.
 * Returns the number of cells whose state changed.
 */
size_t raster_trace(struct raster *r, struct vec2 from, struct vec2 to, bool hit);

/*
 * Trace every beam of a scan taken from sensor pose `sensor` (world frame). Valid
 * beams are traced with their echo; NO_ECHO and OUT_OF_RANGE beams are traced free up
 * to noecho_m (0: not at all); other invalid beams are skipped. Returns the number of
 * cells changed.
 */
size_t raster_add_scan(struct raster *r, const struct scan *s, struct pose2 sensor,
		       double noecho_m);

/* True when cell (cx, cy) is free and one of its four neighbours inside is unknown. */
bool raster_is_frontier(const struct raster *r, int32_t cx, int32_t cy);

/*
 * The frontier cells, in row order over the known bounding box: writes at most cap
 * (cx, cy) pairs to out_cx / out_cy (either may be NULL with cap 0) and returns how
 * many frontier cells there are in all.
 */
size_t raster_frontiers(const struct raster *r, int32_t *out_cx, int32_t *out_cy, size_t cap);

/* The same within the cell box [cx0, cx1] x [cy0, cy1] (clipped to the known box). */
size_t raster_frontiers_in(const struct raster *r, int32_t cx0, int32_t cy0, int32_t cx1,
			   int32_t cy1, int32_t *out_cx, int32_t *out_cy, size_t cap);

/* Known-free area (m^2): the coverage estimate. */
double raster_free_area_m2(const struct raster *r);

/*
 * What a 360-degree sensor at p would see: n_rays rays (evenly spaced from angle 0)
 * of length range_m, each stopped by the first occupied cell or the raster's edge (space
 * beyond the extent cannot be mapped, so it is no gain). Unknown cells do not stop
 * a ray (they may well be free: the optimistic assumption of Gonzalez-Banos and
 * Latombe). For each ray the unknown part of its path is integrated in polar
 * coordinates, so unknown_m2 estimates the unexplored area visible from p without a
 * per-cell visited mark. With free_path_m > 0 each ray's length L_u in unknown cells is
 * also weighed by the chance that a surface lies there, 1 - exp(-L_u / free_path_m)
 * (surfaces met at a constant rate along a ray: free_path_m is their mean distance).
 */
struct raster_view {
	double unknown_m2;      /* unexplored area visible from p (m^2) */
	uint32_t rays;          /* rays cast */
	uint32_t rays_unknown;  /* rays that reach at least one unknown cell */
	uint32_t rays_frontier; /* rays that pass from a free cell into an unknown one */
	uint32_t rays_hit;      /* rays stopped by an occupied cell within range_m */
	double reach_sum_m;     /* sum over rays of where they end (occupied cell or range_m) */
	double unknown_hits;    /* sum over rays of 1 - exp(-L_u / free_path_m), L_u the ray's
				   length in unknown cells: the expected number of rays that
				   meet a surface there (0 unless free_path_m > 0) */
};
void raster_view(const struct raster *r, struct vec2 p, double range_m, uint32_t n_rays,
		 double free_path_m, struct raster_view *out);

#endif
