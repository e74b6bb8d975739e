#include "core/icp.h"

#include <math.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/nbv_err.h"

/* Tuning: a line's spread across it is at most this fraction of the spread along it (a
 * corner or a pole is rounder). An absolute bound in sensor sigmas was tried as well: it
 * turns the points of gently curved walls into corners and costs accuracy. */
#define ICP_PLANARITY_MAX 0.1
/* Bound of the Jacobi sweeps of the 3x3 eigenvalue solve (converges in ~5). */
/* Tuning: steps below these leave the rejection distance and gate as they are. */
#define ICP_SETTLE_XY_M      0.001
#define ICP_SETTLE_THETA_RAD 0.001
/* Longest correspondence cycle detected as convergence (iterations). */
#define ICP_CYCLE 4u
/* Tuning: beam spacings a depth jump must exceed (a surface up to 75 deg incidence) */
#define ICP_JUMP_BEAMS 4.0
/* Tuning: a scan normal's window reaches at least this many beam spacings each side */
#define ICP_NORMAL_BEAMS 2.5
/* Tuning: point-to-line residual gate, in RMS of the last iteration. */
#define ICP_GATE_K 3.0
/* Marks a filled beam direction table. */
#define ICP_DIR_MAGIC 0x1c9d1a7bu

void icp_params_default(struct icp_params *p, double r_max_m, double sigma_m)
{
	if (!(r_max_m > 0.0))
		r_max_m = 8.0;
	if (!(sigma_m > 0.0))
		sigma_m = 0.01;
	memset(p, 0, sizeof(*p));
	p->metric = ICP_POINT_TO_LINE;
	p->d_max_m = r_max_m / 10.0;
	p->d_min_m = 5.0 * sigma_m;
	p->shrink_k = 3.0;
	p->max_iter = 50;
	p->eps_xy_m = 1e-5;
	p->eps_theta_rad = 1e-5;
	p->min_pairs = 12;
	p->sigma_m = sigma_m;
	p->max_corr_xy_m = r_max_m / 4.0;
	p->max_corr_theta_rad = geom_deg2rad(60.0);
	p->degen_min = 0.005;
	p->max_fit_m = 5.0 * sigma_m;
	p->restarts = 0;
	p->restart_theta_rad = geom_deg2rad(5.0);
	p->corner_lines = false;
	p->normal_radius_m = r_max_m / 32.0;
	p->jump_m = r_max_m / 20.0;
}

void icp_workspace_init(struct icp_workspace *ws)
{
	memset(ws->stamp, 0, sizeof(ws->stamp));
	ws->gen = 0;
}

void icp_scan_workspace_init(struct icp_scan_workspace *ws)
{
	memset(ws->dirs, 0, sizeof(ws->dirs));
	ws->dir_last = 0;
}

static bool params_ok(const struct icp_params *p)
{
	return p && (p->metric == ICP_POINT_TO_POINT || p->metric == ICP_POINT_TO_LINE) &&
	       p->d_max_m > 0.0 && p->d_min_m > 0.0 && p->d_min_m <= p->d_max_m &&
	       p->shrink_k > 0.0 && p->max_iter >= 1 && p->max_iter <= 100000u &&
	       p->eps_xy_m >= 0.0 && p->eps_theta_rad >= 0.0 && p->sigma_m > 0.0 &&
	       p->max_corr_xy_m > 0.0 && p->max_corr_theta_rad > 0.0 && p->degen_min >= 0.0 &&
	       p->normal_radius_m > 0.0 && p->jump_m > 0.0 && p->max_fit_m > 0.0 &&
	       p->restarts <= 64u && p->restart_theta_rad >= 0.0;
}

static bool pose_finite(struct pose2 t)
{
	return isfinite(t.x) && isfinite(t.y) && isfinite(t.theta);
}

static void result_reset(struct icp_result *out, struct pose2 guess)
{
	memset(out, 0, sizeof(*out));
	out->valid = false;
	out->t = guess;
	out->reason = NBV_EINVAL;
	out->status = ICP_BAD_ARG;
}

static int fail(struct icp_result *out, int reason, enum icp_status st)
{
	out->valid = false;
	out->reason = reason;
	out->status = st;
	return reason;
}

/* ---- small linear algebra ----------------------------------------------------------- */

/* Solve the 3x3 system h x = b (Cramer). False if (near) singular. The matrices are
 * not const: ISO C before C2X cannot pass double[3][3] as const double (*)[3]. */
static bool solve3(double h[3][3], const double b[3], double x[3])
{
	double c00 = h[1][1] * h[2][2] - h[1][2] * h[2][1];
	double c01 = h[1][2] * h[2][0] - h[1][0] * h[2][2];
	double c02 = h[1][0] * h[2][1] - h[1][1] * h[2][0];
	double det = h[0][0] * c00 + h[0][1] * c01 + h[0][2] * c02;
	double scale = fabs(h[0][0]) + fabs(h[1][1]) + fabs(h[2][2]);
	if (!(fabs(det) > 1e-12 * scale * scale * scale) || !isfinite(det))
		return false;
	double inv[3][3];
	inv[0][0] = c00;
	inv[0][1] = h[0][2] * h[2][1] - h[0][1] * h[2][2];
	inv[0][2] = h[0][1] * h[1][2] - h[0][2] * h[1][1];
	inv[1][0] = c01;
	inv[1][1] = h[0][0] * h[2][2] - h[0][2] * h[2][0];
	inv[1][2] = h[0][2] * h[1][0] - h[0][0] * h[1][2];
	inv[2][0] = c02;
	inv[2][1] = h[0][1] * h[2][0] - h[0][0] * h[2][1];
	inv[2][2] = h[0][0] * h[1][1] - h[0][1] * h[1][0];
	for (int i = 0; i < 3; i++)
		x[i] = (inv[i][0] * b[0] + inv[i][1] * b[1] + inv[i][2] * b[2]) / det;
	return true;
}

static bool invert3(double h[3][3], double out[3][3])
{
	for (int c = 0; c < 3; c++) {
		double e[3] = {0, 0, 0}, x[3];
		e[c] = 1.0;
		if (!solve3(h, e, x))
			return false;
		for (int r = 0; r < 3; r++)
			out[r][c] = x[r];
	}
	return true;
}

/* Smallest eigenvalue of a symmetric 3x3 matrix. */
static double eig_min3(double m[3][3])
{
	double l[3];
	geom_eig3(m, l, NULL);
	return fmin(l[0], fmin(l[1], l[2]));
}

/* ---- the iteration engine, shared by both reference types ---------------------------- */

/*
 * Fills pairs[] for every stride-th data point under transform t with rejection
 * distance dmax and returns how many; *sum_d2 gets the sum of their squared distances.
 * normals: whether the metric needs reference normals.
 */
typedef unsigned (*icp_find_fn)(void *ctx, struct pose2 t, double dmax, bool normals,
				unsigned stride, struct icp_pair *pairs, double *sum_d2);
/* Fills the normals of pairs found without them (NULL: find always gives them). */
typedef void (*icp_normals_fn)(void *ctx, struct icp_pair *pairs, unsigned m);

/* Lu-Milios closed form: the rigid step (in the reference frame) best mapping p onto q. */
static bool step_p2p(const struct icp_pair *pr, unsigned m, struct pose2 *d)
{
	double W = 0, spx = 0, spy = 0, sqx = 0, sqy = 0;
	for (unsigned i = 0; i < m; i++) {
		double w = pr[i].w;
		W += w;
		spx += w * pr[i].px;
		spy += w * pr[i].py;
		sqx += w * pr[i].qx;
		sqy += w * pr[i].qy;
	}
	if (!(W > 0.0))
		return false;
	double mpx = spx / W, mpy = spy / W, mqx = sqx / W, mqy = sqy / W;
	double sxx = 0, sxy = 0, syx = 0, syy = 0;
	for (unsigned i = 0; i < m; i++) {
		double w = pr[i].w, ax = pr[i].px - mpx, ay = pr[i].py - mpy;
		double bx = pr[i].qx - mqx, by = pr[i].qy - mqy;
		sxx += w * ax * bx;
		sxy += w * ax * by;
		syx += w * ay * bx;
		syy += w * ay * by;
	}
	double th = atan2(sxy - syx, sxx + syy);
	double c = cos(th), s = sin(th);
	d->theta = th;
	d->x = mqx - (c * mpx - s * mpy);
	d->y = mqy - (s * mpx + c * mpy);
	return true;
}

/*
 * Normal equations of the point-to-line error about the centre (cx, cy), the rotation
 * column scaled by 1/lever. Line pairs give one row, point pairs two, loose none.
 */
static void accumulate_pl(const struct icp_pair *pr, unsigned m, double cx, double cy, double lever,
			  double gate2, double h[3][3], double g[3], double *sse, double *rows)
{
	double h00 = 0, h01 = 0, h02 = 0, h11 = 0, h12 = 0, h22 = 0, g0 = 0, g1 = 0, g2 = 0;
	double e2 = 0, nr = 0, il = 1.0 / lever;
	for (unsigned i = 0; i < m; i++) {
		const struct icp_pair *q = &pr[i];
		if (q->kind == ICP_REF_LOOSE)
			continue;
		double w = q->w, lx = (q->px - cx) * il, ly = (q->py - cy) * il;
		double ex = q->px - q->qx, ey = q->py - q->qy;
		if (q->kind == ICP_REF_LINE) {
			double j2 = q->nx * -ly + q->ny * lx;
			double e = q->nx * ex + q->ny * ey;
			if (e * e > gate2)
				continue;
			/* weighted row once, then its products (no -ffast-math to do it) */
			double wx = w * q->nx, wy = w * q->ny, wj = w * j2;
			h00 += wx * q->nx;
			h01 += wx * q->ny;
			h02 += wx * j2;
			h11 += wy * q->ny;
			h12 += wy * j2;
			h22 += wj * j2;
			g0 += wx * e;
			g1 += wy * e;
			g2 += wj * e;
			e2 += w * e * e;
			nr += w;
		} else {
			/* rows [1 0 -ly] ex and [0 1 lx] ey */
			if (ex * ex + ey * ey > 2.0 * gate2)
				continue;
			h00 += w;
			h11 += w;
			h02 += w * -ly;
			h12 += w * lx;
			h22 += w * (lx * lx + ly * ly);
			g0 += w * ex;
			g1 += w * ey;
			g2 += w * (-ly * ex + lx * ey);
			e2 += w * (ex * ex + ey * ey);
			nr += 2.0 * w;
		}
	}
	h[0][0] = h00;
	h[0][1] = h[1][0] = h01;
	h[0][2] = h[2][0] = h02;
	h[1][1] = h11;
	h[1][2] = h[2][1] = h12;
	h[2][2] = h22;
	g[0] = g0;
	g[1] = g1;
	g[2] = g2;
	*sse = e2;
	*rows = nr;
}

/* Weighted centroid of the data points of the pairs and their RMS spread (>= floor). */
static void centre_of(const struct icp_pair *pr, unsigned m, double floor_m, double *cx, double *cy,
		      double *lever)
{
	double W = 0, sx = 0, sy = 0;
	for (unsigned i = 0; i < m; i++) {
		W += pr[i].w;
		sx += pr[i].w * pr[i].px;
		sy += pr[i].w * pr[i].py;
	}
	*cx = W > 0 ? sx / W : 0.0;
	*cy = W > 0 ? sy / W : 0.0;
	double s2 = 0;
	for (unsigned i = 0; i < m; i++) {
		double dx = pr[i].px - *cx, dy = pr[i].py - *cy;
		s2 += pr[i].w * (dx * dx + dy * dy);
	}
	double l = W > 0 ? sqrt(s2 / W) : 0.0;
	*lever = l > floor_m ? l : floor_m;
}

/*
 * The prior's rows of a point-to-line step (p->prior; see core/icp.h): the step solves
 * for the increment (dx, dy, dth) of t about its own position, which are the parameters
 * of t, so the prior's information L adds L s^2 to the normal equations and
 * -L s^2 (t - prior_mean) to their right side (s = sigma_m: the rows of h are weighted as
 * 1 / s^2 relative, the prior's are absolute).
 */
static void icp_prior_rows(const struct icp_params *p, struct pose2 t, double h[3][3], double b[3])
{
	if (!p->prior)
		return;
	double s2 = p->sigma_m * p->sigma_m;
	struct pose2 g = p->prior_mean;
	double e[3] = {t.x - g.x, t.y - g.y, geom_angle_diff(t.theta, g.theta)};
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j < 3; j++) {
			double l = 0.5 * (p->prior_info[i][j] + p->prior_info[j][i]) * s2;
			h[i][j] += l;
			b[i] -= l * e[j];
		}
	}
}

/*
 * Gauss-Newton point-to-line step, returned as a pose in the reference frame. The
 * rotation is taken about (cx, cy), the data sensor's position: every data point is
 * within r_max of it, which keeps the 3x3 system well conditioned far from the origin
 * of a global map without a pass to find the centroid.
 */
static bool step_pl(const struct icp_pair *pr, unsigned m, double cx, double cy, double gate2,
		    const struct icp_params *p, struct pose2 t, double *rms2, struct pose2 *d)
{
	double lever = 1.0, h[3][3], g[3], sse, rows, x[3];
	accumulate_pl(pr, m, cx, cy, lever, gate2, h, g, &sse, &rows);
	*rms2 = rows > 0.0 ? sse / rows : INFINITY;
	double b[3] = {-g[0], -g[1], -g[2]};
	icp_prior_rows(p, t, h, b);
	if (!solve3(h, b, x))
		return false;
	double th = x[2] / lever;
	/* p' = c + R(th)(p - c) + dt  ==  R(th) p + (c - R(th) c + dt) */
	double c = cos(th), s = sin(th);
	d->theta = th;
	d->x = cx - (c * cx - s * cy) + x[0];
	d->y = cy - (s * cx + c * cy) + x[1];
	return true;
}

static void pairs_apply(struct icp_pair *pr, unsigned m, struct pose2 d)
{
	double c = cos(d.theta), s = sin(d.theta);
	for (unsigned i = 0; i < m; i++) {
		double x = pr[i].px, y = pr[i].py;
		pr[i].px = c * x - s * y + d.x;
		pr[i].py = s * x + c * y + d.y;
		double dx = pr[i].px - pr[i].qx, dy = pr[i].py - pr[i].qy;
		pr[i].d2 = dx * dx + dy * dy;
	}
}

/* Floor of the squared residual gate: ICP_GATE_K x the noise of a pair of points. */
static double gate_floor2(const struct icp_params *p)
{
	return 2.0 * ICP_GATE_K * ICP_GATE_K * p->sigma_m * p->sigma_m;
}

/*
 * The information matrix of the estimate t in the parameters of t, (x m, y m, theta
 * rad), from the point-to-line normal equations h about the centre (cx, cy) with the
 * rotation column scaled by 1/lever: info = A^-T (h / s2) A^-1, where A maps the centre
 * parameters to those of t (see the covariance below, s2 A h^-1 A^T) and
 *   A^-1 = [[1 0 (ty - cy)] [0 1 -(tx - cx)] [0 0 lever]].
 * It is defined when h is singular (a corridor without end: zero information along its
 * axis), so a caller can combine the constrained directions with a prior.
 */
static void icp_information(double h[3][3], double s2, struct pose2 t, double cx, double cy,
			    double lever, struct icp_result *out)
{
	double ai[3][3] = {{1, 0, t.y - cy}, {0, 1, -(t.x - cx)}, {0, 0, lever}};
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j < 3; j++) {
			double v = 0;
			for (int k = 0; k < 3; k++)
				for (int l = 0; l < 3; l++)
					v += ai[k][i] * h[k][l] * ai[l][j];
			out->info[i][j] = v / s2;
		}
	}
	out->has_info = true;
}

/*
 * Final quality of the last pairs (moved to the final estimate): residual, degeneracy
 * and covariance, the latter two from the point-to-line information whatever the metric
 * (a point-to-point Hessian is isotropic in translation and cannot see a corridor).
 *
 * Degeneracy: the information matrix with the rotation column scaled by the RMS lever
 * arm, divided by the summed weight of its rows, has eigenvalues of 0.1-0.3 for a room
 * and near (normal noise)^2 (~3e-4) along a corridor's axis; below degen_min the
 * alignment is not trusted. A wrong minimum is caught before, by the RMS distance of the
 * inliers to their lines (fit_m above max_fit_m).
 */
static int finish(const struct icp_params *p, struct icp_pair *pr, unsigned m, struct pose2 t,
		  double gate2, struct icp_result *out)
{
	double cx, cy, lever, h[3][3], g[3], sse, rows;
	centre_of(pr, m, p->d_min_m, &cx, &cy, &lever);
	if (!(gate2 < INFINITY)) {
		/* point-to-point ran without a gate: derive one from an ungated pass, so that
		 * the fit, degeneracy and covariance below see the same kind of inliers */
		accumulate_pl(pr, m, cx, cy, lever, INFINITY, h, g, &sse, &rows);
		gate2 = rows > 0.0 ? ICP_GATE_K * ICP_GATE_K * sse / rows : INFINITY;
		if (gate2 < gate_floor2(p))
			gate2 = gate_floor2(p);
	}
	accumulate_pl(pr, m, cx, cy, lever, gate2, h, g, &sse, &rows);
	out->fit_m = rows > 0 ? sqrt(sse / rows) : 0.0;
	if (p->metric == ICP_POINT_TO_POINT) {
		double W = 0, s = 0;
		for (unsigned i = 0; i < m; i++) {
			W += pr[i].w;
			s += pr[i].w * pr[i].d2;
		}
		out->residual_m = W > 0 ? sqrt(s / W) : 0.0;
	} else {
		out->residual_m = out->fit_m;
	}
	if (rows < 3.0)
		return fail(out, NBV_EDEGEN, ICP_POOR_FIT);
	/* Covariance scale: the residual variance floored at the sensor's. */
	double s2 = rows > 3.0 ? sse / (rows - 3.0) : sse;
	if (s2 < p->sigma_m * p->sigma_m)
		s2 = p->sigma_m * p->sigma_m;
	/* the information exists whatever the conditioning (a corridor's is rank 2) and
	 * the fit (a poor one is weighted by its own residuals) */
	icp_information(h, s2, t, cx, cy, lever, out);
	/* a wrong local minimum leaves the inliers far off their lines */
	if (!(out->fit_m <= p->max_fit_m))
		return fail(out, NBV_EDEGEN, ICP_POOR_FIT);
	double hn[3][3];
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			hn[i][j] = rows > 0 ? h[i][j] / rows : 0.0;
	out->info_min = eig_min3(hn);
	if (!(out->info_min >= p->degen_min))
		return fail(out, NBV_EDEGEN, ICP_DEGENERATE);
	/* Covariance: s2 H^-1 (the inverse of out->info). */
	double hi[3][3];
	if (!invert3(h, hi))
		return fail(out, NBV_EDEGEN, ICP_DEGENERATE);
	/* Unscale the rotation (th = x2 / lever), then map the centre-rotation parameters
	 * to those of t: dx_t = dx - dth (ty - cy), dy_t = dy + dth (tx - cx). */
	double a[3][3] = {
		{1, 0, -(t.y - cy) / lever}, {0, 1, (t.x - cx) / lever}, {0, 0, 1.0 / lever}};
	for (int i = 0; i < 3; i++) {
		for (int j = 0; j < 3; j++) {
			double v = 0;
			for (int k = 0; k < 3; k++)
				for (int l = 0; l < 3; l++)
					v += a[i][k] * hi[k][l] * a[j][l];
			out->cov[i][j] = s2 * v;
		}
	}
	out->valid = true;
	out->reason = NBV_OK;
	out->status = ICP_OK;
	return NBV_OK;
}

/*
 * Coarse-to-fine schedule. The first steps are point-to-point on every
 * ICP_COARSE_STRIDE-th data point whatever the metric: point-to-line has the narrower
 * basin (a wrong pairing pulls along a whole line), and point-to-point converges slowly,
 * so these are the many steps, and they only need to bring the estimate into the basin.
 * Once a coarse step is below the thresholds, the metric's steps run on every point
 * until the step is below eps. Tried and rejected: an intermediate level on every 2nd
 * point (the switch to full resolution then needs as many steps as before); point-to-line
 * coarse steps (10-15 % faster on the synthetic benchmark, but wrong minima in the
 * partial-map test and more failures on the real ACES log: 10.0 % against 8.2 % of the
 * pairs off by over 10 cm).
 */
#define ICP_COARSE_STRIDE    4u
#define ICP_COARSE_XY_M      0.02 /* tuning */
#define ICP_COARSE_THETA_RAD 0.02 /* tuning */

static int icp_run(const struct icp_params *p, struct pose2 guess, icp_find_fn find,
		   icp_normals_fn normals, void *ctx, struct icp_pair *pairs,
		   struct icp_result *out)
{
	struct pose2 t = guess, d = {0, 0, 0};
	double dmax = p->d_max_m;
	bool pl = p->metric == ICP_POINT_TO_LINE;
	unsigned m = 0, stride = 1;
	bool coarse = true;
	/* Point-to-line rows whose residual exceeds ICP_GATE_K x the last RMS (floored at
	 * the noise of two points) are left out: the rejection distance, set by the point
	 * distances along the lines, lets through pairs from surfaces the other scan does
	 * not see. */
	double gate_min2 = gate_floor2(p);
	double gate2 = INFINITY;
	struct pose2 hist[ICP_CYCLE];
	unsigned n_hist = 0;
	out->reason = NBV_OK;
	out->status = ICP_OK;
	for (unsigned it = 0; it < p->max_iter; it++) {
		double sum_d2 = 0.0;
		stride = coarse ? ICP_COARSE_STRIDE : 1u;
		m = find(ctx, t, dmax, pl, stride, pairs, &sum_d2);
		if (stride > 1u && m < 2u * p->min_pairs) {
			stride = 1u; /* a sparse overlap: keep every point */
			m = find(ctx, t, dmax, pl, stride, pairs, &sum_d2);
		}
		out->iterations = it + 1;
		out->pairs = m;
		if (m < p->min_pairs || m < 3)
			return fail(out, NBV_EDEGEN, ICP_FEW_PAIRS);
		double rms2 = INFINITY;
		/* with a prior the coarse steps are point-to-line too: the closed-form
		 * point-to-point step cannot take the prior and slides along a corridor */
		bool ok = pl && (!coarse || p->prior)
				  ? step_pl(pairs, m, t.x, t.y, gate2, p, t, &rms2, &d)
				  : step_p2p(pairs, m, &d);
		if (!ok)
			return fail(out, NBV_EDEGEN, ICP_DEGENERATE);
		t = pose_compose(d, t);
		out->t = t;
#ifdef ICP_TRACE
		ICP_TRACE(it, coarse, stride, m, d, pairs, gate2, dmax);
#endif
		if (!isfinite(t.x) || !isfinite(t.y) || !isfinite(t.theta) ||
		    hypot(t.x - guess.x, t.y - guess.y) > p->max_corr_xy_m ||
		    fabs(geom_angle_diff(t.theta, guess.theta)) > p->max_corr_theta_rad)
			return fail(out, NBV_EDEGEN, ICP_DIVERGED);
		double step_xy = hypot(d.x, d.y), step_th = fabs(d.theta);
		/* The rejection distance and the gate follow the residuals (before the step:
		 * slightly conservative, one pass less) while the estimate moves; once steps
		 * are below ICP_SETTLE they stay, else their every small change flips a few
		 * marginal pairs and the pairing never settles to an eps step. */
		if (step_xy >= ICP_SETTLE_XY_M || step_th >= ICP_SETTLE_THETA_RAD) {
			double r = p->shrink_k * sqrt(sum_d2 / m);
			if (r < dmax)
				dmax = r > p->d_min_m ? r : p->d_min_m;
			if (rms2 < INFINITY)
				gate2 = ICP_GATE_K * ICP_GATE_K * rms2 > gate_min2
						? ICP_GATE_K * ICP_GATE_K * rms2
						: gate_min2;
		}
		if (coarse) {
			coarse = !(step_xy < ICP_COARSE_XY_M && step_th < ICP_COARSE_THETA_RAD);
			continue;
		}
		if (step_xy < p->eps_xy_m && step_th < p->eps_theta_rad) {
			out->converged = true;
			break;
		}
		/* A pairing can alternate between two or three sets whose optima lie within
		 * 1e-4 of each other: back at an estimate of the last ICP_CYCLE steps is as
		 * converged as it gets (else such a cycle runs to the iteration cap). */
		bool cycle = false;
		for (unsigned h = 0; h < ICP_CYCLE && h < n_hist; h++)
			cycle = cycle ||
				(hypot(t.x - hist[h].x, t.y - hist[h].y) < p->eps_xy_m &&
				 fabs(geom_angle_diff(t.theta, hist[h].theta)) < p->eps_theta_rad);
		if (cycle) {
			out->converged = true;
			break;
		}
		hist[n_hist % ICP_CYCLE] = t;
		n_hist++;
	}
	if (stride > 1u) {
		/* the cap hit a subsampled iteration: judge the result on every point */
		double sum_d2;
		m = find(ctx, t, dmax, pl, 1u, pairs, &sum_d2);
		out->pairs = m;
		if (m < p->min_pairs || m < 3)
			return fail(out, NBV_EDEGEN, ICP_FEW_PAIRS);
	} else {
		/* the pairs were found before the last step: move them with it */
		pairs_apply(pairs, m, d);
	}
	if (!pl && normals)
		normals(ctx, pairs, m);
	return finish(p, pairs, m, t, pl ? gate2 : INFINITY, out);
}

/*
 * icp_run() from the guess and, when that lands in a wrong minimum (poor fit) or
 * diverges, from up to p->restarts guesses turned by +-restart_theta_rad, +-2x, ...:
 * a heading error of several degrees puts the far points beyond d_max, and restarts in
 * heading are what recovers most of those on real logs. The first valid result wins.
 */
static int icp_solve(const struct icp_params *p, struct pose2 guess, icp_find_fn find,
		     icp_normals_fn normals, void *ctx, struct icp_pair *pairs,
		     struct icp_result *out)
{
	int rc = icp_run(p, guess, find, normals, ctx, pairs, out);
	unsigned iters = out->iterations;
	for (unsigned r = 0; r < p->restarts && !out->valid; r++) {
		if (out->status != ICP_POOR_FIT && out->status != ICP_DIVERGED)
			break;
		double k = (double)(r / 2u + 1u) * ((r & 1u) ? -1.0 : 1.0);
		struct pose2 g = guess;
		g.theta = geom_angle_norm(g.theta + k * p->restart_theta_rad);
		result_reset(out, g);
		rc = icp_run(p, g, find, normals, ctx, pairs, out);
		iters += out->iterations;
		out->restarts = r + 1u;
		if (out->valid &&
		    fabs(geom_angle_diff(out->t.theta, guess.theta)) > p->max_corr_theta_rad) {
			rc = fail(out, NBV_EDEGEN, ICP_DIVERGED);
		}
	}
	out->iterations = iters;
	return rc;
}

/*
 * Kind and normal of a neighbourhood from its point sums s = {x, y, xx, xy, yy} over n
 * points: a line when the spread across the principal axis is well below the spread
 * along it; a corner, blob or pole otherwise; loose with fewer than 3 points.
 */
static uint8_t pca_normal(unsigned n, const double s[5], double *nx, double *ny, double *ratio)
{
	*nx = *ny = 0.0;
	if (ratio)
		*ratio = INFINITY;
	if (n < 3)
		return ICP_REF_LOOSE;
	double in = 1.0 / n, mx = s[0] * in, my = s[1] * in;
	double a = s[2] * in - mx * mx, b = s[3] * in - mx * my, d = s[4] * in - my * my;
	double half = 0.5 * (a - d), rad = sqrt(half * half + b * b);
	double lmin = 0.5 * (a + d) - rad, lmax = 0.5 * (a + d) + rad;
	if (ratio && lmax > 0.0)
		*ratio = fmax(lmin, 0.0) / lmax;
	if (!(lmax > 0.0) || lmin > ICP_PLANARITY_MAX * lmax)
		return ICP_REF_POINT;
	/* eigenvector of lmin: (b, lmin - a) or (lmin - d, b), the better conditioned */
	double vx = b, vy = lmin - a, ux = lmin - d, uy = b;
	if (ux * ux + uy * uy > vx * vx + vy * vy) {
		vx = ux;
		vy = uy;
	}
	double len = sqrt(vx * vx + vy * vy);
	if (!(len > 0.0))
		return ICP_REF_POINT;
	*nx = vx / len;
	*ny = vy / len;
	return ICP_REF_LINE;
}

/* ---- pmap reference ------------------------------------------------------------------ */

struct map_ctx {
	const struct pmap *ref;
	const struct vec2 *pts;
	size_t n;
	const struct icp_params *p;
	struct icp_workspace *ws;
};

/* Tuning: a map normal whose spread ratio (across / along) is above ICP_SHRINK_RATIO
 * tries up to ICP_SHRINK_TRIES halvings of its disc that keep ICP_SHRINK_MIN_PTS points */
#define ICP_SHRINK_RATIO   0.02
#define ICP_SHRINK_TRIES   2u
#define ICP_SHRINK_MIN_PTS 4u

/* pca_normal() of the k map points neigh[] around q. */
static uint8_t disc_normal(const struct pmap *ref, const struct pmap_point *q,
			   const uint32_t *neigh, size_t k, double *nx, double *ny, double *ratio)
{
	const struct pmap_point *pp = ref->pts;
	double s[5] = {0, 0, 0, 0, 0};
	for (size_t i = 0; i < k; i++) {
		/* relative to q: well-conditioned sums of squares */
		double x = pp[neigh[i]].x - q->x, y = pp[neigh[i]].y - q->y;
		s[0] += x;
		s[1] += y;
		s[2] += x * x;
		s[3] += x * y;
		s[4] += y * y;
	}
	return pca_normal((unsigned)k, s, nx, ny, ratio);
}

/* PCA normal of the map around point j (cached per call); returns its kind. */
static uint8_t map_normal(struct map_ctx *c, uint32_t j, double *nx, double *ny)
{
	struct icp_workspace *ws = c->ws;
	if (ws->stamp[j] != ws->gen) {
		const struct pmap_point *q = &c->ref->pts[j];
		double r = c->p->normal_radius_m;
		size_t k = 0;
		for (unsigned tries = 0; tries < 4; tries++) {
			k = pmap_radius(c->ref, q->x, q->y, r, ws->neigh, ICP_NORMAL_NEIGH);
			if (k <= ICP_NORMAL_NEIGH)
				break;
			r *= 0.6; /* too dense here: a smaller disc keeps the fit local */
		}
		if (k > ICP_NORMAL_NEIGH)
			k = ICP_NORMAL_NEIGH;
		double vx, vy, ratio;
		uint8_t kind = disc_normal(c->ref, q, ws->neigh, k, &vx, &vy, &ratio);
		/*
		 * Near a corner the disc takes in the other wall: the point is no line (its
		 * point-to-point rows carry the along-wall offset between two scans' beam
		 * samples, up to half their spacing and of one sign along the stretch: a
		 * noise-free rotation error of ~3 mrad at r_max 8), or a line tilted towards
		 * the corner (the same offset, scaled by the tilt). Smaller discs, while they
		 * hold enough points, keep the normal whose spread across is the smallest
		 * part of the spread along: the wall's own line, and the corner's point rows
		 * only at the corner itself. On a clean wall the full disc stays (the ratio
		 * is noise over length, smallest for the longest stretch).
		 */
		for (unsigned tries = 0;
		     c->p->corner_lines && ratio > ICP_SHRINK_RATIO && tries < ICP_SHRINK_TRIES;
		     tries++) {
			r *= 0.5;
			size_t k2 = pmap_radius(c->ref, q->x, q->y, r, ws->neigh, ICP_NORMAL_NEIGH);
			if (k2 < ICP_SHRINK_MIN_PTS)
				break;
			if (k2 > ICP_NORMAL_NEIGH)
				k2 = ICP_NORMAL_NEIGH;
			double sx, sy, r2;
			uint8_t k2kind = disc_normal(c->ref, q, ws->neigh, k2, &sx, &sy, &r2);
			if (k2kind == ICP_REF_LINE && r2 < ratio) {
				kind = k2kind;
				vx = sx;
				vy = sy;
				ratio = r2;
			}
		}
		float fx = (float)vx, fy = (float)vy;
		ws->nrm_x[j] = fx;
		ws->nrm_y[j] = fy;
		ws->nrm_kind[j] = kind;
		ws->stamp[j] = ws->gen;
	}
	*nx = ws->nrm_x[j];
	*ny = ws->nrm_y[j];
	return ws->nrm_kind[j];
}

/*
 * The reference geometry of pair pr: its point's map normal; at a point that is no line
 * (a corner), the line through it and the reference point next nearest to the data
 * point (Censi's PL-ICP pairs every point with the segment of its two nearest), which at
 * a corner is the data point's own wall. Point-to-point rows there would carry the
 * along-wall offset between the two scans' beam samples (up to half their spacing, of
 * one sign along the stretch: a noise-free rotation error of ~3 mrad at r_max 8).
 */
#define ICP_PAIR_LINE_SIN 0.5 /* tuning: 30 degrees */
static void pair_normal(struct map_ctx *c, struct icp_pair *pr)
{
	pr->kind = map_normal(c, pr->ref, &pr->nx, &pr->ny);
	if (pr->kind != ICP_REF_POINT || !c->p->corner_lines)
		return;
	double d2;
	int32_t k = pmap_nearest(c->ref, pr->px, pr->py, c->p->normal_radius_m, pr->ref, &d2);
	if (k < 0)
		return;
	double tx = c->ref->pts[k].x - pr->qx, ty = c->ref->pts[k].y - pr->qy;
	double len = sqrt(tx * tx + ty * ty);
	/* the data point must lie along that line, not across it (the other wall's sample:
	 * then the point rows stay, off by less than the data point's distance to q) */
	double ex = pr->px - pr->qx, ey = pr->py - pr->qy;
	if (!(len > 0.0) ||
	    fabs(ex * ty - ey * tx) > ICP_PAIR_LINE_SIN * len * sqrt(ex * ex + ey * ey))
		return;
	pr->nx = -ty / len;
	pr->ny = tx / len;
	pr->kind = ICP_REF_LINE;
}

static unsigned map_find(void *vctx, struct pose2 t, double dmax, bool normals, unsigned stride,
			 struct icp_pair *pairs, double *sum_d2)
{
	struct map_ctx *c = vctx;
	double co = cos(t.theta), si = sin(t.theta), s2 = c->p->sigma_m * c->p->sigma_m;
	double sd2 = 0.0;
	unsigned m = 0;
	for (size_t i = 0; i < c->n; i += stride) {
		double px = co * c->pts[i].x - si * c->pts[i].y + t.x;
		double py = si * c->pts[i].x + co * c->pts[i].y + t.y;
		double d2;
		int32_t j = pmap_nearest(c->ref, px, py, dmax, PMAP_NIL, &d2);
		if (j < 0)
			continue;
		const struct pmap_point *q = &c->ref->pts[j];
		struct icp_pair *pr = &pairs[m++];
		pr->px = px;
		pr->py = py;
		pr->qx = q->x;
		pr->qy = q->y;
		pr->d2 = d2;
		sd2 += d2;
		/* inverse variance of the pair, relative to two fresh points */
		pr->w = 2.0 * s2 / (s2 + q->sigma * q->sigma);
		pr->ref = (uint32_t)j;
		pr->nx = pr->ny = 0.0;
		pr->kind = ICP_REF_LOOSE;
		if (normals)
			pair_normal(c, pr);
	}
	*sum_d2 = sd2;
	return m;
}

static void map_normals(void *vctx, struct icp_pair *pairs, unsigned m)
{
	for (unsigned i = 0; i < m; i++)
		pair_normal(vctx, &pairs[i]);
}

int icp_align(const struct pmap *ref, const struct vec2 *pts, size_t n, struct pose2 guess,
	      const struct icp_params *p, struct icp_workspace *ws, struct icp_result *out)
{
	if (!out)
		return NBV_EINVAL;
	result_reset(out, guess);
	if (!ref || !ws || (!pts && n > 0) || !params_ok(p))
		return fail(out, NBV_EINVAL, ICP_BAD_ARG);
	if (n > ICP_MAX_POINTS)
		return fail(out, NBV_EFULL, ICP_TOO_MANY);
	if (!pose_finite(guess))
		return fail(out, NBV_EINVAL, ICP_BAD_ARG);
	for (size_t i = 0; i < n; i++)
		if (!isfinite(pts[i].x) || !isfinite(pts[i].y))
			return fail(out, NBV_EINVAL, ICP_BAD_ARG);
	if (n == 0 || ref->n == 0)
		return fail(out, NBV_EDEGEN, ICP_EMPTY);
	if (++ws->gen == 0) {
		memset(ws->stamp, 0, sizeof(ws->stamp));
		ws->gen = 1;
	}
	struct map_ctx c = {ref, pts, n, p, ws};
	return icp_solve(p, guess, map_find, map_normals, &c, ws->pairs, out);
}

/* ---- scan reference ------------------------------------------------------------------ */

/*
 * Beam directions of the scan geometry (start, step, n), cached in the workspace: the
 * mission's scanner keeps one geometry, so the trigonometry runs once, not per match.
 */
static const struct icp_dir_table *dir_table(struct icp_scan_workspace *ws, const struct scan *s)
{
	for (unsigned t = 0; t < 2; t++) {
		struct icp_dir_table *d = &ws->dirs[t];
		if (d->magic == ICP_DIR_MAGIC && d->n == s->n_beams &&
		    d->start_rad == s->start_rad && d->step_rad == s->step_rad)
			return d;
	}
	/* replace the entry not used last */
	ws->dir_last = (ws->dir_last & 1u) ^ 1u;
	struct icp_dir_table *d = &ws->dirs[ws->dir_last];
	for (unsigned i = 0; i < s->n_beams; i++) {
		double a = s->start_rad + (double)i * s->step_rad;
		d->c[i] = cos(a);
		d->s[i] = sin(a);
	}
	d->magic = ICP_DIR_MAGIC;
	d->n = s->n_beams;
	d->start_rad = s->start_rad;
	d->step_rad = s->step_rad;
	return d;
}

/* End points (and unit rays and ranges if ux) of the valid beams of s, with their beam
 * numbers. */
static unsigned scan_points(const struct scan *s, const struct icp_dir_table *d, double *x,
			    double *y, double *ux, double *uy, double *rr, uint16_t *beam)
{
	unsigned k = 0;
	double r_max = s->r_max_m;
	for (unsigned i = 0; i < s->n_beams; i++) {
		double r = s->range_m[i];
		/* scan_beam_valid(), inline: this loop runs for every beam of every match */
		if (s->status[i] != SCAN_BEAM_OK || !(r > 0.0 && r <= r_max))
			continue;
		x[k] = r * d->c[i];
		y[k] = r * d->s[i];
		if (ux) {
			ux[k] = d->c[i];
			uy[k] = d->s[i];
			rr[k] = r;
		}
		beam[k] = (uint16_t)i;
		k++;
	}
	return k;
}

/*
 * Normals of all reference points: a PCA over the points of the same contiguous run
 * (no gap above jump_m) within about normal_radius_m of the point, found by a two-pointer
 * sweep (the window moves monotonically with k) and summed from prefix sums, so the cost
 * is O(n) whatever the window size (at 0.25 deg and 1 m a window holds ~60 beams).
 */
static void scan_normals(struct icp_scan_workspace *ws, const struct icp_params *p, double step_rad)
{
	unsigned n = ws->n_ref;
	double(*ps)[SCAN_MAX_BEAMS + 1] = ws->ps;
	for (unsigned i = 0; i < 5; i++)
		ps[i][0] = 0.0;
	/* centred on the first point: keeps the sums of squares well conditioned */
	double ox = ws->rx[0], oy = ws->ry[0];
	for (unsigned k = 0; k < n; k++) {
		double x = ws->rx[k] - ox, y = ws->ry[k] - oy;
		ps[0][k + 1] = ps[0][k] + x;
		ps[1][k + 1] = ps[1][k] + y;
		ps[2][k + 1] = ps[2][k] + x * x;
		ps[3][k + 1] = ps[3][k] + x * y;
		ps[4][k + 1] = ps[4][k] + y * y;
	}
	/*
	 * Far from the sensor the beams spread: at range r neighbouring points of one
	 * surface are r dphi / cos(incidence) apart. The jump limit and the normal window
	 * grow with that spacing (ICP_JUMP_BEAMS, ICP_NORMAL_BEAMS), so that a wall 30 m
	 * away still has lines, and not only within jump_m / normal_radius_m.
	 */
	double j2 = p->jump_m * p->jump_m, r2 = p->normal_radius_m * p->normal_radius_m;
	/* seg[k]: last index of the run holding k */
	uint16_t *seg = ws->seg;
	seg[n - 1] = (uint16_t)(n - 1);
	for (unsigned k = n - 1; k-- > 0;) {
		double dx = ws->rx[k + 1] - ws->rx[k], dy = ws->ry[k + 1] - ws->ry[k];
		double ux = ws->ux[k + 1] - ws->ux[k], uy = ws->uy[k + 1] - ws->uy[k];
		double rr = ws->rr[k] > ws->rr[k + 1] ? ws->rr[k] : ws->rr[k + 1];
		/* |u_k+1 - u_k| is the angle between the two beams (invalid ones between) */
		double lim2 = ICP_JUMP_BEAMS * ICP_JUMP_BEAMS * rr * rr * (ux * ux + uy * uy);
		if (lim2 < j2)
			lim2 = j2;
		seg[k] = dx * dx + dy * dy <= lim2 ? seg[k + 1] : (uint16_t)k;
	}
	double nb2 = ICP_NORMAL_BEAMS * ICP_NORMAL_BEAMS * step_rad * step_rad;
	unsigned lo = 0, hi = 0;
	for (unsigned k = 0; k < n; k++) {
		double rk2 = nb2 * ws->rr[k] * ws->rr[k];
		double w2 = rk2 > r2 ? rk2 : r2;
		if (k > 0 && seg[k - 1] != seg[k])
			lo = k; /* a new run starts at k */
		while (lo < k) {
			double dx = ws->rx[lo] - ws->rx[k], dy = ws->ry[lo] - ws->ry[k];
			if (dx * dx + dy * dy <= w2)
				break;
			lo++;
		}
		if (hi < k)
			hi = k;
		while (hi < seg[k]) {
			double dx = ws->rx[hi + 1] - ws->rx[k], dy = ws->ry[hi + 1] - ws->ry[k];
			if (dx * dx + dy * dy > w2)
				break;
			hi++;
		}
		double s[5];
		for (unsigned i = 0; i < 5; i++)
			s[i] = ps[i][hi + 1] - ps[i][lo];
		ws->kind[k] = pca_normal(hi - lo + 1u, s, &ws->nx[k], &ws->ny[k], NULL);
	}
}

struct scan_ctx {
	struct icp_scan_workspace *ws;
	const struct icp_params *p;
};

/*
 * Bracket of the bearing of (px, py) among the reference rays: the number of rays at or
 * below it (rays are sorted by angle). Found by walking from the previous data point's
 * bracket with cross-product signs (no atan2): consecutive data points have nearly
 * consecutive bearings, so the walk is a step or two. A point outside the wedge of the
 * reference rays gets the nearer end. Needs the wedge to span at most 180 degrees.
 */
static unsigned scan_bracket(const struct icp_scan_workspace *ws, double px, double py, unsigned br)
{
	unsigned n = ws->n_ref;
	if (br > n)
		br = n;
	while (br < n && ws->ux[br] * py - ws->uy[br] * px >= 0.0)
		br++;
	while (br > 0 && ws->ux[br - 1] * py - ws->uy[br - 1] * px < 0.0)
		br--;
	if (br > 0 && br < n)
		return br; /* inside the wedge: the signs are monotone there */
	/* at an end: inside the wedge it is right, outside take the nearer end (outside,
	 * the signs wrap around behind the sensor and the walk may end at either) */
	double c0 = ws->ux[0] * py - ws->uy[0] * px;
	double c1 = ws->ux[n - 1] * py - ws->uy[n - 1] * px;
	if (c0 >= 0.0 && c1 <= 0.0)
		return br;
	double d0 = ws->ux[0] * px + ws->uy[0] * py;
	double d1 = ws->ux[n - 1] * px + ws->uy[n - 1] * py;
	return d0 >= d1 ? 0u : n;
}

/*
 * Exact nearest reference point to (px, py) within sqrt(*best), bracket up the number of
 * rays at or below its bearing. With a = u.p and c = u x p for the unit ray u of a
 * reference point at range r, its squared distance is (a - r)^2 + c^2, and every point
 * farther from the bearing than ray k, on k's side, is at least lb2(k) away: c^2 while
 * a > 0, |p|^2 beyond 90 degrees; the bound only grows away from the bearing.
 *
 * First a fixed window of ICP_WIN rays around the bracket (straight-line code, no
 * data-dependent branch: the walk it replaces mispredicted its exits about once per
 * point), then one bound test on each side; only when a side's next ray could still be
 * nearer does the walk continue there (a grazing surface, a point far off the scan).
 * Ties between equally distant points go to the lower index.
 */
#define ICP_WIN 4u

static inline double ray_lb2(const struct icp_scan_workspace *ws, unsigned k, double px, double py,
			     double pn2)
{
	double a = ws->ux[k] * px + ws->uy[k] * py, cr = ws->ux[k] * py - ws->uy[k] * px;
	return a > 0.0 ? cr * cr : pn2;
}

static inline double ray_d2(const struct icp_scan_workspace *ws, unsigned k, double px, double py)
{
	double a = ws->ux[k] * px + ws->uy[k] * py, cr = ws->ux[k] * py - ws->uy[k] * px;
	double e = a - ws->rr[k];
	return e * e + cr * cr;
}

static inline uint64_t d2_key(double d2, unsigned k)
{
	uint64_t u;
	memcpy(&u, &d2, sizeof(u));
	return (u & ~(uint64_t)3u) | k;
}

static inline double key_d2(uint64_t u)
{
	double d;
	u &= ~(uint64_t)3u;
	memcpy(&d, &u, sizeof(d));
	return d;
}

static int scan_nearest(const struct icp_scan_workspace *ws, double px, double py, unsigned up,
			double *best)
{
	unsigned n = ws->n_ref;
	double pn2 = px * px + py * py, bd = *best;
	int bi = -1;
	unsigned lo = 0, hi = n; /* rays [lo, hi) are done */
	if (n >= ICP_WIN) {
		lo = up >= ICP_WIN / 2u ? up - ICP_WIN / 2u : 0u;
		lo = lo < n - ICP_WIN ? lo : n - ICP_WIN;
		hi = lo + ICP_WIN;
		/* the nearest of the window without a branch: the squared distances as bit
		 * patterns (ordered as the values, >= 0) with the window index in the two
		 * lowest bits, so that integer minima (cmov) give distance and index; ties
		 * within 4 ulp go to the lower index */
		uint64_t k0 = d2_key(ray_d2(ws, lo, px, py), 0u);
		uint64_t k1 = d2_key(ray_d2(ws, lo + 1u, px, py), 1u);
		uint64_t k2 = d2_key(ray_d2(ws, lo + 2u, px, py), 2u);
		uint64_t k3 = d2_key(ray_d2(ws, lo + 3u, px, py), 3u);
		k0 = k1 < k0 ? k1 : k0;
		k2 = k3 < k2 ? k3 : k2;
		k0 = k2 < k0 ? k2 : k0;
		double dw = key_d2(k0);
		unsigned sw = 0u - (unsigned)(dw < bd);
		bi = (int)(((lo + (unsigned)(k0 & 3u)) & sw) | ((unsigned)bi & ~sw));
		bd = dw < bd ? dw : bd;
	} else {
		lo = hi = up;
	}
	/* the window holds the bracket's neighbours on both sides (lo < up <= hi or an
	 * end), so rays below lo are below the bearing and rays from hi up above it */
	for (unsigned k = hi; k < n && ray_lb2(ws, k, px, py, pn2) <= bd; k++) {
		double d2 = ray_d2(ws, k, px, py);
		if (d2 < bd) {
			bd = d2;
			bi = (int)k;
		}
	}
	for (unsigned k = lo; k-- > 0 && ray_lb2(ws, k, px, py, pn2) <= bd;) {
		double d2 = ray_d2(ws, k, px, py);
		if (d2 <= bd && d2 < *best) {
			bd = d2;
			bi = (int)k;
		}
	}
	*best = bd;
	return bi;
}

/*
 * The window of ICP_WIN rays from lo (lo >= 1, lo + ICP_WIN < n) and the rays lo - 1
 * and hi = lo + ICP_WIN just outside it, for the point (px, py): false unless the
 * bracket lies inside the window (ray lo - 1 at or below the bearing, ray hi above it).
 * Else *bracket, the window's nearest (*key: its squared distance as a bit pattern with
 * the window index in the two lowest bits, see d2_key()) and the distance bounds *lh,
 * *ll of the rays from hi up and from lo - 1 down (ray_lb2()). With SSE2 (every x86-64)
 * two rays per instruction; elsewhere the same arithmetic one ray at a time. Both give
 * the same bits: the same products and sums in the same order, and the minimum of
 * non-negative doubles is the minimum of their bit patterns.
 */
#if defined(__SSE2__)
static inline __attribute__((always_inline)) bool scan_window(const struct icp_scan_workspace *ws,
							      double px, double py, unsigned lo,
							      unsigned *bracket, uint64_t *key,
							      double *lh, double *ll)
{
	static const uint8_t bits[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};
	unsigned hi = lo + ICP_WIN;
	__m128d vx = _mm_set1_pd(px), vy = _mm_set1_pd(py), zero = _mm_setzero_pd();
	/* lane 0: ray lo - 1, lane 1: ray hi */
	__m128d bx = _mm_loadh_pd(_mm_load_sd(&ws->ux[lo - 1u]), &ws->ux[hi]);
	__m128d by = _mm_loadh_pd(_mm_load_sd(&ws->uy[lo - 1u]), &ws->uy[hi]);
	__m128d ba = _mm_add_pd(_mm_mul_pd(bx, vx), _mm_mul_pd(by, vy));
	__m128d bc = _mm_sub_pd(_mm_mul_pd(bx, vy), _mm_mul_pd(by, vx));
	/* cl >= 0 and ch < 0: mask bits 0 (cl >= 0) and 1 (ch >= 0) are 1, 0 */
	if (_mm_movemask_pd(_mm_cmpge_pd(bc, zero)) != 1)
		return false;
	__m128d ux0 = _mm_loadu_pd(&ws->ux[lo]), ux1 = _mm_loadu_pd(&ws->ux[lo + 2u]);
	__m128d uy0 = _mm_loadu_pd(&ws->uy[lo]), uy1 = _mm_loadu_pd(&ws->uy[lo + 2u]);
	__m128d a0 = _mm_add_pd(_mm_mul_pd(ux0, vx), _mm_mul_pd(uy0, vy));
	__m128d a1 = _mm_add_pd(_mm_mul_pd(ux1, vx), _mm_mul_pd(uy1, vy));
	__m128d c0 = _mm_sub_pd(_mm_mul_pd(ux0, vy), _mm_mul_pd(uy0, vx));
	__m128d c1 = _mm_sub_pd(_mm_mul_pd(ux1, vy), _mm_mul_pd(uy1, vx));
	__m128d e0 = _mm_sub_pd(a0, _mm_loadu_pd(&ws->rr[lo]));
	__m128d e1 = _mm_sub_pd(a1, _mm_loadu_pd(&ws->rr[lo + 2u]));
	__m128d d0 = _mm_add_pd(_mm_mul_pd(e0, e0), _mm_mul_pd(c0, c0));
	__m128d d1 = _mm_add_pd(_mm_mul_pd(e1, e1), _mm_mul_pd(c1, c1));
	unsigned below = (unsigned)_mm_movemask_pd(_mm_cmpge_pd(c0, zero)) |
			 (unsigned)_mm_movemask_pd(_mm_cmpge_pd(c1, zero)) << 2;
	*bracket = lo + bits[below];
	/* keys: the bit patterns with the window index in the two lowest bits */
	__m128i mask = _mm_set1_epi64x(~(long long)3);
	__m128d k0 = _mm_castsi128_pd(
		_mm_or_si128(_mm_and_si128(_mm_castpd_si128(d0), mask), _mm_set_epi64x(1, 0)));
	__m128d k1 = _mm_castsi128_pd(
		_mm_or_si128(_mm_and_si128(_mm_castpd_si128(d1), mask), _mm_set_epi64x(3, 2)));
	__m128d km = _mm_min_pd(k0, k1);
	km = _mm_min_sd(km, _mm_unpackhi_pd(km, km));
	double kd = _mm_cvtsd_f64(km);
	memcpy(key, &kd, sizeof(*key));
	/* bounds beyond the window: c^2 while a > 0, else |p|^2 */
	__m128d pn2 = _mm_set1_pd(px * px + py * py);
	__m128d pos = _mm_cmpgt_pd(ba, zero);
	__m128d lb = _mm_or_pd(_mm_and_pd(pos, _mm_mul_pd(bc, bc)), _mm_andnot_pd(pos, pn2));
	*ll = _mm_cvtsd_f64(lb);
	*lh = _mm_cvtsd_f64(_mm_unpackhi_pd(lb, lb));
	return true;
}
#else
static inline __attribute__((always_inline)) bool scan_window(const struct icp_scan_workspace *ws,
							      double px, double py, unsigned lo,
							      unsigned *bracket, uint64_t *key,
							      double *lh, double *ll)
{
	unsigned hi = lo + ICP_WIN;
	double ah = ws->ux[hi] * px + ws->uy[hi] * py, ch = ws->ux[hi] * py - ws->uy[hi] * px;
	double al = ws->ux[lo - 1u] * px + ws->uy[lo - 1u] * py;
	double cl = ws->ux[lo - 1u] * py - ws->uy[lo - 1u] * px;
	if (!(cl >= 0.0 && ch < 0.0))
		return false;
	double pn2 = px * px + py * py;
	unsigned below = 0;
	uint64_t kk[ICP_WIN];
	for (unsigned j = 0; j < ICP_WIN; j++) {
		unsigned k = lo + j;
		double a = ws->ux[k] * px + ws->uy[k] * py;
		double cr = ws->ux[k] * py - ws->uy[k] * px;
		double e = a - ws->rr[k];
		below += (unsigned)(cr >= 0.0);
		kk[j] = d2_key(e * e + cr * cr, j);
	}
	*bracket = lo + below;
	uint64_t k0 = kk[1] < kk[0] ? kk[1] : kk[0];
	uint64_t k2 = kk[3] < kk[2] ? kk[3] : kk[2];
	*key = k2 < k0 ? k2 : k0;
	*lh = ah > 0.0 ? ch * ch : pn2;
	*ll = al > 0.0 ? cl * cl : pn2;
	return true;
}
#endif

/*
 * scan_nearest() without the bracket walk, for a point whose bracket is about g (the
 * previous point's plus the stride): the window of ICP_WIN rays around g, then the rays
 * just outside it show whether the bracket lies inside the window (ray lo-1 at or below
 * the bearing, ray hi above it: such a step exists only for a point within the wedge,
 * where the signs fall monotonically, so the bracket is lo plus the window's rays at
 * or below). The usual case costs no branch that depends on the point; otherwise, or
 * near the ends of the scan, the bracket walk and scan_nearest(). *bracket gets the
 * point's bracket. Always inlined: GCC keeps a function with two callers out of line, and
 * the call in scan_find() is the hot one (4 % more instructions out of line).
 */
static inline __attribute__((always_inline)) int
scan_nearest_from(const struct icp_scan_workspace *ws, double px, double py, unsigned g,
		  unsigned *bracket, double *best)
{
	unsigned n = ws->n_ref;
	if (n >= ICP_WIN + 2u) {
		unsigned lo = g >= ICP_WIN / 2u + 1u ? g - ICP_WIN / 2u : 1u;
		lo = lo < n - ICP_WIN - 1u ? lo : n - ICP_WIN - 1u;
		unsigned hi = lo + ICP_WIN;
		uint64_t k0;
		double lh, ll;
		if (scan_window(ws, px, py, lo, bracket, &k0, &lh, &ll)) {
			double pn2 = px * px + py * py, bd = *best;
			double dw = key_d2(k0);
			int bi = -1;
			unsigned sw = 0u - (unsigned)(dw < bd);
			bi = (int)(((lo + (unsigned)(k0 & 3u)) & sw) | ((unsigned)bi & ~sw));
			bd = dw < bd ? dw : bd;
			if (lh <= bd) {
				for (unsigned k = hi; k < n && ray_lb2(ws, k, px, py, pn2) <= bd;
				     k++) {
					double d2 = ray_d2(ws, k, px, py);
					if (d2 < bd) {
						bd = d2;
						bi = (int)k;
					}
				}
			}
			if (ll <= bd) {
				for (unsigned k = lo;
				     k-- > 0 && ray_lb2(ws, k, px, py, pn2) <= bd;) {
					double d2 = ray_d2(ws, k, px, py);
					if (d2 <= bd && d2 < *best) {
						bd = d2;
						bi = (int)k;
					}
				}
			}
			*best = bd;
			return bi;
		}
	}
	unsigned b = scan_bracket(ws, px, py, g);
	*bracket = b;
	return scan_nearest(ws, px, py, b, best);
}

static unsigned scan_find(void *vctx, struct pose2 t, double dmax, bool normals, unsigned stride,
			  struct icp_pair *pairs, double *sum_d2)
{
	struct scan_ctx *c = vctx;
	struct icp_scan_workspace *ws = c->ws;
	double co = cos(t.theta), si = sin(t.theta), d2max = dmax * dmax, sd2 = 0.0;
	unsigned m = 0, br = 0, n = ws->n_data;
	(void)normals; /* precomputed for every reference point, both metrics */
	/* Where to look for each point's bracket: after a search of every point, its bracket
	 * then (the estimate moves little between searches); else the previous point's plus
	 * the stride. The former keeps the search of one point independent of the previous
	 * one's: the chain of bracket, loads, products and sign tests from point to point
	 * is what the loop waited for (see README "Scan matching"). Taking a subsampled
	 * search's brackets for the points near those it searched was not faster. */
	bool prev = ws->dbr_ok && stride == 1u;
	for (unsigned i = 0; i < n; i += stride) {
		double px = co * ws->dx[i] - si * ws->dy[i] + t.x;
		double py = si * ws->dx[i] + co * ws->dy[i] + t.y;
		double d2 = d2max;
		unsigned g = prev ? ws->dbr[i] : br + stride;
		int k = scan_nearest_from(ws, px, py, g, &br, &d2);
		ws->dbr[i] = (uint16_t)br;
		/* written whether found or not (kept only if found: no branch) */
		unsigned found = (unsigned)(k >= 0);
		k = k >= 0 ? k : 0;
		struct icp_pair *pr = &pairs[m];
		m += found;
		pr->px = px;
		pr->py = py;
		pr->qx = ws->rx[k];
		pr->qy = ws->ry[k];
		pr->nx = ws->nx[k];
		pr->ny = ws->ny[k];
		pr->kind = ws->kind[k];
		pr->w = 1.0;
		pr->d2 = d2;
		pr->ref = (uint32_t)k;
		sd2 += (double)found * d2;
	}
	ws->dbr_ok = stride == 1u;
	*sum_d2 = sd2;
	return m;
}

int icp_scan_nearest(const struct icp_scan_workspace *ws, double px, double py, double dmax,
		     unsigned hint, double *d2)
{
	double bd = dmax * dmax;
	unsigned br;
	int k = ws->n_ref > 0 ? scan_nearest_from(ws, px, py, hint, &br, &bd) : -1;
	if (d2)
		*d2 = bd;
	return k;
}

int icp_match_scans(const struct scan *ref, const struct scan *data, struct pose2 guess,
		    const struct icp_params *p, struct icp_scan_workspace *ws,
		    struct icp_result *out)
{
	if (!out)
		return NBV_EINVAL;
	result_reset(out, guess);
	if (!ref || !data || !ws || !params_ok(p) || ref->n_beams > SCAN_MAX_BEAMS ||
	    data->n_beams > SCAN_MAX_BEAMS || !(ref->step_rad > 0.0) ||
	    (double)(ref->n_beams > 0 ? ref->n_beams - 1 : 0) * ref->step_rad > GEOM_PI + 1e-9 ||
	    !pose_finite(guess) || !isfinite(ref->start_rad) || !isfinite(data->start_rad) ||
	    !isfinite(data->step_rad))
		return fail(out, NBV_EINVAL, ICP_BAD_ARG);
	uint16_t rbeam[SCAN_MAX_BEAMS];
	ws->n_ref =
		scan_points(ref, dir_table(ws, ref), ws->rx, ws->ry, ws->ux, ws->uy, ws->rr, rbeam);
	ws->n_data =
		scan_points(data, dir_table(ws, data), ws->dx, ws->dy, NULL, NULL, NULL, ws->dbeam);
	if (ws->n_ref == 0 || ws->n_data == 0)
		return fail(out, NBV_EDEGEN, ICP_EMPTY);
	scan_normals(ws, p, ref->step_rad);
	ws->dbr_ok = false; /* brackets of another reference */
	struct scan_ctx c = {ws, p};
	return icp_solve(p, guess, scan_find, NULL, &c, ws->pairs, out);
}
