/*
 * Correlative scan matching (Olson, "Real-time correlative scan matching", ICRA 2009): a
 * robust initializer for pose errors too large for ICP's basin. The reference points are
 * rasterised once into a likelihood grid (each cell holds exp(-d^2 / 2 s^2) of the
 * distance d to the nearest reference point, quantised to 0..255); a second grid holds at
 * each cell the maximum of the fine grid over the k x k block starting there, so that the
 * score of a translation block of k x k fine candidates is bounded from above by one
 * look-up per point. The search is exhaustive over a window around the guess (default
 * +-0.5 m, +-15 degrees), branch and bound: every rotation's coarse blocks are scored,
 * the best block is expanded first, then every block whose bound beats the best exact
 * score found so far.
 *
 * Besides the best pose the result carries
 * - a covariance from the score surface: the exact score over a 9 x 9 x 9 lattice around
 *   the best pose (2 fine cells, 1 rotation step apart), weighted by
 *   exp(-cov_points x relative score loss) (a log-likelihood that counts the scan as
 *   cov_points independent measurements), weighted covariance,
 *   plus the lattice's quantisation floor (step^2 / 12 per axis);
 * - an ambiguity verdict: the best exact score of a pose distinct from the best one
 *   (farther than sep_xy_m or sep_theta_rad) is looked for by a second branch and bound
 *   that stops as soon as one reaches ambiguous_ratio x best; a corridor without visible
 *   ends, or a symmetric room, is reported ambiguous instead of picked at random.
 *
 * Transform convention as ICP (core/icp.h): t maps a data point p into the reference
 * frame, q ~ pose_apply(t, p).
 *
 * Memory: everything is in struct corr_workspace (about 2.3 MB at CORR_GRID_DIM 1024:
 * place it statically). Only the part of the grid the reference needs is written per
 * call; a reference larger than the grid is clipped around the reference centroid (the
 * points outside count for nothing; corr_result.clipped says so).
 */
#ifndef NBV_CORR_H
#define NBV_CORR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"

/* Fine grid side (cells). 1024 x 0.03 m = 30 m: a 181-beam scan out to ~13 m with the
 * search margins. */
#define CORR_GRID_DIM 1024u
/* Data points scored (more are decimated evenly: the search cost is linear in them). */
#define CORR_MAX_POINTS 1024u
/* Rotations per side of the guess (257 in all): the angular step is widened to fit. */
#define CORR_MAX_HALF_ANGLES 128u
/* Coarse blocks per axis of the translation window; the block size k grows to fit. */
#define CORR_MAX_BLOCKS 16u
/* Half width of the likelihood kernel in fine cells (the kernel is cut at 3 s). */
#define CORR_MAX_KERNEL 16u
/* Lattice of the covariance estimate: CORR_COV_HALF steps each way, translation steps of
 * CORR_COV_STEP fine cells (+-0.24 m at 3 cm), rotation steps of one search step. */
#define CORR_COV_HALF 4
#define CORR_COV_STEP 2

struct corr_params {
	double res_m;           /* fine cell and translation step (0.03 m) */
	double kernel_sigma_m;  /* s of the likelihood kernel (0.05 m; >= res, ~ noise + res) */
	double win_xy_m;        /* translation window half width around the guess (0.5 m) */
	double win_theta_rad;   /* rotation window half width (15 deg) */
	unsigned block;         /* fine cells per coarse block and axis (8) */
	unsigned max_points;    /* data points scored, <= CORR_MAX_POINTS (400) */
	double sep_xy_m;        /* a pose farther than this from the best is distinct (0.2 m) */
	double sep_theta_rad;   /* ... or turned more than this (5 deg) */
	double ambiguous_ratio; /* distinct score >= ratio x best -> ambiguous (0.9) */
	double cov_points;      /* the covariance reads the relative score loss times this as
				 * a log-likelihood: the scan counts as this many independent
				 * measurements (tuning, 30: its points sample few surfaces) */
};

/* Outcome of one search. valid is set false first thing. */
struct corr_result {
	bool valid;
	bool ambiguous;        /* a distinct pose scores >= ambiguous_ratio x best */
	bool clipped;          /* reference points fell outside the grid */
	struct pose2 t;        /* best data -> reference transform */
	double score;          /* best score / points scored, 0..1 (1: every point on a cell of
				* a reference point) */
	double second;         /* best distinct score found, same scale (a lower bound of the
				* true second peak when the search stopped early) */
	struct pose2 t_second; /* where it was found */
	double cov[3][3];      /* covariance of (x m, y m, theta rad) from the score surface */
	double spread[3][3];   /* its weighted part alone, without the lattice's quantisation
				* floor: ~0 where one lattice step already loses most of the
				* score, wide along a direction few points constrain */
	unsigned points;       /* data points scored */
	unsigned angles;       /* rotations searched */
	unsigned expanded;     /* coarse blocks expanded into fine candidates */
	int reason;            /* NBV_OK or the error returned */
};

/*
 * Workspace: the two grids and the scratch of one search. The reference is set once by
 * corr_set_reference() and can be matched against many times.
 */
struct corr_workspace {
	uint8_t fine[CORR_GRID_DIM * CORR_GRID_DIM];   /* likelihood, 255 = on a point */
	uint8_t coarse[CORR_GRID_DIM * CORR_GRID_DIM]; /* max of fine over the k x k block */
	uint32_t bound[(2 * CORR_MAX_HALF_ANGLES + 1) * CORR_MAX_BLOCKS * CORR_MAX_BLOCKS];
	int32_t cell[CORR_MAX_POINTS];                   /* cell index of each rotated point */
	double px[CORR_MAX_POINTS], py[CORR_MAX_POINTS]; /* decimated data points */
	uint8_t lut[256];                                /* kernel value by quantised d^2 */
	double ox, oy;  /* world position of cell (0, 0)'s corner */
	unsigned w, h;  /* grid part in use */
	unsigned pad;   /* empty margin kept around the reference (cells) */
	double res_m;   /* resolution the grid was built with */
	unsigned block; /* k the coarse grid was built with */
	unsigned n_ref; /* reference points rasterised */
	bool clipped;   /* some reference points were outside the grid */
	bool ready;     /* a reference is set */
};

/* Defaults: 3 cm cells, s 5 cm, +-0.5 m, +-15 deg, blocks of 8, 400 points. */
void corr_params_default(struct corr_params *p);

/*
 * Rasterise n reference points ref (their own frame) for the search window of p. Returns
 * NBV_OK, NBV_EINVAL (bad parameters, NULL pointers), NBV_EDEGEN (n == 0). A reference
 * that does not fit the grid is clipped (ws->clipped).
 */
int corr_set_reference(struct corr_workspace *ws, const struct vec2 *ref, size_t n,
		       const struct corr_params *p);

/*
 * Search the window of p around guess for the transform of the n data points pts (their
 * own frame) into the reference frame. p must have the res_m and block (and a window no
 * larger than) the reference was set with. Returns NBV_OK (out->valid), NBV_EINVAL (bad
 * arguments, no reference set, parameters changed), NBV_EDEGEN (no data point, or no data
 * point can land near the reference).
 */
int corr_match(struct corr_workspace *ws, const struct vec2 *pts, size_t n, struct pose2 guess,
	       const struct corr_params *p, struct corr_result *out);

/*
 * The score of the n data points pts at the transform t (any pose, not only a lattice
 * one), on corr_result.score's scale: the same points (decimated as corr_match() with p)
 * against the fine grid, each at the cell it falls in, divided by 255 x points. A point
 * outside the grid scores 0. Returns -1 for bad arguments (no reference set, NULL, no
 * finite point, p's resolution not the grid's).
 */
double corr_score_at(const struct corr_workspace *ws, const struct vec2 *pts, size_t n,
		     struct pose2 t, const struct corr_params *p);

#endif
