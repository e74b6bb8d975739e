#include "sim/mission.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

#define ODOM_TIMEOUT_MS 1000u
#define REST_MPS        0.005 /* "at rest" before a scan: |v| and |omega| below these */
#define REST_RADPS      0.01
#define HEADING_TOL_RAD 0.002 /* rotation done */
#define POS_TOL_M       0.005 /* straight move done */
#define BRAKE_ACC       0.4   /* tuning: planned deceleration, below the base's limits */
#define BRAKE_ALPHA     1.0
#define KP_LIN          2.0 /* tuning: proportional tail, 1/s */
#define KP_ANG          3.0
#define K_HEADING       2.0 /* tuning: heading hold while driving, (rad/s)/rad */

void sim_mission_params_default(struct sim_mission_params *p)
{
	p->max_steps = 200;
	p->v_mps = 0.5;
	p->omega_radps = 0.8;
	p->move_timeout_s = 60.0;
	p->coverage_mark = 0.9;
}

struct run {
	struct sim *s;
	struct base base;
	struct base_odom odom;
	struct pose2 last_truth;
	double dist_m;
	const struct sim_mission_params *mp;
};

static int cycle(struct run *r, double v, double w)
{
	int rc = base_set_velocity(&r->base, v, w);
	if (rc == NBV_OK)
		rc = base_read_odom(&r->base, &r->odom, ODOM_TIMEOUT_MS);
	struct pose2 t = sim_true_pose(r->s);
	r->dist_m += hypot(t.x - r->last_truth.x, t.y - r->last_truth.y);
	r->last_truth = t;
	return rc;
}

static bool at_rest(const struct base_odom *o)
{
	return fabs(o->v_mps) < REST_MPS && fabs(o->omega_radps) < REST_RADPS;
}

/* Upper bound on cycles of one move: the timeout at the fastest plausible rate (1 kHz). */
static uint32_t max_cycles(const struct run *r)
{
	double c = r->mp->move_timeout_s * 1000.0;
	return c > 1e7 ? 10000000u : (uint32_t)c;
}

static int rotate_to(struct run *r, double heading_rad)
{
	double t0 = r->odom.t_s;
	for (uint32_t i = 0, n = max_cycles(r); i < n; i++) {
		double err = geom_angle_diff(heading_rad, r->odom.pose.theta);
		if (fabs(err) < HEADING_TOL_RAD && at_rest(&r->odom))
			return NBV_OK;
		if (r->odom.t_s - t0 > r->mp->move_timeout_s)
			break;
		double a = fabs(err);
		double w = fmin(fmin(r->mp->omega_radps, KP_ANG * a), sqrt(2.0 * BRAKE_ALPHA * a));
		int rc = cycle(r, 0.0, err < 0 ? -w : w);
		if (rc != NBV_OK)
			return rc;
	}
	base_stop(&r->base);
	return NBV_ETIMEDOUT;
}

static int drive_to(struct run *r, struct vec2 target)
{
	double t0 = r->odom.t_s;
	for (uint32_t i = 0, n = max_cycles(r); i < n; i++) {
		double th = r->odom.pose.theta;
		double dx = target.x - r->odom.pose.x, dy = target.y - r->odom.pose.y;
		double along = dx * cos(th) + dy * sin(th), lat = -dx * sin(th) + dy * cos(th);
		if (fabs(along) < POS_TOL_M && at_rest(&r->odom))
			return NBV_OK;
		if (r->odom.t_s - t0 > r->mp->move_timeout_s)
			break;
		double a = fabs(along);
		double v = fmin(fmin(r->mp->v_mps, KP_LIN * a), sqrt(2.0 * BRAKE_ACC * a));
		double w = 0.0;
		if (a > 0.1) /* hold the line to the target; near it, just stop */
			w = fmax(-0.3, fmin(0.3, K_HEADING * atan2(lat, a)));
		int rc = cycle(r, along < 0 ? -v : v, w);
		if (rc != NBV_OK)
			return rc;
	}
	base_stop(&r->base);
	return NBV_ETIMEDOUT;
}

/* Settle, then read one fresh odometry sample. */
static int settle(struct run *r)
{
	for (uint32_t i = 0; i < 1000u; i++) {
		int rc = cycle(r, 0.0, 0.0);
		if (rc != NBV_OK)
			return rc;
		if (at_rest(&r->odom))
			return NBV_OK;
	}
	return NBV_ETIMEDOUT;
}

static void finish(struct run *r, struct mapper *m, struct sim_mission_result *out)
{
	const struct sim_world *w = sim_world_of(r->s);
	out->distance_m = r->dist_m;
	out->coverage = sim_coverage_fraction(r->s);
	out->map_points = m->global.n;
	out->est_free_area_m2 = raster_free_area_m2(&m->ras);
	sim_map_error_pmap(w, &m->global, &out->map_err);
	struct sim_completeness c;
	memset(&c, 0, sizeof(c));
	if (sim_completeness_pmap(w, sim_coverage(r->s), &m->global, SIM_COMPLETENESS_TOL_M, &c) ==
	    NBV_OK)
		out->completeness = c.fraction;
	struct sim_pose_error pe = sim_pose_error(m->pose, sim_true_pose(r->s));
	out->pose_err_m = pe.dist_m;
	out->pose_err_rad = pe.dtheta_rad;
	out->collisions = sim_collisions(r->s);
	out->sim_time_s = sim_time_s(r->s);
}

int sim_mission_run(struct sim *s, struct mapper *m, const struct mapper_params *prm,
		    const struct sim_mission_params *mp, struct sim_mission_result *out,
		    sim_mission_step_fn fn, void *ctx)
{
	if (!s || !m || !prm || !mp || !out)
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	out->dist_to_mark_m = -1.0;
	struct run r = {s, sim_base(s), {{0, 0, 0}, 0, 0, 0}, sim_true_pose(s), 0.0, mp};
	struct scanner sc = sim_scanner(s);
	int rc = mapper_init(m, prm, sim_true_pose(s));
	if (rc == NBV_OK)
		rc = base_enable(&r.base);
	if (rc == NBV_OK)
		rc = scanner_start(&sc);
	if (rc == NBV_OK)
		rc = settle(&r);
	struct scan scans[MAPPER_SCANS];
	const struct scan *sp[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2], &scans[3]};
	struct mapper_step_result res;
	uint32_t max_steps =
		mp->max_steps < SIM_MISSION_MAX_STEPS ? mp->max_steps : SIM_MISSION_MAX_STEPS;
	for (uint32_t step = 0; rc == NBV_OK && step < max_steps; step++) {
		/* four scans 90 degrees apart, at rest */
		struct pose2 odom[MAPPER_SCANS];
		double h0 = r.odom.pose.theta;
		for (unsigned i = 0; rc == NBV_OK && i < MAPPER_SCANS; i++) {
			if (i > 0)
				rc = rotate_to(&r, geom_angle_norm(h0 + (double)i * GEOM_PI / 2.0));
			if (rc == NBV_OK)
				rc = settle(&r);
			odom[i] = r.odom.pose;
			if (rc == NBV_OK)
				rc = scanner_read(&sc, &scans[i], ODOM_TIMEOUT_MS);
		}
		if (rc != NBV_OK)
			break;
		rc = mapper_step(m, sp, odom, &res);
		out->steps = step + 1u;
		out->end = res.end;
		out->icp_fallbacks += res.global.ran && !res.global.ok ? 1u : 0u;
		double cov = sim_coverage_fraction(s);
		if (out->dist_to_mark_m < 0.0 && cov >= mp->coverage_mark)
			out->dist_to_mark_m = r.dist_m;
		struct sim_pose_error pe = sim_pose_error(m->pose, sim_true_pose(s));
		if (pe.dist_m > out->max_pose_err_m)
			out->max_pose_err_m = pe.dist_m;
		if (fn) {
			struct sim_mission_step st = {step, &res, cov, r.dist_m, pe.dist_m};
			fn(ctx, &st);
		}
		if (rc == NBV_EFULL) {
			rc = NBV_OK; /* a mission end the mapper reported (res.end = map_full) */
			break;
		}
		if (rc != NBV_OK || res.selected < 0)
			break;
		/* the plan's legs, closed-loop on odometry: rotate to face each point, drive */
		for (unsigned i = 0; rc == NBV_OK && i < res.motion.n_legs; i++) {
			struct vec2 t = res.motion.legs[i].to_odom;
			double dx = t.x - r.odom.pose.x, dy = t.y - r.odom.pose.y;
			if (hypot(dx, dy) > POS_TOL_M)
				rc = rotate_to(&r, atan2(dy, dx));
			if (rc == NBV_OK)
				rc = drive_to(&r, t);
		}
		if (rc == NBV_ETIMEDOUT) {
			/* The move did not end: the base model stopped the robot at an obstacle the
			 * map put elsewhere (a localization error). Observe from where it stands.
			 */
			out->blocked_moves++;
			rc = settle(&r);
		}
	}
	base_stop(&r.base);
	out->status = rc;
	finish(&r, m, out);
	return rc;
}
