/*
 * ICP: iterative closest point alignment (SPEC 2.3), in the manner of Lu and Milios
 * (1997): pair every data point with its nearest reference point, solve the least-squares
 * rotation and translation, apply, repeat until the step is below eps or the iteration
 * cap is reached.
 *
 * Two error metrics:
 * - ICP_POINT_TO_POINT: Lu-Milios closed form (centroids and the cross-covariance give
 *   the rotation exactly, then the translation).
 * - ICP_POINT_TO_LINE (default): Censi's PL-ICP error, the distance of the data point to
 *   the line through its reference point (the reference's local PCA normal), solved as a
 *   linearized 3x3 least-squares (Gauss-Newton) step. Reference points without a line
 *   (corners, poles: enum icp_ref_kind) give the two point-to-point rows; with a map
 *   reference and corner_lines such a point first tries smaller normal discs, then the
 *   line through it and the reference point next nearest to the data point (icp.c:
 *   pair_normal; point rows at a corner carry the offset between two scans' samples
 *   along the wall). On the
 *   benchmark (tests/bench/bench_icp.c) it is 3x more accurate and 1.6x faster.
 *
 * Schedule (both metrics): point-to-point steps on every 4th data point until a step is
 * below 2 cm / 0.02 rad (widens the basin of point-to-line, and these are cheap), then
 * the metric's steps on every point. Pairs farther than the rejection distance are
 * dropped; it starts at d_max and shrinks to shrink_k x the RMS pair distance (never
 * below d_min) while the steps are above 1 mm; point-to-line rows with a residual above
 * 3x the last RMS are dropped too. Convergence: a step below eps_xy and eps_theta, or the
 * estimate returning within eps to one of the last 4 (a pairing cycle), else the
 * iteration cap (converged false, still valid if the checks below pass).
 *
 * Optionally (restarts > 0; default off) a start that ends in a wrong minimum
 * (ICP_POOR_FIT) or diverges is retried from the guess turned by +-5 and +-10 degrees;
 * the first valid result counts.
 *
 * Validity: at least min_pairs pairs; the estimate within max_corr of the guess and
 * finite (else ICP_DIVERGED); the RMS point-to-line distance of the inliers at most
 * max_fit_m (else ICP_POOR_FIT: a wrong local minimum); the point-to-line information of
 * the final pairs
 * well conditioned in all three directions (else ICP_DEGENERATE: a straight wall, a
 * corridor without visible end). The covariance is s^2 (J^T J)^-1 of the point-to-line
 * rows (s^2 the residual variance, floored at sigma^2), whatever the metric.
 *
 * Two reference types:
 * - icp_align(): the reference is a struct pmap (partial or global map); its hashed grid
 *   gives the nearest neighbours, normals come from a PCA of the map points within
 *   normal_radius_m of the reference point (computed on first use, cached per call in
 *   the workspace).
 * - icp_match_scans(): scan-to-scan fast path, no grid to build (no 512 KB pmap_init).
 *   The reference scan's end points are ordered by angle, so the exact nearest
 *   neighbour of a data point is found by walking the beams outward from its bearing
 *   until the distance to the next beam's ray exceeds the best distance so far; the
 *   bearing is bracketed with cross products from the previous data point's (after a
 *   search of every point: from the point's own bracket in that search), no atan2.
 *   Normals: PCA over the neighbouring beams within normal_radius_m (not across a
 *   depth jump above jump_m), from prefix sums.
 *
 * The transform convention is that of pose_apply(): the result t maps a data point p to
 * the reference frame, q ~ pose_apply(t, p). For two scans, t is the data sensor pose in
 * the reference sensor frame (pose_between(ref_pose, data_pose)).
 *
 * Information: out->info is s^-2 J^T J of the final point-to-line rows in the parameters
 * of t (the inverse of cov when that exists, s^2 the residual variance floored at
 * sigma^2), filled also when the result is ICP_DEGENERATE or ICP_POOR_FIT (has_info
 * tells), so that a caller with a prior can use the directions the scans do constrain (a
 * corridor's heading and cross position), take the rest from the prior, and judge the
 * consistency itself (core/mapper.c: a chi-square test).
 *
 * Prior (optional, icp_params.prior): every point-to-line step then minimises the
 * point-to-line error plus (t - prior_mean)^T prior_info (t - prior_mean), the coarse
 * steps included (a MAP estimate; the closed-form point-to-point step cannot take it).
 * The result's info stays the scans' alone.
 *
 * Failure: a result whose valid flag is false says why (reason, status); the caller
 * falls back to odometry. The estimate t is still filled with the last iterate (or the
 * guess) for logging, never to be trusted. All alignment failures return NBV_EDEGEN
 * (the input does not determine the pose); status tells which.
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
	ICP_POOR_FIT = 7,   /* converged, but the inliers lie far off their lines (fit_m) */
};

/*
 * Tuning of one alignment. icp_params_default() gives the SPEC values; every field is
 * configuration.
 */
struct icp_params {
	enum icp_metric metric;
	double d_max_m;            /* initial correspondence rejection distance (r_max/10) */
	double d_min_m;            /* floor of the shrinking rejection distance (~5 sigma) */
	double shrink_k;           /* rejection distance shrinks to shrink_k x RMS distance (3) */
	unsigned max_iter;         /* iteration cap (50) */
	double eps_xy_m;           /* convergence: translation step below this (1e-5 m) ... */
	double eps_theta_rad;      /* ... and rotation step below this (1e-5 rad) */
	unsigned min_pairs;        /* fewer correspondences -> ICP_FEW_PAIRS (12) */
	double sigma_m;            /* sensor range noise: covariance floor, residual gate
				    * floor, pmap pair weights 1 / (sigma^2 + sigma_ref^2) */
	double max_corr_xy_m;      /* |t - guess| beyond this is divergence (r_max/4) */
	double max_corr_theta_rad; /* |theta - guess| beyond this is divergence (60 deg) */
	double degen_min;          /* min normalised information eigenvalue (0.005; see icp.c:
				    * a room gives ~0.2, a corridor without end ~3e-4) */
	double normal_radius_m;    /* neighbourhood of a PCA normal (r_max/32; a scan's reaches
				    * at least 2.5 beam spacings at the point's range) */
	double jump_m;             /* scan reference: neighbour beams farther apart than this
				    * (r_max/20) and than 4 beam spacings at their range are a
				    * depth jump, not one surface */
	double max_fit_m;          /* fit_m above this is a wrong minimum (5 sigma) */
	unsigned restarts;         /* after a wrong minimum or divergence, retry from the
				    * guess turned by +-1, +-2 x restart_theta_rad (0: off;
				    * 4 helps the real logs a little but cost a mission test
				    * its coverage: the mapper has its own guards) */
	double restart_theta_rad;  /* heading step of the restarts (5 deg) */
	bool corner_lines;         /* map reference: no point rows on wall samples near a
				    * corner (smaller discs, then the two-point line; icp.c
				    * pair_normal). false: off (a mission test's single seeds
				    * regress with it on; README "Systematic error") */
	bool prior;                /* MAP estimate: every point-to-line step also pulls
				    * towards prior_mean with prior_info (false) */
	struct pose2 prior_mean;   /* the prior's mean (usually the guess) */
	double prior_info[3][3];   /* its information (x m, y m, theta rad): a
				    * corridor's axis then stays where the prior has it instead
				    * of sliding out of the window (ICP_DIVERGED); the result's
				    * info is the scans' alone */
};

/*
 * Outcome of one alignment. valid is set false first thing; everything else is filled
 * whatever the outcome (t is the last iterate, for logging).
 */
struct icp_result {
	bool valid;
	bool converged;         /* step below eps (or a pairing cycle) before the cap */
	struct pose2 t;         /* data -> reference transform */
	unsigned iterations;    /* iterations run (all starts) */
	unsigned restarts;      /* extra starts tried (0: the guess was enough) */
	unsigned pairs;         /* correspondences used in the last iteration */
	double residual_m;      /* RMS of the minimised error over the last pairs */
	double fit_m;           /* RMS point-to-line distance of the inlier pairs (both
				 * metrics: the validity check against max_fit_m) */
	double cov[3][3];       /* covariance of (x m, y m, theta rad) (valid results) */
	double info[3][3];      /* information of (x m, y m, theta rad) at t, s^-2 J^T J:
				 * filled when has_info, valid or not (ICP_DEGENERATE too) */
	bool has_info;          /* info holds the information of the final pairs (status
				 * ICP_OK, ICP_DEGENERATE or ICP_POOR_FIT: weighted by the
				 * residuals, the caller judges) */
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

/* Beam directions of one scan geometry (cached: see icp_scan_workspace_init()). */
struct icp_dir_table {
	uint32_t magic;             /* ICP_DIR_MAGIC when filled (so garbage never matches) */
	unsigned n;                 /* beams */
	double start_rad, step_rad; /* the geometry it was computed for */
	double c[SCAN_MAX_BEAMS], s[SCAN_MAX_BEAMS]; /* cos, sin of each beam angle */
};

/*
 * Workspace of icp_match_scans() (about 90 KB): reference end points ordered by beam,
 * their unit rays and normals, and the data points.
 */
struct icp_scan_workspace {
	struct icp_pair pairs[SCAN_MAX_BEAMS];
	double rx[SCAN_MAX_BEAMS], ry[SCAN_MAX_BEAMS]; /* reference end points */
	double ux[SCAN_MAX_BEAMS], uy[SCAN_MAX_BEAMS]; /* their unit rays */
	double rr[SCAN_MAX_BEAMS];                     /* their ranges */
	double nx[SCAN_MAX_BEAMS], ny[SCAN_MAX_BEAMS]; /* normals (kind ICP_REF_LINE) */
	uint8_t kind[SCAN_MAX_BEAMS];                  /* enum icp_ref_kind */
	uint16_t seg[SCAN_MAX_BEAMS];                  /* last index of each point's run */
	double ps[5][SCAN_MAX_BEAMS + 1];              /* prefix sums x y xx xy yy */
	double dx[SCAN_MAX_BEAMS], dy[SCAN_MAX_BEAMS]; /* data points, data frame */
	uint16_t dbeam[SCAN_MAX_BEAMS];                /* beam of each data point */
	uint16_t dbr[SCAN_MAX_BEAMS];                  /* its bracket in the last search */
	bool dbr_ok;                                   /* dbr holds a search of every point */
	unsigned n_ref, n_data;
	struct icp_dir_table dirs[2]; /* beam directions of the last two geometries seen */
	unsigned dir_last;            /* entry filled last */
};

/*
 * SPEC defaults: point-to-line, d_max = r_max/10, d_min = 5 sigma, 50 iterations,
 * eps 1e-5 m / 1e-5 rad. r_max_m and sigma_m must be > 0 (else the fields get the
 * values for r_max 8 m, sigma 0.01 m).
 */
void icp_params_default(struct icp_params *p, double r_max_m, double sigma_m);

/* Prepare a workspace once (clears the normal cache). */
void icp_workspace_init(struct icp_workspace *ws);
/* Prepare a scan workspace (empties its cache of beam directions). Optional: the cache
 * entries carry a magic value, so a workspace that was never prepared works too. */
void icp_scan_workspace_init(struct icp_scan_workspace *ws);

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

/*
 * The correspondence search of icp_match_scans() on its own: the index (into ws->rx,
 * ws->ry) of the reference point nearest to (px, py) in the reference sensor frame and
 * closer than dmax, or -1; *d2 (may be NULL) gets its squared distance. ws holds the
 * reference of the last icp_match_scans() call that got past its argument checks. hint:
 * a guess of the number of reference rays below the point's bearing (any value gives
 * the same answer, a good one sooner; icp_match_scans() uses the previous point's).
 * Exact: the point a search over all reference points finds (of points within 4 ulp of
 * the same distance, the lower index).
 */
int icp_scan_nearest(const struct icp_scan_workspace *ws, double px, double py, double dmax,
		     unsigned hint, double *d2);

#endif
