/* The configuration-space planner (core/cspace.h): doors, clearance, re-checks, one flood. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "core/cspace.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"
#include "core/rng.h"

static struct pmap map;
static struct raster ras;
static struct cspace cs, cs2;

static double urand(struct rng *r, double lo, double hi)
{
	return lo + (hi - lo) * rng_uniform(r);
}

/* Known free square [-5, 5]^2 (everything else unknown), no map points. */
static void setup_free(void)
{
	pmap_init(&map, 0.25);
	raster_init(&ras, 0.1, 0.0, 0.0);
	int32_t x0, y0, x1, y1;
	raster_cell_of(&ras, -5.0, -5.0, &x0, &y0);
	raster_cell_of(&ras, 5.0, 5.0, &x1, &y1);
	for (int32_t y = y0; y < y1; y++)
		for (int32_t x = x0; x < x1; x++)
			raster_set(&ras, x, y, RASTER_FREE);
}

/* Map points every 2 cm from a to b, their raster cells occupied (as beams leave them). */
static void wall(struct vec2 a, struct vec2 b)
{
	double len = vec2_dist(a, b);
	unsigned n = (unsigned)ceil(len / 0.02);
	for (unsigned i = 0; i <= n; i++) {
		double t = n ? (double)i / n : 0.0;
		double x = a.x + t * (b.x - a.x), y = a.y + t * (b.y - a.y);
		assert_true(pmap_add(&map, x, y, 0.01) >= 0);
		int32_t cx, cy;
		if (raster_cell_of(&ras, x, y, &cx, &cy))
			raster_set(&ras, cx, cy, RASTER_OCCUPIED);
	}
}

static struct reach_params params(void)
{
	struct reach_params p;
	reach_params_default(&p);
	p.robot_radius_m = 0.30;
	p.margin_m = 0.10;
	return p;
}

/* Smallest distance from any map point to the legs from `from` (brute force, exact). */
static double legs_clearance(struct vec2 from, const struct vec2 *legs, int n)
{
	double best = INFINITY;
	struct vec2 a = from;
	for (int i = 0; i < n; i++) {
		for (uint32_t k = 0; k < map.n; k++) {
			struct vec2 q = {map.pts[k].x, map.pts[k].y};
			double d = sqrt(geom_seg_dist2(q, a, legs[i]));
			if (d < best)
				best = d;
		}
		a = legs[i];
	}
	return best;
}

static int plan_to(struct reach_params *rp, struct cspace_params *cp, struct vec2 s, struct vec2 g,
		   struct vec2 *legs, double *len)
{
	assert_int_equal(cspace_plan(&cs, &map, &ras, rp, cp, s, 50.0), NBV_OK);
	return cspace_path(&cs, &map, &ras, rp, g, legs, REACH_MAX_LEGS, len);
}

static void test_around_wall(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	setup_free();
	const struct vec2 P0 = {0.0, 0.0}, Q = {3.0, 0.0};
	/* a wall across the straight line, open above y = 1.5 */
	wall((struct vec2){1.5, -5.0}, (struct vec2){1.5, 1.5});
	assert_int_equal(reach_segment(&map, &ras, &p, P0, Q), REACH_PATH_BLOCKED);
	struct vec2 legs[REACH_MAX_LEGS];
	double len = 0;
	int n = plan_to(&p, &cp, P0, Q, legs, &len);
	assert_true(n >= 2);
	assert_true(cs.expanded > 1000);
	assert_true(legs[n - 1].x == Q.x && legs[n - 1].y == Q.y);
	/* around the wall end at (1.5, 1.5) with 0.4 m clearance */
	assert_true(len > 2.0 * sqrt(1.5 * 1.5 + 1.9 * 1.9) - 0.05);
	assert_true(len < 8.0);
	assert_true(cspace_check_legs(&map, &ras, &p, P0, legs, (unsigned)n, NULL) == REACH_OK);
	assert_true(legs_clearance(P0, legs, n) >= 0.4);
	/* a straight-reachable goal is one leg of its own length */
	n = cspace_path(&cs, &map, &ras, &p, (struct vec2){-2.0, 1.0}, legs, REACH_MAX_LEGS, &len);
	assert_int_equal(n, 1);
	assert_true(fabs(len - sqrt(5.0)) < 1e-9);
	/* close the wall: no path (the square's edge is unknown space) */
	wall((struct vec2){1.5, 1.5}, (struct vec2){1.5, 5.5});
	n = plan_to(&p, &cp, P0, Q, legs, &len);
	assert_int_equal(n, -(int)REACH_NO_PATH);
}

/* A wall through (1.5, 0) at angle `deg` from the y axis with a door of width w centred on
 * the x axis; start at (0, 0), goal at (3, 0). Returns the path's waypoint count. */
static int door_path(double w, double deg, struct vec2 *legs, double *len)
{
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	setup_free();
	double a = deg * GEOM_PI / 180.0;
	struct vec2 dir = {sin(a), cos(a)}, c = {1.5, 0.0};
	/* the wall runs across the whole known square */
	struct vec2 j1 = {c.x + 0.5 * w * dir.x, c.y + 0.5 * w * dir.y};
	struct vec2 j2 = {c.x - 0.5 * w * dir.x, c.y - 0.5 * w * dir.y};
	wall(j1, (struct vec2){c.x + 8.0 * dir.x, c.y + 8.0 * dir.y});
	wall(j2, (struct vec2){c.x - 8.0 * dir.x, c.y - 8.0 * dir.y});
	int n = plan_to(&p, &cp, (struct vec2){0.0, 0.0}, (struct vec2){3.0, 0.0}, legs, len);
	if (n > 0) {
		assert_true(legs_clearance((struct vec2){0.0, 0.0}, legs, n) >= 0.4);
		assert_true(cspace_check_legs(&map, &ras, &p, (struct vec2){0.0, 0.0}, legs,
					      (unsigned)n, NULL) == REACH_OK);
	}
	return n;
}

static void test_doors(void **state)
{
	(void)state;
	struct vec2 legs[REACH_MAX_LEGS];
	double len;
	/* 0.9 m at r 0.3 + m 0.1: passable, straight on and at angles (the 0.2 m grid of
	 * the old planner only passed it where a cell centre lined up) */
	static const double angles[] = {0.0, 10.0, 30.0, 45.0, -20.0};
	for (size_t i = 0; i < sizeof(angles) / sizeof(angles[0]); i++)
		assert_true(door_path(0.9, angles[i], legs, &len) >= 1);
	/* off-grid door positions too: every position of the door within a cell */
	for (int k = 0; k < 5; k++) {
		struct reach_params p = params();
		struct cspace_params cp;
		cspace_params_default(&cp);
		setup_free();
		double yc = 0.01 * k;
		wall((struct vec2){1.5, yc + 0.45}, (struct vec2){1.5, 6.0});
		wall((struct vec2){1.5, yc - 0.45}, (struct vec2){1.5, -6.0});
		assert_true(plan_to(&p, &cp, (struct vec2){0, 0}, (struct vec2){3, 0}, legs,
				    &len) >= 1);
	}
	/* the bound of the header: 2 (r + m) + cell + 2 s = 0.853 m passes too */
	for (size_t i = 0; i < sizeof(angles) / sizeof(angles[0]); i++)
		assert_true(door_path(0.86, angles[i], legs, &len) >= 1);
	/* 0.75 m < 2 (r + m) = 0.8 m: never */
	assert_int_equal(door_path(0.75, 0.0, legs, &len), -(int)REACH_NO_PATH);
	assert_int_equal(door_path(0.75, 30.0, legs, &len), -(int)REACH_NO_PATH);
	assert_int_equal(door_path(0.79, 0.0, legs, &len), -(int)REACH_NO_PATH);
}

/* Tight cells (cspace_params.tight_share): a door the map narrowed below 2 (r + m) is
 * passed with r + share x m, only as far as the door needs, and no goal is a tight cell. */
static void test_tight_door(void **state)
{
	(void)state;
	struct reach_params p = params(), tp = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	struct vec2 legs[REACH_MAX_LEGS], P0 = {0.0, 0.0}, G = {3.0, 0.0};
	double len = 0.0;
	tp.margin_m = 0.05; /* share 0.5 of m 0.1 */
	for (int k = 0; k < 4; k++) {
		/* 0.80 m: closed to the full margin (< 2 (r + m) + 2 s), open to the tight
		 * one (2 x 0.35 + cell + 2 s = 0.754 m), at every offset within a cell */
		double yc = 0.0125 * k;
		setup_free();
		wall((struct vec2){1.5, yc + 0.40}, (struct vec2){1.5, 6.0});
		wall((struct vec2){1.5, yc - 0.40}, (struct vec2){1.5, -6.0});
		cp.tight_share = 1.0;
		assert_int_equal(plan_to(&p, &cp, P0, G, legs, &len), -(int)REACH_NO_PATH);
		cp.tight_share = 0.5;
		assert_int_equal(cspace_plan(&cs, &map, &ras, &p, &cp, P0, 50.0), NBV_OK);
		int n = cspace_path(&cs, &map, &ras, &tp, G, legs, REACH_MAX_LEGS, &len);
		assert_true(n >= 1);
		assert_true(legs_clearance(P0, legs, n) >= 0.35);
		assert_true(cspace_check_legs(&map, &ras, &tp, P0, legs, (unsigned)n, NULL) ==
			    REACH_OK);
		/* the door's middle is a way through, not a place to stop */
		assert_true(isinf(cspace_cost(&cs, (struct vec2){1.5, yc})));
		n = cspace_path(&cs, &map, &ras, &tp, (struct vec2){1.5, yc}, legs, REACH_MAX_LEGS,
				&len);
		assert_int_equal(n, -(int)REACH_NO_PATH);
		/* beyond the door, full cells again: cost is finite and the path short */
		assert_true(isfinite(cspace_cost(&cs, G)));
		assert_true(len < 3.5);
		/* 0.68 m < 2 x 0.35: closed to the tight margin too */
		setup_free();
		wall((struct vec2){1.5, yc + 0.34}, (struct vec2){1.5, 6.0});
		wall((struct vec2){1.5, yc - 0.34}, (struct vec2){1.5, -6.0});
		assert_int_equal(plan_to(&p, &cp, P0, G, legs, &len), -(int)REACH_NO_PATH);
	}
	/* full cells only where tight ones are not needed: in the open, the same flood */
	setup_free();
	cp.tight_share = 1.0;
	assert_int_equal(cspace_plan(&cs, &map, &ras, &p, &cp, P0, 50.0), NBV_OK);
	cp.tight_share = 0.75;
	assert_int_equal(cspace_plan(&cs2, &map, &ras, &p, &cp, P0, 50.0), NBV_OK);
	assert_int_equal(cs.expanded, cs2.expanded);
	assert_true(cspace_cost(&cs, G) == cspace_cost(&cs2, G));
	cp.tight_share = 1.5;
	assert_int_equal(cspace_params_check(&cp), NBV_EINVAL);
}

/* Property: on random cluttered maps, every leg of every plan keeps r + m from every map
 * point (exact brute force over all points), and every leg passes the re-check. */
static void test_clearance_property(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	unsigned plans = 0;
	for (uint64_t seed = 1; seed <= 40; seed++) {
		struct rng r;
		rng_seed(&r, seed);
		setup_free();
		cp.clear_weight = (seed % 3u) == 0 ? 0.0 : 2.0; /* shortest paths too */
		unsigned nseg = 4u + (unsigned)(rng_next(&r) % 10u);
		for (unsigned i = 0; i < nseg; i++) {
			struct vec2 a = {urand(&r, -4.5, 4.5), urand(&r, -4.5, 4.5)};
			double ang = urand(&r, 0.0, GEOM_PI), l = urand(&r, 0.2, 3.0);
			struct vec2 b = {a.x + l * cos(ang), a.y + l * sin(ang)};
			if (hypot(a.x, a.y) < 0.8 ||
			    geom_seg_dist2((struct vec2){0, 0}, a, b) < 0.64)
				continue; /* keep the start clear */
			wall(a, b);
		}
		/* single points (clutter) with noise */
		for (unsigned i = 0; i < 30; i++) {
			struct vec2 q = {urand(&r, -4.5, 4.5), urand(&r, -4.5, 4.5)};
			if (hypot(q.x, q.y) > 0.8)
				assert_true(pmap_add(&map, q.x, q.y, 0.01) >= 0);
		}
		assert_int_equal(cspace_plan(&cs, &map, &ras, &p, &cp, (struct vec2){0, 0}, 50.0),
				 NBV_OK);
		for (unsigned g = 0; g < 12; g++) {
			struct vec2 goal = {urand(&r, -4.5, 4.5), urand(&r, -4.5, 4.5)};
			struct vec2 legs[REACH_MAX_LEGS];
			double len;
			int n = cspace_path(&cs, &map, &ras, &p, goal, legs, REACH_MAX_LEGS, &len);
			if (n <= 0)
				continue;
			plans++;
			assert_true(legs_clearance((struct vec2){0, 0}, legs, n) >= 0.4);
			assert_true(cspace_check_legs(&map, &ras, &p, (struct vec2){0, 0}, legs,
						      (unsigned)n, NULL) == REACH_OK);
		}
	}
	assert_true(plans > 100); /* the property was exercised, not vacuous */
}

/* The distance transform is exact: brute force over the point cells. */
static void test_transform_exact(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	struct rng r;
	rng_seed(&r, 7);
	setup_free();
	/* 25 points in [-4, 4] x [-4, 0]: the north half is farther than the cap (3.2 m) */
	for (unsigned i = 0; i < 25; i++)
		assert_true(pmap_add(&map, urand(&r, -4, 4), urand(&r, -4, 0), 0.01) >= 0);
	assert_int_equal(cspace_plan(&cs, &map, &ras, &p, &cp, (struct vec2){0, 0}, 1.0), NBV_OK);
	unsigned far = 0;
	for (unsigned t = 0; t < 400; t++) {
		struct vec2 q = {urand(&r, -4.9, 4.9), urand(&r, -4.9, 4.9)};
		int32_t cx, cy;
		assert_true(cspace_cell(&cs, q, &cx, &cy));
		struct vec2 c = cspace_centre(&cs, cx, cy);
		double best = INFINITY;
		for (uint32_t k = 0; k < map.n; k++) {
			int32_t px, py;
			assert_true(cspace_cell(&cs, (struct vec2){map.pts[k].x, map.pts[k].y}, &px,
						&py));
			struct vec2 pc = cspace_centre(&cs, px, py);
			best = fmin(best, vec2_dist(c, pc));
		}
		double cap = sqrt((double)CSPACE_PEN_TABLE) * cs.cell_m;
		if (best < cap)
			assert_true(fabs(cspace_clearance(&cs, q) - best) < 1e-6);
		else
			assert_true(cspace_clearance(&cs, q) >= cap);
		far += best >= cap;
	}
	assert_true(far > 0 && far < 400); /* both sides of the cap were exercised */
}

/* The re-check sees an obstacle that appears on the path after planning. */
static void test_recheck(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	setup_free();
	wall((struct vec2){1.5, -5.0}, (struct vec2){1.5, 1.0});
	struct vec2 legs[REACH_MAX_LEGS], P0 = {0, 0};
	double len;
	int n = plan_to(&p, &cp, P0, (struct vec2){3.0, 0.0}, legs, &len);
	assert_true(n >= 2);
	unsigned bad = 99;
	assert_true(cspace_check_legs(&map, &ras, &p, P0, legs, (unsigned)n, &bad) == REACH_OK);
	/* a box appears in the middle of the second leg */
	struct vec2 m = {0.5 * (legs[0].x + legs[1].x), 0.5 * (legs[0].y + legs[1].y)};
	wall((struct vec2){m.x - 0.1, m.y}, (struct vec2){m.x + 0.1, m.y});
	assert_true(cspace_check_legs(&map, &ras, &p, P0, legs, (unsigned)n, &bad) ==
		    REACH_PATH_BLOCKED);
	assert_int_equal(bad, 1);
	/* from halfway along the first leg the rest of the plan is still blocked */
	struct vec2 half = {0.5 * legs[0].x, 0.5 * legs[0].y};
	assert_true(cspace_check_legs(&map, &ras, &p, half, legs, (unsigned)n, &bad) ==
		    REACH_PATH_BLOCKED);
	/* space on the path that turns unknown (a cleared map region) fails it too */
	setup_free();
	n = plan_to(&p, &cp, P0, (struct vec2){3.0, 0.0}, legs, &len);
	assert_int_equal(n, 1);
	int32_t cx, cy;
	raster_cell_of(&ras, 1.5, 0.0, &cx, &cy);
	raster_set(&ras, cx, cy, RASTER_UNKNOWN);
	assert_true(cspace_check_legs(&map, &ras, &p, P0, legs, 1, &bad) == REACH_PATH_UNKNOWN);
	assert_int_equal(bad, 0);
}

/* One flood for all goals gives what a flood per goal gives, path for path. */
static void test_one_flood(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	struct rng r;
	rng_seed(&r, 3);
	setup_free();
	wall((struct vec2){1.5, -5.0}, (struct vec2){1.5, 1.0});
	wall((struct vec2){-2.0, 0.5}, (struct vec2){-2.0, 5.0});
	wall((struct vec2){-4.0, -2.0}, (struct vec2){0.0, -2.0});
	struct vec2 goals[20];
	for (int i = 0; i < 20; i++)
		goals[i] = (struct vec2){urand(&r, -4.5, 4.5), urand(&r, -4.5, 4.5)};
	struct vec2 s = {0.2, 0.1};
	assert_int_equal(cspace_plan(&cs, &map, &ras, &p, &cp, s, 50.0), NBV_OK);
	unsigned found = 0;
	for (int i = 19; i >= 0; i--) {
		struct vec2 l1[REACH_MAX_LEGS], l2[REACH_MAX_LEGS];
		double len1 = -1, len2 = -1;
		int n1 = cspace_path(&cs, &map, &ras, &p, goals[i], l1, REACH_MAX_LEGS, &len1);
		assert_int_equal(cspace_plan(&cs2, &map, &ras, &p, &cp, s, 50.0), NBV_OK);
		int n2 = cspace_path(&cs2, &map, &ras, &p, goals[i], l2, REACH_MAX_LEGS, &len2);
		assert_int_equal(n1, n2);
		assert_true(cspace_cost(&cs, goals[i]) == cspace_cost(&cs2, goals[i]));
		for (int k = 0; k < n1; k++)
			assert_true(l1[k].x == l2[k].x && l1[k].y == l2[k].y);
		if (n1 > 0) {
			found++;
			assert_true(len1 == len2);
		}
	}
	assert_true(found >= 10);
}

/* The clearance cost keeps a path off the walls where there is room. */
static void test_prefers_clearance(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	struct vec2 legs[REACH_MAX_LEGS], P0 = {0.0, -2.0}, G = {3.0, -2.0};
	double len, c_w, c_0;
	/* a 2 m door in a wall at x = 1.5, start and goal beside its lower jamb */
	setup_free();
	wall((struct vec2){1.5, 1.0}, (struct vec2){1.5, 5.5});
	wall((struct vec2){1.5, -1.0}, (struct vec2){1.5, -5.5});
	int n = plan_to(&p, &cp, P0, G, legs, &len);
	assert_true(n >= 2);
	c_w = legs_clearance(P0, legs, n);
	cp.clear_weight = 0.0;
	n = plan_to(&p, &cp, P0, G, legs, &len);
	assert_true(n >= 2);
	c_0 = legs_clearance(P0, legs, n);
	assert_true(c_0 >= 0.4 && c_0 < 0.5); /* the shortest path grazes the jamb */
	assert_true(c_w > c_0 + 0.2);         /* the weighted one keeps well off it */
}

/* A robot that stands inside the clearance (pose error, a door's jamb) still gets out:
 * the flood escapes by cells that get farther from the points, and the legs pass. */
static void test_escape(void **state)
{
	(void)state;
	struct reach_params p = params();
	struct cspace_params cp;
	cspace_params_default(&cp);
	setup_free();
	wall((struct vec2){0.3, -5.0}, (struct vec2){0.3, 5.0}); /* 0.3 m east of the robot */
	struct vec2 legs[REACH_MAX_LEGS], P0 = {0.0, 0.0}, G = {-2.0, 1.0};
	double len;
	int n = plan_to(&p, &cp, P0, G, legs, &len);
	assert_true(n >= 1);
	assert_true(cspace_check_legs(&map, &ras, &p, P0, legs, (unsigned)n, NULL) == REACH_OK);
	/* but never along the wall, only away from it */
	n = cspace_path(&cs, &map, &ras, &p, (struct vec2){0.0, 2.0}, legs, REACH_MAX_LEGS, &len);
	if (n > 0)
		assert_true(legs_clearance(legs[0], legs + 1, n - 1) >= 0.4);
	int32_t cx, cy;
	assert_true(cspace_cell(&cs, (struct vec2){0.0, 0.5}, &cx, &cy));
	assert_true(isinf(cspace_cell_cost(&cs, cx, cy))); /* beside the wall: never entered */
}

static void test_params(void **state)
{
	(void)state;
	struct cspace_params cp;
	cspace_params_default(&cp);
	assert_int_equal(cspace_params_check(&cp), NBV_OK);
	cp.cell_m = 0.0;
	assert_int_equal(cspace_params_check(&cp), NBV_EINVAL);
	cspace_params_default(&cp);
	cp.clear_decay_m = 0.0;
	assert_int_equal(cspace_params_check(&cp), NBV_EINVAL);
	struct reach_params p = params();
	setup_free();
	cspace_params_default(&cp);
	assert_int_equal(cspace_plan(NULL, &map, &ras, &p, &cp, (struct vec2){0, 0}, 1.0),
			 NBV_EINVAL);
	/* nothing known: nothing reached, no path */
	raster_init(&ras, 0.1, 0.0, 0.0);
	struct vec2 legs[REACH_MAX_LEGS];
	double len;
	assert_int_equal(plan_to(&p, &cp, (struct vec2){0, 0}, (struct vec2){1, 0}, legs, &len),
			 -(int)REACH_NO_PATH);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_around_wall),     cmocka_unit_test(test_doors),
		cmocka_unit_test(test_tight_door),      cmocka_unit_test(test_clearance_property),
		cmocka_unit_test(test_transform_exact), cmocka_unit_test(test_recheck),
		cmocka_unit_test(test_one_flood),       cmocka_unit_test(test_prefers_clearance),
		cmocka_unit_test(test_escape),          cmocka_unit_test(test_params),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
