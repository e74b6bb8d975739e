#include "core/explore.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

static const char *const gen_names[] = {"circle", "rim"};
static const char *const strat_names[] = {"j", "gb", "frontier", "random"};
static const char *const end_names[] = {"none",       "no_candidate", "cannot_turn", "low_gain",
					"step_limit", "map_full",     "error"};
static const char *const nmodel_names[] = {"count", "raster", "hit"};

const char *explore_generator_name(enum explore_generator g)
{
	return (unsigned)g < 2u ? gen_names[g] : "?";
}

const char *explore_strategy_name(enum explore_strategy s)
{
	return (unsigned)s < (unsigned)EXPLORE_STRATEGIES ? strat_names[s] : "?";
}

const char *explore_end_name(enum explore_end e)
{
	return (unsigned)e < (unsigned)EXPLORE_ENDS ? end_names[e] : "?";
}

const char *explore_nmodel_name(enum explore_nmodel m)
{
	return (unsigned)m < (unsigned)EXPLORE_NMODELS ? nmodel_names[m] : "?";
}

static int parse_name(const char *name, const char *const *names, int n)
{
	if (!name)
		return -1;
	for (int i = 0; i < n; i++)
		if (strcmp(name, names[i]) == 0)
			return i;
	return -1;
}

int explore_strategy_parse(const char *name, enum explore_strategy *out)
{
	int i = parse_name(name, strat_names, EXPLORE_STRATEGIES);
	if (i < 0)
		return NBV_EINVAL;
	*out = (enum explore_strategy)i;
	return NBV_OK;
}

int explore_generator_parse(const char *name, enum explore_generator *out)
{
	int i = parse_name(name, gen_names, 2);
	if (i < 0)
		return NBV_EINVAL;
	*out = (enum explore_generator)i;
	return NBV_OK;
}

int explore_nmodel_parse(const char *name, enum explore_nmodel *out)
{
	int i = parse_name(name, nmodel_names, EXPLORE_NMODELS);
	if (i < 0)
		return NBV_EINVAL;
	*out = (enum explore_nmodel)i;
	return NBV_OK;
}

void explore_params_default(struct explore_params *p)
{
	p->r_max_m = 8.0;
	p->sigma_m = 0.01;
	p->p_m = 100.0;
	p->k_theta_radpm = 0.02;
	p->k_xy_mpm = 0.02;
	p->lambda_perm = 0.2;
	p->a_max_m = 0.0;
	p->gain_min_nats = 10.0;
	p->gb_area_min_m2 = 1.0;
	p->view_rays = 180;
	p->n_model = EXPLORE_N_COUNT;
}

size_t explore_candidates(enum explore_generator gen, uint32_t k, double r_max_m, struct vec2 p,
			  struct rng *rng, struct explore_cand *out, size_t cap)
{
	size_t n = k;
	if (n > cap)
		n = cap;
	if (n > EXPLORE_MAX_CANDS)
		n = EXPLORE_MAX_CANDS;
	double r_in = r_max_m / 4.0, r_out = r_max_m / 2.0;
	for (size_t i = 0; i < n; i++) {
		double r, a;
		if (gen == EXPLORE_GEN_RIM && rng) {
			/* uniform by area: r^2 uniform between r_in^2 and r_out^2 */
			double u = rng_uniform(rng);
			r = sqrt(r_in * r_in + u * (r_out * r_out - r_in * r_in));
			a = rng_range(rng, -GEOM_PI, GEOM_PI);
		} else {
			r = r_out;
			a = 2.0 * GEOM_PI * (double)i / (double)n;
		}
		memset(&out[i], 0, sizeof(out[i]));
		out[i].q.x = p.x + r * cos(a);
		out[i].q.y = p.y + r * sin(a);
		out[i].verdict = REACH_OK;
	}
	return n;
}

void explore_here(const struct raster *ras, double r_max_m, uint32_t n_rays,
		  struct explore_situation *sit)
{
	double rays = n_rays > 0 ? (double)n_rays : 1.0;
	sit->free_path_m = r_max_m;
	sit->hit_share = 1.0 / rays;
	if (!ras || n_rays == 0 || !(r_max_m > 0.0))
		return;
	struct raster_view v;
	raster_view(ras, sit->p, r_max_m, n_rays, 0.0, &v);
	if (v.rays_hit == 0)
		return;
	sit->free_path_m = fmin(v.reach_sum_m / (double)v.rays_hit, r_max_m);
	sit->hit_share = (double)v.rays_hit / rays;
}

double explore_entropy_h(double p_m, double s_m)
{
	return log(p_m / s_m) - 0.5 * log(2.0 * GEOM_PI * exp(1.0));
}

struct seen_ctx {
	double inv_s2;
	double sum;
};

static int seen_cb(void *ctx, uint32_t idx, const struct pmap_point *pt)
{
	struct seen_ctx *c = ctx;
	(void)idx;
	c->sum += 0.5 * log1p(pt->sigma * pt->sigma * c->inv_s2);
	return 0;
}

int explore_eval_j(const struct pmap *map, const struct raster *ras,
		   const struct explore_params *prm, const struct explore_situation *sit,
		   struct explore_cand *c)
{
	if (!map || !prm || !sit || !c || !(prm->sigma_m > 0.0) || !(prm->p_m > 0.0))
		return NBV_EINVAL;
	c->d_m = vec2_dist(c->q, sit->p);
	double v_th = sit->v0_theta_rad + prm->k_theta_radpm * c->c_m;
	double v_xy = sit->v0_xy_m + prm->k_xy_mpm * c->c_m;
	double e_th = v_th * c->d_m;
	c->sigma_unc_m = sqrt(e_th * e_th + v_xy * v_xy);
	double s2 = prm->sigma_m * prm->sigma_m + c->sigma_unc_m * c->sigma_unc_m;
	c->s_m = sqrt(s2);
	c->h_nats = explore_entropy_h(prm->p_m, c->s_m);
	struct seen_ctx sc = {1.0 / s2, 0.0};
	c->n_a = (uint32_t)pmap_visit_radius(map, c->q.x, c->q.y, prm->r_max_m, seen_cb, &sc);
	c->gain_seen_nats = sc.sum;
	if (prm->n_model == EXPLORE_N_HIT && ras && c->viewed) {
		/* N_k points came from the rays from p that met a surface: each ray from q
		 * expected to meet one in unknown space brings as many (README) */
		double rays = prm->view_rays > 0 ? (double)prm->view_rays : 1.0;
		double share = sit->hit_share > 0.0 ? sit->hit_share : 1.0;
		c->n_new = (double)sit->n_k * c->unknown_hits / (rays * share);
	} else if (prm->n_model == EXPLORE_N_RASTER && ras && c->viewed && c->rays_unknown > 0) {
		double rays = prm->view_rays > 0 ? (double)prm->view_rays : 1.0;
		c->n_new = (double)sit->n_k * (double)c->rays_unknown / rays;
	} else if (prm->n_model == EXPLORE_N_RASTER && ras && c->viewed) {
		c->n_new = 0.0;
	} else {
		c->n_new = sit->n_k > c->n_a ? (double)(sit->n_k - c->n_a) : 0.0;
	}
	/* h(s) < 0 only for s > P / sqrt(2 pi e): no new information, not a penalty */
	c->gain_new_nats = c->n_new * fmax(c->h_nats, 0.0);
	c->gain_nats = c->gain_new_nats + c->gain_seen_nats;
	c->a_m = fmax(sit->a_m, prm->r_max_m);
	if (prm->a_max_m > 0.0 && c->a_m > prm->a_max_m)
		c->a_m = prm->a_max_m; /* departure from SPEC when set: README */
	c->j = -c->gain_nats / (1.0 + c->c_m / c->a_m);
	return NBV_OK;
}

static bool needs_view(const struct explore_params *prm, enum explore_strategy s)
{
	return s != EXPLORE_STRAT_J || prm->n_model != EXPLORE_N_COUNT;
}

size_t explore_score(const struct pmap *map, const struct raster *ras,
		     const struct explore_params *prm, const struct explore_situation *sit,
		     enum explore_strategy strat, struct explore_cand *c, size_t n)
{
	size_t eligible = 0;
	for (size_t i = 0; i < n; i++) {
		c[i].eligible = false;
		c[i].score = INFINITY;
		if (!c[i].reachable)
			continue;
		if (ras && needs_view(prm, strat)) {
			struct raster_view v;
			double fp = 0.0;
			if (prm->n_model == EXPLORE_N_HIT)
				fp = sit->free_path_m > 0.0 ? sit->free_path_m : prm->r_max_m;
			raster_view(ras, c[i].q, prm->r_max_m, prm->view_rays, fp, &v);
			c[i].unknown_hits = v.unknown_hits;
			c[i].unknown_m2 = v.unknown_m2;
			c[i].rays_unknown = v.rays_unknown;
			c[i].rays_frontier = v.rays_frontier;
			c[i].viewed = true;
		}
		if (explore_eval_j(map, ras, prm, sit, &c[i]) != NBV_OK)
			continue;
		switch (strat) {
		case EXPLORE_STRAT_J:
			c[i].score = c[i].j;
			c[i].eligible = true;
			break;
		case EXPLORE_STRAT_GB:
			c[i].score = -c[i].unknown_m2 * exp(-prm->lambda_perm * c[i].c_m);
			c[i].eligible = c[i].viewed;
			break;
		case EXPLORE_STRAT_FRONTIER:
			c[i].score = c[i].c_m;
			c[i].eligible = c[i].viewed && c[i].rays_frontier > 0;
			break;
		case EXPLORE_STRAT_RANDOM:
			c[i].score = 0.0;
			c[i].eligible = true;
			break;
		}
		eligible += c[i].eligible ? 1u : 0u;
	}
	return eligible;
}

int explore_select(const struct explore_params *prm, enum explore_strategy strat,
		   const struct explore_cand *c, size_t n, struct rng *rng, enum explore_end *end)
{
	int best = -1;
	size_t n_elig = 0, n_frontier = 0;
	for (size_t i = 0; i < n; i++) {
		if (!c[i].eligible)
			continue;
		n_elig++;
		n_frontier += c[i].rays_frontier > 0 ? 1u : 0u;
		/* ties keep the first: the order of generation, reproducible */
		if (best < 0 || c[i].score < c[best].score)
			best = (int)i;
	}
	if (best < 0) {
		bool any_reachable = false;
		for (size_t i = 0; i < n; i++)
			any_reachable = any_reachable || c[i].reachable;
		/* frontier: reachable candidates exist but none sees a frontier */
		*end = any_reachable && strat == EXPLORE_STRAT_FRONTIER ? EXPLORE_END_LOW_GAIN
									: EXPLORE_END_NO_CANDIDATE;
		return -1;
	}
	switch (strat) {
	case EXPLORE_STRAT_J:
		if (c[best].gain_nats < prm->gain_min_nats) {
			*end = EXPLORE_END_LOW_GAIN;
			return -1;
		}
		break;
	case EXPLORE_STRAT_GB:
		if (c[best].unknown_m2 < prm->gb_area_min_m2) {
			*end = EXPLORE_END_LOW_GAIN;
			return -1;
		}
		break;
	case EXPLORE_STRAT_FRONTIER: break;
	case EXPLORE_STRAT_RANDOM: {
		if (n_frontier == 0) {
			*end = EXPLORE_END_LOW_GAIN;
			return -1;
		}
		uint32_t k = rng ? rng_below(rng, (uint32_t)n_elig) : 0u;
		for (size_t i = 0; i < n; i++) {
			if (!c[i].eligible)
				continue;
			if (k == 0) {
				best = (int)i;
				break;
			}
			k--;
		}
		break;
	}
	}
	*end = EXPLORE_END_NONE;
	return best;
}
