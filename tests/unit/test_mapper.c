#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"

/*
 * A tiny ray-cast world of wall segments (the real simulator is sim/; this one keeps
 * the unit test self-contained): a 10 m x 8 m room [-3, 7] x [-4, 4] split by an inner
 * wall at x = 2 from y = -4 up to y = 1 (a 3 m opening above it).
 */
struct seg {
	struct vec2 a, b;
};
static const struct seg room[] = {
	{{-3, -4}, {7, -4}}, {{7, -4}, {7, 4}}, {{7, 4}, {-3, 4}},
	{{-3, 4}, {-3, -4}}, {{2, -4}, {2, 1}},
};
static const struct seg *world = room;
static size_t world_n = sizeof(room) / sizeof(room[0]);

static struct mapper mp;
static struct scan scans[MAPPER_SCANS];
static struct rng noise;
static double noise_m;

static void take_scan(struct scan *s, struct pose2 pose)
{
	scan_init_lms(s, 180, 1.0, 8.0);
	for (unsigned i = 0; i < s->n_beams; i++) {
		double a = pose.theta + scan_beam_angle(s, i);
		struct vec2 o = {pose.x, pose.y}, d = {8.0 * cos(a), 8.0 * sin(a)};
		double best = 2.0;
		for (size_t k = 0; k < world_n; k++) {
			double t;
			if (geom_ray_seg(o, d, world[k].a, world[k].b, &t) && t < best)
				best = t;
		}
		if (best <= 1.0) {
			s->range_m[i] = best * 8.0 + noise_m * rng_gauss(&noise);
			s->status[i] = SCAN_BEAM_OK;
		} else {
			s->status[i] = SCAN_BEAM_NO_ECHO;
		}
	}
}

/* Four scans 90 degrees apart at true pose p; odometry = truth composed with `err`. */
static void observe(struct pose2 p, struct pose2 err, struct pose2 odom[MAPPER_SCANS])
{
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		struct pose2 t = pose_make(p.x, p.y, p.theta + (double)i * GEOM_PI / 2.0);
		take_scan(&scans[i], t);
		odom[i] = pose_compose(err, t);
	}
}

static const struct scan *const scan_ptrs[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2],
							   &scans[3]};

/* RMS distance of the map points to the nearest wall. */
static double map_rms(const struct pmap *m)
{
	double sum = 0;
	for (uint32_t i = 0; i < m->n; i++) {
		struct vec2 p = {m->pts[i].x, m->pts[i].y};
		double best = 1e9;
		for (size_t k = 0; k < world_n; k++) {
			double d2 = geom_seg_dist2(p, world[k].a, world[k].b);
			if (d2 < best)
				best = d2;
		}
		sum += best;
	}
	return m->n ? sqrt(sum / m->n) : 0.0;
}

static struct mapper_params base_params(void)
{
	struct mapper_params p;
	mapper_params_default(&p);
	p.icp_enable = false;
	return p;
}

static void setup_world(const struct seg *w, size_t n)
{
	world = w;
	world_n = n;
	rng_seed(&noise, 3);
	noise_m = 0.0;
}

static void test_params(void **state)
{
	(void)state;
	struct mapper_params p;
	mapper_params_default(&p);
	const char *bad = NULL;
	assert_int_equal(mapper_params_check(&p, &bad), NBV_OK);
	p.robot_radius_m = -1;
	assert_int_equal(mapper_params_check(&p, &bad), NBV_EINVAL);
	assert_string_equal(bad, "robot_radius");
	mapper_params_default(&p);
	p.k_circle = 0;
	assert_int_equal(mapper_params_check(&p, &bad), NBV_EINVAL);
	assert_string_equal(bad, "k_circle");
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_EINVAL);
	enum mapper_motion_model mm;
	assert_int_equal(mapper_motion_parse("planned", &mm), NBV_OK);
	assert_int_equal(mm, MAPPER_MOTION_PLANNED);
	assert_int_equal(mapper_motion_parse("x", &mm), NBV_EINVAL);
}

static void test_chain_length(void **state)
{
	(void)state;
	struct mapper_params p = base_params();
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	/* 126 points on a circle of radius 2 (0.1 m apart), in scrambled order */
	for (int k = 0; k < 126; k++) {
		int i = (k * 37) % 126;
		double a = 2.0 * GEOM_PI * i / 126.0;
		pmap_add(&mp.partial, 2.0 * cos(a), 2.0 * sin(a), 0.01);
	}
	double len = mapper_chain_length(&mp, &mp.partial, (struct vec2){0, 0}, 0.3);
	assert_true(fabs(len - 126.0 * 2.0 * 2.0 * sin(GEOM_PI / 126.0)) < 1e-6);
	/* with gap 0.05 nothing joins */
	assert_true(mapper_chain_length(&mp, &mp.partial, (struct vec2){0, 0}, 0.05) == 0.0);
}

static void test_first_step(void **state)
{
	(void)state;
	setup_world(room, sizeof(room) / sizeof(room[0]));
	struct mapper_params p = base_params();
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	struct mapper_step_result res;
	/* out of order: localize before a partial map exists */
	assert_int_equal(mapper_localize(&mp, &res), NBV_ESTATE);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	assert_int_equal(res.status, NBV_OK);
	assert_int_equal(res.step, 0);
	/* 4 x 181 beams see every direction twice: fusion leaves about one point a beam */
	assert_true(res.partial_points > 250 && res.partial_points < 4 * 181);
	assert_true(res.map_points > 0 && res.map_points <= res.partial_points);
	/* visible wall length from (0,0): ~ 8 + 5 + 5 + 5 + 5 + 1 m plus what the door shows */
	assert_true(res.a_m > 25.0 && res.a_m < 45.0);
	/* free space: the west part (5 x 8 = 40 m^2) and some of the east through the door */
	assert_true(res.free_area_m2 > 38.0 && res.free_area_m2 < 75.0);
	assert_true(map_rms(&mp.global) < 0.005);
	assert_int_equal(res.n_cands, 16);
	/* r_max/2 = 4 m in a 10 m x 8 m room: only (2.83, 2.83), through the door, fits */
	assert_int_equal(res.n_reachable, 1);
	assert_true(res.selected >= 0);
	assert_int_equal(res.end, EXPLORE_END_NONE);
	for (uint32_t i = 0; i < res.n_cands; i++) {
		const struct explore_cand *c = &res.cands[i];
		/* east of the inner wall below the door, or outside the room: rejected */
		if (c->q.x > 1.5 && c->q.y < 1.0)
			assert_false(c->reachable);
		if (c->q.x < -2.5 || fabs(c->q.y) > 3.5)
			assert_false(c->reachable);
		if (c->reachable) {
			assert_int_equal(c->verdict, REACH_OK);
			assert_true(c->gain_nats > 0.0);
			assert_true(c->j < 0.0);
			assert_true(fabs(c->c_m - 4.0) < 1e-9);
		} else {
			assert_true(c->verdict != REACH_OK);
		}
	}
	/* the selection has the lowest J of all reachable */
	const struct explore_cand *s = &res.cands[res.selected];
	for (uint32_t i = 0; i < res.n_cands; i++)
		if (res.cands[i].reachable)
			assert_true(s->j <= res.cands[i].j);
	/* the plan: from the heading of the last scan (-90 deg), turn, then 4 m */
	assert_int_equal(res.motion.n_legs, 1);
	double bearing = atan2(s->q.y, s->q.x);
	assert_true(fabs(res.motion.legs[0].turn_rad - geom_angle_diff(bearing, -GEOM_PI / 2)) <
		    1e-9);
	assert_true(fabs(res.motion.legs[0].dist_m - 4.0) < 1e-9);
	/* odometry equals the world here */
	assert_true(fabs(res.motion.legs[0].to_odom.x - s->q.x) < 1e-9);
}

/* A whole small mission with exact teleports: coverage grows, the map stays exact. */
static void test_mission_small(void **state)
{
	(void)state;
	setup_world(room, sizeof(room) / sizeof(room[0]));
	struct mapper_params p = base_params();
	p.step_limit = 12;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 truth = pose_identity();
	struct mapper_step_result res;
	double area0 = 0;
	unsigned steps = 0;
	for (; steps < 20; steps++) {
		struct pose2 odom[MAPPER_SCANS];
		observe(truth, pose_identity(), odom);
		assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
		if (steps == 0)
			area0 = res.free_area_m2;
		if (res.selected < 0)
			break;
		/* teleport to the candidate, heading of the last leg */
		const struct mapper_leg *l = &res.motion.legs[res.motion.n_legs - 1];
		double heading = truth.theta + 1.5 * GEOM_PI;
		for (unsigned i = 0; i < res.motion.n_legs; i++)
			heading += res.motion.legs[i].turn_rad;
		truth = pose_make(l->to.x, l->to.y, heading);
	}
	assert_true(res.end != EXPLORE_END_NONE);
	assert_true(res.end != EXPLORE_END_ERROR);
	assert_true(steps >= 1);
	/* the room is 80 m^2 less the robot-inaccessible bits; most of it is seen */
	assert_true(res.free_area_m2 > area0);
	assert_true(res.free_area_m2 > 0.9 * 78.0);
	assert_true(map_rms(&mp.global) < 0.005);
}

/*
 * Odometry drifts (each move adds 2 % of its length in x, 1 % in y and 0.02 rad to the
 * odometry error) and ranges carry 1 cm noise. With ICP the pose error stays at the
 * centimetre level and the map sharp; without it the same run is visibly worse.
 */
static double drift_mission(bool icp, double *pose_err, unsigned *steps_out)
{
	setup_world(room, sizeof(room) / sizeof(room[0]));
	noise_m = 0.01;
	struct mapper_params p;
	mapper_params_default(&p);
	p.icp_enable = icp;
	p.step_limit = 8;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 truth = pose_identity(), err = pose_identity();
	struct mapper_step_result res;
	unsigned steps = 0;
	for (; steps < 10; steps++) {
		struct pose2 odom[MAPPER_SCANS];
		observe(truth, err, odom);
		assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
		if (icp && steps > 0)
			assert_true(res.global.ran);
		if (res.selected < 0)
			break;
		const struct mapper_leg *l = &res.motion.legs[res.motion.n_legs - 1];
		double heading = truth.theta + 1.5 * GEOM_PI, len = res.motion.length_m;
		for (unsigned i = 0; i < res.motion.n_legs; i++)
			heading += res.motion.legs[i].turn_rad;
		/* the robot goes where the mapper believes the target is; the map is in the
		 * mapper's world, which is the true world as long as the estimate is good */
		truth = pose_make(l->to.x, l->to.y, heading);
		err = pose_compose(err, pose_make(0.02 * len, 0.01 * len, 0.02));
	}
	struct pose2 est = mp.pose;
	struct pose2 last = pose_make(truth.x, truth.y, truth.theta + 1.5 * GEOM_PI);
	*pose_err = hypot(est.x - last.x, est.y - last.y);
	*steps_out = steps;
	return map_rms(&mp.global);
}

static void test_mission_drift_icp(void **state)
{
	(void)state;
	double e_icp, e_odo;
	unsigned s_icp, s_odo;
	double rms_icp = drift_mission(true, &e_icp, &s_icp);
	double rms_odo = drift_mission(false, &e_odo, &s_odo);
	print_message("drift mission: icp %u steps rms %.4f m pose err %.4f m; odometry %u steps "
		      "rms %.4f m pose err %.4f m\n",
		      s_icp, rms_icp, e_icp, s_odo, rms_odo, e_odo);
	assert_true(s_icp >= 2);
	assert_true(rms_icp < 0.02);
	assert_true(e_icp < 0.05);
	assert_true(rms_odo > rms_icp);
}

/* A featureless corridor (2 m wide, 40 m long): ICP cannot fix the translation along it,
 * the estimate takes it from the prior and the heading from the walls. */
static const struct seg corridor[] = {
	{{-20, -1}, {20, -1}},
	{{-20, 1}, {20, 1}},
	{{-20, -1}, {-20, 1}},
	{{20, -1}, {20, 1}},
};

static void test_partial_heading_in_corridor(void **state)
{
	(void)state;
	setup_world(corridor, sizeof(corridor) / sizeof(corridor[0]));
	noise_m = 0.01;
	struct mapper_params p;
	mapper_params_default(&p);
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	/* odometry over-reports every 90-degree turn by 2 % (0.031 rad) */
	struct pose2 odom[MAPPER_SCANS];
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		take_scan(&scans[i], pose_make(0, 0, (double)i * GEOM_PI / 2.0));
		odom[i] = pose_make(0, 0, (double)i * GEOM_PI / 2.0 * 1.02);
	}
	struct mapper_step_result res;
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, &res), NBV_OK);
	for (unsigned i = 1; i < MAPPER_SCANS; i++) {
		double err = geom_angle_diff(mp.rel[i].theta, (double)i * GEOM_PI / 2.0);
		double odo = geom_angle_diff(odom[i].theta, (double)i * GEOM_PI / 2.0);
		assert_true(res.partial[i - 1].ran);
		assert_true(res.partial[i - 1].ok);
		assert_true(fabs(err) < 0.005);
		assert_true(fabs(odo) > 0.03);
		assert_true(hypot(mp.rel[i].x, mp.rel[i].y) < 0.15);
	}
	/* without ICP the same input keeps the odometry's heading error */
	p.icp_enable = false;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, &res), NBV_OK);
	double worst = 0;
	for (unsigned i = 1; i < MAPPER_SCANS; i++) {
		double err = fabs(geom_angle_diff(mp.rel[i].theta, (double)i * GEOM_PI / 2.0));
		err += hypot(mp.rel[i].x, mp.rel[i].y) / 8.0; /* translation as heading at 8 m */
		worst = fmax(worst, err);
	}
	print_message("corridor: worst odometry error %.4f rad-equivalent\n", worst);
	assert_true(worst > 0.03);
}

/*
 * Two observations in the featureless corridor, 2 m apart along it; odometry reports
 * the move 0.12 m too long, 0.04 m to the side and 0.02 rad turned. ICP is degenerate
 * along the axis: the estimate must take the along-axis position from odometry (no jump
 * to wherever ICP slid) and the cross position and heading from the walls.
 */
static void corridor_two_steps(struct pose2 err, const struct mapper_params *p,
			       struct mapper_step_result *res)
{
	setup_world(corridor, sizeof(corridor) / sizeof(corridor[0]));
	noise_m = 0.01;
	assert_int_equal(mapper_init(&mp, p, pose_identity()), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, res), NBV_OK);
	assert_int_equal(mapper_localize(&mp, res), NBV_OK);
	assert_int_equal(mapper_fuse(&mp, res), NBV_OK);
	/* the robot turns back to heading 0 and drives 2 m; odometry = err (+) truth */
	observe(pose_make(2.0, 0.0, 0.0), err, odom);
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, res), NBV_OK);
	assert_int_equal(mapper_localize(&mp, res), NBV_OK);
}

static void test_corridor_axis_from_odometry(void **state)
{
	(void)state;
	struct mapper_params p;
	mapper_params_default(&p);
	struct mapper_step_result res;
	struct pose2 err = pose_make(0.12, 0.04, 0.02);
	corridor_two_steps(err, &p, &res);
	/* odometry's guess of scan 1 of the second step, and the estimate */
	struct pose2 g = res.global.guess, x = mp.obs_pose;
	print_message("corridor: guess (%.3f %.3f %.4f) estimate (%.3f %.3f %.4f) status %u "
		      "chi2 %.2f\n",
		      g.x, g.y, g.theta, x.x, x.y, x.theta, res.global.status, res.global.chi2);
	assert_true(res.global.ran);
	assert_true(res.global.ok);
	assert_false(res.global.rejected);
	assert_false(res.fuse_skipped);
	assert_int_equal(res.global.status, ICP_DEGENERATE);
	/* along the axis: odometry's value (within 2 cm: grazing beams inform it a little),
	 * not the truth 0.12 m away */
	assert_true(fabs(x.x - g.x) < 0.02);
	assert_true(fabs(x.x - 2.0) > 0.1);
	/* across it and in heading: the walls (truth 0, 0) */
	assert_true(fabs(x.y) < 0.01);
	assert_true(fabs(geom_angle_diff(x.theta, 0.0)) < 0.005);
	assert_true(fabs(g.y) > 0.03);
	/* the posterior knows which is which */
	assert_true(mp.obs_cov[0][0] > 25.0 * mp.obs_cov[1][1]);
	assert_true(sqrt(mp.obs_cov[0][0]) > 0.03);
	/* V0 of the criterion is the posterior's, not the (zero) floor */
	assert_true(mp.v_xy_m > 0.03 && mp.v_theta_rad > 0.0);
	assert_int_equal(mapper_fuse(&mp, &res), NBV_OK);
}

/*
 * A correction the motion cannot explain: the robot is 0.35 m from where odometry says,
 * and the odometry model claims 0.5 % per metre. ICP finds the true pose, the chi-square
 * test rejects it, and the partial map is not fused (M_k and the raster unchanged). With
 * the default model (2 % per metre) the same correction is consistent and fused.
 */
static void wrong_correction(double odo_xy_mpm, struct mapper_step_result *res,
			     uint32_t *points_before, double *area_before)
{
	setup_world(room, sizeof(room) / sizeof(room[0]));
	noise_m = 0.01;
	struct mapper_params p;
	mapper_params_default(&p);
	p.odo_xy_mpm = odo_xy_mpm;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, res), NBV_OK);
	*points_before = mp.global.n;
	*area_before = raster_free_area_m2(&mp.ras);
	/* truth: 1 m east, odometry says 1.35 m (and its frame is the first step's) */
	struct pose2 t = pose_make(1.0, 0.5, 0.0);
	observe(t, pose_identity(), odom);
	for (unsigned i = 0; i < MAPPER_SCANS; i++)
		odom[i] = pose_compose(pose_make(0.35, 0.0, 0.0), odom[i]);
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, res), NBV_OK);
	assert_int_equal(mapper_localize(&mp, res), NBV_OK);
	assert_int_equal(mapper_fuse(&mp, res), NBV_OK);
}

static void test_wrong_correction_not_fused(void **state)
{
	(void)state;
	struct mapper_step_result res;
	uint32_t n0;
	double a0;
	wrong_correction(0.005, &res, &n0, &a0);
	print_message("tight prior: chi2 %.1f rejected %d, map %u -> %u points\n", res.global.chi2,
		      res.global.rejected, n0, mp.global.n);
	assert_true(res.global.ran);
	assert_true(res.global.rejected);
	assert_false(res.global.ok);
	assert_true(res.global.chi2 > mp.prm.chi2_max);
	assert_true(res.fuse_skipped);
	assert_int_equal(res.fused + res.added, 0);
	assert_int_equal(mp.global.n, n0);
	assert_true(raster_free_area_m2(&mp.ras) == a0);
	/* the pose stays the prior's (odometry) */
	assert_memory_equal(&mp.obs_pose, &res.global.guess, sizeof(mp.obs_pose));
	assert_true(fabs(mp.obs_pose.x - 1.35) < 0.02);
	/* ... but as uncertain as the correction asked for: the same one next step passes */
	assert_true(mp.v_xy_m > 0.3);
	/* the default model allows 2 cm/m + turn: 0.35 m after 1.35 m is still a surprise;
	 * a prior of 25 cm/m explains it: ICP's pose is taken and fused */
	wrong_correction(0.25, &res, &n0, &a0);
	print_message("loose prior: chi2 %.1f ok %d, x %.3f\n", res.global.chi2, res.global.ok,
		      mp.obs_pose.x);
	assert_true(res.global.ok);
	assert_false(res.fuse_skipped);
	assert_true(fabs(mp.obs_pose.x - 1.0) < 0.02);
	assert_true(res.fused + res.added > 0);
}

/* ICP's information in a corridor: degenerate (not valid), yet the information is there,
 * with its null direction along the axis. */
static void test_icp_information_degenerate(void **state)
{
	(void)state;
	setup_world(corridor, sizeof(corridor) / sizeof(corridor[0]));
	noise_m = 0.005;
	struct mapper_params p;
	mapper_params_default(&p);
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	take_scan(&scans[0], pose_identity());
	size_t n = scan_to_points(&scans[0], NULL, mp.pts, SCAN_MAX_BEAMS, NULL);
	for (size_t i = 0; i < n; i++)
		(void)pmap_add(&mp.partial, mp.pts[i].x, mp.pts[i].y, 0.01);
	take_scan(&scans[1], pose_make(0.5, 0.0, 0.0));
	n = scan_to_points(&scans[1], NULL, mp.pts, SCAN_MAX_BEAMS, NULL);
	struct icp_result r;
	int rc = icp_align(&mp.partial, mp.pts, n, pose_make(0.5, 0.02, 0.01), &p.icp, &mp.icpws,
			   &r);
	assert_int_equal(rc, NBV_EDEGEN);
	assert_false(r.valid);
	assert_int_equal(r.status, ICP_DEGENERATE);
	assert_true(r.has_info);
	/* y and theta: well informed (sd below 5 mm / 2 mrad); x: next to nothing */
	assert_true(r.info[1][1] > 1.0 / (0.005 * 0.005));
	assert_true(r.info[2][2] > 1.0 / (0.002 * 0.002));
	assert_true(r.info[0][0] < 1e-3 * r.info[1][1]);
	assert_true(fabs(r.info[0][1] - r.info[1][0]) <= 1e-9 * r.info[1][1]);
}

/* Same seed, same input: bit-identical estimates and maps. */
static void test_deterministic(void **state)
{
	(void)state;
	double e1, e2;
	unsigned s1, s2;
	double r1 = drift_mission(true, &e1, &s1);
	struct pose2 p1 = mp.pose;
	uint32_t n1 = mp.global.n;
	double v1 = mp.v_xy_m;
	double r2 = drift_mission(true, &e2, &s2);
	assert_int_equal(s1, s2);
	assert_int_equal(n1, mp.global.n);
	assert_true(r1 == r2 && e1 == e2 && v1 == mp.v_xy_m);
	assert_memory_equal(&p1, &mp.pose, sizeof(p1));
}

/* A 5 m x 5 m room with a 1.2 m door east into a 3 m wide, 20 m long corridor: every
 * circle candidate 4 m from the room's north-west corner is outside the room or behind
 * a wall, so without the far-frontier goals the mission ends at the door (low gain or
 * no candidate); with them it follows the corridor. */
static const struct seg long_corr[] = {
	{{-2.5, -2.5}, {2.5, -2.5}}, {{-2.5, 2.5}, {2.5, 2.5}},   {{-2.5, -2.5}, {-2.5, 2.5}},
	{{2.5, -2.5}, {2.5, -0.6}},  {{2.5, 0.6}, {2.5, 2.5}},    {{2.5, -1.5}, {22.5, -1.5}},
	{{2.5, 1.5}, {22.5, 1.5}},   {{22.5, -1.5}, {22.5, 1.5}},
};

static unsigned run_corridor(uint32_t far_k, double *x_reached, enum explore_end *end)
{
	setup_world(long_corr, sizeof(long_corr) / sizeof(long_corr[0]));
	struct mapper_params p = base_params();
	p.far_k = far_k;
	p.n_model = EXPLORE_N_RASTER;
	p.step_limit = 20;
	struct pose2 truth = pose_make(-1.5, 1.8, 0.0); /* north-west corner of the room */
	assert_int_equal(mapper_init(&mp, &p, truth), NBV_OK);
	struct mapper_step_result res;
	unsigned far_used = 0;
	*x_reached = 0;
	for (unsigned steps = 0; steps < 20; steps++) {
		struct pose2 odom[MAPPER_SCANS];
		observe(truth, pose_identity(), odom);
		assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
		if (res.selected < 0)
			break;
		far_used += res.cands[res.selected].far ? 1u : 0u;
		const struct mapper_leg *l = &res.motion.legs[res.motion.n_legs - 1];
		truth = pose_make(l->to.x, l->to.y, 0.0);
		*x_reached = fmax(*x_reached, truth.x);
		/* every waypoint of the plan is inside the building, clear of the walls */
		for (unsigned i = 0; i < res.motion.n_legs; i++) {
			struct vec2 w = res.motion.legs[i].to;
			bool in_room = fabs(w.x) < 2.05 && fabs(w.y) < 2.05;
			bool in_corr = w.x > 2.0 && w.x < 22.05 && fabs(w.y) < 1.05;
			assert_true(in_room || in_corr);
		}
	}
	*end = res.end;
	return far_used;
}

static void test_far_frontiers(void **state)
{
	(void)state;
	double x_far, x_local;
	enum explore_end e_far, e_local;
	unsigned used = run_corridor(16, &x_far, &e_far);
	run_corridor(0, &x_local, &e_local);
	print_message("corridor: far goals used %u, reached x %.1f m (%s); without: %.1f m (%s)\n",
		      used, x_far, explore_end_name(e_far), x_local, explore_end_name(e_local));
	assert_true(used >= 1);
	assert_true(x_far > 10.0);
	assert_true(x_local < 5.0); /* stuck in or at the door of the room */
	assert_true(x_far > x_local + 10.0);
	assert_true(e_local == EXPLORE_END_NO_CANDIDATE || e_local == EXPLORE_END_LOW_GAIN);
	assert_true(e_far != EXPLORE_END_ERROR);
}

static void test_map_full(void **state)
{
	(void)state;
	setup_world(room, sizeof(room) / sizeof(room[0]));
	struct mapper_params p = base_params();
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	assert_int_equal(pmap_set_capacity(&mp.global, 100), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	struct mapper_step_result res;
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_EFULL);
	assert_int_equal(res.status, NBV_EFULL);
	assert_int_equal(res.end, EXPLORE_END_MAP_FULL);
	assert_int_equal(res.selected, -1);
	assert_int_equal(mp.global.n, 100);
	assert_true(res.dropped > 0);
	assert_int_equal(res.motion.n_legs, 0);
}

static void test_step_limit_and_turn(void **state)
{
	(void)state;
	setup_world(room, sizeof(room) / sizeof(room[0]));
	struct mapper_params p = base_params();
	p.step_limit = 1;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	struct mapper_step_result res;
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	assert_int_equal(res.end, EXPLORE_END_STEP_LIMIT);
	assert_int_equal(res.selected, -1);
	assert_true(res.map_points > 0); /* the last observation is still merged */
	/* a wall 0.25 m from the robot, inside its disc (default radius 0.30 m): it cannot
	 * turn */
	p.step_limit = 10;
	assert_true(p.robot_radius_m > 0.25);
	assert_int_equal(mapper_init(&mp, &p, pose_make(-2.75, 0, 0)), NBV_OK);
	observe(pose_make(-2.75, 0, 0), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	assert_int_equal(res.end, EXPLORE_END_CANNOT_TURN);
	assert_string_equal(explore_end_name(res.end), "cannot_turn");
}

/*
 * Nothing within r_max (the middle of a big hall): an honest observation, never an
 * error. The first step gives an empty map with free space from the beams without echo;
 * a later one falls back to odometry for the alignment (recorded as a failed ICP run),
 * still frees space and still scores candidates.
 */
static void test_no_echo_at_all(void **state)
{
	(void)state;
	static const struct seg nothing[1] = {{{100, 100}, {101, 100}}};
	struct mapper_params p = base_params();
	p.icp_enable = true;
	struct pose2 odom[MAPPER_SCANS];
	struct mapper_step_result res;
	/* first step in the void */
	setup_world(nothing, 1);
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	observe(pose_identity(), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	assert_int_equal(res.status, NBV_OK);
	assert_int_not_equal(res.end, EXPLORE_END_ERROR);
	assert_int_equal(res.partial_points, 0);
	assert_int_equal(res.map_points, 0);
	assert_true(res.free_area_m2 > 0.0);
	/* a step with walls, then one more in the void 1 m on */
	setup_world(room, sizeof(room) / sizeof(room[0]));
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	observe(pose_identity(), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	uint32_t points = res.map_points;
	double free_m2 = res.free_area_m2;
	assert_true(points > 0);
	setup_world(nothing, 1);
	observe(pose_make(0.5, 0.5, 0.3), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, &res), NBV_OK);
	assert_int_equal(res.status, NBV_OK);
	assert_int_not_equal(res.end, EXPLORE_END_ERROR);
	assert_int_equal(res.partial_points, 0);
	assert_true(res.global.ran);
	assert_false(res.global.ok);
	assert_int_equal(res.global.status, ICP_EMPTY);
	assert_true(res.global.result.x == res.global.guess.x &&
		    res.global.result.y == res.global.guess.y &&
		    res.global.result.theta == res.global.guess.theta);
	assert_true(fabs(res.pose.x - 0.5) < 1e-9 && fabs(res.pose.y - 0.5) < 1e-9);
	assert_int_equal(res.map_points, points);
	assert_true(res.free_area_m2 >= free_m2);
	assert_true(res.n_cands > 0);
}

/*
 * Sparse pillars (0.4 m squares, nothing else within range): ICP's information on the
 * few faces it sees is millimetres whether the pairing is right or not.
 */
static const struct seg pillars[] = {
	{{-2.2, 2.3}, {-1.8, 2.3}},   {{-1.8, 2.3}, {-1.8, 2.7}},   {{-1.8, 2.7}, {-2.2, 2.7}},
	{{-2.2, 2.7}, {-2.2, 2.3}},   {{1.8, 2.3}, {2.2, 2.3}},     {{2.2, 2.3}, {2.2, 2.7}},
	{{2.2, 2.7}, {1.8, 2.7}},     {{1.8, 2.7}, {1.8, 2.3}},     {{4.8, -2.2}, {5.2, -2.2}},
	{{5.2, -2.2}, {5.2, -1.8}},   {{5.2, -1.8}, {4.8, -1.8}},   {{4.8, -1.8}, {4.8, -2.2}},
	{{-1.2, -3.2}, {-0.8, -3.2}}, {{-0.8, -3.2}, {-0.8, -2.8}}, {{-0.8, -2.8}, {-1.2, -2.8}},
	{{-1.2, -2.8}, {-1.2, -3.2}}, {{3.3, 0.8}, {3.7, 0.8}},     {{3.7, 0.8}, {3.7, 1.2}},
	{{3.7, 1.2}, {3.3, 1.2}},     {{3.3, 1.2}, {3.3, 0.8}},
};

static void pillar_two_steps(struct pose2 truth, struct pose2 err, bool check,
			     struct mapper_step_result *res)
{
	setup_world(pillars, sizeof(pillars) / sizeof(pillars[0]));
	noise_m = 0.01;
	struct mapper_params p;
	mapper_params_default(&p);
	p.corr_check = check;
	p.odo_xy_mpm = 0.06;
	assert_int_equal(mapper_init(&mp, &p, pose_identity()), NBV_OK);
	struct pose2 odom[MAPPER_SCANS];
	observe(pose_identity(), pose_identity(), odom);
	assert_int_equal(mapper_step(&mp, scan_ptrs, odom, res), NBV_OK);
	observe(truth, pose_identity(), odom);
	for (unsigned i = 0; i < MAPPER_SCANS; i++)
		odom[i] = pose_compose(err, odom[i]);
	assert_int_equal(mapper_build_partial(&mp, scan_ptrs, odom, res), NBV_OK);
	assert_int_equal(mapper_localize(&mp, res), NBV_OK);
}

/*
 * A wrong minimum the chi-square test cannot see: odometry is 0.40, 0.40 m and 0.04 rad
 * off after a 1.5 m move, and the prior (6 cm per metre) is wide. ICP from the guess pairs
 * the few pillar faces it sees with the wrong ones, 15 cm from the truth, claims
 * millimetres and passes the test (chi2 13.8 < 16.27): without the check it is fused.
 * With it, that pose scores well below the best pose the correlative matcher finds in the
 * prior window, ICP from that peak finds no consistent pose, and nothing is fused.
 */
static void test_sparse_pillars_wrong_minimum(void **state)
{
	(void)state;
	struct mapper_step_result res;
	struct pose2 truth = pose_make(1.5, 0.3, 0.0), err = pose_make(0.40, 0.40, 0.04);
	pillar_two_steps(truth, err, false, &res);
	double off = hypot(mp.obs_pose.x - truth.x, mp.obs_pose.y - truth.y);
	print_message("pillars, no check: ok %d chi2 %.1f, %.3f m off\n", res.global.ok,
		      res.global.chi2, off);
	assert_true(res.global.ok);
	assert_true(res.global.chi2 <= mp.prm.chi2_max);
	assert_true(off > 0.1);
	assert_false(res.fuse_skipped);
	pillar_two_steps(truth, err, true, &res);
	print_message("pillars, check: ok %d rejected %d inconsistent %d ratio %.2f\n",
		      res.global.ok, res.global.rejected, res.global.inconsistent,
		      res.global.corr_ratio);
	assert_false(res.global.ok);
	assert_true(res.global.rejected);
	assert_true(res.global.inconsistent);
	assert_true(res.global.corr_checked);
	assert_true(res.global.corr_ratio < 0.85);
	assert_true(res.fuse_skipped);
	uint32_t n0 = mp.global.n;
	assert_int_equal(mapper_fuse(&mp, &res), NBV_OK);
	assert_int_equal(mp.global.n, n0);
	assert_int_equal(res.fused + res.added, 0);
}

/* The check leaves a right minimum alone: a 5 cm / 0.02 rad error is corrected, to the
 * same pose as without the check. */
static void test_sparse_pillars_right_minimum(void **state)
{
	(void)state;
	struct mapper_step_result res;
	struct pose2 truth = pose_make(1.5, 0.3, 0.0), err = pose_make(0.05, -0.05, 0.02);
	pillar_two_steps(truth, err, false, &res);
	struct pose2 plain = mp.obs_pose;
	pillar_two_steps(truth, err, true, &res);
	double off = hypot(mp.obs_pose.x - truth.x, mp.obs_pose.y - truth.y);
	print_message("pillars, small error: ok %d ratio %.2f, %.3f m off\n", res.global.ok,
		      res.global.corr_ratio, off);
	assert_true(res.global.ok);
	assert_true(res.global.corr_checked);
	assert_true(res.global.corr_ratio >= 0.85);
	assert_true(off < 0.03);
	assert_memory_equal(&mp.obs_pose, &plain, sizeof(plain));
	assert_false(res.fuse_skipped);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_params),
		cmocka_unit_test(test_chain_length),
		cmocka_unit_test(test_first_step),
		cmocka_unit_test(test_mission_small),
		cmocka_unit_test(test_map_full),
		cmocka_unit_test(test_mission_drift_icp),
		cmocka_unit_test(test_partial_heading_in_corridor),
		cmocka_unit_test(test_corridor_axis_from_odometry),
		cmocka_unit_test(test_wrong_correction_not_fused),
		cmocka_unit_test(test_icp_information_degenerate),
		cmocka_unit_test(test_deterministic),
		cmocka_unit_test(test_far_frontiers),
		cmocka_unit_test(test_step_limit_and_turn),
		cmocka_unit_test(test_no_echo_at_all),
		cmocka_unit_test(test_sparse_pillars_wrong_minimum),
		cmocka_unit_test(test_sparse_pillars_right_minimum),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
