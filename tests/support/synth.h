/*
 * Synthetic laser scans for tests and benchmarks: a world of line segments, ray cast
 * exactly, with Gaussian range noise from core/rng.h. Deliberately tiny and independent
 * of the simulator in sim/ (which models the LMS in full): tests of the core algorithms
 * must not depend on it.
 */
#ifndef NBV_TEST_SYNTH_H
#define NBV_TEST_SYNTH_H

#include "core/geom.h"
#include "core/rng.h"
#include "core/scan.h"

#define SYNTH_MAX_SEGS 2048u /* segments of one synthetic world (the bench grid: 1680) */

struct synth_world {
	struct vec2 a[SYNTH_MAX_SEGS], b[SYNTH_MAX_SEGS];
	unsigned n;
};

void synth_clear(struct synth_world *w);
/* Add segment a-b (ignored when the world is full). */
void synth_seg(struct synth_world *w, double ax, double ay, double bx, double by);
/* Axis-aligned rectangle outline [x0, x1] x [y0, y1]. */
void synth_box(struct synth_world *w, double x0, double y0, double x1, double y1);
/* Regular n-gon of radius r around (cx, cy) (a pillar), rotated by phase_rad. */
void synth_ngon(struct synth_world *w, double cx, double cy, double r, unsigned n,
		double phase_rad);

/* Worlds used by the ICP and fusion tests and the benchmark. */
void synth_world_room(struct synth_world *w);     /* 8 x 6 m room with an alcove */
void synth_world_clutter(struct synth_world *w);  /* the room with boxes and pillars */
void synth_world_corridor(struct synth_world *w); /* two parallel 200 m walls, 2 m apart */
void synth_world_cave(struct synth_world *w);     /* irregular polygon cave, pillars */

/* Range along the ray from o in direction angle_rad up to r_max (r_max + 1 if none). */
double synth_cast(const struct synth_world *w, struct vec2 o, double angle_rad, double r_max);

/*
 * Fill s (already set up by scan_init_lms) as seen from sensor pose `pose`: exact range
 * plus N(0, sigma_m^2) noise (rng may be NULL for none); beyond r_max -> NO_ECHO.
 * Returns the number of valid beams.
 */
unsigned synth_scan(const struct synth_world *w, struct pose2 pose, double sigma_m, struct rng *rng,
		    struct scan *s);

#endif
