/*
 * A synthetic ring corridor for the observation-graph test and bench (header only: the
 * benches link no test support). Walls: the outer rectangle [0, 20] x [0, 12] m and the
 * inner one [2, 18] x [2, 10] m, a corridor 2 m wide around a block. Node k stands on the
 * corridor's centre line (the rectangle [1, 19] x [1, 11], 56 m around) at arc length
 * k * step from (1, 1), heading along it; its partial map is every wall sample (5 cm
 * apart) within range of it (no occlusion: the samples are consistent between nodes,
 * which is all the graph needs), in its own frame. The drifted estimate integrates the
 * true relative motions with a heading error of bias_rad per node, as odometry would.
 */
#ifndef NBV_TEST_RING_OBS_H
#define NBV_TEST_RING_OBS_H

#include <math.h>

#include "core/geom.h"
#include "core/pmap.h"

#define RING_PERIM_M 56.0

static const double ring_walls[8][4] = {
	{0, 0, 20, 0}, {20, 0, 20, 12}, {20, 12, 0, 12}, {0, 12, 0, 0},
	{2, 2, 18, 2}, {18, 2, 18, 10}, {18, 10, 2, 10}, {2, 10, 2, 2},
};

/* True pose at arc length s along the centre line. */
static inline struct pose2 ring_true_pose(double s)
{
	s = fmod(s, RING_PERIM_M);
	if (s < 0)
		s += RING_PERIM_M;
	if (s < 18.0)
		return (struct pose2){1.0 + s, 1.0, 0.0};
	if (s < 28.0)
		return (struct pose2){19.0, 1.0 + (s - 18.0), 0.5 * GEOM_PI};
	if (s < 46.0)
		return (struct pose2){19.0 - (s - 28.0), 11.0, GEOM_PI};
	return (struct pose2){1.0, 11.0 - (s - 46.0), -0.5 * GEOM_PI};
}

/* Distance of world point p to the nearest wall. */
static inline double ring_wall_dist(struct vec2 p)
{
	double best = INFINITY;
	for (int i = 0; i < 8; i++) {
		double ax = ring_walls[i][0], ay = ring_walls[i][1];
		double dx = ring_walls[i][2] - ax, dy = ring_walls[i][3] - ay;
		double t = ((p.x - ax) * dx + (p.y - ay) * dy) / (dx * dx + dy * dy);
		t = fmin(1.0, fmax(0.0, t));
		best = fmin(best, hypot(p.x - ax - t * dx, p.y - ay - t * dy));
	}
	return best;
}

/* Node frame points of the walls within range_m of pose t into m (cleared first). */
static inline void ring_partial(struct pmap *m, struct pose2 t, double range_m)
{
	pmap_clear(m);
	struct pose2 inv = pose_inverse(t);
	for (int i = 0; i < 8; i++) {
		double ax = ring_walls[i][0], ay = ring_walls[i][1];
		double dx = ring_walls[i][2] - ax, dy = ring_walls[i][3] - ay;
		double len = hypot(dx, dy);
		int n = (int)(len / 0.05);
		for (int k = 0; k < n; k++) {
			struct vec2 w = {ax + dx * k / n, ay + dy * k / n};
			if (hypot(w.x - t.x, w.y - t.y) > range_m || m->n >= 1600u)
				continue;
			struct vec2 q = pose_apply(inv, w);
			(void)pmap_add(m, q.x, q.y, 0.01);
		}
	}
}

/* RMS distance of the map's points to the walls (m). */
static inline double ring_map_rms(const struct pmap *m)
{
	double s = 0.0;
	for (uint32_t i = 0; i < m->n; i++) {
		double d = ring_wall_dist((struct vec2){m->pts[i].x, m->pts[i].y});
		s += d * d;
	}
	return m->n ? sqrt(s / m->n) : 0.0;
}

#endif
