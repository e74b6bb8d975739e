/*
 * The mapper step (SPEC 2.2-2.10): everything the mission does at one observation
 * position, between taking the four scans and driving to the next position.
 *
 *   1. mapper_build_partial: the four scans (90 degrees apart, odometry poses as first
 *      guesses) aligned by ICP 2->1, 3->(1+2), 4->(1+2+3) and fused into m_k;
 *   2. mapper_localize: the observation pose estimated from the odometry prior (the
 *      last pose's covariance plus the motion's, odo_* parameters) and ICP of m_k
 *      against the global map M_k (its information, also when degenerate), with a
 *      chi-square verdict on the correction (see mapper.c, "localization as
 *      estimation");
 *   3. mapper_fuse: m_k merged into M_k (points with a correspondent closer than
 *      d_fuse are fused with it, the rest added) and every beam traced into the
 *      free-space raster -- only when phase 2 confirmed the pose (res->fuse_skipped);
 *   4. mapper_score: candidates generated, checked for reachability, scored by the
 *      strategy, one selected (or the reason the mission ends), and its motion plan.
 * mapper_step() calls the four in order. They are separate so a caller can time each
 * phase (core has no clock) and log between them.
 *
 * Frames: the world frame is the frame in which mapper_init() is given the start pose
 * (usually the odometry frame at start, or the simulator's world). Odometry poses
 * passed to the step are in the base's odometry frame; the mapper keeps the
 * correction between the two (odom_to_world) so that the controller can drive to the
 * selected position closed-loop on odometry (mapper_world_to_odom).
 *
 * Memory: struct mapper holds the global and partial point maps, the raster, the
 * planner's and the correlative matcher's workspaces (18.7 MB at the default
 * capacities): allocate it statically or once at start-up. Nothing else is
 * allocated; every loop is bounded.
 */
#ifndef NBV_MAPPER_H
#define NBV_MAPPER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/corr.h"
#include "core/cspace.h"
#include "core/explore.h"
#include "core/fuse.h"
#include "core/geom.h"
#include "core/icp.h"
#include "core/obsgraph.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"
#include "core/rng.h"
#include "core/scan.h"

#define MAPPER_SCANS       4u                              /* 4 x 90 degrees (SPEC 2.2) */
#define MAPPER_PARTIAL_CAP (MAPPER_SCANS * SCAN_MAX_BEAMS) /* points of one m_k: 1604 */
/* Frontier cells the far-goal search considers (the first ones in raster order beyond
 * it are ignored): 8192 cells are 800 m of frontier at 0.1 m, far more than a floor. */
#define MAPPER_MAX_FRONTIERS 8192u
/* Reference points of the correlative initializer (M_k around the guess, decimated). */
#define MAPPER_CORR_REF 8192u

/* The motion model of reachability and of the plan handed to the controller. */
enum mapper_motion_model {
	MAPPER_MOTION_STRAIGHT = 0, /* the paper's: one rotation in place, one straight move */
	MAPPER_MOTION_PLANNED = 1,  /* configuration-space path (core/cspace.h) in straight legs */
};
const char *mapper_motion_name(enum mapper_motion_model m); /* "straight", "planned" */
int mapper_motion_parse(const char *name, enum mapper_motion_model *out); /* NBV_OK/EINVAL */

/* How scans and partial maps are aligned (see mapper.c, align()). */
enum mapper_align {
	MAPPER_ALIGN_PLAIN = 0,   /* one icp_align() over all points (SPEC 2.3 as written) */
	MAPPER_ALIGN_TRIMMED = 1, /* overlap filter, coarse pass, trim, fine pass */
};
const char *mapper_align_name(enum mapper_align a);               /* "plain", "trimmed" */
int mapper_align_parse(const char *name, enum mapper_align *out); /* NBV_OK/EINVAL */

/*
 * Every parameter of the mapper, with its configuration name, default and unit. The
 * controller exposes each one as an option under the quoted name.
 */
struct mapper_params {
	/* sensor and maps */
	double r_max_m;           /* "r_max": range cap of the mission (m), default 8 */
	double sigma_m;           /* "sigma": sensor accuracy, sigma_p of a fresh point (m), 0.01 */
	double sigma_min_m;       /* "sigma_min": floor of a fused point's sigma (m), 0.002 */
	double d_fuse_m;          /* "d_fuse": fusion distance (m), default r_max / 100 = 0.08 */
	double pmap_cell_m;       /* "pmap_cell": point-map index cell (m), 0.25 */
	double raster_cell_m;     /* "raster_cell": free-space raster cell (m), 0.1 */
	double noecho_free_m;     /* "noecho_free": beams without echo are free up to (m); default
				     r_max (simulator, reflective rooms), 0 for dark surfaces */
	bool icp_enable;          /* "icp": align by ICP (true) or trust odometry (false), true */
	struct icp_params icp;    /* ICP tuning (core/icp.h names, prefixed "icp_"); defaults
				     from icp_params_default(r_max 8 m, sigma 0.01 m), absolute
				     values: they do not follow a later change of r_max */
	unsigned fuse_passes;     /* "fuse_passes": bound on clustering passes, 8 */
	enum mapper_align align;  /* "align": plain | trimmed, trimmed */
	double overlap_m;         /* "overlap": trimmed: a point takes part when the reference has a
				     point within this of its guessed position (m), 0.5 */
	double trim_keep;         /* "trim_keep": trimmed: fraction of points kept for the fine
				     pass (nearest first), 0.8 */
	double fine_d_max_m;      /* "fine_d_max": trimmed: d_max of the fine pass (m), 0.2 */
	double partial_max_dxy_m; /* "partial_max_dxy": ICP's search window for a scan against
				     m_k: a result farther than this from the start diverged
				     (m), 0.15 (the robot turns in place between the scans) */
	double global_max_dxy_m;  /* "global_max_dxy": the same for the localization (m), 0.5 */
	double max_dtheta_rad;    /* "max_dtheta": the same for the heading (rad), 0.2 */
	bool corr_init;           /* "corr_init": when the localization's ICP fails or is
				     rejected, retry from the correlative matcher's peak
				     (core/corr.h) within 3 prior sigmas, true */
	bool corr_check;          /* "corr_check": an accepted localization must also score
				     near the correlative matcher's best in the prior window,
				     or ICP reruns from that peak (mapper.c align()), false */
	bool corr_spread;         /* "corr_spread": with corr_check, ICP's information is
				     widened by the score surface's spread (info_spread()), false */
	double chi2_max;          /* "chi2_max": an alignment whose correction is inconsistent
				     with the prior beyond this chi-square (3 dof) is rejected
				     and not fused, 16.27 (p = 0.001) */
	/* odometry error model of the localization prior (sigma grows linearly with the
	   motion, floored at 2 mm / 1 mrad); defaults fit the simulated base (sim/base_model.h:
	   0.5-1 % scale, 0.002 rad/m bias) with margin */
	double odo_xy_mpm;        /* "odo_xy_mpm": position error per metre driven (m/m), 0.02 */
	double odo_theta_radpm;   /* "odo_theta_radpm": heading error per metre (rad/m), 0.005 */
	double odo_xy_mprad;      /* "odo_xy_mprad": position error per radian turned (m/rad),
				     0.001 (the scanner sits on the axis of a turn in place) */
	double odo_theta_radprad; /* "odo_theta_radprad": heading error per radian (rad/rad), 0.02
				   */
	/* exploration (SPEC 2.7-2.11) */
	enum explore_strategy strategy;   /* "strategy": j | gb | frontier | random, j */
	enum explore_generator generator; /* "generator": circle | rim, circle */
	uint32_t k_circle;                /* "k_circle": candidates of the circle generator, 16 */
	uint32_t k_rim;                   /* "k_rim": candidates of the rim generator, 32 */
	double p_m;                       /* "map_length_p": P of the uniform prior (m), 100 */
	double k_theta_radpm;             /* "k_theta": rotational error growth (rad/m), 0.02 */
	double k_xy_mpm;                  /* "k_xy": translational error growth (m/m), 0.02 */
	double v0_theta_rad;   /* "v0_theta": floor of the current rotational pose error (rad), 0 */
	double v0_xy_m;        /* "v0_xy": floor of the current translational pose error (m), 0 */
	double lambda_perm;    /* "gb_lambda": gb path length weight (1/m), 0.2 */
	double j_a_max_m;      /* j: cap of the path-cost length a (m), 0: none (SPEC) */
	double gain_min_nats;  /* "gain_min": j ends below this best E[dH] (nats), 10 */
	double gb_area_min_m2; /* "gb_area_min": gb ends below this A_u (m^2), 1 */
	uint32_t view_rays;    /* "view_rays": rays of a candidate's raster view, 180 */
	enum explore_nmodel n_model; /* "n_model": count (paper) | raster | hit, raster
					(raster explores much further: README) */
	double chain_gap_m; /* "chain_gap": neighbours farther apart break a point chain when
			       measuring a (m), default 0.3 (tuning: ~ 2 beam gaps at r_max) */
	/* robot and motion (SPEC 2.8) */
	double robot_radius_m;   /* "robot_radius": robot disc (m), 0.30 (the simulated base's) */
	double margin_m;         /* "margin": safety margin around the disc (m), 0.10 */
	double free_halfwidth_m; /* "free_halfwidth": corridor that must be known free (m), 0.20 */
	enum mapper_motion_model motion; /* "motion": straight | planned, straight */
	double plan_cell_m;              /* "plan_cell": planner grid cell (m), 0.05 */
	double plan_clear_weight;        /* "plan_clear_weight": extra cost per metre at the
					    clearance limit (w of core/cspace.h), 2 */
	double plan_clear_decay_m;       /* "plan_clear_decay": clearance beyond r + m over which
					    the extra cost falls by e, and what legs keep (m), 0.3 */
	uint32_t far_k;   /* "far_k": when no local candidate is worth going to, up to
			     this many frontier goals anywhere in the planner window are
			     scored too (0: off, the paper's behaviour), default 16 */
	double far_sep_m; /* "far_sep": frontier goals at least this far apart (m), 2 */
	/* observation graph (core/obsgraph.h, issue 14 item 3) */
	bool loop_enable;       /* "loop": graph of the observation positions, loop closure and
				   map rebuild, false (on, not better in every world and seed yet:
				   README, "Loop closure in the mission") */
	uint32_t loop_min_hops; /* "loop_min_hops": a closure spans at least this many edges, 6 */
	uint32_t loop_inject; /* "loop_inject": fault test: a wrong closure at this step, 0: off */
	/* mission */
	uint32_t step_limit; /* "step_limit": observation positions at most, 200 */
	uint64_t seed;       /* "seed": PRNG seed (rim candidates, random strategy), 1 */
};

void mapper_params_default(struct mapper_params *p);
/* Check every value's range. NBV_OK, or NBV_EINVAL with *bad_name (if not NULL) set to the
 * quoted name of the first bad parameter. */
int mapper_params_check(const struct mapper_params *p, const char **bad_name);

/* One scan-matching result as the run log records it. */
struct mapper_match {
	bool ran;                /* an alignment was attempted */
	bool ok;                 /* ICP's information was used (consistent with the prior) */
	bool rejected;           /* the chi-square test failed: result is the prior, not fused */
	struct pose2 rejected_t; /* the rejected estimate (when rejected) */
	double chi2;             /* consistency of the ICP estimate with the prior (3 dof) */
	uint32_t iterations;     /* ICP iterations */
	uint32_t pairs;          /* correspondences used in the last iteration */
	double residual_m;       /* RMS distance of the pairs after alignment (m) */
	struct pose2 guess;      /* first guess (odometry) */
	struct pose2 result;     /* pose used */
	double cov_xx, cov_yy, cov_tt;    /* posterior covariance diagonal (m^2, m^2, rad^2) */
	double meas_xx, meas_yy, meas_tt; /* the scans' alone (ok: ICP's inverse information,
					     at least the posterior's) */
	uint8_t status;                   /* enum icp_status of the attempt */
	uint32_t used;                    /* points that took part (trimmed: after the trim) */
	bool corr;                        /* ICP ran again from the correlative matcher's peak */
	bool corr_checked;                /* the correlative check ran (prm.corr_check) */
	double corr_ratio;                /* its score of the result / the window's best */
	double corr_cov[3]; /* the score surface's covariance diagonal (core/corr.h) */
	bool inconsistent;  /* rejected by that check (rejected is set too) */
};

/* The plan for reaching the selected candidate, from the pose after the last scan. */
struct mapper_leg {
	double turn_rad;     /* rotation in place first (CCW positive), normalised */
	double dist_m;       /* then straight forward */
	struct vec2 to;      /* end of the leg (m, world frame) */
	struct vec2 to_odom; /* the same point in the odometry frame of the last scan */
};
struct mapper_motion {
	uint8_t n_legs; /* 0 when nothing is selected */
	struct mapper_leg legs[REACH_MAX_LEGS];
	double length_m; /* sum of dist_m */
};

/* Everything one step produced, for the controller and the run log. */
struct mapper_step_result {
	int status;    /* NBV_OK, or the error that ended the step (NBV_EFULL...) */
	uint32_t step; /* index of this observation position, from 0 */
	/* partial map */
	struct mapper_match partial[MAPPER_SCANS - 1]; /* 2->1, 3->(1,2), 4->(1,2,3) */
	uint32_t partial_points;                       /* N_k */
	double a_m;                                    /* map length one observation covers (m) */
	/* localization */
	struct mapper_match global; /* m_k against M_k */
	struct pose2 pose;          /* robot pose estimate at the last scan (world) */
	bool fuse_skipped;          /* m_k was not merged: the localization was rejected or
				       found nothing to align with (mapper_localize) */
	/* global map */
	uint32_t fused, added; /* points of m_k fused into M_k / added to it */
	uint32_t merged;       /* pairs merged by the clustering after the insert */
	uint32_t dropped;      /* points of m_k that found no room (map full) */
	uint32_t map_points;   /* |M_k| after the step */
	struct obsg_step loop; /* the observation graph's part of the step (mapper_fuse) */
	double free_area_m2;   /* known free area of the raster */
	/* selection */
	const struct explore_cand *cands; /* the scored candidates (inside struct mapper,
					     valid until the next step) */
	uint32_t n_cands, n_reachable, n_eligible;
	uint32_t n_far;              /* of which far-frontier goals (the fallback ran) */
	int selected;                /* index into cands, -1 when the mission ends */
	enum explore_end end;        /* EXPLORE_END_NONE while the mission goes on */
	struct mapper_motion motion; /* how to get to the selected candidate */
};

/*
 * The mapper's state, caller-owned. Fields are public so a caller can read the maps
 * (write map.txt, draw map.svg) and a checkpoint can save them; change them only
 * through the functions.
 */
struct mapper {
	struct mapper_params prm;
	struct explore_params xprm; /* derived from prm */
	struct reach_params rprm;   /* derived from prm */
	struct cspace_params cprm;  /* derived from prm */
	struct pmap global;         /* M_k, world frame */
	struct pmap partial;        /* m_k, in the frame of the first scan of the step */
	struct raster ras;          /* free space, world frame */
	struct cspace plan;         /* planner workspace */
	bool planned_ok;            /* plan holds this step's flood (mapper_score) */
	struct rng rng;
	uint32_t step;                          /* observation positions merged so far */
	bool have_partial;                      /* mapper_build_partial succeeded for this step */
	bool localized;                         /* mapper_localize ran for this step */
	struct pose2 odom[MAPPER_SCANS];        /* odometry poses of this step's scans */
	struct pose2 rel[MAPPER_SCANS];         /* pose of scan i in scan 1's frame, after ICP */
	const struct scan *scans[MAPPER_SCANS]; /* this step's scans (caller-owned) */
	struct pose2 obs_pose;                  /* world pose of the first scan of this step */
	struct pose2 pose;                      /* world pose of the last scan of this step */
	struct pose2 odom_last;     /* odometry pose of the last scan of the previous step */
	double v_theta_rad, v_xy_m; /* current pose error (V0): deviations of cov */
	double cov[3][3];           /* covariance of pose (x m, y m, theta rad), world */
	double obs_cov[3][3];       /* covariance of obs_pose after mapper_localize */
	double rel_cov[MAPPER_SCANS][3][3]; /* covariance of rel[i] in scan 1's frame */
	bool scan_used[MAPPER_SCANS];       /* scan i is in m_k (its alignment consistent) */
	bool fuse_ok;                       /* mapper_fuse merges m_k (mapper_localize) */
	uint32_t n_k;                       /* points of the last partial map */
	double a_m;                         /* map length one observation covers (m) */
	struct explore_cand cands[EXPLORE_MAX_CANDS];
	uint32_t n_cands;
	struct fuse_params fprm; /* derived from prm */
	struct obsg og;          /* observation graph (holds every step's m_k and scans) */
	/* the odometry of the last node's own scans (first to last, in its first scan's
	 * frame) and its covariance: the start of the next node's odometry edge */
	struct pose2 og_intra;
	double og_intra_cov[3][3];
	/* workspaces */
	struct icp_workspace icpws;
	struct corr_workspace corrws;      /* correlative initializer (2.3 MB) */
	struct vec2 cref[MAPPER_CORR_REF]; /* its reference points */
	struct fuse_workspace fusews;
	struct vec2 pts[MAPPER_PARTIAL_CAP];
	struct vec2 apts[MAPPER_PARTIAL_CAP], pts2[MAPPER_PARTIAL_CAP];
	double adist[MAPPER_PARTIAL_CAP];
	double sig[MAPPER_PARTIAL_CAP];
	int32_t fx[MAPPER_MAX_FRONTIERS], fy[MAPPER_MAX_FRONTIERS]; /* frontier cells (far goals) */
	double bearing[MAPPER_PARTIAL_CAP];
	uint32_t order[MAPPER_PARTIAL_CAP];
};

/*
 * Set up an empty mapper: parameters checked (NBV_EINVAL on a bad one), maps cleared,
 * the raster centred on start (the world pose of the robot at its first scan).
 */
int mapper_init(struct mapper *m, const struct mapper_params *prm, struct pose2 start);

/*
 * Phase 1: build m_k from four scans with their odometry poses (odometry frame).
 * The scans must stay valid until mapper_fuse() returns. NBV_OK or NBV_EINVAL. Scans
 * without a single echo within r_max give an empty m_k (NBV_OK): phase 2 then keeps the
 * odometry guess (res->global.ran, status ICP_EMPTY) and phase 3 still traces the beams.
 */
int mapper_build_partial(struct mapper *m, const struct scan *const scans[MAPPER_SCANS],
			 const struct pose2 odom[MAPPER_SCANS], struct mapper_step_result *res);
/*
 * Phase 2: localize m_k against M_k. NBV_OK or NBV_ESTATE (no partial map). Sets
 * m->obs_pose, m->pose, their covariances (obs_cov, cov) and V0 (v_theta_rad, v_xy_m:
 * the posterior's deviations, floored by v0_theta / v0_xy; the floors alone when ICP is
 * off). res->global.ok: ICP's information was used; res->global.rejected: the
 * correction failed the chi-square test (res->global.chi2 > chi2_max), the pose is the
 * prior's; res->fuse_skipped: phase 3 will not merge m_k (rejected, or ICP found nothing
 * usable to align with while M_k is not empty: a pose nothing confirms).
 */
int mapper_localize(struct mapper *m, struct mapper_step_result *res);
/*
 * Localize one scan against M_k (between steps: the mission does it while driving): the
 * scan's sensor pose in the world, estimated by the same alignment as phase 2 (trimmed
 * or plain) from the guess with a prior of max_dxy_m / 3 and max_dtheta_rad / 3
 * standard deviation (ICP's search window is max_dxy_m / max_dtheta_rad) and the same
 * chi-square verdict. out gets the record (out->result: the pose to use, the guess when
 * ICP found nothing or was rejected). NBV_OK when the alignment was used, NBV_EDEGEN
 * when it was not, NBV_EINVAL. Uses m's workspaces (not during a step); changes neither
 * the maps nor m->pose.
 */
int mapper_localize_scan(struct mapper *m, const struct scan *s, struct pose2 guess,
			 double max_dxy_m, double max_dtheta_rad, struct mapper_match *out);
/* Phase 3: merge m_k into M_k and trace the beams. NBV_OK, NBV_ESTATE, or NBV_EFULL
 * (M_k is full: what fit was merged; res->end = EXPLORE_END_MAP_FULL). */
int mapper_fuse(struct mapper *m, struct mapper_step_result *res);
/* Phase 4: candidates, reachability, scores, selection and the motion plan. NBV_OK
 * (res->selected >= 0, or res->end says why the mission ends) or NBV_ESTATE. */
int mapper_score(struct mapper *m, struct mapper_step_result *res);

/*
 * The four phases in order. Returns the first error (res->status holds it too, and
 * res->end is EXPLORE_END_MAP_FULL or EXPLORE_END_ERROR), else NBV_OK.
 */
int mapper_step(struct mapper *m, const struct scan *const scans[MAPPER_SCANS],
		const struct pose2 odom[MAPPER_SCANS], struct mapper_step_result *res);

/* A world point in the odometry frame of the last scan (for closed-loop driving). */
struct vec2 mapper_world_to_odom(const struct mapper *m, struct vec2 w);

/*
 * The length of the point chains of a point set seen from `centre`: points sorted by
 * bearing, consecutive ones closer than gap_m joined. Used for a (SPEC 2.9). Uses
 * m's workspace; n <= MAPPER_PARTIAL_CAP. Returns the length (m).
 */
double mapper_chain_length(struct mapper *m, const struct pmap *pts, struct vec2 centre,
			   double gap_m);

#endif
