#include "core/mapper.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

static void m3_zero(double a[3][3])
{
	memset(a, 0, sizeof(double[3][3]));
}

static const char *const motion_names[] = {"straight", "planned"};
static const char *const align_names[] = {"plain", "trimmed"};

const char *mapper_align_name(enum mapper_align a)
{
	return (unsigned)a < 2u ? align_names[a] : "?";
}

int mapper_align_parse(const char *name, enum mapper_align *out)
{
	for (unsigned i = 0; name && i < 2u; i++) {
		if (strcmp(name, align_names[i]) == 0) {
			*out = (enum mapper_align)i;
			return NBV_OK;
		}
	}
	return NBV_EINVAL;
}

const char *mapper_motion_name(enum mapper_motion_model mm)
{
	return (unsigned)mm < 2u ? motion_names[mm] : "?";
}

int mapper_motion_parse(const char *name, enum mapper_motion_model *out)
{
	for (unsigned i = 0; name && i < 2u; i++) {
		if (strcmp(name, motion_names[i]) == 0) {
			*out = (enum mapper_motion_model)i;
			return NBV_OK;
		}
	}
	return NBV_EINVAL;
}

void mapper_params_default(struct mapper_params *p)
{
	memset(p, 0, sizeof(*p));
	p->r_max_m = 8.0;
	p->sigma_m = 0.01;
	p->sigma_min_m = 0.002;
	p->d_fuse_m = 0.08;
	p->pmap_cell_m = PMAP_DEFAULT_CELL_M;
	p->raster_cell_m = RASTER_DEFAULT_CELL_M;
	p->noecho_free_m = 8.0;
	p->icp_enable = true;
	icp_params_default(&p->icp, p->r_max_m, p->sigma_m);
	p->fuse_passes = 8;
	p->align = MAPPER_ALIGN_TRIMMED;
	p->overlap_m = 0.5;
	p->trim_keep = 0.8;
	p->fine_d_max_m = 0.2;
	p->partial_max_dxy_m = 0.15;
	p->global_max_dxy_m = 0.5;
	p->max_dtheta_rad = 0.2;
	p->chi2_max = 16.27;
	p->corr_init = true;
	p->corr_check = false;
	p->corr_spread = false;
	p->odo_xy_mpm = 0.02;
	p->odo_theta_radpm = 0.005;
	p->odo_theta_radprad = 0.02;
	p->odo_xy_mprad = 0.001;
	p->strategy = EXPLORE_STRAT_J;
	p->generator = EXPLORE_GEN_CIRCLE;
	p->k_circle = 16;
	p->k_rim = 32;
	p->p_m = 100.0;
	p->k_theta_radpm = 0.02;
	p->k_xy_mpm = 0.02;
	p->v0_theta_rad = 0.0;
	p->v0_xy_m = 0.0;
	p->lambda_perm = 0.2;
	p->gain_min_nats = 10.0;
	p->gb_area_min_m2 = 1.0;
	p->view_rays = 180;
	p->n_model = EXPLORE_N_RASTER;
	p->chain_gap_m = 0.3;
	p->robot_radius_m = 0.30;
	p->margin_m = 0.10;
	p->free_halfwidth_m = 0.20;
	p->motion = MAPPER_MOTION_STRAIGHT;
	p->plan_cell_m = 0.05;
	p->plan_clear_weight = 2.0;
	p->plan_clear_decay_m = 0.3;
	p->far_k = 16;
	p->far_sep_m = 2.0;
	p->loop_enable = false;
	p->loop_min_hops = 6;
	p->loop_inject = 0;
	p->step_limit = 200;
	p->seed = 1;
}

#define CHECK(cond, name)                                                                          \
	do {                                                                                       \
		if (!(cond)) {                                                                     \
			if (bad_name)                                                              \
				*bad_name = (name);                                                \
			return NBV_EINVAL;                                                         \
		}                                                                                  \
	} while (0)

int mapper_params_check(const struct mapper_params *p, const char **bad_name)
{
	if (!p)
		return NBV_EINVAL;
	CHECK(p->r_max_m > 0.0 && p->r_max_m <= 81.83, "r_max");
	CHECK(p->sigma_m > 0.0 && p->sigma_m < 1.0, "sigma");
	CHECK(p->sigma_min_m > 0.0 && p->sigma_min_m <= p->sigma_m, "sigma_min");
	CHECK(p->d_fuse_m >= 0.0 && p->d_fuse_m < 1.0, "d_fuse");
	CHECK(p->pmap_cell_m > 0.0 && p->pmap_cell_m <= 10.0, "pmap_cell");
	CHECK(p->raster_cell_m >= 0.01 && p->raster_cell_m <= 1.0, "raster_cell");
	CHECK(p->noecho_free_m >= 0.0 && p->noecho_free_m <= p->r_max_m, "noecho_free");
	CHECK(p->fuse_passes >= 1 && p->fuse_passes <= 64, "fuse_passes");
	CHECK(p->icp.max_iter >= 1 && p->icp.max_iter <= 1000, "icp_max_iter");
	CHECK(p->icp.d_max_m > 0.0 && p->icp.d_min_m > 0.0 && p->icp.d_min_m <= p->icp.d_max_m,
	      "icp_d_max");
	CHECK((unsigned)p->align < 2u, "align");
	CHECK(p->chi2_max > 0.0, "chi2_max");
	CHECK(p->odo_xy_mpm >= 0.0 && p->odo_xy_mpm < 1.0, "odo_xy_mpm");
	CHECK(p->odo_theta_radpm >= 0.0 && p->odo_theta_radpm < 1.0, "odo_theta_radpm");
	CHECK(p->odo_theta_radprad >= 0.0 && p->odo_theta_radprad < 1.0, "odo_theta_radprad");
	CHECK(p->odo_xy_mprad >= 0.0 && p->odo_xy_mprad < 1.0, "odo_xy_mprad");
	CHECK(p->overlap_m > 0.0 && p->overlap_m <= 10.0, "overlap");
	CHECK(p->trim_keep > 0.0 && p->trim_keep <= 1.0, "trim_keep");
	CHECK(p->fine_d_max_m > 0.0 && p->fine_d_max_m <= 10.0, "fine_d_max");
	CHECK(p->partial_max_dxy_m > 0.0, "partial_max_dxy");
	CHECK(p->global_max_dxy_m > 0.0, "global_max_dxy");
	CHECK(p->max_dtheta_rad > 0.0 && p->max_dtheta_rad <= GEOM_PI, "max_dtheta");
	CHECK((unsigned)p->strategy < (unsigned)EXPLORE_STRATEGIES, "strategy");
	CHECK((unsigned)p->generator < 2u, "generator");
	CHECK(p->k_circle >= 1 && p->k_circle <= EXPLORE_MAX_CANDS, "k_circle");
	CHECK(p->k_rim >= 1 && p->k_rim <= EXPLORE_MAX_CANDS, "k_rim");
	CHECK(p->p_m > 0.0, "map_length_p");
	CHECK(p->k_theta_radpm >= 0.0 && p->k_theta_radpm < 1.0, "k_theta");
	CHECK(p->k_xy_mpm >= 0.0 && p->k_xy_mpm < 1.0, "k_xy");
	CHECK(p->v0_theta_rad >= 0.0 && p->v0_theta_rad < 1.0, "v0_theta");
	CHECK(p->v0_xy_m >= 0.0 && p->v0_xy_m < 10.0, "v0_xy");
	CHECK(p->lambda_perm >= 0.0, "gb_lambda");
	CHECK(isfinite(p->gain_min_nats), "gain_min");
	CHECK(p->gb_area_min_m2 >= 0.0, "gb_area_min");
	CHECK(p->view_rays >= 8 && p->view_rays <= 4096, "view_rays");
	CHECK((unsigned)p->n_model < (unsigned)EXPLORE_NMODELS, "n_model");
	CHECK(p->chain_gap_m > 0.0, "chain_gap");
	CHECK(p->robot_radius_m > 0.0 && p->robot_radius_m < 5.0, "robot_radius");
	CHECK(p->margin_m >= 0.0 && p->margin_m < 5.0, "margin");
	CHECK(p->free_halfwidth_m >= 0.0 && p->free_halfwidth_m < 5.0, "free_halfwidth");
	CHECK((unsigned)p->motion < 2u, "motion");
	CHECK(p->plan_cell_m >= 0.01 && p->plan_cell_m <= 1.0, "plan_cell");
	CHECK(p->plan_clear_weight >= 0.0 && p->plan_clear_weight <= 100.0, "plan_clear_weight");
	CHECK(p->plan_clear_decay_m >= 0.01 && p->plan_clear_decay_m <= 10.0, "plan_clear_decay");
	CHECK(p->loop_min_hops >= 2 && p->loop_min_hops <= OBSG_MAX_NODES, "loop_min_hops");
	CHECK(p->step_limit >= 1, "step_limit");
	CHECK(p->far_k <= EXPLORE_MAX_CANDS / 2u, "far_k");
	CHECK(p->far_sep_m >= 0.0, "far_sep");
	return NBV_OK;
}

int mapper_init(struct mapper *m, const struct mapper_params *prm, struct pose2 start)
{
	if (!m || !prm || mapper_params_check(prm, NULL) != NBV_OK)
		return NBV_EINVAL;
	m->prm = *prm;
	struct explore_params *x = &m->xprm;
	explore_params_default(x);
	x->r_max_m = prm->r_max_m;
	x->sigma_m = prm->sigma_m;
	x->p_m = prm->p_m;
	x->k_theta_radpm = prm->k_theta_radpm;
	x->k_xy_mpm = prm->k_xy_mpm;
	x->lambda_perm = prm->lambda_perm;
	x->a_max_m = prm->j_a_max_m;
	x->gain_min_nats = prm->gain_min_nats;
	x->gb_area_min_m2 = prm->gb_area_min_m2;
	x->view_rays = prm->view_rays;
	x->n_model = prm->n_model;
	fuse_params_default(&m->fprm, prm->r_max_m, prm->sigma_m);
	m->fprm.d_fuse_m = prm->d_fuse_m;
	m->fprm.sigma_min_m = prm->sigma_min_m;
	m->fprm.sigma_m = prm->sigma_m;
	m->fprm.max_passes = prm->fuse_passes;
	icp_workspace_init(&m->icpws);
	reach_params_default(&m->rprm);
	m->rprm.robot_radius_m = prm->robot_radius_m;
	m->rprm.margin_m = prm->margin_m;
	m->rprm.free_halfwidth_m = prm->free_halfwidth_m;
	cspace_params_default(&m->cprm);
	m->cprm.cell_m = prm->plan_cell_m;
	m->cprm.clear_weight = prm->plan_clear_weight;
	m->cprm.clear_decay_m = prm->plan_clear_decay_m;
	m->planned_ok = false;
	pmap_init(&m->global, prm->pmap_cell_m);
	pmap_init(&m->partial, prm->pmap_cell_m);
	raster_init(&m->ras, prm->raster_cell_m, start.x, start.y);
	struct obsg_params op;
	obsg_params_default(&op, prm->r_max_m, &prm->icp);
	op.enable = prm->loop_enable && prm->icp_enable;
	op.loop_min_hops = prm->loop_min_hops;
	op.inject_wrong_at = prm->loop_inject;
	if (obsg_init(&m->og, &op, (struct vec2){start.x, start.y}) != NBV_OK)
		return NBV_EINVAL;
	m->og_intra = pose_identity();
	m3_zero(m->og_intra_cov);
	rng_seed(&m->rng, prm->seed);
	m->step = 0;
	m->have_partial = false;
	m->localized = false;
	m->obs_pose = start;
	m->pose = start;
	m->odom_last = pose_identity();
	m->v_theta_rad = prm->v0_theta_rad;
	m->v_xy_m = prm->v0_xy_m;
	m3_zero(m->cov);
	m3_zero(m->obs_cov);
	m->fuse_ok = true;
	m->n_k = 0;
	m->a_m = prm->r_max_m;
	m->n_cands = 0;
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		m->scans[i] = NULL;
		m->odom[i] = pose_identity();
		m->rel[i] = pose_identity();
		m3_zero(m->rel_cov[i]);
		m->scan_used[i] = true;
	}
	return NBV_OK;
}

static void result_clear(struct mapper_step_result *res, const struct mapper *m)
{
	memset(res, 0, sizeof(*res));
	res->step = m->step;
	res->selected = -1;
	res->end = EXPLORE_END_NONE;
	res->pose = m->pose;
	res->a_m = m->a_m;
}

/* ---- alignment and fusion ------------------------------------------------------------ */

/* Heapsort helpers (also used for the point chains below). */
static void sort_by_key(const double *key, uint32_t *idx, size_t n);

/* ---- localization as estimation ----------------------------------------------------- */

/*
 * Poses are estimated, not accepted or rejected: every alignment has a prior (the guess
 * and the covariance the motion accumulated since the reference pose) and ICP gives a
 * measurement of the same pose with its information matrix (core/icp.h: defined also
 * when the scans leave a direction unconstrained). The estimate is the minimum of
 *   (x - g)^T P^-1 (x - g) + (x - t)^T H (x - t),
 * linearised at the guess: x = g + (P^-1 + H)^-1 H (t - g), covariance (P^-1 + H)^-1,
 * so a corridor's axis keeps the odometry value and its cross position and heading come
 * from the walls. The minimum itself, chi2 = d^T (P + H^-1)^-1 d with d = t - g, is the
 * consistency of the two: above chi2_max the scans say something the motion cannot
 * explain (a wrong minimum, a symmetric room matched one period off), and the result is
 * rejected, never averaged in.
 */
#define MAPPER_FIT_K       2.0   /* poor fits up to this x icp max_fit are used, tuning */
#define MAPPER_MIN_PAIRS   6u    /* ICP's min_pairs with a prior (its own default: 12) */
#define PRIOR_XY_FLOOR_M   0.002 /* prior never tighter than this (m), tuning */
#define PRIOR_TH_FLOOR_RAD 0.001 /* nor in heading (rad), tuning */

/* out = j a j^T + b (out may alias a or b) */
static void m3_sandwich_add(double j[3][3], double a[3][3], double b[3][3], double out[3][3])
{
	double r[3][3];
	for (int i = 0; i < 3; i++) {
		for (int k = 0; k < 3; k++) {
			double v = 0.0;
			for (int p = 0; p < 3; p++)
				for (int q = 0; q < 3; q++)
					v += j[i][p] * a[p][q] * j[k][q];
			r[i][k] = v + b[i][k];
		}
	}
	for (int i = 0; i < 3; i++)
		for (int k = 0; k < 3; k++)
			out[i][k] = 0.5 * (r[i][k] + r[k][i]);
}

/*
 * Covariance of a (+) b from those of a (world) and b (in a's frame): the Jacobians of
 * pose_compose(), [I, perp(R_a b.xy); 0 1] for a and diag(R_a, 1) for b.
 */
static void cov_compose(struct pose2 a, double ca[3][3], struct pose2 b, double cb[3][3],
			double out[3][3])
{
	double c = cos(a.theta), s = sin(a.theta);
	double bx = c * b.x - s * b.y, by = s * b.x + c * b.y;
	double ja[3][3] = {{1, 0, -by}, {0, 1, bx}, {0, 0, 1}};
	double jb[3][3] = {{c, -s, 0}, {s, c, 0}, {0, 0, 1}};
	double z[3][3], t[3][3];
	m3_zero(z);
	m3_sandwich_add(jb, cb, z, t);
	m3_sandwich_add(ja, ca, t, out);
}

/* Covariance of an odometry motion of dist_m and turn_rad (isotropic in translation,
 * so the frame does not matter): the odo_* parameters, floored. */
static void motion_cov(const struct mapper_params *p, double dist_m, double turn_rad,
		       double q[3][3])
{
	double sxy = PRIOR_XY_FLOOR_M + p->odo_xy_mpm * dist_m + p->odo_xy_mprad * turn_rad;
	double sth =
		PRIOR_TH_FLOOR_RAD + p->odo_theta_radpm * dist_m + p->odo_theta_radprad * turn_rad;
	m3_zero(q);
	q[0][0] = q[1][1] = sxy * sxy;
	q[2][2] = sth * sth;
}

/* Directions whose information is below this fraction of the largest count as
 * unconstrained in the chi-square (their scan term would be numerical noise). */
#define CHI2_RANK_REL 1e-4

/*
 * The estimate from the prior (guess g, covariance pc) and an ICP result that already
 * includes that prior (icp_params.prior: t is the MAP estimate) with the scans'
 * information h: the posterior covariance post = (P^-1 + H)^-1 and the chi-square of the
 * correction, the minimum of the combined cost,
 *   (t - g)^T P^-1 (t - g) + (t - t_s)^T H (t - t_s),
 * where t_s, the scans' own minimum, is not needed: at the MAP estimate
 * H (t - t_s) = -u with u = P^-1 (t - g), so the second term is u^T H^+ u (H^+ the
 * pseudo-inverse: u has no component in H's null space, a corridor's axis). False when
 * a matrix is singular (the prior is floored: cannot happen with finite input).
 */
static bool estimate(struct pose2 g, double pc[3][3], struct pose2 t, double h[3][3],
		     double post[3][3], double *chi2)
{
	double pi[3][3], sm[3][3], hs[3][3];
	if (!geom_inv3(pc, pi))
		return false;
	for (int i = 0; i < 3; i++) {
		for (int k = 0; k < 3; k++) {
			hs[i][k] = 0.5 * (h[i][k] + h[k][i]);
			sm[i][k] = pi[i][k] + hs[i][k];
		}
	}
	if (!geom_inv3(sm, post))
		return false;
	double d[3] = {t.x - g.x, t.y - g.y, geom_angle_diff(t.theta, g.theta)}, u[3];
	double c = 0.0;
	for (int i = 0; i < 3; i++) {
		u[i] = pi[i][0] * d[0] + pi[i][1] * d[1] + pi[i][2] * d[2];
		c += d[i] * u[i];
	}
	double l[3], v[3][3];
	geom_eig3(hs, l, v);
	double lmax = fmax(l[0], fmax(l[1], l[2]));
	for (int k = 0; k < 3; k++) {
		if (!(l[k] > CHI2_RANK_REL * lmax) || !(l[k] > 0.0))
			continue;
		double pu = v[0][k] * u[0] + v[1][k] * u[1] + v[2][k] * u[2];
		c += pu * pu / l[k];
	}
	*chi2 = c;
	return isfinite(c);
}

/* One icp_align() call, recorded into out. Returns true when the result carries an
 * estimate with its information (valid, or degenerate: see core/icp.h). */
static bool icp_once(struct mapper *m, const struct pmap *ref, const struct vec2 *pts, size_t n,
		     struct pose2 guess, const struct icp_params *ip, struct mapper_match *out,
		     struct icp_result *r)
{
	(void)icp_align(ref, pts, n, guess, ip, &m->icpws, r);
	out->iterations += r->iterations;
	out->pairs = r->pairs;
	out->residual_m = r->residual_m;
	out->status = (uint8_t)r->status;
	/* a poor fit counts (its information is weighted by its residuals) up to twice
	 * ICP's bound: beyond, the pairing itself is wrong */
	return r->has_info &&
	       (r->status != ICP_POOR_FIT || r->fit_m <= MAPPER_FIT_K * ip->max_fit_m);
}

/*
 * The correlative matcher (core/corr.h) over the prior's window: the reference is M_k's
 * points within r_max + the window of the guess (every k-th beyond MAPPER_CORR_REF),
 * the window 3 prior sigmas (clamped). True with *cr (valid) and the parameters used.
 */
#define MAPPER_CORR_WIN_MIN_M  0.1   /* tuning */
#define MAPPER_CORR_WIN_MAX_M  1.0   /* tuning: beyond, the prior is lost anyway */
#define MAPPER_CORR_TH_MIN_RAD 0.05  /* tuning */
#define MAPPER_CORR_TH_MAX_RAD 0.35  /* 20 degrees */
#define MAPPER_CHECK_RES_M     0.05  /* tuning: the check's cells (the initializer: 0.03) */
#define MAPPER_CHECK_KERNEL_M  0.08  /* tuning: its kernel (>= res + noise) */
#define MAPPER_CHECK_POINTS    200u  /* tuning: its data points */
#define MAPPER_CHECK_REF       2048u /* tuning: its reference points (every k-th beyond) */
static bool corr_search(struct mapper *m, const struct pmap *ref, const struct vec2 *pts, size_t n,
			struct pose2 guess, double prior[3][3], bool check, struct corr_params *cp,
			struct corr_result *cr)
{
	corr_params_default(cp);
	if (check) {
		/* the check of every step on a coarser grid (a third of the cells, of the
		 * rotations and of the points): it tells a wrong minimum >= ~2 kernels off
		 * and a direction few points fix, not the last centimetre */
		cp->res_m = MAPPER_CHECK_RES_M;
		cp->kernel_sigma_m = MAPPER_CHECK_KERNEL_M;
		cp->max_points = MAPPER_CHECK_POINTS;
	}
	double sxy = sqrt(fmax(prior[0][0], prior[1][1])), sth = sqrt(prior[2][2]);
	cp->win_xy_m = fmin(fmax(3.0 * sxy, MAPPER_CORR_WIN_MIN_M), MAPPER_CORR_WIN_MAX_M);
	cp->win_theta_rad = fmin(fmax(3.0 * sth, MAPPER_CORR_TH_MIN_RAD), MAPPER_CORR_TH_MAX_RAD);
	double reach = m->prm.r_max_m + cp->win_xy_m + 0.5;
	size_t k = 0, seen = 0, cap = check ? MAPPER_CHECK_REF : MAPPER_CORR_REF;
	uint32_t stride = 1;
	for (int pass = 0; pass < 2; pass++) {
		k = seen = 0;
		for (uint32_t i = 0; i < ref->n; i++) {
			const struct pmap_point *q = &ref->pts[i];
			if (fabs(q->x - guess.x) > reach || fabs(q->y - guess.y) > reach)
				continue;
			if (seen++ % stride == 0 && k < cap)
				m->cref[k++] = (struct vec2){q->x, q->y};
		}
		if (seen <= cap)
			break;
		stride = (uint32_t)(seen / cap + 1u);
	}
	if (k == 0 || corr_set_reference(&m->corrws, m->cref, k, cp) != NBV_OK)
		return false;
	return corr_match(&m->corrws, pts, n, guess, cp, cr) == NBV_OK && cr->valid &&
	       cr->score > 0.0;
}

/*
 * ICP's information h is the curvature at the minimum it found: along a direction only a
 * few points constrain (a door frame at the end of a corridor, a pillar's edge) it claims
 * millimetres although another pose a few centimetres along it fits as well. The
 * correlative matcher's score surface (core/corr.h, corr_result.spread: the weighted
 * spread without the lattice's floor) sees that: h becomes (h^-1 + spread)^-1, unchanged
 * where one lattice step loses most of the score (spread ~0), widened where it does not.
 * A singular h (a corridor's axis: nothing to widen there) is left as it is.
 */
static void info_spread(double h[3][3], double (*spread)[3])
{
	double hc[3][3], s[3][3], out[3][3];
	if (!geom_inv3(h, hc))
		return;
	for (int i = 0; i < 3; i++)
		for (int k = 0; k < 3; k++)
			s[i][k] = 0.5 * (hc[i][k] + hc[k][i]) +
				  (i < 2 && k < 2 ? 0.5 * (spread[i][k] + spread[k][i]) : 0.0);
	if (!geom_inv3(s, out))
		return;
	for (int i = 0; i < 3; i++)
		for (int k = 0; k < 3; k++)
			h[i][k] = 0.5 * (out[i][k] + out[k][i]);
}

/* Record the estimate into out (diagonal of the covariance, the pose). */
static void match_set(struct mapper_match *out, struct pose2 x, double post[3][3])
{
	out->result = x;
	out->cov_xx = post[0][0];
	out->cov_yy = post[1][1];
	out->cov_tt = post[2][2];
}

/*
 * Estimate the pose of pts (n points in their own frame) in the reference map's frame
 * from the prior (guess, covariance prior) and ICP. Fills out and post (the posterior
 * covariance; the prior when ICP is off, finds nothing or is rejected) and returns the
 * pose to use. out->ok: ICP's information was used; out->rejected: the chi-square test
 * failed (the result is the prior's, and the caller must not fuse the points).
 *
 * MAPPER_ALIGN_PLAIN is one icp_align() call over all points (the SPEC's procedure).
 * MAPPER_ALIGN_TRIMMED (default) guards it against the partial overlap every mission
 * alignment has (a scan or a partial map always shows space the reference has never
 * seen, whose points pair with the wrong surfaces inside d_max and pull the estimate
 * off, even from an exact guess):
 *  1. overlap: only points with a reference point within overlap_m of their guessed
 *     position take part;
 *  2. coarse pass: icp_align() with the configured parameters, combined with the prior;
 *  3. trim: the points' nearest-reference distances at that estimate; the trim_keep
 *     fraction nearest (and within fine_d_max) is kept;
 *  4. fine pass from the estimate, d_max = fine_d_max, combined with the prior.
 * max_dxy / max_dth bound ICP's search (its divergence window), not the verdict.
 */
static struct pose2 align_from(struct mapper *m, const struct pmap *ref, const struct vec2 *pts,
			       size_t n, struct pose2 guess, struct pose2 start, double prior[3][3],
			       double max_dxy, double max_dth, double (*spread)[3],
			       struct mapper_match *out, double post[3][3]);

/*
 * The consistency check of an accepted ICP estimate (prm.corr_check). The chi-square
 * test only sees a wrong minimum that is farther from the guess than the prior is wide,
 * and ICP's information claims the same millimetres at a wrong minimum as at the right
 * one (it is the curvature at the minimum it found: a few pillar faces paired with the
 * wrong faces fit as well as with the right ones). The correlative matcher searches the
 * whole prior window exhaustively: at a pose that scores below MAPPER_CORR_CONSIST x the
 * best score in the window, the points sit measurably farther from the reference than at
 * another pose the motion allows, so that minimum is not the estimate. ICP then runs
 * again from the correlative peak; when that result does not score as well either, the
 * observation is rejected as by the chi-square test (not fused, covariance raised).
 */
#define MAPPER_CORR_CONSIST 0.85 /* tuning: ICP's pose / best score in the window */

static double corr_ratio(struct mapper *m, const struct vec2 *pts, size_t n, struct pose2 x,
			 const struct corr_params *cp, const struct corr_result *cr)
{
	double s = corr_score_at(&m->corrws, pts, n, x, cp);
	return s >= 0.0 ? s / cr->score : 0.0;
}

static struct pose2 align(struct mapper *m, const struct pmap *ref, const struct vec2 *pts,
			  size_t n, struct pose2 guess, double prior[3][3], double max_dxy,
			  double max_dth, bool use_corr, struct mapper_match *out,
			  double post[3][3])
{
	struct corr_params cp;
	struct corr_result cr;
	/* the check's search comes first: its score surface also weighs ICP's information */
	bool have = use_corr && m->prm.corr_check && m->prm.icp_enable && ref->n > 0 && n > 0 &&
		    corr_search(m, ref, pts, n, guess, prior, true, &cp, &cr);
	double(*spread)[3] = have && m->prm.corr_spread ? cr.spread : NULL;
	struct pose2 x = align_from(m, ref, pts, n, guess, guess, prior, max_dxy, max_dth, spread,
				    out, post);
	if (!use_corr || !out->ran || n == 0 || (out->ok && !m->prm.corr_check))
		return x;
	if (!have && !corr_search(m, ref, pts, n, guess, prior, false, &cp, &cr))
		return x;
	for (int i = 0; i < 3; i++)
		out->corr_cov[i] = cr.cov[i][i];
	if (out->ok) {
		out->corr_checked = true;
		out->corr_ratio = corr_ratio(m, pts, n, x, &cp, &cr);
		if (out->corr_ratio >= MAPPER_CORR_CONSIST)
			return x;
	} else if (cr.ambiguous) {
		/* a failed ICP is retried only from an unambiguous peak */
		return x;
	}
	/* ICP again from the correlative peak (the prior stays the motion's) */
	struct mapper_match first = *out;
	x = align_from(m, ref, pts, n, guess, cr.t, prior, max_dxy, max_dth, spread, out, post);
	out->iterations += first.iterations;
	out->corr = true;
	for (int i = 0; i < 3; i++)
		out->corr_cov[i] = cr.cov[i][i];
	if (!first.ok)
		return x;
	out->corr_checked = true;
	out->corr_ratio = out->ok ? corr_ratio(m, pts, n, x, &cp, &cr) : 0.0;
	if (out->ok && out->corr_ratio >= MAPPER_CORR_CONSIST)
		return x;
	/* neither minimum is the window's best: the scans cannot tell, nothing is fused */
	out->ok = false;
	out->rejected = true;
	out->inconsistent = true;
	out->rejected_t = first.result;
	memcpy(post, prior, sizeof(double[3][3]));
	match_set(out, guess, prior);
	return guess;
}

static struct pose2 align_from(struct mapper *m, const struct pmap *ref, const struct vec2 *pts,
			       size_t n, struct pose2 guess, struct pose2 start, double prior[3][3],
			       double max_dxy, double max_dth, double (*spread)[3],
			       struct mapper_match *out, double post[3][3])
{
	memset(out, 0, sizeof(*out));
	out->guess = guess;
	memcpy(post, prior, sizeof(double[3][3]));
	match_set(out, guess, prior);
	if (!m->prm.icp_enable || ref->n == 0)
		return guess;
	out->ran = true;
	if (n == 0) {
		/* nothing seen (no echo within r_max): no information, the prior stands */
		out->status = (uint8_t)ICP_EMPTY;
		return guess;
	}
	struct icp_result r;
	struct icp_params ip = m->prm.icp;
	ip.max_corr_xy_m = fmin(ip.max_corr_xy_m, max_dxy);
	ip.max_corr_theta_rad = fmin(ip.max_corr_theta_rad, max_dth);
	/* the prior regularises every step: a few pairs add what they constrain */
	ip.min_pairs = ip.min_pairs < MAPPER_MIN_PAIRS ? ip.min_pairs : MAPPER_MIN_PAIRS;
	ip.prior = true;
	ip.prior_mean = guess;
	if (!geom_inv3(prior, ip.prior_info))
		return guess; /* floored: cannot happen */
	double chi2 = 0.0;
	if (m->prm.align == MAPPER_ALIGN_PLAIN) {
		if (!icp_once(m, ref, pts, n, start, &ip, out, &r))
			return guess;
	} else {
		if (n > MAPPER_PARTIAL_CAP)
			n = MAPPER_PARTIAL_CAP;
		size_t k = 0;
		for (size_t i = 0; i < n; i++) {
			struct vec2 w = pose_apply(start, pts[i]);
			if (pmap_nearest(ref, w.x, w.y, m->prm.overlap_m, PMAP_NIL, NULL) >= 0)
				m->apts[k++] = pts[i];
		}
		out->used = (uint32_t)k;
		if (!icp_once(m, ref, m->apts, k, start, &ip, out, &r))
			return guess;
		struct pose2 coarse = r.t;
		double lim2 = m->prm.fine_d_max_m * m->prm.fine_d_max_m;
		for (size_t i = 0; i < k; i++) {
			struct vec2 w = pose_apply(coarse, m->apts[i]);
			double d2 = INFINITY;
			if (pmap_nearest(ref, w.x, w.y, m->prm.fine_d_max_m, PMAP_NIL, &d2) < 0)
				d2 = INFINITY;
			m->adist[i] = d2;
			m->order[i] = (uint32_t)i;
		}
		sort_by_key(m->adist, m->order, k);
		size_t keep = (size_t)((double)k * m->prm.trim_keep + 0.5);
		size_t kk = 0;
		for (size_t j = 0; j < keep && j < k; j++) {
			uint32_t i = m->order[j];
			if (m->adist[i] > lim2)
				break;
			m->pts2[kk++] = m->apts[i];
		}
		out->used = (uint32_t)kk;
		struct icp_params fine = ip;
		fine.d_max_m = fmax(fmin(ip.d_max_m, m->prm.fine_d_max_m), ip.d_min_m);
		if (!icp_once(m, ref, m->pts2, kk, coarse, &fine, out, &r))
			return guess;
	}
	struct pose2 x = r.t;
	if (spread)
		info_spread(r.info, spread);
	if (!estimate(guess, prior, x, r.info, post, &chi2)) {
		memcpy(post, prior, sizeof(double[3][3]));
		return guess;
	}
	out->chi2 = chi2;
	if (!(chi2 <= m->prm.chi2_max)) {
		/* the scans contradict the motion: not fused, the prior stands */
		out->rejected = true;
		out->rejected_t = x;
		memcpy(post, prior, sizeof(double[3][3]));
		return guess;
	}
	out->ok = true;
	match_set(out, x, post);
	/* the scans' own covariance, for a caller that has the prior elsewhere (the graph's
	 * odometry edge); the posterior's where the scans leave a direction free */
	double hc[3][3];
	if (geom_inv3(r.info, hc)) {
		out->meas_xx = fmax(hc[0][0], post[0][0]);
		out->meas_yy = fmax(hc[1][1], post[1][1]);
		out->meas_tt = fmax(hc[2][2], post[2][2]);
	} else {
		out->meas_xx = out->cov_xx;
		out->meas_yy = out->cov_yy;
		out->meas_tt = out->cov_tt;
	}
	return x;
}

/* ---- point chains (a) ----------------------------------------------------------------- */

static void sift_down(const double *key, uint32_t *idx, size_t start, size_t n)
{
	size_t root = start;
	while (2u * root + 1u < n) {
		size_t child = 2u * root + 1u, sw = root;
		if (key[idx[sw]] < key[idx[child]])
			sw = child;
		if (child + 1u < n && key[idx[sw]] < key[idx[child + 1u]])
			sw = child + 1u;
		if (sw == root)
			return;
		uint32_t t = idx[root];
		idx[root] = idx[sw];
		idx[sw] = t;
		root = sw;
	}
}

/* Heapsort of idx[0..n) by key: O(n log n), no recursion, no allocation. */
static void sort_by_key(const double *key, uint32_t *idx, size_t n)
{
	if (n < 2)
		return;
	for (size_t s = n / 2u; s-- > 0;)
		sift_down(key, idx, s, n);
	for (size_t end = n - 1u; end > 0; end--) {
		uint32_t t = idx[0];
		idx[0] = idx[end];
		idx[end] = t;
		sift_down(key, idx, 0, end);
	}
}

double mapper_chain_length(struct mapper *m, const struct pmap *pts, struct vec2 centre,
			   double gap_m)
{
	size_t n = pts->n < MAPPER_PARTIAL_CAP ? pts->n : MAPPER_PARTIAL_CAP;
	for (size_t i = 0; i < n; i++) {
		m->bearing[i] = atan2(pts->pts[i].y - centre.y, pts->pts[i].x - centre.x);
		m->order[i] = (uint32_t)i;
	}
	sort_by_key(m->bearing, m->order, n);
	double len = 0.0, g2 = gap_m * gap_m;
	for (size_t k = 0; n > 1 && k < n; k++) {
		const struct pmap_point *a = &pts->pts[m->order[k]];
		const struct pmap_point *b = &pts->pts[m->order[(k + 1u) % n]];
		double dx = b->x - a->x, dy = b->y - a->y, d2 = dx * dx + dy * dy;
		if (d2 < g2)
			len += sqrt(d2);
	}
	return len;
}

/* ---- phases --------------------------------------------------------------------------- */

int mapper_build_partial(struct mapper *m, const struct scan *const scans[MAPPER_SCANS],
			 const struct pose2 odom[MAPPER_SCANS], struct mapper_step_result *res)
{
	if (!m || !scans || !odom || !res)
		return NBV_EINVAL;
	for (unsigned i = 0; i < MAPPER_SCANS; i++)
		if (!scans[i])
			return NBV_EINVAL;
	result_clear(res, m);
	m->have_partial = false;
	m->localized = false;
	pmap_clear(&m->partial);
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		m->scans[i] = scans[i];
		m->odom[i] = odom[i];
		size_t n = scan_to_points(scans[i], NULL, m->pts, SCAN_MAX_BEAMS, NULL);
		struct pose2 rel = pose_identity();
		m->scan_used[i] = true;
		if (i == 0) {
			m3_zero(m->rel_cov[0]);
		} else {
			/* prior: scan i-1's estimate and the odometry of the turn since */
			struct pose2 step = pose_between(odom[i - 1u], odom[i]);
			struct pose2 guess = pose_compose(m->rel[i - 1u], step);
			double q[3][3], prior[3][3];
			motion_cov(&m->prm, hypot(step.x, step.y), fabs(step.theta), q);
			cov_compose(m->rel[i - 1u], m->rel_cov[i - 1u], step, q, prior);
			struct mapper_match *pm = &res->partial[i - 1u];
			rel = align(m, &m->partial, m->pts, n, guess, prior,
				    m->prm.partial_max_dxy_m, m->prm.max_dtheta_rad, false, pm,
				    m->rel_cov[i]);
			/* only a scan whose pose m_k confirms is fused into it (and traced): one
			 * that contradicts the turn, or found nothing to align with, would bring
			 * the odometry's heading error (1-2 % of the turn: 5-20 cm at r_max)
			 * into the map */
			m->scan_used[i] = pm->ok || !m->prm.icp_enable || m->partial.n == 0;
		}
		m->rel[i] = rel;
		for (size_t k = 0; m->scan_used[i] && k < n; k++) {
			struct vec2 p = pose_apply(rel, m->pts[k]);
			/* MAPPER_PARTIAL_CAP holds four full scans: cannot fail */
			(void)pmap_add(&m->partial, p.x, p.y, m->prm.sigma_m);
		}
	}
	/* no echo at all within r_max (a big empty hall) is an honest observation, not an
	 * error: m_k is empty, phase 2 falls back to odometry (recorded in res->global) and
	 * phase 3 still frees the beams without echo up to noecho_free_m */
	/* SPEC 2.2: the aligned points are fused into m_k (2.4) */
	struct fuse_stats fst;
	(void)fuse_map(&m->partial, &m->fprm, &fst);
	m->n_k = m->partial.n;
	m->a_m = fmax(mapper_chain_length(m, &m->partial, (struct vec2){0, 0}, m->prm.chain_gap_m),
		      m->prm.r_max_m);
	res->partial_points = m->n_k;
	res->a_m = m->a_m;
	m->have_partial = true;
	return NBV_OK;
}

int mapper_localize_scan(struct mapper *m, const struct scan *s, struct pose2 guess,
			 double max_dxy_m, double max_dtheta_rad, struct mapper_match *out)
{
	if (!m || !s || !out || !(max_dxy_m > 0.0) || !(max_dtheta_rad > 0.0))
		return NBV_EINVAL;
	size_t n = scan_to_points(s, NULL, m->pts, SCAN_MAX_BEAMS, NULL);
	/* the search window is 3 sigma of the prior */
	double prior[3][3], post[3][3];
	m3_zero(prior);
	prior[0][0] = prior[1][1] = max_dxy_m * max_dxy_m / 9.0;
	prior[2][2] = max_dtheta_rad * max_dtheta_rad / 9.0;
	(void)align(m, &m->global, m->pts, n, guess, prior, max_dxy_m, max_dtheta_rad, false, out,
		    post);
	return out->ok ? NBV_OK : NBV_EDEGEN;
}

int mapper_localize(struct mapper *m, struct mapper_step_result *res)
{
	if (!m || !res)
		return NBV_EINVAL;
	if (!m->have_partial)
		return NBV_ESTATE;
	/* prior: the last pose's estimate and the odometry since (the world frame is
	 * defined by the start pose: exact) */
	struct pose2 guess = m->obs_pose;
	double prior[3][3];
	m3_zero(prior);
	if (m->step > 0) {
		struct pose2 mv = pose_between(m->odom_last, m->odom[0]);
		double q[3][3];
		/* the net motion (the legs between are not known here: a multi-leg path
		 * turns and drives more, which k_xy and k_theta's margins cover) */
		motion_cov(&m->prm, hypot(mv.x, mv.y), fabs(mv.theta), q);
		guess = pose_compose(m->pose, mv);
		cov_compose(m->pose, m->cov, mv, q, prior);
	}
	struct pose2 obs = guess;
	memcpy(m->obs_cov, prior, sizeof(m->obs_cov));
	m->fuse_ok = true;
	if (m->global.n > 0) {
		/* m_k's points are in scan 1's frame: its pose in the world is the unknown */
		uint32_t n = m->partial.n;
		if (n > MAPPER_PARTIAL_CAP)
			n = MAPPER_PARTIAL_CAP;
		for (uint32_t i = 0; i < n; i++)
			m->pts[i] = (struct vec2){m->partial.pts[i].x, m->partial.pts[i].y};
		obs = align(m, &m->global, m->pts, n, guess, prior, m->prm.global_max_dxy_m,
			    m->prm.max_dtheta_rad, m->prm.corr_init, &res->global, m->obs_cov);
		/* fused only what the map confirms: a rejected correction, or points that
		 * found nothing to align with, stay out of M_k (SPEC departure: README) */
		m->fuse_ok = res->global.ok || (n == 0 && m->prm.icp_enable);
		if (!m->prm.icp_enable)
			m->fuse_ok = true;
	} else {
		match_set(&res->global, guess, prior);
		res->global.guess = guess;
	}
	res->fuse_skipped = !m->fuse_ok;
	if (res->global.rejected) {
		/* Not fused, but not forgotten: the pose is at least as uncertain as the
		 * correction the scans asked for (d d^T added), so that the same correction
		 * seen again next step (the prior was wrong: a push, a slip) is consistent,
		 * while a one-off wrong match is not repeated. */
		struct pose2 t = res->global.rejected_t;
		double d[3] = {t.x - guess.x, t.y - guess.y, geom_angle_diff(t.theta, guess.theta)};
		for (int i = 0; i < 3; i++)
			for (int k = 0; k < 3; k++)
				m->obs_cov[i][k] += d[i] * d[k];
	}
	m->obs_pose = obs;
	m->pose = pose_compose(obs, m->rel[MAPPER_SCANS - 1u]);
	cov_compose(obs, m->obs_cov, m->rel[MAPPER_SCANS - 1u], m->rel_cov[MAPPER_SCANS - 1u],
		    m->cov);
	/* the current pose error of the criterion (V0): the posterior's deviations, never
	 * below the configured floor (SPEC 2.10 uses the floor alone: README) */
	m->v_theta_rad = m->prm.v0_theta_rad;
	m->v_xy_m = m->prm.v0_xy_m;
	if (m->prm.icp_enable) {
		/* (without ICP nothing is estimated: the SPEC's floor alone) */
		m->v_theta_rad = fmax(m->v_theta_rad, sqrt(fmax(m->cov[2][2], 0.0)));
		m->v_xy_m = fmax(m->v_xy_m, sqrt(fmax(m->cov[0][0] + m->cov[1][1], 0.0)));
	}
	res->pose = m->pose;
	m->localized = true;
	return NBV_OK;
}

/*
 * The observation graph's part of phase 3 (core/obsgraph.h): the fused m_k becomes a node,
 * a loop closure is looked for, and when one moved the nodes the maps are rebuilt and the
 * pose estimate follows its node. A mapper resumed from a checkpoint has no graph for the
 * steps before (the graph is not checkpointed): it goes on without one.
 */
static int graph_step(struct mapper *m, struct mapper_step_result *res)
{
	if (m->og.n_nodes != m->step || !m->og.prm.enable)
		return NBV_OK;
	const struct mapper_match *gl = &res->global;
	/* the scans of m_k (a scan left out of it is not stored: a rebuild traces nothing
	 * of it, as the mapper did not) */
	const struct scan *sp[MAPPER_SCANS];
	for (unsigned i = 0; i < MAPPER_SCANS; i++)
		sp[i] = m->scan_used[i] ? m->scans[i] : NULL;
	struct obsg_obs o = {
		.partial = &m->partial,
		.sigma = m->sig,
		.scans = sp,
		.rel = m->rel,
		.odom = m->odom[0],
		.pose = m->obs_pose,
		.loc_ok = gl->ok,
		.loc_rot_only = false,
		.cov_xx = gl->meas_xx,
		.cov_yy = gl->meas_yy,
		.cov_tt = gl->meas_tt,
		.fused = m->fuse_ok,
	};
	/* the odometry edge's covariance: the base's motion model (motion_cov) over the last
	 * node's scans and the travel since, composed leg by leg */
	if (m->og.n_nodes > 0) {
		struct pose2 mv = pose_between(m->odom_last, m->odom[0]);
		double q[3][3];
		motion_cov(&m->prm, hypot(mv.x, mv.y), fabs(mv.theta), q);
		cov_compose(m->og_intra, m->og_intra_cov, mv, q, o.odo_cov);
	}
	m->og_intra = pose_identity();
	m3_zero(m->og_intra_cov);
	for (unsigned i = 1; i < MAPPER_SCANS; i++) {
		struct pose2 st = pose_between(m->odom[i - 1u], m->odom[i]), next;
		double q[3][3], c[3][3];
		motion_cov(&m->prm, hypot(st.x, st.y), fabs(st.theta), q);
		cov_compose(m->og_intra, m->og_intra_cov, st, q, c);
		next = pose_compose(m->og_intra, st);
		m->og_intra = next;
		memcpy(m->og_intra_cov, c, sizeof c);
	}
	struct obsg_maps mp = {&m->global, &m->ras,   &m->fprm,
			       &m->fusews, &m->icpws, m->prm.noecho_free_m};
	int rc = obsg_add(&m->og, &o, &mp, &res->loop);
	if (res->loop.added) {
		m->obs_pose = res->loop.pose;
		m->pose = pose_compose(m->obs_pose, m->rel[MAPPER_SCANS - 1u]);
		res->pose = m->pose;
	}
	return rc;
}

int mapper_fuse(struct mapper *m, struct mapper_step_result *res)
{
	if (!m || !res)
		return NBV_EINVAL;
	if (!m->localized)
		return NBV_ESTATE;
	/* SPEC 2.5: new points carry sigma_p combined with the alignment's uncertainty
	 * (translation, and rotation times the distance from the observation position) */
	double c_xy = 0.0, c_tt = 0.0;
	if (res->global.ok) {
		/* the posterior (without a localization nothing is added, as SPEC 2.5) */
		c_xy = 0.5 * fmax(m->obs_cov[0][0] + m->obs_cov[1][1], 0.0);
		c_tt = fmax(m->obs_cov[2][2], 0.0);
	}
	uint32_t n = m->partial.n < MAPPER_PARTIAL_CAP ? m->partial.n : MAPPER_PARTIAL_CAP;
	for (uint32_t i = 0; i < n; i++) {
		const struct pmap_point *q = &m->partial.pts[i];
		m->pts[i] = pose_apply(m->obs_pose, (struct vec2){q->x, q->y});
		double r2 = q->x * q->x + q->y * q->y;
		m->sig[i] = sqrt(q->sigma * q->sigma + c_xy + c_tt * r2);
	}
	struct fuse_stats fst;
	/* mapper_localize: unless the map confirms this observation, it is not merged */
	int status = fuse_insert(&m->global, m->pts, m->sig, m->fuse_ok ? n : 0, &m->fprm,
				 &m->fusews, &fst);
	res->fused = fst.fused;
	res->added = fst.added;
	res->merged = fst.merged;
	res->dropped = fst.full;
	if (status != NBV_OK && status != NBV_EFULL)
		status = NBV_EFAULT; /* cannot happen with checked arguments: report, never hide */
	for (unsigned i = 0; m->fuse_ok && i < MAPPER_SCANS; i++)
		if (m->scan_used[i])
			raster_add_scan(&m->ras, m->scans[i], pose_compose(m->obs_pose, m->rel[i]),
					m->prm.noecho_free_m);
	/* a skipped observation is still a node: its partial map waits there, unmerged,
	 * until a rebuild after a loop closure places it */
	int gst = graph_step(m, res);
	if (status == NBV_OK)
		status = gst;
	m->odom_last = m->odom[MAPPER_SCANS - 1u];
	m->step++;
	m->have_partial = false;
	m->localized = false;
	res->map_points = m->global.n;
	res->free_area_m2 = raster_free_area_m2(&m->ras);
	if (status != NBV_OK) {
		res->status = status;
		res->end = EXPLORE_END_MAP_FULL;
	}
	return status;
}

static void plan_motion(const struct mapper *m, const struct explore_cand *c,
			struct mapper_motion *mo)
{
	memset(mo, 0, sizeof(*mo));
	double heading = m->pose.theta;
	struct vec2 from = {m->pose.x, m->pose.y};
	for (unsigned i = 0; i < c->n_legs && i < REACH_MAX_LEGS; i++) {
		struct mapper_leg *l = &mo->legs[i];
		double bearing = atan2(c->legs[i].y - from.y, c->legs[i].x - from.x);
		l->dist_m = vec2_dist(from, c->legs[i]);
		l->turn_rad = l->dist_m > 0.0 ? geom_angle_diff(bearing, heading) : 0.0;
		l->to = c->legs[i];
		l->to_odom = mapper_world_to_odom(m, c->legs[i]);
		if (l->dist_m > 0.0)
			heading = bearing;
		from = c->legs[i];
		mo->length_m += l->dist_m;
		mo->n_legs++;
	}
}

/*
 * Flood limits, in cost (m): the local candidates' paths up to two sensor ranges, far goals
 * up to three (farther ones wait for a later step). A step costs its length times 1 + the
 * clearance penalty, at most 1 + w next to a wall and about 1 + w/2 in a corridor or door,
 * so the limits allow for half the weight.
 */
static double flood_limit(const struct mapper *m, double ranges)
{
	return ranges * m->prm.r_max_m * (1.0 + 0.5 * m->prm.plan_clear_weight);
}

/* Goal cells stand within this of a frontier cell (the known-free corridor keeps them a
 * little inside; tuning: free_halfwidth + a raster cell + slack). */
#define MAPPER_FAR_REACH_M 0.5

/*
 * The step's one flood, begun on first need: the configuration space around p, and (when
 * the far-frontier search is on) every frontier cell in the window marked as a goal, so
 * the same flood serves the local candidates and the far goals, whichever comes first.
 */
static void ensure_flood(struct mapper *m, struct vec2 p)
{
	if (m->planned_ok)
		return;
	m->planned_ok = true;
	if (cspace_begin(&m->plan, &m->global, &m->ras, &m->rprm, &m->cprm, p) != NBV_OK ||
	    m->prm.far_k == 0)
		return;
	int32_t x0, y0, x1, y1;
	double half = 0.5 * (double)CSPACE_DIM * m->plan.cell_m;
	raster_cell_of(&m->ras, p.x - half, p.y - half, &x0, &y0);
	raster_cell_of(&m->ras, p.x + half, p.y + half, &x1, &y1);
	size_t nf =
		raster_frontiers_in(&m->ras, x0, y0, x1, y1, m->fx, m->fy, MAPPER_MAX_FRONTIERS);
	if (nf > MAPPER_MAX_FRONTIERS)
		nf = MAPPER_MAX_FRONTIERS;
	/* sampled about a raster cell apart */
	int32_t stride = (int32_t)fmax(1.0, floor(m->ras.cell_m / m->plan.cell_m + 0.5));
	for (size_t i = 0; i < nf; i++)
		cspace_mark_goal(&m->plan, raster_cell_centre(&m->ras, m->fx[i], m->fy[i]),
				 MAPPER_FAR_REACH_M, stride);
}

/*
 * Far-frontier goals: the candidates of SPEC 2.7 all lie within r_max/2 of the robot, so
 * once its neighbourhood is explored the mission would end (low gain or no candidate)
 * with unexplored space elsewhere in the map. This fallback goes on with the step's flood
 * until it has settled enough goal cells (next to frontiers, at least far_sep_m apart,
 * cheapest first) and adds up to far_k of them whose paths pull into safe legs, as
 * candidates; they are then scored by the same criterion.
 */
static uint32_t add_far_goals(struct mapper *m, struct vec2 p, uint32_t first)
{
	ensure_flood(m, p);
	if (m->plan.n_goal_cells == 0)
		return 0; /* no frontier in the window: nothing to flood for */
	/* The flood goes on only until it has settled the goals it needs: one more each time
	 * the goals so far are used up, at most four tries a wanted goal (a goal whose path
	 * cannot be pulled into legs is skipped). */
	uint32_t budget = 4u * m->prm.far_k + 2u;
	if (budget > CSPACE_MAX_GOALS)
		budget = CSPACE_MAX_GOALS;
	double limit = flood_limit(m, 3.0);
	uint32_t n = first;
	double sep2 = m->prm.far_sep_m * m->prm.far_sep_m;
	for (uint32_t j = 0; j < budget && n < EXPLORE_MAX_CANDS && n - first < m->prm.far_k; j++) {
		if (j >= m->plan.n_goals &&
		    cspace_flood(&m->plan, limit, j + 1u, m->prm.far_sep_m) <= j)
			break; /* no goal left within the limit */
		struct vec2 g = cspace_centre(&m->plan, m->plan.goals[j].cx, m->plan.goals[j].cy);
		/* a goal where the robot stands is no goal; one a little off still is (the local
		 * candidates stand r_max/2 away and may all be in unknown space) */
		if (vec2_dist2(g, p) < 0.25 * sep2)
			continue;
		struct explore_cand *c = &m->cands[n];
		memset(c, 0, sizeof(*c));
		c->q = g;
		c->far = true;
		double len = 0.0;
		int nl = cspace_path(&m->plan, &m->global, &m->ras, &m->rprm, g, c->legs,
				     REACH_MAX_LEGS, &len);
		if (nl <= 0)
			continue; /* not a usable goal: try the next one */
		c->verdict = REACH_OK;
		c->reachable = true;
		c->n_legs = (uint8_t)nl;
		c->c_m = len;
		n++;
	}
	return n - first;
}

int mapper_score(struct mapper *m, struct mapper_step_result *res)
{
	if (!m || !res)
		return NBV_EINVAL;
	res->selected = -1;
	res->cands = m->cands;
	res->n_cands = 0;
	m->n_cands = 0;
	if (m->step == 0)
		return NBV_ESTATE;
	struct vec2 p = {m->pose.x, m->pose.y};
	if (m->step >= m->prm.step_limit) {
		res->end = EXPLORE_END_STEP_LIMIT;
		return NBV_OK;
	}
	/* turning in place sweeps the robot's own disc: the margin is for moving */
	if (!reach_disc_clear(&m->global, p, m->prm.robot_radius_m)) {
		res->end = EXPLORE_END_CANNOT_TURN;
		return NBV_OK;
	}
	uint32_t k = m->prm.generator == EXPLORE_GEN_RIM ? m->prm.k_rim : m->prm.k_circle;
	m->n_cands = (uint32_t)explore_candidates(m->prm.generator, k, m->prm.r_max_m, p, &m->rng,
						  m->cands, EXPLORE_MAX_CANDS);
	bool planned = m->prm.motion == MAPPER_MOTION_PLANNED;
	m->planned_ok = false;
	for (uint32_t i = 0; i < m->n_cands; i++) {
		struct explore_cand *c = &m->cands[i];
		c->verdict = reach_segment(&m->global, &m->ras, &m->rprm, p, c->q);
		c->n_legs = 1;
		c->legs[0] = c->q;
		c->c_m = vec2_dist(p, c->q);
		if (planned && c->verdict != REACH_OK && c->verdict != REACH_TARGET_OUTSIDE &&
		    c->verdict != REACH_TARGET_UNKNOWN && c->verdict != REACH_TARGET_BLOCKED) {
			double len = 0.0;
			ensure_flood(m, p);
			/* the flood goes only as far as this candidate needs */
			m->plan.goal_sep_m = m->prm.far_sep_m;
			(void)cspace_settle(&m->plan, c->q, flood_limit(m, 2.0));
			int nl = cspace_path(&m->plan, &m->global, &m->ras, &m->rprm, c->q, c->legs,
					     REACH_MAX_LEGS, &len);
			if (nl > 0) {
				c->verdict = REACH_OK;
				c->n_legs = (uint8_t)nl;
				c->c_m = len;
			} else {
				c->n_legs = 1;
				c->legs[0] = c->q;
			}
		}
		c->reachable = c->verdict == REACH_OK;
		res->n_reachable += c->reachable ? 1u : 0u;
	}
	struct explore_situation sit = {p, m->n_k, m->a_m, m->v_theta_rad, m->v_xy_m, 0.0, 0.0};
	if (m->prm.n_model == EXPLORE_N_HIT)
		explore_here(&m->ras, m->prm.r_max_m, m->xprm.view_rays, &sit);
	res->n_eligible = (uint32_t)explore_score(&m->global, &m->ras, &m->xprm, &sit,
						  m->prm.strategy, m->cands, m->n_cands);
	res->n_cands = m->n_cands;
	enum explore_end end = EXPLORE_END_NONE;
	res->selected =
		explore_select(&m->xprm, m->prm.strategy, m->cands, m->n_cands, &m->rng, &end);
	if (res->selected < 0 && m->prm.far_k > 0 &&
	    (end == EXPLORE_END_LOW_GAIN || end == EXPLORE_END_NO_CANDIDATE)) {
		uint32_t nfar = add_far_goals(m, p, m->n_cands);
		if (nfar > 0) {
			/* scores are per candidate: the local ones keep theirs */
			res->n_far = nfar;
			res->n_reachable += nfar;
			res->n_eligible += (uint32_t)explore_score(&m->global, &m->ras, &m->xprm,
								   &sit, m->prm.strategy,
								   m->cands + m->n_cands, nfar);
			m->n_cands += nfar;
			res->n_cands = m->n_cands;
			res->selected = explore_select(&m->xprm, m->prm.strategy, m->cands,
						       m->n_cands, &m->rng, &end);
		}
	}
	res->end = end;
	if (res->selected >= 0)
		plan_motion(m, &m->cands[res->selected], &res->motion);
	return NBV_OK;
}

int mapper_step(struct mapper *m, const struct scan *const scans[MAPPER_SCANS],
		const struct pose2 odom[MAPPER_SCANS], struct mapper_step_result *res)
{
	if (!m || !res)
		return NBV_EINVAL;
	int rc = mapper_build_partial(m, scans, odom, res);
	if (rc == NBV_OK)
		rc = mapper_localize(m, res);
	if (rc == NBV_OK)
		rc = mapper_fuse(m, res);
	if (rc == NBV_OK)
		rc = mapper_score(m, res);
	if (rc != NBV_OK) {
		res->status = rc;
		if (res->end == EXPLORE_END_NONE)
			res->end = EXPLORE_END_ERROR;
		res->selected = -1;
	}
	return rc;
}

struct vec2 mapper_world_to_odom(const struct mapper *m, struct vec2 w)
{
	/* odom_to_world maps the odometry frame onto the world: pose (world) of the last scan
	 * composed with the inverse of its odometry pose */
	struct pose2 o2w = pose_compose(m->pose, pose_inverse(m->odom_last));
	return pose_apply(pose_inverse(o2w), w);
}
