#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/explore.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/rng.h"

static struct pmap map;
static struct raster ras;

#define NEAR(a, b, eps) assert_true(fabs((a) - (b)) < (eps))

static struct explore_params defaults(void)
{
	struct explore_params p;
	explore_params_default(&p);
	return p;
}

static void test_entropy(void **state)
{
	(void)state;
	/* ln(100 / 0.01) - 0.5 ln(2 pi e) = 9.210340 - 1.418939 */
	NEAR(explore_entropy_h(100.0, 0.01), 7.791401838771511, 1e-12);
	NEAR(explore_entropy_h(100.0, 0.09), 5.594177261435291, 1e-12);
}

/*
 * Hand-computed case 1: q at d = C = 2 m, k_theta = 0.02 rad/m, k_xy = 0.02 m/m,
 * V0 = 0: V_theta = 0.04 rad, V_xy = 0.04 m, sigma_unc = sqrt(0.08^2 + 0.04^2) =
 * 0.0894427 m, s = sqrt(0.01^2 + 0.008) = 0.09 m, h(s) = 5.5941773 nats.
 * N_k = 10 and two map points (sigma 0.01) within r_max of q: N = 8.
 * E[dH] = 8 * 5.5941773 + 2 * 0.5 ln(1 + 1e-4 / 0.0081) = 44.753418 + 0.012270
 *       = 44.765688;  a = 8 m: J = -44.765688 / (1 + 2/8) = -35.812551.
 */
static void test_j_hand_case1(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	pmap_init(&map, 0.25);
	pmap_add(&map, 3.0, 0.0, 0.01);
	pmap_add(&map, 2.0, 5.0, 0.01);
	pmap_add(&map, 30.0, 0.0, 0.01); /* beyond r_max of q */
	struct explore_situation sit = {{0, 0}, 10, 8.0, 0.0, 0.0, 0.0, 0.0};
	struct explore_cand c;
	memset(&c, 0, sizeof(c));
	c.q = (struct vec2){2.0, 0.0};
	c.c_m = 2.0;
	assert_int_equal(explore_eval_j(&map, NULL, &p, &sit, &c), NBV_OK);
	NEAR(c.d_m, 2.0, 1e-12);
	NEAR(c.sigma_unc_m, 0.08944271909999159, 1e-12);
	NEAR(c.s_m, 0.09, 1e-12);
	assert_int_equal(c.n_a, 2);
	NEAR(c.n_new, 8.0, 1e-12);
	NEAR(c.gain_seen_nats, 0.012270, 1e-6);
	NEAR(c.gain_nats, 44.76568818407414, 1e-9);
	NEAR(c.a_m, 8.0, 1e-12);
	NEAR(c.j, -35.81255054725931, 1e-9);
}

/*
 * Hand-computed case 2: a planned path C = 5 m to a q at d = 3 m, current pose errors
 * V0 = 0.01 rad / 0.005 m: V_theta = 0.11 rad, V_xy = 0.105 m,
 * sigma_unc = sqrt(0.33^2 + 0.105^2) = 0.3463019 m, s = 0.3464462 m, h = 4.2462593.
 * N_k = 100, three seen points (sigma 0.005, 0.01, 0.02): N = 97, seen term 0.0021841.
 * E[dH] = 97 * 4.2462593 + 0.0021841 = 411.889333; a = 10 m: J = -411.889333 / 1.5
 *       = -274.592889.
 */
static void test_j_hand_case2(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	pmap_init(&map, 0.25);
	pmap_add(&map, 0.0, 3.0, 0.005);
	pmap_add(&map, 4.0, 0.0, 0.01);
	pmap_add(&map, 0.0, -4.0, 0.02);
	struct explore_situation sit = {{0, 0}, 100, 10.0, 0.01, 0.005, 0.0, 0.0};
	struct explore_cand c;
	memset(&c, 0, sizeof(c));
	c.q = (struct vec2){0.0, -3.0};
	c.c_m = 5.0;
	assert_int_equal(explore_eval_j(&map, NULL, &p, &sit, &c), NBV_OK);
	NEAR(c.sigma_unc_m, 0.3463018914184559, 1e-12);
	NEAR(c.h_nats, 4.246259265065985, 1e-9);
	assert_int_equal(c.n_a, 3);
	NEAR(c.gain_seen_nats, 0.002184089611495549, 1e-12);
	NEAR(c.gain_nats, 411.8893328010121, 1e-9);
	NEAR(c.j, -274.59288853400807, 1e-9);
	/* a below r_max is raised to r_max */
	sit.a_m = 1.0;
	explore_eval_j(&map, NULL, &p, &sit, &c);
	NEAR(c.a_m, 8.0, 1e-12);
	assert_int_equal(explore_eval_j(NULL, NULL, &p, &sit, &c), NBV_EINVAL);
}

/* The paper's two qualitative cases. */
static void test_j_qualitative(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	pmap_init(&map, 0.25);
	struct explore_situation sit = {{0, 0}, 300, 12.0, 0.0, 0.0, 0.0, 0.0};
	/* equal information (empty map around both, pose error model off): nearer wins */
	p.k_theta_radpm = 0.0;
	p.k_xy_mpm = 0.0;
	struct explore_cand c[2];
	memset(c, 0, sizeof(c));
	c[0].q = (struct vec2){4.0, 0.0};
	c[0].c_m = 4.0;
	c[1].q = (struct vec2){2.0, 0.0};
	c[1].c_m = 2.0;
	c[0].reachable = c[1].reachable = true;
	assert_int_equal(explore_score(&map, NULL, &p, &sit, EXPLORE_STRAT_J, c, 2), 2);
	NEAR(c[0].gain_nats, c[1].gain_nats, 1e-9);
	enum explore_end end;
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 2, NULL, &end), 1);
	assert_int_equal(end, EXPLORE_END_NONE);
	/* with the pose error model on, the nearer one is also more informative */
	p = defaults();
	explore_score(&map, NULL, &p, &sit, EXPLORE_STRAT_J, c, 2);
	assert_true(c[1].gain_nats > c[0].gain_nats);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 2, NULL, &end), 1);

	/* equal distance: the one with fewer mapped points around it (more new) wins */
	for (int i = 0; i < 200; i++)
		pmap_add(&map, 3.0 + 0.01 * i, 6.0, 0.01); /* within r_max of (3, 3) only */
	memset(c, 0, sizeof(c));
	c[0].q = (struct vec2){3.0, 3.0};
	c[1].q = (struct vec2){3.0, -3.0};
	c[0].c_m = c[1].c_m = sqrt(18.0);
	c[0].reachable = c[1].reachable = true;
	explore_score(&map, NULL, &p, &sit, EXPLORE_STRAT_J, c, 2);
	NEAR(c[0].d_m, c[1].d_m, 1e-12);
	assert_int_equal(c[0].n_a, 200);
	assert_int_equal(c[1].n_a, 0);
	assert_true(c[1].gain_nats > c[0].gain_nats);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 2, NULL, &end), 1);
}

static void test_generators(void **state)
{
	(void)state;
	struct explore_cand c[EXPLORE_MAX_CANDS];
	struct vec2 p = {1.0, -2.0};
	size_t n = explore_candidates(EXPLORE_GEN_CIRCLE, 16, 8.0, p, NULL, c, EXPLORE_MAX_CANDS);
	assert_int_equal(n, 16);
	for (size_t i = 0; i < n; i++) {
		NEAR(vec2_dist(c[i].q, p), 4.0, 1e-12);
		NEAR(atan2(c[i].q.y - p.y, c[i].q.x - p.x),
		     geom_angle_norm(2.0 * GEOM_PI * (double)i / 16.0), 1e-9);
		assert_false(c[i].reachable);
	}
	struct rng r1, r2;
	rng_seed(&r1, 7);
	rng_seed(&r2, 7);
	struct explore_cand d[EXPLORE_MAX_CANDS];
	n = explore_candidates(EXPLORE_GEN_RIM, 32, 8.0, p, &r1, c, EXPLORE_MAX_CANDS);
	assert_int_equal(n, 32);
	explore_candidates(EXPLORE_GEN_RIM, 32, 8.0, p, &r2, d, EXPLORE_MAX_CANDS);
	double mean_r2 = 0;
	for (size_t i = 0; i < n; i++) {
		double r = vec2_dist(c[i].q, p);
		assert_true(r >= 2.0 - 1e-12 && r <= 4.0 + 1e-12);
		assert_true(c[i].q.x == d[i].q.x && c[i].q.y == d[i].q.y); /* reproducible */
		mean_r2 += r * r / (double)n;
	}
	/* uniform by area: E[r^2] = (2^2 + 4^2) / 2 = 10 */
	assert_true(mean_r2 > 8.5 && mean_r2 < 11.5);
	/* capped by the output size and EXPLORE_MAX_CANDS */
	assert_int_equal(explore_candidates(EXPLORE_GEN_CIRCLE, 16, 8.0, p, NULL, c, 5), 5);
	assert_int_equal(explore_candidates(EXPLORE_GEN_CIRCLE, 1000, 8.0, p, NULL, c, 1000),
			 EXPLORE_MAX_CANDS);
}

/* Free room 0..4 x 0..4 m around the origin cell, east half-space unknown beyond x = 4. */
static void make_room(void)
{
	raster_init(&ras, 0.1, 0.0, 0.0);
	int32_t ox, oy;
	raster_cell_of(&ras, 0.0, 0.0, &ox, &oy);
	for (int32_t y = -40; y <= 40; y++)
		for (int32_t x = -40; x <= 40; x++) {
			bool wall = x == -40 || y == -40 || y == 40;
			raster_set(&ras, ox + x, oy + y, wall ? RASTER_OCCUPIED : RASTER_FREE);
		}
}

static void test_baselines(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	p.r_max_m = 8.0;
	pmap_init(&map, 0.25);
	make_room();
	struct explore_situation sit = {{0, 0}, 300, 8.0, 0.0, 0.0, 0.0, 0.0};
	struct explore_cand c[3];
	memset(c, 0, sizeof(c));
	c[0].q = (struct vec2){-3.0, 0.0}; /* far from the open east side */
	c[1].q = (struct vec2){3.5, 0.0};  /* next to it */
	c[2].q = (struct vec2){1.0, 0.0};
	for (int i = 0; i < 3; i++) {
		c[i].c_m = vec2_dist(c[i].q, sit.p);
		c[i].reachable = true;
	}
	enum explore_end end;
	/* gb: the one seeing most unknown, discounted by distance */
	assert_int_equal(explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_GB, c, 3), 3);
	for (int i = 0; i < 3; i++) {
		assert_true(c[i].viewed);
		NEAR(c[i].score, -c[i].unknown_m2 * exp(-0.2 * c[i].c_m), 1e-9);
	}
	assert_true(c[1].unknown_m2 > c[2].unknown_m2 && c[2].unknown_m2 > c[0].unknown_m2);
	int gb = explore_select(&p, EXPLORE_STRAT_GB, c, 3, NULL, &end);
	assert_true(gb == 1 || gb == 2);
	assert_true(c[gb].score <= c[1].score && c[gb].score <= c[2].score);
	/* frontier: nearest candidate that sees a frontier; all see the open side here */
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_FRONTIER, c, 3);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_FRONTIER, c, 3, NULL, &end), 2);
	/* close the east side: nobody sees a frontier, the mission ends on low gain */
	int32_t ox, oy;
	raster_cell_of(&ras, 0.0, 0.0, &ox, &oy);
	for (int32_t y = -40; y <= 40; y++)
		raster_set(&ras, ox + 40, oy + y, RASTER_OCCUPIED);
	assert_int_equal(explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_FRONTIER, c, 3), 0);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_FRONTIER, c, 3, NULL, &end), -1);
	assert_int_equal(end, EXPLORE_END_LOW_GAIN);
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_GB, c, 3);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_GB, c, 3, NULL, &end), -1);
	assert_int_equal(end, EXPLORE_END_LOW_GAIN);
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_RANDOM, c, 3);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_RANDOM, c, 3, NULL, &end), -1);
	assert_int_equal(end, EXPLORE_END_LOW_GAIN);
}

static void test_random_and_ends(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	pmap_init(&map, 0.25);
	make_room();
	struct explore_situation sit = {{0, 0}, 300, 8.0, 0.0, 0.0, 0.0, 0.0};
	struct explore_cand c[8];
	memset(c, 0, sizeof(c));
	for (int i = 0; i < 8; i++) {
		c[i].q = (struct vec2){-3.0 + 0.8 * i, 1.0};
		c[i].c_m = vec2_dist(c[i].q, sit.p);
		c[i].reachable = i != 3;
	}
	struct rng r;
	rng_seed(&r, 42);
	int seen[8] = {0};
	enum explore_end end;
	for (int k = 0; k < 200; k++) {
		assert_int_equal(explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_RANDOM, c, 8),
				 7);
		int i = explore_select(&p, EXPLORE_STRAT_RANDOM, c, 8, &r, &end);
		assert_true(i >= 0 && i < 8 && i != 3);
		seen[i]++;
	}
	for (int i = 0; i < 8; i++)
		assert_true(i == 3 ? seen[i] == 0 : seen[i] > 10);
	/* no reachable candidate */
	for (int i = 0; i < 8; i++)
		c[i].reachable = false;
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_J, c, 8);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 8, NULL, &end), -1);
	assert_int_equal(end, EXPLORE_END_NO_CANDIDATE);
	/* j: gain below the threshold (N_k = 0 and no seen points: E = 0) */
	c[0].reachable = true;
	sit.n_k = 0;
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_J, c, 8);
	NEAR(c[0].gain_nats, 0.0, 1e-12);
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 8, NULL, &end), -1);
	assert_int_equal(end, EXPLORE_END_LOW_GAIN);
	p.gain_min_nats = -1.0;
	assert_int_equal(explore_select(&p, EXPLORE_STRAT_J, c, 8, NULL, &end), 0);
}

static void test_nmodel_raster(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	p.n_model = EXPLORE_N_RASTER;
	pmap_init(&map, 0.25);
	make_room();
	struct explore_situation sit = {{0, 0}, 360, 8.0, 0.0, 0.0, 0.0, 0.0};
	struct explore_cand c[1];
	memset(c, 0, sizeof(c));
	c[0].q = (struct vec2){3.5, 0.0};
	c[0].c_m = 3.5;
	c[0].reachable = true;
	explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_J, c, 1);
	assert_true(c[0].viewed);
	/* N = N_k * rays reaching unknown / rays */
	NEAR(c[0].n_new, 360.0 * c[0].rays_unknown / 180.0, 1e-9);
	assert_true(c[0].rays_unknown > 0 && c[0].rays_unknown < 180);
}

/*
 * Two views around centres 20 m apart, each with free space to 2 m and a wall at 2 m on
 * its west half; on the east half the first has a one-cell sliver of unknown cells
 * in front of a wall (a gap of a wall line, a shadow: nothing new behind it), the second
 * open unknown space to r_max. Both have the same rays reaching unknown, so the raster
 * model gives them the same N(q); the hit model must give the sliver much less (a ray
 * meets a surface in 0.1 m of unknown with probability 1 - exp(-0.1 / 2)), and the
 * candidate facing open unknown space must win.
 */
static void make_views(void)
{
	raster_init(&ras, 0.1, 10.0, 0.0);
	for (int k = 0; k < 2; k++) {
		double px = 20.0 * k;
		int32_t ox, oy;
		raster_cell_of(&ras, px, 0.0, &ox, &oy);
		for (int32_t y = -45; y <= 45; y++)
			for (int32_t x = -45; x <= 45; x++) {
				struct vec2 c = raster_cell_centre(&ras, ox + x, oy + y);
				double r = hypot(c.x - px, c.y);
				bool east = c.x > px;
				if (r < 2.0)
					raster_set(&ras, ox + x, oy + y, RASTER_FREE);
				else if (!east && r < 2.3)
					raster_set(&ras, ox + x, oy + y, RASTER_OCCUPIED);
				else if (east && k == 0 && r >= 2.1 && r < 2.4)
					raster_set(&ras, ox + x, oy + y, RASTER_OCCUPIED);
			}
	}
}

static void test_nmodel_hit(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	p.r_max_m = 4.0;
	pmap_init(&map, 0.25);
	make_views();
	struct explore_situation sit = {{10, 0}, 360, 8.0, 0.0, 0.0, 2.0, 1.0};
	struct explore_cand c[2];
	for (int m = 0; m < 2; m++) {
		p.n_model = m == 0 ? EXPLORE_N_RASTER : EXPLORE_N_HIT;
		memset(c, 0, sizeof(c));
		for (int k = 0; k < 2; k++) {
			c[k].q = (struct vec2){20.0 * k, 0.0};
			c[k].c_m = 10.0;
			c[k].reachable = true;
		}
		assert_int_equal(explore_score(&map, &ras, &p, &sit, EXPLORE_STRAT_J, c, 2), 2);
		/* the same rays reach unknown from both (the east half, within a ray or two) */
		assert_true(c[0].rays_unknown > 80 && c[0].rays_unknown < 100);
		assert_true(abs((int)c[0].rays_unknown - (int)c[1].rays_unknown) <= 2);
		if (m == 0) {
			/* the raster model cannot tell them apart */
			NEAR(c[0].n_new / c[1].n_new, 1.0, 0.03);
			continue;
		}
		/* hit: about 1 - exp(-L/2) a ray, L ~0.1 m against ~2 m */
		NEAR(c[0].n_new, 360.0 * c[0].unknown_hits / 180.0, 1e-9);
		assert_true(c[0].n_new < 0.15 * c[1].n_new);
		assert_true(c[1].n_new > 0.5 * 360.0 * 0.5 * 0.6);
		int best = -1;
		enum explore_end end;
		best = explore_select(&p, EXPLORE_STRAT_J, c, 2, NULL, &end);
		assert_int_equal(best, 1);
	}
}

/* The free path from the centre of a round room of radius 2 m is about 2 m, every ray
 * meets a surface; where half the rays meet none within r_max it is capped at r_max and
 * the share is a half; with no surface at all r_max and one ray's share. */
static void test_here(void **state)
{
	(void)state;
	make_views();
	struct explore_situation s = {{0, 0}, 100, 8.0, 0.0, 0.0, 0.0, 0.0};
	explore_here(&ras, 4.0, 180, &s);
	NEAR(s.free_path_m, 2.05, 0.1);
	NEAR(s.hit_share, 1.0, 1e-12);
	/* west half: walls at 2 m; east half open to r_max 4: (90 x ~2 m + 90 x 4 m) / 90
	 * hits = 6 m, capped at r_max */
	s.p = (struct vec2){20, 0};
	explore_here(&ras, 4.0, 180, &s);
	NEAR(s.free_path_m, 4.0, 1e-9);
	NEAR(s.hit_share, 0.5, 0.02);
	raster_init(&ras, 0.1, 0.0, 0.0);
	s.p = (struct vec2){0, 0};
	explore_here(&ras, 4.0, 180, &s);
	NEAR(s.free_path_m, 4.0, 1e-12);
	NEAR(s.hit_share, 1.0 / 180.0, 1e-12);
	explore_here(NULL, 3.0, 180, &s);
	NEAR(s.free_path_m, 3.0, 1e-12);
}

/* Few points seen from where the robot stands, because few rays met a surface (an open
 * hall): N(q) counts new points per ray that meets a surface, so N_k scaled by that share
 * is not taken for "nothing to see" (the raster model's N_k x the share of rays). */
static void test_nmodel_hit_sparse(void **state)
{
	(void)state;
	struct explore_params p = defaults();
	p.r_max_m = 4.0;
	p.n_model = EXPLORE_N_HIT;
	pmap_init(&map, 0.25);
	make_views();
	struct explore_cand c[1];
	memset(c, 0, sizeof(c));
	c[0].q = (struct vec2){20.0, 0.0};
	c[0].c_m = 10.0;
	c[0].reachable = true;
	struct explore_situation dense = {{10, 0}, 40, 8.0, 0.0, 0.0, 2.0, 1.0};
	explore_score(&map, &ras, &p, &dense, EXPLORE_STRAT_J, c, 1);
	double n_dense = c[0].n_new;
	struct explore_situation sparse = dense;
	sparse.hit_share = 0.1; /* the same 40 points from a tenth of the rays */
	explore_score(&map, &ras, &p, &sparse, EXPLORE_STRAT_J, c, 1);
	NEAR(c[0].n_new, 10.0 * n_dense, 1e-9 * n_dense);
}

static void test_names(void **state)
{
	(void)state;
	enum explore_strategy s;
	for (int i = 0; i < EXPLORE_STRATEGIES; i++) {
		assert_int_equal(
			explore_strategy_parse(explore_strategy_name((enum explore_strategy)i), &s),
			NBV_OK);
		assert_int_equal(s, i);
	}
	assert_int_equal(explore_strategy_parse("nope", &s), NBV_EINVAL);
	enum explore_generator g;
	assert_int_equal(explore_generator_parse("rim", &g), NBV_OK);
	assert_int_equal(g, EXPLORE_GEN_RIM);
	enum explore_nmodel m;
	assert_int_equal(explore_nmodel_parse("raster", &m), NBV_OK);
	assert_int_equal(m, EXPLORE_N_RASTER);
	assert_int_equal(explore_nmodel_parse("hit", &m), NBV_OK);
	assert_int_equal(m, EXPLORE_N_HIT);
	assert_string_equal(explore_nmodel_name(EXPLORE_N_HIT), "hit");
	assert_string_equal(explore_end_name(EXPLORE_END_CANNOT_TURN), "cannot_turn");
	assert_string_equal(explore_end_name(EXPLORE_END_STEP_LIMIT), "step_limit");
	assert_string_equal(explore_end_name((enum explore_end)99), "?");
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_entropy),           cmocka_unit_test(test_j_hand_case1),
		cmocka_unit_test(test_j_hand_case2),      cmocka_unit_test(test_j_qualitative),
		cmocka_unit_test(test_generators),        cmocka_unit_test(test_baselines),
		cmocka_unit_test(test_random_and_ends),   cmocka_unit_test(test_nmodel_raster),
		cmocka_unit_test(test_nmodel_hit),        cmocka_unit_test(test_here),
		cmocka_unit_test(test_nmodel_hit_sparse), cmocka_unit_test(test_names),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
