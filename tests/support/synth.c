#include "tests/support/synth.h"

#include <math.h>

void synth_clear(struct synth_world *w)
{
	w->n = 0;
}

void synth_seg(struct synth_world *w, double ax, double ay, double bx, double by)
{
	if (w->n >= SYNTH_MAX_SEGS)
		return;
	w->a[w->n] = (struct vec2){ax, ay};
	w->b[w->n] = (struct vec2){bx, by};
	w->n++;
}

void synth_box(struct synth_world *w, double x0, double y0, double x1, double y1)
{
	synth_seg(w, x0, y0, x1, y0);
	synth_seg(w, x1, y0, x1, y1);
	synth_seg(w, x1, y1, x0, y1);
	synth_seg(w, x0, y1, x0, y0);
}

void synth_ngon(struct synth_world *w, double cx, double cy, double r, unsigned n, double phase_rad)
{
	for (unsigned i = 0; i < n; i++) {
		double a0 = phase_rad + 2.0 * GEOM_PI * i / n;
		double a1 = phase_rad + 2.0 * GEOM_PI * (i + 1) / n;
		synth_seg(w, cx + r * cos(a0), cy + r * sin(a0), cx + r * cos(a1),
			  cy + r * sin(a1));
	}
}

void synth_world_room(struct synth_world *w)
{
	synth_clear(w);
	/* 8 x 6 m, an alcove in the top wall so that no symmetry fools ICP */
	synth_seg(w, -4, -3, 4, -3);
	synth_seg(w, 4, -3, 4, 3);
	synth_seg(w, 4, 3, 1, 3);
	synth_seg(w, 1, 3, 1, 4);
	synth_seg(w, 1, 4, -1, 4);
	synth_seg(w, -1, 4, -1, 3);
	synth_seg(w, -1, 3, -4, 3);
	synth_seg(w, -4, 3, -4, -3);
}

void synth_world_clutter(struct synth_world *w)
{
	synth_world_room(w);
	synth_box(w, 2.0, -2.2, 2.6, -1.5);
	synth_box(w, -3.0, 1.0, -2.2, 1.6);
	synth_ngon(w, 1.8, 1.5, 0.15, 8, 0.0);
	synth_ngon(w, -2.0, -1.8, 0.2, 6, 0.3);
	synth_ngon(w, 3.2, 0.8, 0.1, 6, 0.0);
	synth_seg(w, -1.5, -0.8, -0.9, -1.4);
}

void synth_world_corridor(struct synth_world *w)
{
	synth_clear(w);
	synth_seg(w, -100, -1, 100, -1);
	synth_seg(w, -100, 1, 100, 1);
}

void synth_world_cave(struct synth_world *w)
{
	synth_clear(w);
	/* a closed irregular outline (radius 3..6 m, wobbling), a few pillars and rocks */
	const unsigned n = 48;
	for (unsigned i = 0; i < n; i++) {
		double a0 = 2.0 * GEOM_PI * i / n, a1 = 2.0 * GEOM_PI * (i + 1) / n;
		double r0 = 4.5 + 1.2 * sin(3.0 * a0) + 0.5 * cos(7.0 * a0 + 1.0);
		double r1 = 4.5 + 1.2 * sin(3.0 * a1) + 0.5 * cos(7.0 * a1 + 1.0);
		synth_seg(w, r0 * cos(a0), r0 * sin(a0), r1 * cos(a1), r1 * sin(a1));
	}
	synth_ngon(w, 1.5, 1.0, 0.3, 7, 0.2);
	synth_ngon(w, -2.0, 0.5, 0.4, 5, 0.0);
	synth_ngon(w, 0.5, -2.2, 0.25, 9, 0.5);
	synth_ngon(w, -1.0, 2.5, 0.2, 6, 0.1);
}

double synth_cast(const struct synth_world *w, struct vec2 o, double angle_rad, double r_max)
{
	struct vec2 d = {r_max * cos(angle_rad), r_max * sin(angle_rad)};
	double best = 2.0, t;
	for (unsigned i = 0; i < w->n; i++)
		if (geom_ray_seg(o, d, w->a[i], w->b[i], &t) && t < best)
			best = t;
	return best <= 1.0 ? best * r_max : r_max + 1.0;
}

unsigned synth_scan(const struct synth_world *w, struct pose2 pose, double sigma_m, struct rng *rng,
		    struct scan *s)
{
	unsigned valid = 0;
	struct vec2 o = {pose.x, pose.y};
	for (unsigned i = 0; i < s->n_beams; i++) {
		double r = synth_cast(w, o, pose.theta + scan_beam_angle(s, i), s->r_max_m);
		if (r > s->r_max_m) {
			s->status[i] = SCAN_BEAM_NO_ECHO;
			s->range_m[i] = 0.0;
			continue;
		}
		if (rng && sigma_m > 0.0)
			r += sigma_m * rng_gauss(rng);
		if (r <= 0.0 || r > s->r_max_m) {
			s->status[i] = SCAN_BEAM_NO_ECHO;
			s->range_m[i] = 0.0;
			continue;
		}
		s->status[i] = SCAN_BEAM_OK;
		s->range_m[i] = r;
		valid++;
	}
	return valid;
}
