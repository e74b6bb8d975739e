/*
 * Ground-truth metrics (SPEC 4): coverage, map error, completeness and pose error. They
 * take plain arrays (struct vec2, or a struct pmap) so they do not depend on the mapper.
 *
 * Coverage: the reachable free area is the set of raster cells (sim/world.h) 4-connected
 * to the start cell through cells of the start cell's class (FREE inside a building,
 * OUTSIDE in an open world). It is NOT robot-disc aware: a pocket the robot cannot enter
 * but the sensor can see counts, which is what a map should cover. The footprint of a
 * scan is the set of cells the true beams cross, from the true sensor position to the
 * first solid cell or the beam length (the true range capped at the mission's r_max).
 * Coverage = |seen and reachable| / |reachable|.
 *
 * Map error: the distance of each map point to the nearest true obstacle segment (exact).
 *
 * Completeness: the fraction of the true obstacle boundary (segment length) that lies
 * within tol_m (SPEC: 5 cm) of some map point. With a coverage (its reachable set), only
 * boundary within two raster cells of a reachable cell counts, so walls the robot can
 * never see (the outer faces of a building, sealed pockets) do not. The boundary is
 * sampled every tol_m / 4.
 */
#ifndef NBV_SIM_METRICS_H
#define NBV_SIM_METRICS_H

#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "sim/world.h"

#define SIM_COMPLETENESS_TOL_M 0.05 /* SPEC 4 */

struct sim_coverage {
	const struct sim_world *world; /* borrowed; its raster is the coverage raster */
	uint8_t *reach;                /* grid.w * grid.h: 1 when reachable */
	uint8_t *seen;                 /* 1 when some footprint crossed the cell */
	size_t n_reach;                /* reachable cells */
	size_t n_seen;                 /* reachable cells seen */
	double cell_area_m2;
};

/*
 * Flood-fill the reachable area from start. NBV_OK; NBV_EDEGEN when the start cell is
 * solid or outside the raster (c is then empty but valid: fraction 0, free is safe);
 * NBV_EINVAL for NULL arguments; NBV_EIO out of memory.
 */
int sim_cov_init(struct sim_coverage *c, const struct sim_world *w, struct pose2 start);
void sim_cov_free(struct sim_coverage *c);
/* Forget what was seen (keeps the reachable set). */
void sim_cov_reset(struct sim_coverage *c);

/* Mark the cells a ray from o at angle_rad crosses over len_m (stops at solid cells). */
void sim_cov_add_ray(struct sim_coverage *c, struct vec2 o, double angle_rad, double len_m);

/*
 * A scan footprint: n rays from the sensor pose at pose.theta + start_rad + i * step_rad
 * with lengths min(len_m[i], cap_m) (len_m[i] may be INFINITY: no hit).
 */
void sim_cov_add_rays(struct sim_coverage *c, struct pose2 pose, double start_rad, double step_rad,
		      const double *len_m, unsigned n, double cap_m);

/* Seen fraction of the reachable area in [0, 1] (0 when nothing is reachable). */
double sim_cov_fraction(const struct sim_coverage *c);
/* Reachable area (m^2). */
double sim_cov_area_m2(const struct sim_coverage *c);

struct sim_map_error {
	size_t n;      /* points measured */
	double mean_m; /* mean distance to the nearest true obstacle */
	double rms_m;
	double max_m;
};

/* Map error of n points. NBV_OK (n == 0 gives zeros) or NBV_EINVAL. */
int sim_map_error(const struct sim_world *w, const struct vec2 *pts, size_t n,
		  struct sim_map_error *out);
/* The same over the points of a point map. */
int sim_map_error_pmap(const struct sim_world *w, const struct pmap *m, struct sim_map_error *out);

struct sim_completeness {
	double total_m;   /* boundary length considered */
	double covered_m; /* of which within tol_m of a map point */
	double fraction;  /* covered / total (0 when total is 0) */
};

/*
 * Completeness of n points at tolerance tol_m (> 0). cov may be NULL (all boundary
 * counts). NBV_OK, NBV_EINVAL, or NBV_EIO (out of memory).
 */
int sim_completeness(const struct sim_world *w, const struct sim_coverage *cov,
		     const struct vec2 *pts, size_t n, double tol_m, struct sim_completeness *out);
int sim_completeness_pmap(const struct sim_world *w, const struct sim_coverage *cov,
			  const struct pmap *m, double tol_m, struct sim_completeness *out);

struct sim_pose_error {
	double dist_m;     /* |position difference| */
	double dtheta_rad; /* |heading difference|, in [0, pi] */
};

struct sim_pose_error sim_pose_error(struct pose2 est, struct pose2 truth);

#endif
