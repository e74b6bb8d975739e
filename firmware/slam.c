#include "firmware/slam.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "firmware/atomic.h"
#include "firmware/jsonw.h"
#include "firmware/outputs.h"

void slam_params_default(struct slam_params *p)
{
	memset(p, 0, sizeof(*p));
	p->max_range_m = 80.0;
	p->r_max_m = 40.0;
	p->node_dist_m = 0.5;
	p->node_angle_rad = geom_deg2rad(15.0);
	p->local_nodes = 10;
	p->odo_xy_per_m = 0.1;
	p->odo_th_per_m = 0.02;
	p->odo_th_per_rad = 0.05;
	p->odo_xy_floor_m = 0.02;
	p->odo_th_floor_rad = 0.01;
	p->match_xy_floor_m = 0.01;
	p->match_th_floor_rad = 0.003;
	p->chi2_gate = 16.27;
	p->loop_radius_m = 4.0;
	p->loop_min_sep = 20;
	p->loop_min_score = 0.3;
	p->loop_max_fit_m = 0.05;
	p->loops = true;
	p->optimize_every = 25;
	icp_params_default(&p->icp, 8.0, 0.01);
	corr_params_default(&p->corr);
	corr_params_default(&p->corr_loop);
	p->corr_loop.res_m = 0.05;
	p->corr_loop.kernel_sigma_m = 0.08;
	p->corr_loop.win_xy_m = 1.5;
	p->corr_loop.win_theta_rad = geom_deg2rad(45.0);
	graph_params_default(&p->graph);
	p->graph.cg_tol = 1e-6; /* each LM iteration relinearizes: inexact steps suffice */
}

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Diagonal covariance of an odometry motion rel (x, y isotropic, theta). */
static void odo_cov(const struct slam_params *p, struct pose2 rel, double cov[3][3])
{
	double d = hypot(rel.x, rel.y), a = fabs(rel.theta);
	double sxy = p->odo_xy_floor_m + p->odo_xy_per_m * d;
	double sth = p->odo_th_floor_rad + p->odo_th_per_m * d + p->odo_th_per_rad * a;
	memset(cov, 0, sizeof(double) * 9);
	cov[0][0] = cov[1][1] = sxy * sxy;
	cov[2][2] = sth * sth;
}

/* info = cov^-1 (3 x 3, symmetric); false when singular. */
static bool invert(double c[3][3], double info[9])
{
	double a = c[0][0], b = c[0][1], cc = c[0][2], d = c[1][1], e = c[1][2], f = c[2][2];
	double A = d * f - e * e, B = -(b * f - cc * e), C = b * e - cc * d;
	double det = a * A + b * B + cc * C;
	if (!(fabs(det) > 0) || !isfinite(det))
		return false;
	double D = a * f - cc * cc, E = -(a * e - b * cc), F = a * d - b * b;
	double m[9] = {A, B, C, B, D, E, C, E, F};
	for (int i = 0; i < 9; i++)
		info[i] = m[i] / det;
	return true;
}

/* Chi-square of estimate t against guess g with covariance c. */
static double chi2_of(struct pose2 t, struct pose2 g, double c[3][3])
{
	double info[9];
	if (!invert(c, info))
		return INFINITY;
	double e[3] = {t.x - g.x, t.y - g.y, geom_angle_diff(t.theta, g.theta)};
	double s = 0;
	for (int i = 0; i < 3; i++)
		for (int j = 0; j < 3; j++)
			s += e[i] * info[3 * i + j] * e[j];
	return s;
}

/* ICP covariance with the floors added. */
static void match_cov(const struct slam_params *p, double icp[3][3], double cov[3][3])
{
	memcpy(cov, icp, sizeof(double) * 9);
	cov[0][0] += p->match_xy_floor_m * p->match_xy_floor_m;
	cov[1][1] += p->match_xy_floor_m * p->match_xy_floor_m;
	cov[2][2] += p->match_th_floor_rad * p->match_th_floor_rad;
}

/* Points of nodes [a, b] moved into the frame of node f, into out (cap); count. */
static size_t gather(const struct slam_run *run, uint32_t a, uint32_t b, uint32_t f,
		     struct vec2 *out, size_t cap)
{
	size_t n = 0;
	struct pose2 pf = run->g.node[f].pose;
	for (uint32_t k = a; k <= b && k < run->g.n_nodes; k++) {
		struct pose2 t = pose_between(pf, run->g.node[k].pose);
		const struct slam_node *nd = &run->node[k];
		for (uint32_t i = 0; i < nd->npts && n < cap; i++)
			out[n++] = pose_apply(t, run->pts[nd->pt0 + i]);
	}
	return n;
}

static void ref_map(struct slam_run *run, const struct vec2 *pts, size_t n)
{
	pmap_init(&run->ref, 0.0);
	for (size_t i = 0; i < n; i++)
		if (pmap_add(&run->ref, pts[i].x, pts[i].y, run->p.icp.sigma_m) < 0)
			break;
}

/*
 * Localize data points (their frame) against the reference points rbuf[0..nr) from guess
 * with odometry covariance ocov. Returns 2 (ICP passed the gate), 1 (after the
 * correlative search), 0 (no trustworthy result: *t = guess). *cov gets the edge
 * covariance.
 */
static int localize(struct slam_run *run, size_t nr, const struct vec2 *data, size_t nd,
		    struct pose2 guess, double ocov[3][3], struct pose2 *t, double cov[3][3])
{
	const struct slam_params *p = &run->p;
	struct icp_result res;
	*t = guess;
	if (nr < 20 || nd < 20)
		return 0;
	ref_map(run, run->rbuf, nr);
	icp_align(&run->ref, data, nd, guess, &p->icp, &run->iws, &res);
	if (res.valid) {
		double c[3][3];
		match_cov(p, res.cov, cov);
		for (int i = 0; i < 3; i++)
			for (int j = 0; j < 3; j++)
				c[i][j] = cov[i][j] + ocov[i][j];
		if (chi2_of(res.t, guess, c) <= p->chi2_gate) {
			*t = res.t;
			return 2;
		}
		run->st.gate_fail++;
	}
	/* the correlative search, in the normal window, then in the wide one (the raw
	 * odometry of the Radish logs turns 20-40 degrees wrong now and then) */
	for (int w = 0; w < 2; w++) {
		const struct corr_params *cp = w == 0 ? &p->corr : &p->corr_loop;
		struct corr_result cr;
		if (corr_set_reference(&run->cws, run->rbuf, nr, cp) != NBV_OK ||
		    corr_match(&run->cws, data, nd, guess, cp, &cr) != NBV_OK || cr.ambiguous)
			continue;
		icp_align(&run->ref, data, nd, cr.t, &p->icp, &run->iws, &res);
		if (!res.valid || hypot(res.t.x - cr.t.x, res.t.y - cr.t.y) > 0.1)
			continue;
		match_cov(p, res.cov, cov);
		*t = res.t;
		return 1;
	}
	return 0;
}

static int add_edge(struct slam_run *run, uint32_t i, uint32_t j, struct pose2 z, double cov[3][3],
		    enum graph_edge_kind kind, bool robust)
{
	double info[9];
	if (!invert(cov, info))
		return NBV_EINVAL;
	int32_t e = graph_add_edge(&run->g, i, j, z, info, kind, robust);
	return e < 0 ? (int)e : NBV_OK;
}

/* Try a loop closure from node k to the nearest old node; 1 if an edge was added. */
static int try_loop(struct slam_run *run, uint32_t k)
{
	const struct slam_params *p = &run->p;
	if (k < p->loop_min_sep)
		return 0;
	struct pose2 pk = run->g.node[k].pose;
	uint32_t best = UINT32_MAX;
	double best_d = p->loop_radius_m;
	for (uint32_t j = 0; j + p->loop_min_sep <= k; j++) {
		struct pose2 pj = run->g.node[j].pose;
		double d = hypot(pj.x - pk.x, pj.y - pk.y);
		if (d < best_d) {
			best_d = d;
			best = j;
		}
	}
	if (best == UINT32_MAX)
		return 0;
	run->st.loops_tried++;
	uint32_t j = best;
	uint32_t a = j >= 2 ? j - 2 : 0;
	size_t nr = gather(run, a, j + 2 < k - p->loop_min_sep / 2 ? j + 2 : j, j, run->rbuf,
			   ICP_MAX_POINTS);
	size_t nd = gather(run, k >= 2 ? k - 2 : 0, k, k, run->dbuf, ICP_MAX_POINTS);
	if (nr < 50 || nd < 50)
		return 0;
	struct pose2 guess = pose_between(run->g.node[j].pose, pk);
	struct corr_result cr;
	if (corr_set_reference(&run->cws, run->rbuf, nr, &p->corr_loop) != NBV_OK ||
	    corr_match(&run->cws, run->dbuf, nd, guess, &p->corr_loop, &cr) != NBV_OK)
		return 0;
	if (cr.ambiguous) {
		run->st.loops_ambiguous++;
		return 0;
	}
	if (cr.score < p->loop_min_score)
		return 0;
	ref_map(run, run->rbuf, nr);
	struct icp_result res;
	icp_align(&run->ref, run->dbuf, nd, cr.t, &p->icp, &run->iws, &res);
	if (!res.valid || res.fit_m > p->loop_max_fit_m ||
	    hypot(res.t.x - cr.t.x, res.t.y - cr.t.y) > 2.0 * p->corr_loop.res_m + 0.05)
		return 0;
	double cov[3][3];
	match_cov(p, res.cov, cov);
	if (add_edge(run, j, k, res.t, cov, GRAPH_EDGE_LOOP, true) != NBV_OK)
		return 0;
	run->st.loops_added++;
	return 1;
}

static void optimize(struct slam_run *run)
{
	struct graph_result gr;
	double t0 = now_s();
	if (graph_optimize(&run->g, &run->p.graph, &gr) == NBV_OK) {
		run->st.optimizations++;
		run->st.loops_downweighted = 0;
		run->st.odo_downweighted = 0;
		for (uint32_t k = 0; k < run->g.n_edges; k++) {
			const struct graph_edge *e = &run->g.edge[k];
			bool low = e->robust && e->scale < 0.5;
			run->st.loops_downweighted += low && e->kind == GRAPH_EDGE_LOOP;
			run->st.odo_downweighted += low && e->kind == GRAPH_EDGE_ODOM;
		}
	}
	double ms = (now_s() - t0) * 1e3;
	run->st.opt_ms_total += ms;
	run->st.opt_ms_max = fmax(run->st.opt_ms_max, ms);
}

static int new_node(struct slam_run *run, struct pose2 pose, struct pose2 odom, struct pose2 ref,
		    double t_s)
{
	int32_t k = graph_add_node(&run->g, pose);
	if (k < 0)
		return (int)k;
	struct slam_node *nd = &run->node[k];
	nd->odom = odom;
	nd->ref = ref;
	nd->t_s = t_s;
	nd->pt0 = run->n_pts;
	nd->npts = 0;
	nd->scans = 0;
	return (int)k;
}

/* Append the scan points (frame: the scan) to node k, moved by t (scan in node frame). */
static void add_points(struct slam_run *run, uint32_t k, const struct vec2 *pts, size_t n,
		       struct pose2 t)
{
	struct slam_node *nd = &run->node[k];
	for (size_t i = 0; i < n && nd->npts < SLAM_NODE_PTS; i++)
		run->pts[nd->pt0 + nd->npts++] = pose_apply(t, pts[i]);
	run->n_pts = nd->pt0 + nd->npts;
	nd->scans++;
}

int slam_log(struct slam_run *run, const char *path)
{
	const struct slam_params *p = &run->p;
	double t_start = now_s();
	memset(&run->st, 0, sizeof(run->st));
	graph_init(&run->g);
	run->n_pts = 0;
	run->err[0] = '\0';
	icp_workspace_init(&run->iws);
	int rc = match_reader_open(&run->rd, path, p->max_range_m, p->r_max_m);
	if (rc != NBV_OK) {
		snprintf(run->err, sizeof(run->err), "%s", run->rd.err);
		return rc;
	}
	struct pose2 odom_prev = pose_identity(), x_prev = pose_identity();
	uint32_t cur = 0;
	unsigned since_opt = 0, loops_pending = 0;
	for (;;) {
		struct pose2 odom, ref;
		double t_s;
		int k = match_reader_next(&run->rd, &run->scan, &odom, &ref, &t_s);
		if (k <= 0) {
			rc = k;
			if (k < 0)
				snprintf(run->err, sizeof(run->err), "%s", run->rd.err);
			break;
		}
		size_t nd = scan_to_points(&run->scan, NULL, run->dbuf, SCAN_MAX_BEAMS, NULL);
		run->st.scans++;
		if (run->g.n_nodes == 0) {
			int n0 = new_node(run, ref, odom, ref, t_s);
			if (n0 < 0) {
				rc = n0;
				break;
			}
			add_points(run, 0, run->dbuf, nd, pose_identity());
			odom_prev = odom;
			x_prev = ref;
			continue;
		}
		struct pose2 step = pose_between(odom_prev, odom);
		struct pose2 guess_w = pose_compose(x_prev, step);
		struct pose2 xc = run->g.node[cur].pose;
		struct pose2 guess = pose_between(xc, guess_w);
		double ocov[3][3], mcov[3][3];
		odo_cov(p, step, ocov);
		uint32_t a = cur + 1 >= p->local_nodes ? cur + 1 - p->local_nodes : 0;
		size_t nr = gather(run, a, cur, cur, run->rbuf, ICP_MAX_POINTS);
		struct pose2 t;
		int how = localize(run, nr, run->dbuf, nd, guess, ocov, &t, mcov);
		run->st.icp_ok += how == 2;
		run->st.corr_ok += how == 1;
		run->st.odo_only += how == 0;
		struct pose2 xs = pose_compose(xc, t);
		bool far = hypot(t.x, t.y) >= p->node_dist_m || fabs(t.theta) >= p->node_angle_rad;
		if (far) {
			int kn = new_node(run, xs, odom, ref, t_s);
			if (kn < 0) {
				snprintf(run->err, sizeof(run->err),
					 "%s: more than %u nodes; the rest is ignored", path,
					 GRAPH_MAX_NODES);
				rc = NBV_EFULL;
				break;
			}
			uint32_t kk = (uint32_t)kn;
			struct pose2 oz = pose_between(run->node[cur].odom, odom);
			double oc[3][3];
			odo_cov(p, oz, oc);
			rc = add_edge(run, cur, kk, oz, oc, GRAPH_EDGE_ODOM, true);
			if (rc == NBV_OK && how > 0)
				rc = add_edge(run, cur, kk, t, mcov, GRAPH_EDGE_MATCH, false);
			if (rc != NBV_OK) {
				snprintf(run->err, sizeof(run->err),
					 "%s: more than %u edges; the rest is ignored", path,
					 GRAPH_MAX_EDGES);
				rc = NBV_EFULL;
				break;
			}
			add_points(run, kk, run->dbuf, nd, pose_identity());
			cur = kk;
			if (p->loops)
				loops_pending += (unsigned)try_loop(run, kk);
			if (++since_opt >= p->optimize_every && loops_pending > 0) {
				optimize(run);
				since_opt = 0;
				loops_pending = 0;
			}
			x_prev = run->g.node[kk].pose;
		} else {
			add_points(run, cur, run->dbuf, nd, t);
			x_prev = xs;
		}
		odom_prev = odom;
		if (p->limit && run->st.scans >= p->limit)
			break;
	}
	match_reader_close(&run->rd);
	if (run->g.n_nodes > 1 && run->g.n_edges > 0)
		optimize(run);
	run->st.nodes = run->g.n_nodes;
	run->st.edges = run->g.n_edges;
	run->st.run_s = now_s() - t_start;
	return rc;
}

/* Rigid 2-D alignment of a[] onto b[] (Horn): returns T with b ~ T a. */
static struct pose2 align2d(const struct vec2 *a, const struct vec2 *b, size_t n)
{
	double ax = 0, ay = 0, bx = 0, by = 0;
	for (size_t i = 0; i < n; i++) {
		ax += a[i].x;
		ay += a[i].y;
		bx += b[i].x;
		by += b[i].y;
	}
	ax /= (double)n;
	ay /= (double)n;
	bx /= (double)n;
	by /= (double)n;
	double sc = 0, ss = 0;
	for (size_t i = 0; i < n; i++) {
		double px = a[i].x - ax, py = a[i].y - ay, qx = b[i].x - bx, qy = b[i].y - by;
		sc += px * qx + py * qy;
		ss += px * qy - py * qx;
	}
	double th = atan2(ss, sc), c = cos(th), s = sin(th);
	return pose_make(bx - (c * ax - s * ay), by - (s * ax + c * ay), th);
}

static double ate(const struct pose2 *est, const struct pose2 *ref, size_t n, struct vec2 *ea,
		  struct vec2 *rb, double *max_m)
{
	for (size_t i = 0; i < n; i++) {
		ea[i] = (struct vec2){est[i].x, est[i].y};
		rb[i] = (struct vec2){ref[i].x, ref[i].y};
	}
	struct pose2 T = align2d(ea, rb, n);
	double s = 0;
	*max_m = 0;
	for (size_t i = 0; i < n; i++) {
		struct vec2 q = pose_apply(T, ea[i]);
		double d2 = vec2_dist2(q, rb[i]);
		s += d2;
		*max_m = fmax(*max_m, sqrt(d2));
	}
	return sqrt(s / (double)n);
}

/* RMS relative pose error over d_m of reference travel. */
static void rpe(const struct pose2 *est, const struct pose2 *ref, size_t n, double d_m,
		double *err_m, double *err_deg)
{
	static double travel[GRAPH_MAX_NODES];
	travel[0] = 0;
	for (size_t i = 1; i < n; i++)
		travel[i] = travel[i - 1] + hypot(ref[i].x - ref[i - 1].x, ref[i].y - ref[i - 1].y);
	double sm = 0, sd = 0;
	size_t cnt = 0, j = 0;
	for (size_t i = 0; i < n; i++) {
		if (j < i)
			j = i;
		while (j < n && travel[j] - travel[i] < d_m)
			j++;
		if (j >= n)
			break;
		double em, er;
		match_pose_error(pose_between(est[i], est[j]), pose_between(ref[i], ref[j]), &em,
				 &er);
		sm += em * em;
		sd += er * er;
		cnt++;
	}
	*err_m = cnt ? sqrt(sm / (double)cnt) : NAN;
	*err_deg = cnt ? geom_rad2deg(sqrt(sd / (double)cnt)) : NAN;
}

void slam_truth(struct slam_run *run)
{
	static struct pose2 est[GRAPH_MAX_NODES], ref[GRAPH_MAX_NODES], odo[GRAPH_MAX_NODES];
	static struct vec2 ea[GRAPH_MAX_NODES], rb[GRAPH_MAX_NODES];
	size_t n = run->g.n_nodes;
	struct slam_stats *st = &run->st;
	if (n < 2) {
		st->ate_m = st->ate_max_m = st->ate_odo_m = NAN;
		st->rpe1_m = st->rpe1_deg = st->rpe10_m = st->rpe10_deg = NAN;
		st->rpe1_odo_m = st->rpe10_odo_m = NAN;
		return;
	}
	for (size_t i = 0; i < n; i++) {
		est[i] = run->g.node[i].pose;
		ref[i] = run->node[i].ref;
		odo[i] = run->node[i].odom;
	}
	double mx;
	st->ate_m = ate(est, ref, n, ea, rb, &st->ate_max_m);
	st->ate_odo_m = ate(odo, ref, n, ea, rb, &mx);
	double d;
	rpe(est, ref, n, 1.0, &st->rpe1_m, &st->rpe1_deg);
	rpe(est, ref, n, 10.0, &st->rpe10_m, &st->rpe10_deg);
	rpe(odo, ref, n, 1.0, &st->rpe1_odo_m, &d);
	rpe(odo, ref, n, 10.0, &st->rpe10_odo_m, &d);
}

static void build_map(struct slam_run *run)
{
	pmap_init(&run->map, 0.0);
	for (uint32_t k = 0; k < run->g.n_nodes; k++) {
		const struct slam_node *nd = &run->node[k];
		struct pose2 pk = run->g.node[k].pose;
		for (uint32_t i = 0; i < nd->npts; i++) {
			struct vec2 q = pose_apply(pk, run->pts[nd->pt0 + i]);
			if (pmap_nearest(&run->map, q.x, q.y, 0.03, PMAP_NIL, NULL) >= 0)
				continue;
			if (pmap_add(&run->map, q.x, q.y, run->p.icp.sigma_m) < 0)
				return;
		}
	}
}

int slam_write_outputs(struct slam_run *run, const char *dir, bool truth)
{
	static struct atomic_file f;
	static struct vec2 path[GRAPH_MAX_NODES], tpath[GRAPH_MAX_NODES];
	static struct out_scene sc;
	static char buf[8192];
	char fn[ATOMIC_PATH_MAX];
	build_map(run);
	snprintf(fn, sizeof(fn), "%s/map.txt", dir);
	int rc = out_map_txt(&f, fn, &run->map, NULL, run->g.n_nodes);
	if (rc != NBV_OK)
		return rc;
	snprintf(fn, sizeof(fn), "%s/traj.txt", dir);
	if ((rc = atomic_open(&f, fn)) != NBV_OK)
		return rc;
	atomic_printf(&f, "# nbvmap slam: optimized node poses of the laser, the log's pose and "
			  "raw odometry\n# t_s x_m y_m theta_rad ref_x ref_y ref_theta odom_x "
			  "odom_y odom_theta scans points\n");
	for (uint32_t k = 0; k < run->g.n_nodes; k++) {
		const struct slam_node *nd = &run->node[k];
		struct pose2 q = run->g.node[k].pose;
		atomic_printf(&f, "%.6f %.5f %.5f %.6f %.5f %.5f %.6f %.5f %.5f %.6f %u %u\n",
			      nd->t_s, q.x, q.y, q.theta, nd->ref.x, nd->ref.y, nd->ref.theta,
			      nd->odom.x, nd->odom.y, nd->odom.theta, nd->scans, nd->npts);
	}
	if ((rc = atomic_commit(&f)) != NBV_OK)
		return rc;
	memset(&sc, 0, sizeof(sc));
	size_t n = run->g.n_nodes;
	for (size_t i = 0; i < n; i++)
		path[i] = (struct vec2){run->g.node[i].pose.x, run->g.node[i].pose.y};
	sc.map = &run->map;
	sc.path = path;
	sc.n_path = n;
	if (truth && n > 1) {
		/* the log's poses drawn in the estimate's frame */
		for (size_t i = 0; i < n; i++)
			tpath[i] = (struct vec2){run->node[i].ref.x, run->node[i].ref.y};
		struct pose2 T = align2d(tpath, path, n);
		for (size_t i = 0; i < n; i++)
			tpath[i] = pose_apply(T, tpath[i]);
		sc.true_path = tpath;
		sc.n_true_path = n;
	}
	if (n > 0)
		sc.robot = run->g.node[n - 1].pose;
	snprintf(sc.legend[0], OUT_LEGEND_CHARS,
		 "nbvmap slam: %u nodes, %u edges, %u loop closures", run->st.nodes, run->st.edges,
		 run->st.loops_added);
	sc.n_legend = 1;
	if (truth) {
		snprintf(sc.legend[1], OUT_LEGEND_CHARS,
			 "ATE %.3f m (odometry %.3f m); RPE 1 m %.3f m, 10 m %.3f m; dashed: log "
			 "poses",
			 run->st.ate_m, run->st.ate_odo_m, run->st.rpe1_m, run->st.rpe10_m);
		sc.n_legend = 2;
	}
	snprintf(fn, sizeof(fn), "%s/map.svg", dir);
	if ((rc = out_svg(&f, fn, &sc)) != NBV_OK)
		return rc;
	const struct slam_stats *st = &run->st;
	struct jsonw w;
	jw_init(&w, buf, sizeof(buf));
	jw_obj(&w, NULL);
	jw_int(&w, "scans", st->scans);
	jw_int(&w, "nodes", st->nodes);
	jw_int(&w, "edges", st->edges);
	jw_int(&w, "map_points", run->map.n);
	jw_obj(&w, "localization");
	jw_int(&w, "icp", st->icp_ok);
	jw_int(&w, "corr_then_icp", st->corr_ok);
	jw_int(&w, "odometry", st->odo_only);
	jw_int(&w, "gate_failed", st->gate_fail);
	jw_end(&w);
	jw_obj(&w, "loops");
	jw_int(&w, "tried", st->loops_tried);
	jw_int(&w, "ambiguous", st->loops_ambiguous);
	jw_int(&w, "added", st->loops_added);
	jw_int(&w, "downweighted", st->loops_downweighted);
	jw_end(&w);
	jw_int(&w, "odometry_edges_downweighted", st->odo_downweighted);
	jw_int(&w, "optimizations", st->optimizations);
	jw_num(&w, "optimize_ms_max", st->opt_ms_max);
	jw_num(&w, "optimize_ms_total", st->opt_ms_total);
	jw_num(&w, "run_s", st->run_s);
	if (truth) {
		jw_obj(&w, "truth");
		jw_num(&w, "ate_m", st->ate_m);
		jw_num(&w, "ate_max_m", st->ate_max_m);
		jw_num(&w, "ate_odometry_m", st->ate_odo_m);
		jw_num(&w, "rpe_1m_m", st->rpe1_m);
		jw_num(&w, "rpe_1m_deg", st->rpe1_deg);
		jw_num(&w, "rpe_10m_m", st->rpe10_m);
		jw_num(&w, "rpe_10m_deg", st->rpe10_deg);
		jw_num(&w, "rpe_1m_odometry_m", st->rpe1_odo_m);
		jw_num(&w, "rpe_10m_odometry_m", st->rpe10_odo_m);
		jw_end(&w);
	}
	jw_end(&w);
	if (jw_finish(&w) < 0)
		return NBV_EFULL;
	snprintf(fn, sizeof(fn), "%s/summary.json", dir);
	if ((rc = atomic_open(&f, fn)) != NBV_OK)
		return rc;
	atomic_printf(&f, "%s\n", buf);
	return atomic_commit(&f);
}
