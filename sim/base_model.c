#include "sim/base_model.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void sim_base_params_exact(struct sim_base_params *p)
{
	memset(p, 0, sizeof(*p));
	p->dt_s = SIM_BASE_DT_S;
	p->v_max_mps = 0.5;
	p->omega_max_radps = 1.0;
	p->a_max_mps2 = 0.5;
	p->alpha_max_radps2 = 1.5;
	p->quick_stop_mps2 = 2.0;
	p->wheel_radius_m = 0.12;
	p->track_m = 0.60;
	p->robot_radius_m = 0.30;
}

void sim_base_params_default(struct sim_base_params *p)
{
	sim_base_params_exact(p);
	p->scale_dist = 0.005;
	p->scale_turn = 0.005;
	p->bias_turn_rad_per_m = 0.002;
	p->sigma_dist_m_per_m = 0.01;
	p->sigma_turn_rad_per_rad = 0.01;
	p->sigma_turn_rad_per_m = 0.005;
}

static bool pos(double x)
{
	return x > 0.0 && isfinite(x);
}

static bool nonneg(double x)
{
	return x >= 0.0 && isfinite(x);
}

int sim_base_params_check(const struct sim_base_params *p)
{
	if (!p || !pos(p->dt_s) || p->dt_s > 1.0 || !pos(p->v_max_mps) ||
	    !pos(p->omega_max_radps) || !pos(p->a_max_mps2) || !pos(p->alpha_max_radps2) ||
	    !pos(p->quick_stop_mps2) || !pos(p->wheel_radius_m) || !pos(p->track_m) ||
	    !nonneg(p->robot_radius_m))
		return NBV_EINVAL;
	if (!isfinite(p->scale_dist) || fabs(p->scale_dist) >= 0.5 || !isfinite(p->scale_turn) ||
	    fabs(p->scale_turn) >= 0.5 || !isfinite(p->bias_turn_rad_per_m) ||
	    !nonneg(p->sigma_dist_m_per_m) || !nonneg(p->sigma_turn_rad_per_rad) ||
	    !nonneg(p->sigma_turn_rad_per_m))
		return NBV_EINVAL;
	return NBV_OK;
}

int sim_base_model_init(struct sim_base_model *m, const struct sim_base_params *p, uint64_t seed,
			struct pose2 start)
{
	if (!m || sim_base_params_check(p) != NBV_OK)
		return NBV_EINVAL;
	memset(m, 0, sizeof(*m));
	m->p = *p;
	rng_seed(&m->rng, seed);
	m->truth = pose_make(start.x, start.y, geom_angle_norm(start.theta));
	m->odom = pose_identity();
	return NBV_OK;
}

static double clampd(double x, double lim)
{
	return x > lim ? lim : (x < -lim ? -lim : x);
}

int sim_base_model_command(struct sim_base_model *m, double v_mps, double omega_radps)
{
	if (!m || !isfinite(v_mps) || !isfinite(omega_radps))
		return NBV_EINVAL;
	m->v_cmd_mps = clampd(v_mps, m->p.v_max_mps);
	m->omega_cmd_radps = clampd(omega_radps, m->p.omega_max_radps);
	return NBV_OK;
}

int sim_base_model_command_wheels(struct sim_base_model *m, double left_mps, double right_mps)
{
	if (!m)
		return NBV_EINVAL;
	return sim_base_model_command(m, 0.5 * (left_mps + right_mps),
				      (right_mps - left_mps) / m->p.track_m);
}

static double approach(double cur, double target, double max_delta)
{
	double d = target - cur;
	return cur + clampd(d, max_delta);
}

/* Exact arc integration of a constant (ds, dth) step. */
static struct pose2 arc(struct pose2 p, double ds, double dth)
{
	double c = fabs(dth) < 1e-9 ? 1.0 - dth * dth / 6.0 : sin(dth / 2.0) / (dth / 2.0);
	double h = p.theta + dth / 2.0;
	return pose_make(p.x + ds * c * cos(h), p.y + ds * c * sin(h),
			 geom_angle_norm(p.theta + dth));
}

void sim_base_model_step(struct sim_base_model *m, const struct sim_world *world, double decel_mps2)
{
	const struct sim_base_params *p = &m->p;
	double dt = p->dt_s;
	double a = decel_mps2 > 0.0 ? decel_mps2 : p->a_max_mps2;
	/* the turn limit scales with the linear one, so a quick stop also stops turning */
	double al = decel_mps2 > 0.0 ? decel_mps2 / p->a_max_mps2 * p->alpha_max_radps2
				     : p->alpha_max_radps2;
	double v0 = m->v_mps, w0 = m->omega_radps;
	double v1 = approach(v0, m->v_cmd_mps, a * dt);
	double w1 = approach(w0, m->omega_cmd_radps, al * dt);
	/* trapezoidal speed profile within the step */
	double ds = 0.5 * (v0 + v1) * dt, dth = 0.5 * (w0 + w1) * dt;
	struct pose2 next = arc(m->truth, ds, dth);
	m->blocked = false;
	if (world && p->robot_radius_m > 0.0 && (ds != 0.0 || dth != 0.0)) {
		double r = p->robot_radius_m;
		struct vec2 pn = {next.x, next.y}, pc = {m->truth.x, m->truth.y};
		double dn = sim_world_obstacle_dist(world, pn, r);
		if (dn < r) {
			double dc = sim_world_obstacle_dist(world, pc, r);
			if (!(dn >= dc)) {
				/* would press into the obstacle: refuse, stop the wheels */
				m->blocked = true;
				m->collisions++;
				v1 = w1 = 0.0;
				ds = dth = 0.0;
				next = m->truth;
			}
		}
	}
	m->v_mps = v1;
	m->omega_radps = w1;
	m->truth = next;
	m->dist_m += fabs(ds);
	m->turn_rad += fabs(dth);

	double dso = ds * (1.0 + p->scale_dist);
	double dtho = dth * (1.0 + p->scale_turn) + p->bias_turn_rad_per_m * ds;
	/* draw every step (even standing still) so the sequence is independent of motion */
	double n1 = rng_gauss(&m->rng), n2 = rng_gauss(&m->rng);
	dso += p->sigma_dist_m_per_m * sqrt(fabs(ds)) * n1;
	dtho += sqrt(p->sigma_turn_rad_per_rad * p->sigma_turn_rad_per_rad * fabs(dth) +
		     p->sigma_turn_rad_per_m * p->sigma_turn_rad_per_m * fabs(ds)) *
		n2;
	m->odom = arc(m->odom, dso, dtho);
	m->odom_v_mps = dso / dt;
	m->odom_omega_radps = dtho / dt;
	m->wheel_left_m += dso - 0.5 * p->track_m * dtho;
	m->wheel_right_m += dso + 0.5 * p->track_m * dtho;
	m->steps++;
	m->t_s = (double)m->steps * dt;
}

void sim_base_model_teleport(struct sim_base_model *m, struct pose2 truth)
{
	m->truth = pose_make(truth.x, truth.y, geom_angle_norm(truth.theta));
}
