/*
 * Next-best-view: candidate observation positions (SPEC 2.7), their scoring by the
 * criterion J (SPEC 2.9), the baseline strategies (SPEC 2.11) and the end conditions
 * of the mission (SPEC 2.10).
 *
 * Every term of the score is kept per candidate (struct explore_cand) so that a run
 * log can be audited candidate by candidate. Reachability (reach.h) fills the
 * reachable flag, the verdict and the travel length C before scoring.
 *
 * The criterion, for a candidate q at distance d from the current position p reached
 * by a path of length C, with N_k points in the last partial map and a the map length
 * one observation covers:
 *   A(q)        map points within r_max of q
 *   N(q)        max(0, N_k - |A(q)|)
 *   V_theta     v0_theta + k_theta * C,   V_xy = v0_xy + k_xy * C
 *   sigma_unc   sqrt((V_theta * d)^2 + V_xy^2)
 *   s^2         sigma^2 + sigma_unc^2
 *   h(s)        ln(P / s) - 0.5 ln(2 pi e)
 *   E[dH]       N(q) h(s) + sum_{i in A(q)} 0.5 ln(1 + sigma_i^2 / s^2)
 *   J           -E[dH] / (1 + C / a)          (lowest J is best)
 */
#ifndef NBV_EXPLORE_H
#define NBV_EXPLORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"
#include "core/rng.h"

#define EXPLORE_MAX_CANDS 64u /* generators' K is capped here (defaults 16 and 32) */

enum explore_generator {
	EXPLORE_GEN_CIRCLE = 0, /* K evenly spaced on radius r_max/2 (default K 16) */
	EXPLORE_GEN_RIM = 1,    /* K uniform in the annulus r_max/4..r_max/2 (default K 32) */
};

enum explore_strategy {
	EXPLORE_STRAT_J = 0,        /* criterion J (default) */
	EXPLORE_STRAT_GB = 1,       /* Gonzalez-Banos & Latombe: max A_u exp(-lambda L) */
	EXPLORE_STRAT_FRONTIER = 2, /* nearest candidate that sees a frontier */
	EXPLORE_STRAT_RANDOM = 3,   /* random reachable candidate (seeded) */
};
#define EXPLORE_STRATEGIES 4

/* Why the mission ends (SPEC 2.10). Values are stable: they appear in logs. */
enum explore_end {
	EXPLORE_END_NONE = 0,         /* not ended: a candidate was selected */
	EXPLORE_END_NO_CANDIDATE = 1, /* no reachable (eligible) candidate */
	EXPLORE_END_CANNOT_TURN = 2,  /* the robot disc is not clear where it stands */
	EXPLORE_END_LOW_GAIN = 3,     /* the best candidate's gain is below the threshold */
	EXPLORE_END_STEP_LIMIT = 4,   /* the step limit is reached */
	EXPLORE_END_MAP_FULL = 5,     /* the global map's capacity is exhausted */
	EXPLORE_END_ERROR = 6,        /* an internal error (see the step's status) */
};
#define EXPLORE_ENDS 7

/* How N(q) is estimated. */
enum explore_nmodel {
	EXPLORE_N_COUNT = 0,  /* SPEC/paper: max(0, N_k - |A(q)|) */
	EXPLORE_N_RASTER = 1, /* N_k times the fraction of virtual rays from q reaching unknown */
	EXPLORE_N_HIT = 2,    /* N_k times the expected fraction of virtual rays from q that meet
				 a surface in unknown space (1 - exp(-L_u / free path) each) */
};
#define EXPLORE_NMODELS 3

/* Stable lower-case names ("circle", "j", "no_candidate", ...) and their parsers. */
const char *explore_generator_name(enum explore_generator g);
const char *explore_strategy_name(enum explore_strategy s);
const char *explore_end_name(enum explore_end e);
const char *explore_nmodel_name(enum explore_nmodel m);
/* Parse a name; NBV_OK or NBV_EINVAL (out unchanged). */
int explore_strategy_parse(const char *name, enum explore_strategy *out);
int explore_generator_parse(const char *name, enum explore_generator *out);
int explore_nmodel_parse(const char *name, enum explore_nmodel *out);

struct explore_params {
	double r_max_m;       /* sensor range cap r_max (m), default 8 */
	double sigma_m;       /* sensor accuracy sigma (m), default 0.01 */
	double p_m;           /* map length P of the uniform prior (m), default 100 */
	double k_theta_radpm; /* rotational pose error growth (rad/m), default 0.02 */
	double k_xy_mpm;      /* translational pose error growth (m/m), default 0.02 */
	double lambda_perm;   /* gb: path length weight lambda (1/m), default 0.2 */
	double a_max_m;       /* j: cap of the path-cost length a (m), 0: none (SPEC: a >= r_max) */
	double gain_min_nats; /* j: end when the best E[dH] is below (nats), default 10 */
	double gb_area_min_m2;       /* gb: end when the best A_u is below (m^2), default 1 */
	uint32_t view_rays;          /* rays of the raster view per candidate, default 180 */
	enum explore_nmodel n_model; /* N(q) estimate, default EXPLORE_N_COUNT */
};

void explore_params_default(struct explore_params *p);

/* The situation at the current observation position, shared by all candidates. */
struct explore_situation {
	struct vec2 p;       /* current robot position (m, world) */
	uint32_t n_k;        /* points in the last partial map */
	double a_m;          /* map length one observation covers (m), >= r_max */
	double v0_theta_rad; /* current rotational pose error estimate (rad) */
	double v0_xy_m;      /* current translational pose error estimate (m) */
	double free_path_m;  /* n_model hit: mean free path of a ray in the map (m), see
				explore_here(); <= 0: r_max */
	double hit_share;    /* n_model hit: share of the rays from p that meet a surface within
				r_max (the rays N_k's points came from), see explore_here();
				<= 0: 1 */
};

/* One candidate with every term of its evaluation, for the run log. */
struct explore_cand {
	struct vec2 q;                    /* position (m, world) */
	bool reachable;                   /* reach verdict == REACH_OK */
	bool eligible;                    /* selectable by the strategy */
	enum reach_verdict verdict;       /* why it was rejected (REACH_OK if not) */
	uint8_t n_legs;                   /* waypoints of the path to it, 1 for a straight move */
	struct vec2 legs[REACH_MAX_LEGS]; /* waypoints, ending with q */
	double c_m;                       /* C: travelled distance along the path (m) */
	double d_m;                       /* d: |q - p| (m) */
	uint32_t n_a;                     /* |A(q)|: map points within r_max of q */
	double n_new;                     /* N(q): expected new points */
	double sigma_unc_m;               /* pose part of the measurement error (m) */
	double s_m;                       /* total deviation s (m) */
	double h_nats;                    /* h(s) (nats a point) */
	double gain_new_nats;             /* N(q) h(s) */
	double gain_seen_nats;            /* sum over A(q) (nats) */
	double gain_nats;                 /* E[dH] (nats) */
	double a_m;                       /* a used (m) */
	double j;                         /* criterion J (nats), lower is better */
	double unknown_m2;                /* raster view: unexplored area visible (m^2) */
	uint32_t rays_unknown;            /* raster view: rays reaching unknown */
	uint32_t rays_frontier;           /* raster view: rays crossing a frontier */
	double unknown_hits;              /* raster view: expected rays meeting a surface in
					     unknown space (n_model hit) */
	bool viewed;                      /* raster view computed */
	bool far;                         /* a far-frontier goal (mapper's fallback), not a
					     generated local candidate */
	double score;                     /* the strategy's score, lower is better */
};

/*
 * Candidate positions around p (SPEC 2.7): circle puts k of them evenly on radius
 * r_max/2 starting at angle 0; rim draws k uniformly (by area) in the annulus
 * r_max/4 .. r_max/2 from rng. Writes min(k, cap, EXPLORE_MAX_CANDS) candidates with
 * every other field cleared, and returns that number.
 */
size_t explore_candidates(enum explore_generator gen, uint32_t k, double r_max_m, struct vec2 p,
			  struct rng *rng, struct explore_cand *out, size_t cap);

/*
 * What the hit model needs from the current position sit->p: n_rays rays of length r_max
 * on the raster, each ending at its first occupied cell or at r_max. sit->free_path_m:
 * the mean free path, the estimate of an exponential distance to the first surface
 * censored at r_max (total length travelled over the number of rays that met a surface),
 * capped at r_max (what lies beyond is not observed: no evidence for a longer one);
 * sit->hit_share: the share of the rays that met a surface. Without a raster, or with no
 * ray meeting a surface: r_max and one ray's share (1 / n_rays).
 */
void explore_here(const struct raster *ras, double r_max_m, uint32_t n_rays,
		  struct explore_situation *sit);

/* h(s) = ln(P / s) - 0.5 ln(2 pi e): relative entropy of a Gaussian of deviation s (nats). */
double explore_entropy_h(double p_m, double s_m);

/*
 * Evaluate J for one candidate whose reachability (c_m) is known: fills d, |A|, N,
 * sigma_unc, s, h, the gain terms, a and j. Returns NBV_OK or NBV_EINVAL.
 */
int explore_eval_j(const struct pmap *map, const struct raster *ras,
		   const struct explore_params *prm, const struct explore_situation *sit,
		   struct explore_cand *c);

/*
 * Score every reachable candidate for the strategy: the J terms always (they are
 * logged for every strategy), the raster view where the strategy or the N model needs
 * it, then eligible and score. Returns the number of eligible candidates.
 */
size_t explore_score(const struct pmap *map, const struct raster *ras,
		     const struct explore_params *prm, const struct explore_situation *sit,
		     enum explore_strategy strat, struct explore_cand *c, size_t n);

/*
 * Pick the eligible candidate with the lowest score (random: a uniformly drawn
 * eligible one), or none. Returns its index (>= 0), or -1 with *end set to why the
 * mission ends (no candidate, or low gain by the strategy's own threshold: j E[dH] <
 * gain_min_nats, gb A_u < gb_area_min_m2; frontier and random end when no reachable
 * candidate sees a frontier). On success *end is EXPLORE_END_NONE.
 */
int explore_select(const struct explore_params *prm, enum explore_strategy strat,
		   const struct explore_cand *c, size_t n, struct rng *rng, enum explore_end *end);

#endif
