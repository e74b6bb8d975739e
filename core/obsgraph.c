#include "core/obsgraph.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void obsg_params_default(struct obsg_params *p, double r_max_m, const struct icp_params *icp)
{
	memset(p, 0, sizeof(*p));
	p->enable = true;
	p->loop_radius_m = 2.0 * (r_max_m > 0.0 ? r_max_m : 8.0);
	p->loop_min_hops = 6;
	p->loop_min_score = 0.15;
	p->loop_max_fit_m = 0.05;
	p->loop_agree_m = 0.15;
	p->loop_gate_chi2 = 100.0;
	p->opt_min_chi2 = 9.0;
	p->odo_xy_floor_m = 0.02;
	p->odo_k_xy_mpm = 0.01;
	p->odo_th_floor_rad = 0.01;
	p->odo_k_th_radpm = 0.005;
	p->odo_k_turn = 0.02;
	p->match_xy_floor_m = 0.01;
	p->match_th_floor_rad = 0.005;
	p->rebuild_min_move_m = 0.005;
	p->inject_wrong_at = 0;
	corr_params_default(&p->corr);
	p->corr.res_m = 0.05;
	p->corr.kernel_sigma_m = 0.08;
	p->corr.win_xy_m = 1.5;
	p->corr.win_theta_rad = geom_deg2rad(45.0);
	if (icp)
		p->icp = *icp;
	else
		icp_params_default(&p->icp, p->loop_radius_m, 0.01);
	graph_params_default(&p->graph);
}

int obsg_init(struct obsg *g, const struct obsg_params *p, struct vec2 centre)
{
	if (!g || !p || !(p->loop_radius_m > 0.0) || p->loop_min_hops < 2 ||
	    !(p->match_xy_floor_m > 0.0) || !(p->match_th_floor_rad > 0.0) ||
	    !(p->odo_xy_floor_m > 0.0) || !(p->odo_th_floor_rad > 0.0))
		return NBV_EINVAL;
	g->prm = *p;
	g->centre = centre;
	g->full = false;
	g->n_nodes = g->n_points = 0;
	g->loops = g->loops_tried = g->loops_ambiguous = g->rebuilds = g->optimizations = 0;
	graph_init(&g->g);
	pmap_init(&g->ref, 0.0);
	g->cws.ready = false;
	return NBV_OK;
}

/* ---- storage ------------------------------------------------------------------------ */

static uint16_t beam_code(const struct scan *s, unsigned i)
{
	if (scan_beam_valid(s, i)) {
		double mm = floor(s->range_m[i] * 1000.0 + 0.5);
		if (mm < 1.0)
			mm = 1.0;
		return (uint16_t)fmin(mm, (double)OBSG_RANGE_MAX);
	}
	if (s->status[i] == SCAN_BEAM_NO_ECHO || s->status[i] == SCAN_BEAM_OUT_OF_RANGE)
		return (uint16_t)OBSG_BEAM_NOECHO;
	return (uint16_t)OBSG_BEAM_SKIP;
}

static void decode_scan(struct obsg *g, uint32_t k, unsigned si)
{
	const struct obsg_node *nd = &g->node[k];
	struct scan *s = &g->scan;
	s->n_beams = nd->n_beams[si];
	s->start_rad = nd->start_rad[si];
	s->step_rad = nd->step_rad[si];
	s->r_max_m = (double)OBSG_RANGE_MAX / 1000.0 + 1.0;
	s->t_s = 0.0;
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS; i++) {
		uint16_t c = g->beams[k][si][i];
		s->range_m[i] = 0.0;
		if (c == OBSG_BEAM_NOECHO) {
			s->status[i] = (uint8_t)SCAN_BEAM_NO_ECHO;
		} else if (c == OBSG_BEAM_SKIP) {
			s->status[i] = (uint8_t)SCAN_BEAM_DAZZLE;
		} else {
			s->status[i] = (uint8_t)SCAN_BEAM_OK;
			s->range_m[i] = (double)c / 1000.0;
		}
	}
}

/* Node k's points moved by pose t, into out / sig (cap); count. */
static size_t node_points(const struct obsg *g, uint32_t k, struct pose2 t, struct vec2 *out,
			  double *sig, size_t cap)
{
	const struct obsg_node *nd = &g->node[k];
	size_t n = 0;
	for (uint32_t i = 0; i < nd->n && n < cap; i++) {
		const struct obsg_point *q = &g->pool[nd->first + i];
		out[n] = pose_apply(t, (struct vec2){(double)q->x, (double)q->y});
		if (sig)
			sig[n] = (double)q->sigma;
		n++;
	}
	return n;
}

/* ---- rebuild ------------------------------------------------------------------------- */

int obsg_rebuild(struct obsg *g, const struct obsg_maps *mp)
{
	if (!g || !mp || !mp->global || !mp->ras || !mp->fprm || !mp->fusews)
		return NBV_EINVAL;
	int rc = NBV_OK;
	/* a node the mapper did not merge (its localization failed) is placed only once a
	 * loop closure the optimization kept (DCS weight >= 0.5) ties it to the map: else it
	 * stands where odometry put it and would bring that error into the map (hop: scratch) */
	for (uint32_t k = 0; k < g->n_nodes; k++)
		g->hop[k] = g->node[k].fused;
	for (uint32_t e = 0; e < g->g.n_edges; e++) {
		const struct graph_edge *ed = &g->g.edge[e];
		if (ed->kind == GRAPH_EDGE_LOOP && ed->scale >= 0.5)
			g->hop[ed->i] = g->hop[ed->j] = 1u;
	}
	pmap_clear(mp->global);
	raster_init(mp->ras, mp->ras->cell_m, g->centre.x, g->centre.y);
	for (uint32_t k = 0; k < g->n_nodes; k++) {
		if (!g->hop[k])
			continue;
		struct pose2 pk = g->g.node[k].pose;
		size_t n = node_points(g, k, pk, g->dbuf, g->sbuf, OBSG_REF_POINTS);
		struct fuse_stats fst;
		int r = fuse_insert(mp->global, g->dbuf, g->sbuf, n, mp->fprm, mp->fusews, &fst);
		if (r != NBV_OK && rc == NBV_OK)
			rc = r == NBV_EFULL ? NBV_EFULL : NBV_EFAULT;
		for (unsigned si = 0; si < OBSG_SCANS; si++) {
			decode_scan(g, k, si);
			(void)raster_add_scan(mp->ras, &g->scan,
					      pose_compose(pk, g->node[k].rel[si]), mp->noecho_m);
		}
	}
	g->rebuilds++;
	return rc;
}

/* ---- optimization -------------------------------------------------------------------- */

static int optimize(struct obsg *g, const struct obsg_maps *mp, struct obsg_step *out)
{
	struct graph_result gr;
	int rc = graph_optimize(&g->g, &g->prm.graph, &gr);
	if (rc != NBV_OK)
		return NBV_OK; /* singular or nothing free: poses unchanged, maps stay */
	g->optimizations++;
	out->optimized = true;
	out->iterations = gr.iterations;
	out->max_move_m = gr.max_move_m;
	out->downweighted = 0;
	for (uint32_t e = 0; e < g->g.n_edges; e++) {
		const struct graph_edge *ed = &g->g.edge[e];
		out->downweighted += ed->kind == GRAPH_EDGE_LOOP && ed->robust && ed->scale < 0.5;
	}
	if (gr.max_move_m > g->prm.rebuild_min_move_m) {
		out->rebuilt = true;
		return obsg_rebuild(g, mp);
	}
	return NBV_OK;
}

/*
 * The consistency of a closure z (j in i's frame, variances vxy, vth) with the graph: its
 * difference from the estimates against the graph's uncertainty of the two nodes (their
 * marginals summed: correlation ignored, which overstates it) plus the closure's own. A
 * drifted open chain is uncertain and accepts a large correction; a graph that a closure
 * has already made stiff rejects a closure that contradicts it, which the robust kernel
 * alone cannot (from a stiff graph its annealing lets a confident wrong edge bend it).
 */
static bool consistent(struct obsg *g, uint32_t i, uint32_t j, struct pose2 z, double vxy,
		       double vth)
{
	double ci[3][3], cj[3][3];
	if (graph_marginal(&g->g, i, &g->prm.graph, ci) != NBV_OK ||
	    graph_marginal(&g->g, j, &g->prm.graph, cj) != NBV_OK)
		return true; /* singular: nothing to test against, the kernel decides */
	struct pose2 est = pose_between(g->g.node[i].pose, g->g.node[j].pose);
	double ex = z.x - est.x, ey = z.y - est.y, et = geom_angle_diff(z.theta, est.theta);
	double sxy = 0.5 * (ci[0][0] + ci[1][1] + cj[0][0] + cj[1][1]) + vxy;
	double sth = ci[2][2] + cj[2][2] + vth;
	double chi2 = (ex * ex + ey * ey) / sxy + et * et / sth;
	return chi2 <= g->prm.loop_gate_chi2;
}

static int32_t add_edge_diag(struct obsg *g, uint32_t i, uint32_t j, struct pose2 z, double vxx,
			     double vyy, double vtt, enum graph_edge_kind kind, bool robust)
{
	double info[9] = {1.0 / vxx, 0, 0, 0, 1.0 / vyy, 0, 0, 0, 1.0 / vtt};
	return graph_add_edge(&g->g, i, j, z, info, kind, robust);
}

int obsg_close(struct obsg *g, uint32_t i, uint32_t j, struct pose2 z, double sigma_xy_m,
	       double sigma_th_rad, const struct obsg_maps *mp, struct obsg_step *out)
{
	if (!g || !mp || !out || i >= g->n_nodes || j >= g->n_nodes || i == j ||
	    !(sigma_xy_m > 0.0) || !(sigma_th_rad > 0.0))
		return NBV_EINVAL;
	double vxy = sigma_xy_m * sigma_xy_m, vth = sigma_th_rad * sigma_th_rad;
	out->pose = g->g.node[g->n_nodes - 1u].pose;
	if (!consistent(g, i, j, z, vxy, vth)) {
		out->loop_why = (uint8_t)OBSG_REJ_INCONSISTENT;
		return NBV_OK;
	}
	int32_t e = add_edge_diag(g, i, j, z, vxy, vxy, vth, GRAPH_EDGE_LOOP, true);
	if (e < 0)
		return (int)e;
	g->loops++;
	out->loop_added = true;
	out->loop_to = i;
	int rc = optimize(g, mp, out);
	out->pose = g->g.node[g->n_nodes - 1u].pose;
	return rc;
}

/* Points of nodes first .. last (chain) in node f's frame into the reference pmap and rbuf;
 * count. */
static size_t gather_ref(struct obsg *g, uint32_t first, uint32_t last, uint32_t f)
{
	size_t nr = 0;
	pmap_clear(&g->ref);
	struct pose2 pf = g->g.node[f].pose;
	for (uint32_t i = first; i <= last && i < g->n_nodes; i++) {
		size_t n0 = nr;
		nr += node_points(g, i, pose_between(pf, g->g.node[i].pose), g->rbuf + nr,
				  g->sbuf + nr, OBSG_REF_POINTS - nr);
		for (size_t q = n0; q < nr; q++)
			(void)pmap_add(&g->ref, g->rbuf[q].x, g->rbuf[q].y, g->sbuf[q]);
	}
	return nr;
}

/*
 * ICP of the nd points in dbuf against the reference pmap from guess, guarded against the
 * partial overlap every pair of observations has (points of space the reference never
 * saw pair with wrong surfaces and pull the estimate off): only points with a reference
 * point within OBSG_OVERLAP_M of their guessed position take part; after a first pass
 * only those within OBSG_FINE_M of the reference, for a second pass with that rejection
 * distance. The result must stay within max_xy / max_th of the guess and fit within
 * loop_max_fit_m. Uses rbuf as scratch. True when res is usable.
 */
#define OBSG_OVERLAP_M 0.5
#define OBSG_FINE_M    0.2
static bool refine(struct obsg *g, size_t nd, struct pose2 guess, double max_xy, double max_th,
		   const struct obsg_maps *mp, struct icp_result *res)
{
	memset(res, 0, sizeof *res); /* too little overlap: no ICP ran, res->valid false */
	struct icp_params ip = g->prm.icp;
	ip.max_corr_xy_m = fmin(ip.max_corr_xy_m, max_xy);
	ip.max_corr_theta_rad = fmin(ip.max_corr_theta_rad, max_th);
	size_t n = 0;
	for (size_t i = 0; i < nd; i++) {
		struct vec2 w = pose_apply(guess, g->dbuf[i]);
		if (pmap_nearest(&g->ref, w.x, w.y, OBSG_OVERLAP_M, PMAP_NIL, NULL) >= 0)
			g->rbuf[n++] = g->dbuf[i];
	}
	if (n < 50 || icp_align(&g->ref, g->rbuf, n, guess, &ip, mp->icpws, res) != NBV_OK ||
	    !res->valid)
		return false;
	struct pose2 coarse = res->t;
	size_t m = 0;
	for (size_t i = 0; i < n; i++) {
		struct vec2 w = pose_apply(coarse, g->rbuf[i]);
		if (pmap_nearest(&g->ref, w.x, w.y, OBSG_FINE_M, PMAP_NIL, NULL) >= 0)
			g->rbuf[m++] = g->rbuf[i];
	}
	ip.d_max_m = fmax(fmin(ip.d_max_m, OBSG_FINE_M), ip.d_min_m);
	if (m < 50 || icp_align(&g->ref, g->rbuf, m, coarse, &ip, mp->icpws, res) != NBV_OK ||
	    !res->valid || res->fit_m > g->prm.loop_max_fit_m)
		return false;
	return hypot(res->t.x - guess.x, res->t.y - guess.y) <= max_xy &&
	       fabs(geom_angle_diff(res->t.theta, guess.theta)) <= max_th;
}

/* ---- loop closure -------------------------------------------------------------------- */

/* Hop distances from node k, up to lim (UINT32_MAX beyond). */
static void hops_from(struct obsg *g, uint32_t k, uint32_t lim)
{
	for (uint32_t i = 0; i < g->n_nodes; i++)
		g->hop[i] = UINT32_MAX;
	uint32_t head = 0, tail = 0;
	g->hop[k] = 0;
	g->queue[tail++] = k;
	while (head < tail) {
		uint32_t u = g->queue[head++];
		if (g->hop[u] + 1u >= lim)
			continue;
		for (uint32_t e = 0; e < g->g.n_edges; e++) {
			const struct graph_edge *ed = &g->g.edge[e];
			uint32_t v;
			if (ed->i == u)
				v = ed->j;
			else if (ed->j == u)
				v = ed->i;
			else
				continue;
			if (g->hop[v] != UINT32_MAX)
				continue;
			g->hop[v] = g->hop[u] + 1u;
			g->queue[tail++] = v; /* each node enters once: tail <= n_nodes */
		}
	}
}

/* Match node k against the neighbourhood of the nearest distant node; 1 if an edge was
 * added. */
static int try_loop(struct obsg *g, uint32_t k, const struct obsg_maps *mp, struct obsg_step *out)
{
	const struct obsg_params *p = &g->prm;
	hops_from(g, k, p->loop_min_hops);
	struct pose2 pk = g->g.node[k].pose;
	uint32_t best = UINT32_MAX;
	double best_d = p->loop_radius_m;
	for (uint32_t j = 0; j < k; j++) {
		if (g->hop[j] != UINT32_MAX)
			continue;
		struct pose2 pj = g->g.node[j].pose;
		double d = hypot(pj.x - pk.x, pj.y - pk.y);
		if (d < best_d) {
			best_d = d;
			best = j;
		}
	}
	if (best == UINT32_MAX)
		return 0;
	uint32_t j = best;
	struct pose2 pj = g->g.node[j].pose;
	/* the reference: j and its chain neighbours that are far from k, in j's frame */
	uint32_t first = j > 0 && g->hop[j - 1u] == UINT32_MAX ? j - 1u : j;
	uint32_t last = j + 1u < k && g->hop[j + 1u] == UINT32_MAX ? j + 1u : j;
	size_t nr = gather_ref(g, first, last, j);
	size_t nd = node_points(g, k, pose_identity(), g->dbuf, NULL, OBSG_REF_POINTS);
	if (nr < 50 || nd < 50)
		return 0;
	out->loop_tried = true;
	g->loops_tried++;
	struct pose2 guess = pose_between(pj, pk);
	struct corr_result cr;
	if (corr_set_reference(&g->cws, g->rbuf, nr, &p->corr) != NBV_OK ||
	    corr_match(&g->cws, g->dbuf, nd, guess, &p->corr, &cr) != NBV_OK) {
		out->loop_why = (uint8_t)OBSG_REJ_CORR;
		return 0;
	}
	out->loop_score = cr.score;
	if (cr.ambiguous) {
		out->loop_why = (uint8_t)OBSG_REJ_AMBIGUOUS;
		out->loop_ambiguous = true;
		g->loops_ambiguous++;
		return 0;
	}
	if (cr.score < p->loop_min_score) {
		out->loop_why = (uint8_t)OBSG_REJ_SCORE;
		return 0;
	}
	struct icp_result res;
	if (!refine(g, nd, cr.t, p->loop_agree_m, 4.0 * p->corr.sep_theta_rad, mp, &res)) {
		out->loop_why = (uint8_t)(res.valid ? OBSG_REJ_FIT : OBSG_REJ_ICP);
		return 0;
	}
	double fx = p->match_xy_floor_m * p->match_xy_floor_m;
	double ft = p->match_th_floor_rad * p->match_th_floor_rad;
	double vx = fmax(res.cov[0][0], 0.0) + fx, vy = fmax(res.cov[1][1], 0.0) + fx;
	double vt = fmax(res.cov[2][2], 0.0) + ft;
	if (!consistent(g, j, k, res.t, 0.5 * (vx + vy), vt)) {
		out->loop_why = (uint8_t)OBSG_REJ_INCONSISTENT;
		return 0;
	}
	if (add_edge_diag(g, j, k, res.t, vx, vy, vt, GRAPH_EDGE_LOOP, true) < 0)
		return 0;
	g->loops++;
	out->loop_added = true;
	out->loop_to = j;
	out->loop_z = res.t;
	return 1;
}

/* The sequential edge k - 1 -> k; 1 if added. */
static int seq_match(struct obsg *g, uint32_t k, struct pose2 guess, const struct obsg_maps *mp)
{
	const struct obsg_params *p = &g->prm;
	uint32_t first = k > OBSG_SEQ_NODES ? k - OBSG_SEQ_NODES : 0;
	size_t nr = gather_ref(g, first, k - 1u, k - 1u);
	size_t nd = node_points(g, k, pose_identity(), g->dbuf, NULL, OBSG_REF_POINTS);
	if (nr < 50 || nd < 50)
		return 0;
	struct icp_result res;
	if (!refine(g, nd, guess, 0.5, 0.2, mp, &res))
		return 0;
	double fx = p->match_xy_floor_m * p->match_xy_floor_m;
	double ft = p->match_th_floor_rad * p->match_th_floor_rad;
	return add_edge_diag(g, k - 1u, k, res.t, fmax(res.cov[0][0], 0.0) + fx,
			     fmax(res.cov[1][1], 0.0) + fx, fmax(res.cov[2][2], 0.0) + ft,
			     GRAPH_EDGE_MATCH, false) >= 0;
}

/*
 * The older node whose partial map overlaps node k's most (at the estimates, within
 * loop_radius_m): every OBSG_ANCHOR_STRIDE-th of its points within OBSG_ANCHOR_M of one of
 * k's counts; ties go to the later node (k - 1 first). Uses ref.
 */
#define OBSG_ANCHOR_M      0.15
#define OBSG_ANCHOR_STRIDE 4u
static uint32_t anchor(struct obsg *g, uint32_t k)
{
	pmap_clear(&g->ref);
	struct pose2 pk = g->g.node[k].pose;
	size_t n = node_points(g, k, pk, g->dbuf, g->sbuf, OBSG_REF_POINTS);
	for (size_t i = 0; i < n; i++)
		(void)pmap_add(&g->ref, g->dbuf[i].x, g->dbuf[i].y, g->sbuf[i]);
	uint32_t best = k - 1u, best_n = 0;
	for (uint32_t jj = k; jj-- > 0;) {
		struct pose2 pj = g->g.node[jj].pose;
		if (hypot(pj.x - pk.x, pj.y - pk.y) > g->prm.loop_radius_m)
			continue;
		const struct obsg_node *nd = &g->node[jj];
		uint32_t c = 0;
		for (uint32_t i = 0; i < nd->n; i += OBSG_ANCHOR_STRIDE) {
			const struct obsg_point *q = &g->pool[nd->first + i];
			struct vec2 w = pose_apply(pj, (struct vec2){(double)q->x, (double)q->y});
			c += pmap_nearest(&g->ref, w.x, w.y, OBSG_ANCHOR_M, PMAP_NIL, NULL) >= 0;
		}
		if (c > best_n) {
			best_n = c;
			best = jj;
		}
	}
	return best;
}

/* ---- the step ------------------------------------------------------------------------ */

int obsg_add(struct obsg *g, const struct obsg_obs *o, const struct obsg_maps *mp,
	     struct obsg_step *out)
{
	if (!g || !o || !mp || !out || !o->partial || !o->scans || !o->rel || !mp->global ||
	    !mp->ras || !mp->fprm || !mp->fusews || !mp->icpws)
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	out->pose = o->pose;
	if (!g->prm.enable || g->full)
		return NBV_OK;
	uint32_t n = o->partial->n;
	if (g->n_nodes >= OBSG_MAX_NODES || n > OBSG_POOL_POINTS - g->n_points ||
	    g->g.n_edges + 3u > GRAPH_MAX_EDGES) {
		g->full = true;
		return NBV_OK;
	}
	int32_t k = graph_add_node(&g->g, o->pose);
	if (k < 0) {
		g->full = true;
		return NBV_OK;
	}
	uint32_t uk = (uint32_t)k;
	struct obsg_node *nd = &g->node[uk];
	nd->first = g->n_points;
	nd->n = n;
	nd->fused = o->fused;
	nd->odom = o->odom;
	for (uint32_t i = 0; i < n; i++) {
		const struct pmap_point *q = &o->partial->pts[i];
		g->pool[nd->first + i] = (struct obsg_point){
			(float)q->x, (float)q->y, (float)(o->sigma ? o->sigma[i] : q->sigma)};
	}
	g->n_points += n;
	for (unsigned si = 0; si < OBSG_SCANS; si++) {
		const struct scan *s = o->scans[si];
		nd->rel[si] = o->rel[si];
		nd->n_beams[si] = s ? s->n_beams : 0;
		nd->start_rad[si] = s ? s->start_rad : 0.0;
		nd->step_rad[si] = s ? s->step_rad : 0.0;
		for (unsigned i = 0; s && i < s->n_beams && i < SCAN_MAX_BEAMS; i++)
			g->beams[uk][si][i] = beam_code(s, i);
	}
	g->n_nodes++;
	out->added = true;
	out->node = uk;
	if (uk == 0)
		return NBV_OK;
	const struct obsg_params *p = &g->prm;
	/* odometry from the previous node: the caller's covariance of the whole path (four
	 * scans' turns and the legs: the net motion's turn, a quarter of it, would make the
	 * edge several times overconfident), else the graph's own model on the net motion */
	uint32_t e_first = g->g.n_edges;
	struct pose2 zo = pose_between(g->node[uk - 1u].odom, o->odom);
	double d = hypot(zo.x, zo.y);
	double sxy = p->odo_xy_floor_m + p->odo_k_xy_mpm * d;
	double sth = p->odo_th_floor_rad + p->odo_k_th_radpm * d + p->odo_k_turn * fabs(zo.theta);
	double vxy = sxy * sxy;
	double oc[3][3], oinfo[3][3],
		oi[9] = {1.0 / vxy, 0, 0, 0, 1.0 / vxy, 0, 0, 0, 1.0 / (sth * sth)};
	memcpy(oc, o->odo_cov, sizeof oc);
	if (oc[0][0] > 0.0 && oc[1][1] > 0.0 && oc[2][2] > 0.0 && geom_inv3(oc, oinfo)) {
		vxy = 0.5 * (oc[0][0] + oc[1][1]);
		for (int r = 0; r < 3; r++)
			for (int c = 0; c < 3; c++)
				oi[3 * r + c] = 0.5 * (oinfo[r][c] + oinfo[c][r]);
	}
	/*
	 * The mapper's localization against the global map, as an edge from the node whose
	 * partial map it mostly matched. Its estimate is the posterior of the scans and the
	 * odometry prior: the edge carries both (the scans' information plus the odometry's),
	 * and there is no separate odometry edge. (With one, the optimizer reshaped the chain
	 * by the odometry's systematic error, the same sign at every step, 0.15-0.3 m a node
	 * across the ring's corridor, against the localization's loose heading floor: 0.1 m to
	 * 0.3 m of bending from a closure that agreed with the estimates within 5 mm.)
	 * Near an old part of the map the anchor is an old node: when it is far along the
	 * graph the localization has closed a loop; that edge is robust, and the chain k - 1 -> k
	 * gets the odometry and the sequential match (else the drift the closure corrects
	 * could not reach the older nodes). Heading-only: from k - 1 with odometry's
	 * translation.
	 */
	int loc_loops = 0;
	bool chain = true; /* k - 1 -> k needs the odometry edge */
	if (o->loc_ok) {
		uint32_t a = o->loc_rot_only ? uk - 1u : anchor(g, uk);
		out->anchor = a;
		/* (k has no edge yet: hops from k - 1, one fewer) */
		hops_from(g, uk - 1u, p->loop_min_hops - 1u);
		bool closes = g->hop[a] == UINT32_MAX;
		struct pose2 zl = pose_between(g->g.node[a].pose, o->pose);
		double fx = p->match_xy_floor_m * p->match_xy_floor_m;
		double ft = p->match_th_floor_rad * p->match_th_floor_rad;
		double lv = o->loc_rot_only ? vxy : fmax(fmax(o->cov_xx, o->cov_yy), 0.0) + fx;
		double li[9] = {
			1.0 / lv, 0, 0, 0, 1.0 / lv, 0, 0, 0, 1.0 / (fmax(o->cov_tt, 0.0) + ft)};
		if (!closes)
			for (int q = 0; q < 9; q++)
				li[q] += oi[q];
		int32_t e = graph_add_edge(&g->g, a, uk, zl, li,
					   closes ? GRAPH_EDGE_LOOP : GRAPH_EDGE_MATCH, closes);
		if (e >= 0 && closes) {
			out->loc_closed = true;
			loc_loops = 1;
		}
		chain = e < 0 || closes;
	}
	if (chain && graph_add_edge(&g->g, uk - 1u, uk, zo, oi, GRAPH_EDGE_ODOM, false) < 0) {
		g->full = true;
		return NBV_OK;
	}
	/* the sequential match: m_k against the partial maps of the last nodes (k - 1's
	 * frame) from the odometry guess; only where the localization gave no chain edge:
	 * where it did, both measure k against the same points (k - 1's are in the map it
	 * matched), and the two edges would count that information twice (a corridor's
	 * sequential ICP along its axis, 0.13 m off at a 1 cm sigma, bent the ring by 0.1 m) */
	if (chain)
		out->seq_ok = seq_match(g, uk, zo, mp) == 1;
	int loops = loc_loops + try_loop(g, uk, mp, out);
	if (p->inject_wrong_at > 0 && uk == p->inject_wrong_at) {
		/* fault test: a closure to node 0 one metre and ten degrees off the truth as
		 * the estimates have it, as confident as a real one */
		struct pose2 z = pose_between(g->g.node[0].pose, g->g.node[uk].pose);
		z.x += 1.0;
		z.theta = geom_angle_norm(z.theta + geom_deg2rad(10.0));
		if (!consistent(g, 0, uk, z, 1e-4, 2.5e-5))
			out->loop_why = (uint8_t)OBSG_REJ_INCONSISTENT;
		else if (add_edge_diag(g, 0, uk, z, 1e-4, 1e-4, 2.5e-5, GRAPH_EDGE_LOOP, true) >= 0)
			loops++;
	}
	/* optimize only when the node's new scan-matching edges disagree with the estimates
	 * (an odometry edge alone contradicting the chain is no reason: the optimizer would
	 * trade its error, systematic and often 0.3 m across a long drive, against the
	 * chain, and bend a chain the localization had right): a closure
	 * that agrees with them, or a localization that closed a loop without a jump, would
	 * only let the graph's other edges reshape a map the mapper's localization built
	 * better; a localization that jumped onto an old part of the map leaves its
	 * sequential and odometry edges far off, and a loop closure the drift it corrects */
	double chi2 = 0.0;
	for (uint32_t e = e_first; loops > 0 && e < g->g.n_edges; e++)
		if (g->g.edge[e].kind != GRAPH_EDGE_ODOM)
			chi2 = fmax(chi2, graph_edge_chi2(&g->g, e));
	int rc = NBV_OK;
	if (loops > 0 && chi2 > p->opt_min_chi2)
		rc = optimize(g, mp, out);
	out->pose = g->g.node[uk].pose;
	return rc;
}
