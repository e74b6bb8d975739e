#include "core/graph.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void graph_params_default(struct graph_params *p)
{
	p->max_iter = 30;
	p->cg_iter = 600;
	p->cg_tol = 1e-9;
	p->lambda0 = 1e-4;
	p->eps_dx = 1e-6;
	p->dcs_phi = 1.0;
	p->dcs_phi_start = 1e4;
	p->dcs_shrink = 0.3;
}

void graph_init(struct graph *g)
{
	g->n_nodes = 0;
	g->n_edges = 0;
}

int32_t graph_add_node(struct graph *g, struct pose2 pose)
{
	if (!g || !isfinite(pose.x) || !isfinite(pose.y) || !isfinite(pose.theta))
		return NBV_EINVAL;
	if (g->n_nodes >= GRAPH_MAX_NODES)
		return NBV_EFULL;
	struct graph_node *n = &g->node[g->n_nodes];
	n->pose = pose_make(pose.x, pose.y, geom_angle_norm(pose.theta));
	n->fixed = g->n_nodes == 0;
	return (int32_t)g->n_nodes++;
}

/* Positive definite 3 x 3 (Sylvester: leading minors > 0) and symmetric. */
static bool spd3(const double *m)
{
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			if (!isfinite(m[3 * i + j]) ||
			    fabs(m[3 * i + j] - m[3 * j + i]) > 1e-9 * (fabs(m[3 * i + j]) + 1))
				return false;
	double d1 = m[0], d2 = m[0] * m[4] - m[1] * m[3];
	double d3 = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) +
		    m[2] * (m[3] * m[7] - m[4] * m[6]);
	return d1 > 0 && d2 > 0 && d3 > 0;
}

int32_t graph_add_edge(struct graph *g, uint32_t i, uint32_t j, struct pose2 z,
		       const double info[9], enum graph_edge_kind kind, bool robust)
{
	if (!g || !info || i >= g->n_nodes || j >= g->n_nodes || i == j || !isfinite(z.x) ||
	    !isfinite(z.y) || !isfinite(z.theta) || !spd3(info))
		return NBV_EINVAL;
	if (g->n_edges >= GRAPH_MAX_EDGES)
		return NBV_EFULL;
	struct graph_edge *e = &g->edge[g->n_edges];
	e->i = i;
	e->j = j;
	e->z = pose_make(z.x, z.y, geom_angle_norm(z.theta));
	memcpy(e->info, info, sizeof(e->info));
	e->robust = robust;
	e->kind = (uint8_t)kind;
	e->scale = 1.0;
	e->chi2 = 0.0;
	return (int32_t)g->n_edges++;
}

/* Error of edge e at the current poses, and (if A, B not NULL) its Jacobians. */
static void edge_error(const struct graph *g, const struct graph_edge *e, double err[3],
		       double A[3][3], double B[3][3])
{
	struct pose2 pi = g->node[e->i].pose, pj = g->node[e->j].pose;
	double ci = cos(pi.theta), si = sin(pi.theta);
	double cz = cos(e->z.theta), sz = sin(e->z.theta);
	double dx = pj.x - pi.x, dy = pj.y - pi.y;
	double ux = ci * dx + si * dy, uy = -si * dx + ci * dy; /* R_i^T dt */
	double vx = ux - e->z.x, vy = uy - e->z.y;
	err[0] = cz * vx + sz * vy;
	err[1] = -sz * vx + cz * vy;
	err[2] = geom_angle_norm(pj.theta - pi.theta - e->z.theta);
	if (!A)
		return;
	/* M = R_z^T R_i^T = R(theta_i + theta_z)^T */
	double cm = cos(pi.theta + e->z.theta), sm = sin(pi.theta + e->z.theta);
	/* d(R_i^T dt)/d theta_i = (-si dx + ci dy, -ci dx - si dy) = (uy, -ux) */
	double wx = uy, wy = -ux;
	double tx = cz * wx + sz * wy, ty = -sz * wx + cz * wy;
	double M[2][2] = {{cm, sm}, {-sm, cm}};
	for (int r = 0; r < 2; r++) {
		A[r][0] = -M[r][0];
		A[r][1] = -M[r][1];
		B[r][0] = M[r][0];
		B[r][1] = M[r][1];
		B[r][2] = 0.0;
	}
	A[0][2] = tx;
	A[1][2] = ty;
	A[2][0] = A[2][1] = 0.0;
	A[2][2] = -1.0;
	B[2][0] = B[2][1] = 0.0;
	B[2][2] = 1.0;
}

static double quad3(const double *m, const double v[3])
{
	double s = 0;
	for (int a = 0; a < 3; a++)
		for (int b = 0; b < 3; b++)
			s += v[a] * m[3 * a + b] * v[b];
	return s;
}

double graph_edge_chi2(const struct graph *g, uint32_t k)
{
	if (!g || k >= g->n_edges)
		return NAN;
	double err[3];
	edge_error(g, &g->edge[k], err, NULL, NULL);
	return quad3(g->edge[k].info, err);
}

/* DCS weight s^2 and robust cost of one edge of chi2 c. */
static double dcs(const struct graph_edge *e, double c, double phi, double *cost)
{
	if (!e->robust) {
		*cost = c;
		return 1.0;
	}
	double s = 2.0 * phi / (phi + c);
	s = s < 1.0 ? s : 1.0;
	*cost = s * s * c + phi * (1.0 - s) * (1.0 - s);
	return s * s;
}

/* Robust total cost at the current poses; updates each edge's chi2 and scale. */
static double total_cost(struct graph *g, double phi)
{
	double sum = 0;
	for (uint32_t k = 0; k < g->n_edges; k++) {
		struct graph_edge *e = &g->edge[k];
		double err[3], cost;
		edge_error(g, e, err, NULL, NULL);
		e->chi2 = quad3(e->info, err);
		e->scale = dcs(e, e->chi2, phi, &cost);
		sum += cost;
	}
	return sum;
}

/* Assemble J^T W J (hd, he) and b = J^T W e with the edges' current scales. */
static void linearize(struct graph *g)
{
	memset(g->hd, 0, sizeof(g->hd[0]) * g->n_nodes);
	memset(g->b, 0, sizeof(g->b[0]) * 3 * g->n_nodes);
	for (uint32_t k = 0; k < g->n_edges; k++) {
		struct graph_edge *e = &g->edge[k];
		double err[3], A[3][3], B[3][3], W[3][3], WA[3][3], WB[3][3];
		edge_error(g, e, err, A, B);
		for (int a = 0; a < 3; a++)
			for (int c = 0; c < 3; c++)
				W[a][c] = e->info[3 * a + c] * e->scale;
		for (int a = 0; a < 3; a++)
			for (int c = 0; c < 3; c++) {
				double sa = 0, sb = 0;
				for (int m = 0; m < 3; m++) {
					sa += W[a][m] * A[m][c];
					sb += W[a][m] * B[m][c];
				}
				WA[a][c] = sa;
				WB[a][c] = sb;
			}
		double(*hi)[3] = g->hd[e->i], (*hj)[3] = g->hd[e->j];
		for (int a = 0; a < 3; a++) {
			double bi = 0, bj = 0;
			for (int m = 0; m < 3; m++) {
				double we = 0;
				for (int c = 0; c < 3; c++)
					we += W[m][c] * err[c];
				bi += A[m][a] * we;
				bj += B[m][a] * we;
			}
			g->b[3 * e->i + (unsigned)a] += bi;
			g->b[3 * e->j + (unsigned)a] += bj;
			for (int c = 0; c < 3; c++) {
				double aa = 0, bb = 0, ab = 0;
				for (int m = 0; m < 3; m++) {
					aa += A[m][a] * WA[m][c];
					bb += B[m][a] * WB[m][c];
					ab += A[m][a] * WB[m][c];
				}
				hi[a][c] += aa;
				hj[a][c] += bb;
				g->he[k][a][c] = ab;
			}
		}
	}
}

/* y = (H + lambda diag(H)) x over the free nodes (fixed nodes' entries are 0). */
static void matvec(const struct graph *g, double lambda, const double *x, double *y)
{
	for (uint32_t n = 0; n < g->n_nodes; n++) {
		const double *xn = x + 3 * n;
		double *yn = y + 3 * n;
		if (g->node[n].fixed) {
			yn[0] = yn[1] = yn[2] = 0.0;
			continue;
		}
		for (int a = 0; a < 3; a++) {
			double s = lambda * g->hd[n][a][a] * xn[a];
			for (int c = 0; c < 3; c++)
				s += g->hd[n][a][c] * xn[c];
			yn[a] = s;
		}
	}
	for (uint32_t k = 0; k < g->n_edges; k++) {
		const struct graph_edge *e = &g->edge[k];
		bool fi = g->node[e->i].fixed, fj = g->node[e->j].fixed;
		const double(*h)[3] = g->he[k];
		const double *xi = x + 3 * e->i, *xj = x + 3 * e->j;
		double *yi = y + 3 * e->i, *yj = y + 3 * e->j;
		for (int a = 0; a < 3; a++) {
			if (!fi)
				yi[a] += h[a][0] * xj[0] + h[a][1] * xj[1] + h[a][2] * xj[2];
			if (!fj)
				yj[a] += h[0][a] * xi[0] + h[1][a] * xi[1] + h[2][a] * xi[2];
		}
	}
}

/*
 * Preconditioner: the block-tridiagonal part of H + lambda diag(H) (the chain of
 * consecutive nodes: odometry and localization edges), factored exactly by the block
 * Thomas recursion S_n = D_n - C_{n-1}^T S_{n-1}^-1 C_{n-1}. It is positive definite (a
 * sum of whole chain-edge blocks and of the diagonal blocks of the other edges), and it
 * leaves CG only the loop closures to resolve. pre[n] = S_n^-1, sub[n] = C_n (rows n,
 * columns n + 1); fixed nodes are decoupled and get 0.
 */
static bool precondition(struct graph *g, double lambda)
{
	uint32_t nn = g->n_nodes;
	memset(g->sub, 0, sizeof(g->sub[0]) * nn);
	for (uint32_t k = 0; k < g->n_edges; k++) {
		const struct graph_edge *e = &g->edge[k];
		if (g->node[e->i].fixed || g->node[e->j].fixed)
			continue;
		if (e->j == e->i + 1) {
			for (int a = 0; a < 3; a++)
				for (int c = 0; c < 3; c++)
					g->sub[e->i][a][c] += g->he[k][a][c];
		} else if (e->i == e->j + 1) {
			for (int a = 0; a < 3; a++)
				for (int c = 0; c < 3; c++)
					g->sub[e->j][a][c] += g->he[k][c][a];
		}
	}
	for (uint32_t n = 0; n < nn; n++) {
		if (g->node[n].fixed) {
			memset(g->pre[n], 0, sizeof(g->pre[n]));
			continue;
		}
		double m[3][3];
		memcpy(m, g->hd[n], sizeof(m));
		for (int a = 0; a < 3; a++)
			m[a][a] *= 1.0 + lambda;
		if (n > 0 && !g->node[n - 1].fixed) {
			/* m -= C^T P C with C = sub[n-1], P = pre[n-1] */
			double pc[3][3];
			for (int a = 0; a < 3; a++)
				for (int c = 0; c < 3; c++)
					pc[a][c] = g->pre[n - 1][a][0] * g->sub[n - 1][0][c] +
						   g->pre[n - 1][a][1] * g->sub[n - 1][1][c] +
						   g->pre[n - 1][a][2] * g->sub[n - 1][2][c];
			for (int a = 0; a < 3; a++)
				for (int c = 0; c < 3; c++)
					m[a][c] -= g->sub[n - 1][0][a] * pc[0][c] +
						   g->sub[n - 1][1][a] * pc[1][c] +
						   g->sub[n - 1][2][a] * pc[2][c];
		}
		if (!geom_inv3(m, g->pre[n]))
			return false;
	}
	return true;
}

static void mul3(const double m[3][3], const double *v, double *out)
{
	for (int a = 0; a < 3; a++)
		out[a] = m[a][0] * v[0] + m[a][1] * v[1] + m[a][2] * v[2];
}

/* z = M^-1 r (forward and back substitution of the block Thomas factorization). */
static void apply_pre(const struct graph *g, const double *r, double *z)
{
	uint32_t nn = g->n_nodes;
	for (uint32_t n = 0; n < nn; n++) {
		double *y = z + 3 * n;
		y[0] = r[3 * n];
		y[1] = r[3 * n + 1];
		y[2] = r[3 * n + 2];
		if (n > 0 && !g->node[n].fixed && !g->node[n - 1].fixed) {
			double w[3];
			mul3(g->pre[n - 1], z + 3 * (n - 1), w);
			for (int a = 0; a < 3; a++)
				y[a] -= g->sub[n - 1][0][a] * w[0] + g->sub[n - 1][1][a] * w[1] +
					g->sub[n - 1][2][a] * w[2];
		}
	}
	for (uint32_t n = nn; n-- > 0;) {
		double t[3] = {z[3 * n], z[3 * n + 1], z[3 * n + 2]};
		if (n + 1 < nn && !g->node[n].fixed && !g->node[n + 1].fixed) {
			double c[3];
			mul3(g->sub[n], z + 3 * (n + 1), c);
			for (int a = 0; a < 3; a++)
				t[a] -= c[a];
		}
		mul3(g->pre[n], t, z + 3 * n);
	}
}

static double dot(const double *a, const double *b, size_t n)
{
	double s = 0;
	for (size_t i = 0; i < n; i++)
		s += a[i] * b[i];
	return s;
}

/* Solve (H + lambda diag H) x = rhs (fixed entries of rhs ignored) by PCG; returns the
 * iterations used. */
static unsigned pcg(struct graph *g, double lambda, const double *rhs, const struct graph_params *p)
{
	size_t n = 3 * (size_t)g->n_nodes;
	memset(g->x, 0, n * sizeof(double));
	for (size_t i = 0; i < n; i++)
		g->r[i] = g->node[i / 3].fixed ? 0.0 : rhs[i];
	double r0 = sqrt(dot(g->r, g->r, n));
	if (!(r0 > 0))
		return 0;
	apply_pre(g, g->r, g->z);
	memcpy(g->p, g->z, n * sizeof(double));
	double rz = dot(g->r, g->z, n);
	unsigned it = 0;
	for (; it < p->cg_iter; it++) {
		matvec(g, lambda, g->p, g->q);
		double pq = dot(g->p, g->q, n);
		if (!(pq > 0))
			break;
		double alpha = rz / pq;
		for (size_t i = 0; i < n; i++) {
			g->x[i] += alpha * g->p[i];
			g->r[i] -= alpha * g->q[i];
		}
		if (sqrt(dot(g->r, g->r, n)) < p->cg_tol * r0)
			break;
		apply_pre(g, g->r, g->z);
		double rz2 = dot(g->r, g->z, n);
		double beta = rz2 / rz;
		rz = rz2;
		for (size_t i = 0; i < n; i++)
			g->p[i] = g->z[i] + beta * g->p[i];
	}
	return it + 1;
}

static bool params_ok(const struct graph_params *p)
{
	return p && p->max_iter > 0 && p->cg_iter > 0 && p->cg_tol > 0 && p->lambda0 >= 0 &&
	       p->eps_dx > 0 && p->dcs_phi > 0 && p->dcs_phi_start >= p->dcs_phi &&
	       p->dcs_shrink > 0 && p->dcs_shrink < 1;
}

int graph_optimize(struct graph *g, const struct graph_params *p, struct graph_result *res)
{
	if (!g || !res || !params_ok(p))
		return NBV_EINVAL;
	memset(res, 0, sizeof(*res));
	unsigned free_nodes = 0;
	for (uint32_t n = 0; n < g->n_nodes; n++)
		free_nodes += !g->node[n].fixed;
	if (free_nodes == 0 || g->n_edges == 0)
		return NBV_EDEGEN;
	const unsigned lm_trials = 10; /* damping increases per iteration, cap */
	res->chi2_start = total_cost(g, p->dcs_phi);
	/* a fixed start, not the largest chi2: starting from least squares lets one wrong,
	 * confident closure bend a weak chain so far that the right ones look wrong (the
	 * ring test in tests/integration/test_slam.c moved by 7 m) */
	double phi = p->dcs_phi_start;
	double lambda = p->lambda0, cost = 0;
	unsigned it = 0;
	for (uint32_t n = 0; n < g->n_nodes; n++)
		g->entry[n] = g->node[n].pose;
	for (; it < p->max_iter; it++) {
		/* graduated robustness: phi anneals from dcs_phi_start down to dcs_phi, so that
		 * loop closures far from a drifted start still pull at first */
		bool final_phi = phi <= p->dcs_phi;
		cost = total_cost(g, phi);
		linearize(g);
		for (size_t i = 0; i < 3 * (size_t)g->n_nodes; i++)
			g->rhs[i] = -g->b[i];
		bool accepted = false;
		double step = 0;
		for (unsigned t = 0; t < lm_trials && !accepted; t++) {
			if (!precondition(g, lambda))
				return NBV_EDEGEN;
			res->cg_total += pcg(g, lambda, g->rhs, p);
			step = 0;
			for (uint32_t n = 0; n < g->n_nodes; n++) {
				g->saved[n] = g->node[n].pose;
				if (g->node[n].fixed)
					continue;
				struct pose2 *q = &g->node[n].pose;
				q->x += g->x[3 * n];
				q->y += g->x[3 * n + 1];
				q->theta = geom_angle_norm(q->theta + g->x[3 * n + 2]);
				for (int a = 0; a < 3; a++)
					step = fmax(step, fabs(g->x[3 * n + (unsigned)a]));
			}
			double c2 = total_cost(g, phi);
			if (isfinite(c2) && c2 <= cost) {
				accepted = true;
				cost = c2;
				lambda = fmax(lambda / 3.0, 1e-12);
			} else {
				for (uint32_t n = 0; n < g->n_nodes; n++)
					g->node[n].pose = g->saved[n];
				total_cost(g, phi);
				lambda = lambda > 0 ? lambda * 4.0 : 1e-6;
			}
		}
		if (final_phi && (!accepted || step < p->eps_dx)) {
			res->converged = true;
			it++;
			break;
		}
		phi = fmax(p->dcs_phi, phi * p->dcs_shrink);
	}
	cost = total_cost(g, p->dcs_phi);
	res->iterations = it;
	res->chi2_end = cost;
	for (uint32_t n = 0; n < g->n_nodes; n++)
		res->max_move_m = fmax(res->max_move_m, hypot(g->node[n].pose.x - g->entry[n].x,
							      g->node[n].pose.y - g->entry[n].y));
	for (uint32_t k = 0; k < g->n_edges; k++)
		res->downweighted += g->edge[k].robust && g->edge[k].scale < 0.5;
	return NBV_OK;
}

int graph_marginal(struct graph *g, uint32_t k, const struct graph_params *p, double cov[3][3])
{
	if (!g || !cov || k >= g->n_nodes || !params_ok(p))
		return NBV_EINVAL;
	memset(cov, 0, sizeof(double) * 9);
	if (g->node[k].fixed)
		return NBV_OK;
	total_cost(g, p->dcs_phi);
	linearize(g);
	if (!precondition(g, 0.0)) {
		for (int a = 0; a < 3; a++)
			cov[a][a] = 1e6;
		return NBV_EDEGEN;
	}
	double *rhs = g->rhs;
	struct graph_params q = *p;
	q.cg_iter = 3 * g->n_nodes + 10; /* exact in exact arithmetic */
	q.cg_tol = 1e-12;
	for (int c = 0; c < 3; c++) {
		memset(rhs, 0, sizeof(rhs[0]) * 3 * g->n_nodes);
		rhs[3 * k + (unsigned)c] = 1.0;
		pcg(g, 0.0, rhs, &q);
		for (int a = 0; a < 3; a++)
			cov[a][c] = g->x[3 * k + (unsigned)a];
	}
	for (int a = 0; a < 3; a++)
		for (int c = a + 1; c < 3; c++)
			cov[a][c] = cov[c][a] = 0.5 * (cov[a][c] + cov[c][a]);
	return NBV_OK;
}
