/*
 * ICP: iterative closest point alignment (SPEC 2.3), in the manner of Lu and Milios
 * (1997): pair every data point with its nearest reference point, solve the least-squares
 * rotation and translation, apply, repeat until the step is below eps or the iteration
 * cap is reached.
 *
 * Two error metrics:
 * - ICP_POINT_TO_POINT: Lu-Milios closed form (centroids and the cross-covariance give
 *   the rotation exactly, then the translation).
 * - ICP_POINT_TO_LINE: Censi's PL-ICP error, the distance of the data point to the line
 *   through its reference point (the reference's local normal), solved as a linearized
 *   3x3 least-squares (Gauss-Newton) step. Reference points without a usable line
 *   (corners, isolated clutter) fall back to the two point-to-point rows.
 *
 * Two reference types:
 * - icp_align(): the reference is a struct pmap (partial or global map); its hashed grid
 *   gives the nearest neighbours, normals come from a PCA of the map points around the
 *   reference point (computed on first use, cached in the workspace).
 * - icp_match_scans(): scan-to-scan fast path. The reference scan's end points are
 *   ordered by angle, so the exact nearest neighbour of a data point is found by walking
 *   the beams outward from its bearing until the distance to the next beam's ray
 *   exceeds the best distance so far (no grid to build: no 512 KB pmap_init). Normals
 *   come from the neighbouring beams.
 *
 * The transform convention is that of pose_apply(): the result t maps a data point p to
 * the reference frame, q ~ pose_apply(t, p). For two scans, t is the data sensor pose in
 * the reference sensor frame (pose_between(ref_pose, data_pose)).
 *
 * Failure: a result whose valid flag is false says why (reason, detail); the caller
 * falls back to odometry. The estimate t is still filled with the last iterate (or the
 * guess) for logging, never to be trusted.
 */
#ifndef NBV_ICP_H
#define NBV_ICP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "core/scan.h"

/*
 * Data points one icp_align() call takes. The mission aligns partial maps of four scans
 * (4 x 401 = 1604 points before fusion) and whole partial maps against the global map;
 * 8192 leaves room for five 401-beam scans unfused and more. Above it icp_align()
 * returns NBV_EFULL (valid = false) rather than dropping points silently: the caller
 * subsamples if it wants to.
 */
#define ICP_MAX_POINTS 8192u
/* Neighbours used for one PCA normal of a pmap reference point (tuning: 24 points of a
 * few fused scans within normal_radius_m). */
#define ICP_NORMAL_NEIGH 24u

enum icp_metric {
	ICP_POINT_TO_POINT = 0,
	ICP_POINT_TO_LINE = 1,
};

/* Why a result is invalid (detail of icp_result.reason). Values are stable: logged. */
enum icp_status {
	ICP_OK = 0,
	ICP_EMPTY = 1,      /* no data or no reference points */
	ICP_FEW_PAIRS = 2,  /* fewer than min_pairs correspondences */
	ICP_DEGENERATE = 3, /* the pairs do not constrain all three dof (a straight wall) */
	ICP_DIVERGED = 4,   /* the estimate left the plausible region or became non-finite */
	ICP_BAD_ARG = 5,    /* invalid parameters or arguments */
	ICP_TOO_MANY = 6,   /* more data points than ICP_MAX_POINTS */
};

/*
 * Tuning of one alignment. icp_params_default() gives the SPEC values; every field is
 * configuration.
 */
struct icp_params {
	enum icp_metric metric;
	double d_max_m;            /* initial correspondence rejection distance (r_max/10) */
	double d_min_m;            /* floor of the shrinking rejection distance (~5 sigma) */
	double shrink_k;           /* rejection distance shrinks to shrink_k x RMS pair distance */
	unsigned max_iter;         /* iteration cap (50) */
	double eps_xy_m;           /* convergence: translation step below this (1e-5 m) ... */
	double eps_theta_rad;      /* ... and rotation step below this (1e-5 rad) */
	unsigned min_pairs;        /* fewer correspondences -> ICP_FEW_PAIRS */
	double sigma_m;            /* sensor range noise: covariance floor and pair weights */
	double max_corr_xy_m;      /* |t - guess| beyond this is divergence (m) */
	double max_corr_theta_rad; /* |theta - guess| beyond this is divergence (rad) */
	double degen_min;          /* min normalised information eigenvalue (see icp.c) */
	double normal_radius_m;    /* pmap reference: neighbourhood of the PCA normal */
	double jump_m;             /* scan reference: neighbour beams farther apart give no line */
};

/*
 * Outcome of one alignment. valid is set false first thing; everything else is filled
 * whatever the outcome (t is the last iterate, for logging).
 */
struct icp_result {
	bool valid;
	bool converged;         /* step below eps before the iteration cap */
	struct pose2 t;         /* data -> reference transform */
	unsigned iterations;    /* iterations run */
	unsigned pairs;         /* correspondences used in the last iteration */
	double residual_m;      /* RMS of the minimised error over the last pairs */
	double cov[3][3];       /* covariance of (x m, y m, theta rad) */
	double info_min;        /* smallest normalised information eigenvalue (degeneracy) */
	int reason;             /* NBV_OK, or the NBV_* error the call returned */
	enum icp_status status; /* detail of reason */
};

/*
 * What the neighbourhood of a reference point looks like, which decides the rows its
 * pairs give: a line gives the point-to-line row; a corner, blob or pole gives both
 * point rows (it fixes both coordinates); a loose point (too few neighbours, or only
 * across a depth jump: geometry unknown) is used by point-to-point only and counts for
 * nothing in the degeneracy test, because a wall seen at grazing incidence would
 * otherwise pass for a constraint along itself.
 */
enum icp_ref_kind {
	ICP_REF_LINE = 0,
	ICP_REF_POINT = 1,
	ICP_REF_LOOSE = 2,
};

/* One correspondence of the last iteration (inside the workspaces). */
struct icp_pair {
	double px, py; /* data point in the reference frame, current estimate */
	double qx, qy; /* reference point */
	double nx, ny; /* unit normal of the reference line (kind ICP_REF_LINE) */
	double w;      /* weight (1 / variance, relative) */
	double d2;     /* squared point distance */
	uint32_t ref;  /* index of the reference point */
	uint8_t kind;  /* enum icp_ref_kind of the reference point */
};

/*
 * Workspace of icp_align() (about 1.4 MB: place it statically, not on a stack). The
 * normal cache holds one normal per pmap index; stamp[] tells which belong to the
 * current call, so nothing is cleared per call.
 */
struct icp_workspace {
	struct icp_pair pairs[ICP_MAX_POINTS];
	float nrm_x[PMAP_CAPACITY], nrm_y[PMAP_CAPACITY]; /* cached normal */
	uint8_t nrm_kind[PMAP_CAPACITY];                  /* enum icp_ref_kind */
	uint32_t stamp[PMAP_CAPACITY];                    /* == gen: cache entry valid */
	uint32_t gen;                                     /* call counter */
	uint32_t neigh[ICP_NORMAL_NEIGH];
};

/*
 * Workspace of icp_match_scans() (about 50 KB): reference end points ordered by beam,
 * their unit rays and normals, and the data points.
 */
struct icp_scan_workspace {
	struct icp_pair pairs[SCAN_MAX_BEAMS];
	double rx[SCAN_MAX_BEAMS], ry[SCAN_MAX_BEAMS]; /* reference end points */
	double ux[SCAN_MAX_BEAMS], uy[SCAN_MAX_BEAMS]; /* their unit rays */
	double nx[SCAN_MAX_BEAMS], ny[SCAN_MAX_BEAMS]; /* normals (kind ICP_REF_LINE) */
	uint8_t kind[SCAN_MAX_BEAMS];                  /* enum icp_ref_kind */
	uint16_t seg[SCAN_MAX_BEAMS];                  /* last index of each point's run */
	double ps[5][SCAN_MAX_BEAMS + 1];              /* prefix sums x y xx xy yy */
	double dx[SCAN_MAX_BEAMS], dy[SCAN_MAX_BEAMS]; /* data points, data frame */
	uint16_t dbeam[SCAN_MAX_BEAMS];                /* beam of each data point */
	uint16_t first_ge[SCAN_MAX_BEAMS + 1];         /* beam -> first ref index with beam >= it */
	unsigned n_ref, n_data;
	double ref_start_rad, ref_step_rad; /* reference angles */
};

/*
 * SPEC defaults: point-to-line, d_max = r_max/10, d_min = 5 sigma, 50 iterations,
 * eps 1e-5 m / 1e-5 rad. r_max_m and sigma_m must be > 0 (else the fields get the
 * values for r_max 8 m, sigma 0.01 m).
 */
void icp_params_default(struct icp_params *p, double r_max_m, double sigma_m);

/* Prepare a workspace once (clears the normal cache). */
void icp_workspace_init(struct icp_workspace *ws);

/*
 * Align n data points pts (their own frame) to the reference map ref, starting from the
 * transform guess. Returns NBV_OK with out->valid true, or (out->valid false):
 * NBV_EINVAL bad arguments or parameters, NBV_EFULL n > ICP_MAX_POINTS, NBV_EDEGEN empty
 * input, too few pairs, degenerate geometry or divergence (out->status tells which).
 * ws must have been prepared by icp_workspace_init() and not modified since.
 */
int icp_align(const struct pmap *ref, const struct vec2 *pts, size_t n, struct pose2 guess,
	      const struct icp_params *p, struct icp_workspace *ws, struct icp_result *out);

/*
 * Align scan data to scan ref (both in their sensor frames) starting from guess (the
 * data sensor pose in the ref sensor frame). Invalid beams are skipped. The reference
 * must span at most 180 degrees (every LMS scan does: the
 * pruned beam walk relies on it). Returns as icp_align().
 */
int icp_match_scans(const struct scan *ref, const struct scan *data, struct pose2 guess,
		    const struct icp_params *p, struct icp_scan_workspace *ws,
		    struct icp_result *out);

#endif
