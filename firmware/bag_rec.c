#include "firmware/bag_rec.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/explore.h"
#include "core/nbv_err.h"
#include "firmware/bag_write.h"
#include "firmware/config.h"

const char *const bagrec_topic_names[BAGREC_N_TOPICS] = {
	"/scan", "/odom", "/tf", "/map", "/nbvmap/candidates", "/nbvmap/path",
};
static const enum rosmsg_type topic_types[BAGREC_N_TOPICS] = {
	ROSMSG_LASERSCAN,     ROSMSG_ODOMETRY,    ROSMSG_TFMESSAGE,
	ROSMSG_OCCUPANCYGRID, ROSMSG_MARKERARRAY, ROSMSG_PATH,
};

/* The largest message: an OccupancyGrid of the whole grid plus its header. */
#define MSG_MAX (GRIDMAP_MAX_CELLS + 4096u)

static struct bagw W;
static uint8_t msg[MSG_MAX];
static int conn[BAGREC_N_TOPICS];
static uint64_t count[BAGREC_N_TOPICS];
static bool open_;
static double range_max_m, t0_s;
static char path_[512], err[768];

static void put_zeros(struct rosser *s, unsigned n)
{
	for (unsigned i = 0; i < n; i++)
		ros_f64(s, 0.0);
}

void bagrec_put_scan(struct rosser *s, uint32_t seq, struct rostime stamp, const struct scan *sc,
		     double rmax_m)
{
	unsigned n = sc->n_beams <= SCAN_MAX_BEAMS ? sc->n_beams : SCAN_MAX_BEAMS;
	ros_header(s, seq, stamp, "laser");
	ros_f32(s, (float)sc->start_rad);
	ros_f32(s, (float)(sc->start_rad + sc->step_rad * (n > 0 ? n - 1 : 0)));
	ros_f32(s, (float)sc->step_rad);
	ros_f32(s, (float)(sc->step_rad / (2.0 * GEOM_PI) / BAGREC_LMS_HZ)); /* time_increment */
	ros_f32(s, (float)(1.0 / BAGREC_LMS_HZ));                            /* scan_time */
	ros_f32(s, (float)BAGREC_RANGE_MIN_M);
	ros_f32(s, (float)rmax_m);
	ros_u32(s, n);
	for (unsigned i = 0; i < n; i++) {
		float v;
		switch (sc->status[i]) {
		case SCAN_BEAM_OK:
		case SCAN_BEAM_OUT_OF_RANGE:
			v = sc->range_m[i] > rmax_m ? INFINITY : (float)sc->range_m[i];
			break;
		case SCAN_BEAM_NO_ECHO: v = INFINITY; break;
		default: v = NAN; break; /* dazzle, overflow, low signal, error, missing */
		}
		ros_f32(s, v);
	}
	ros_u32(s, 0); /* intensities: none */
}

void bagrec_put_odom(struct rosser *s, uint32_t seq, struct rostime stamp, struct pose2 odom)
{
	ros_header(s, seq, stamp, "odom");
	ros_str(s, "base_link");
	ros_pose2(s, odom);
	put_zeros(s, 36); /* pose covariance: unknown */
	put_zeros(s, 6);  /* twist: not estimated at a scan (the robot stands) */
	put_zeros(s, 36);
}

static void put_transform(struct rosser *s, struct rostime stamp, const char *parent,
			  const char *child, struct pose2 p)
{
	ros_header(s, 0, stamp, parent);
	ros_str(s, child);
	ros_pose2(s, p); /* Vector3 translation + Quaternion rotation: the Pose layout */
}

void bagrec_put_tf(struct rosser *s, struct rostime stamp, struct pose2 map_odom,
		   struct pose2 odom_base)
{
	ros_u32(s, 3);
	put_transform(s, stamp, "map", "odom", map_odom);
	put_transform(s, stamp, "odom", "base_link", odom_base);
	put_transform(s, stamp, "base_link", "laser", pose_identity());
}

void bagrec_put_map(struct rosser *s, uint32_t seq, struct rostime stamp, const struct gridmap *g)
{
	ros_header(s, seq, stamp, "map");
	ros_time(s, stamp); /* map_load_time */
	ros_f32(s, (float)g->res_m);
	ros_u32(s, g->w);
	ros_u32(s, g->h);
	ros_pose2(s, pose_make(g->ox_m, g->oy_m, 0.0));
	size_t n = (size_t)g->w * g->h;
	ros_u32(s, (uint32_t)n);
	ros_bytes(s, g->cell, n);
}

static void put_marker(struct rosser *s, struct rostime stamp, const char *ns, int32_t id,
		       int32_t type, int32_t action, struct vec2 q, double size_m,
		       const float rgba[4], const char *text)
{
	ros_header(s, 0, stamp, "map");
	ros_str(s, ns);
	ros_i32(s, id);
	ros_i32(s, type);
	ros_i32(s, action);
	ros_pose2(s, pose_make(q.x, q.y, 0.0));
	ros_f64(s, size_m);
	ros_f64(s, size_m);
	ros_f64(s, size_m);
	for (int k = 0; k < 4; k++)
		ros_f32(s, rgba[k]);
	ros_i32(s, 0); /* lifetime: forever (the next DELETEALL clears it) */
	ros_i32(s, 0);
	ros_u8(s, 0);  /* frame_locked */
	ros_u32(s, 0); /* points */
	ros_u32(s, 0); /* colors */
	ros_str(s, text);
	ros_str(s, ""); /* mesh_resource */
	ros_u8(s, 0);   /* mesh_use_embedded_materials */
}

enum { MARKER_SPHERE = 2, MARKER_TEXT = 9, MARKER_ADD = 0, MARKER_DELETEALL = 3 };

void bagrec_put_cands(struct rosser *s, struct rostime stamp, const struct explore_cand *c,
		      uint32_t n, int selected)
{
	double jmin = INFINITY, jmax = -INFINITY;
	for (uint32_t i = 0; i < n; i++)
		if (c[i].reachable && isfinite(c[i].j)) {
			jmin = fmin(jmin, c[i].j);
			jmax = fmax(jmax, c[i].j);
		}
	static const float none[4] = {0, 0, 0, 0}, grey[4] = {0.6f, 0.6f, 0.6f, 0.6f},
			   red[4] = {1.0f, 0.0f, 0.0f, 1.0f}, white[4] = {1, 1, 1, 1};
	ros_u32(s, 1u + 2u * n);
	put_marker(s, stamp, "", 0, MARKER_SPHERE, MARKER_DELETEALL, (struct vec2){0, 0}, 1.0, none,
		   "");
	for (uint32_t i = 0; i < n; i++) {
		bool chosen = (int)i == selected;
		float col[4] = {grey[0], grey[1], grey[2], grey[3]};
		if (chosen) {
			memcpy(col, red, sizeof col);
		} else if (c[i].reachable && isfinite(c[i].j)) {
			/* lower J is better: blue (best) .. yellow (worst) */
			float t = jmax > jmin ? (float)((c[i].j - jmin) / (jmax - jmin)) : 0.0f;
			col[0] = t;
			col[1] = 0.8f * t;
			col[2] = 1.0f - t;
			col[3] = 1.0f;
		}
		put_marker(s, stamp, chosen ? "chosen" : "candidates", (int32_t)i, MARKER_SPHERE,
			   MARKER_ADD, c[i].q, chosen ? 0.5 : 0.3, col, "");
		char text[48];
		snprintf(text, sizeof text, "J %.1f", c[i].j);
		put_marker(s, stamp, "j", (int32_t)i, MARKER_TEXT, MARKER_ADD,
			   (struct vec2){c[i].q.x, c[i].q.y + 0.35}, 0.25, white, text);
	}
}

void bagrec_put_path(struct rosser *s, uint32_t seq, struct rostime stamp, struct pose2 from,
		     const struct mapper_motion *m)
{
	unsigned n = m->n_legs <= REACH_MAX_LEGS ? m->n_legs : REACH_MAX_LEGS;
	ros_header(s, seq, stamp, "map");
	ros_u32(s, n + 1u);
	ros_header(s, 0, stamp, "map");
	ros_pose2(s, from);
	struct vec2 at = {from.x, from.y};
	for (unsigned i = 0; i < n; i++) {
		struct vec2 to = m->legs[i].to;
		ros_header(s, 0, stamp, "map");
		ros_pose2(s, pose_make(to.x, to.y, atan2(to.y - at.y, to.x - at.x)));
		at = to;
	}
}

static int werr(const char *what, int rc)
{
	snprintf(err, sizeof err, "%.400s: %s: %s%s%s", path_, what, nbv_strerror(rc),
		 W.sys_errno ? ": " : "", W.sys_errno ? strerror(W.sys_errno) : "");
	return rc;
}

int bagrec_open(const char *path, const struct scanner_info *si)
{
	snprintf(path_, sizeof path_, "%s", path);
	memset(count, 0, sizeof count);
	range_max_m = si && si->r_max_m > 0.0 ? si->r_max_m : 8.183;
	t0_s = floor((double)time(NULL));
	int rc = bagw_open(&W, path);
	if (rc != NBV_OK)
		return werr("cannot create", rc);
	for (int t = 0; t < BAGREC_N_TOPICS; t++) {
		conn[t] = bagw_connection(&W, bagrec_topic_names[t], topic_types[t]);
		if (conn[t] < 0)
			return werr("connection", conn[t]);
	}
	open_ = true;
	return NBV_OK;
}

static int emit(enum bagrec_topic t, struct rostime stamp, const struct rosser *s)
{
	if (s->full)
		return NBV_EFULL;
	int rc = bagw_write(&W, conn[t], stamp, s->p, s->len);
	if (rc == NBV_OK)
		count[t]++;
	return rc;
}

int bagrec_step(const struct mapper *mp, const struct mapper_step_result *r,
		const struct scan *const scans[MAPPER_SCANS], const struct pose2 odom[MAPPER_SCANS])
{
	if (!open_)
		return NBV_ESTATE;
	int rc = NBV_OK;
	struct rostime last = {0, 0};
	for (unsigned i = 0; i < MAPPER_SCANS && rc == NBV_OK; i++) {
		struct rostime st = rostime_of(t0_s + scans[i]->t_s);
		last = st;
		uint32_t seq = (uint32_t)count[BAGREC_SCAN];
		struct rosser s = {msg, sizeof msg, 0, false};
		bagrec_put_scan(&s, seq, st, scans[i], range_max_m);
		rc = emit(BAGREC_SCAN, st, &s);
		s = (struct rosser){msg, sizeof msg, 0, false};
		bagrec_put_odom(&s, seq, st, odom[i]);
		if (rc == NBV_OK)
			rc = emit(BAGREC_ODOM, st, &s);
		/* world pose of scan i (after the mapper's alignment) times the inverse
		 * odometry: the map -> odom correction at that scan */
		struct pose2 world = pose_compose(mp->obs_pose, mp->rel[i]);
		struct pose2 map_odom = pose_compose(world, pose_inverse(odom[i]));
		s = (struct rosser){msg, sizeof msg, 0, false};
		bagrec_put_tf(&s, st, map_odom, odom[i]);
		if (rc == NBV_OK)
			rc = emit(BAGREC_TF, st, &s);
	}
	const struct gridmap *g = rc == NBV_OK ? gridmap_of_mapper(mp) : NULL;
	if (rc == NBV_OK && g) {
		struct rosser s = {msg, sizeof msg, 0, false};
		bagrec_put_map(&s, (uint32_t)count[BAGREC_MAP], last, g);
		rc = emit(BAGREC_MAP, last, &s);
	}
	if (rc == NBV_OK) {
		struct rosser s = {msg, sizeof msg, 0, false};
		bagrec_put_cands(&s, last, r->cands ? r->cands : mp->cands,
				 r->cands ? r->n_cands : 0, r->selected);
		rc = emit(BAGREC_CANDS, last, &s);
	}
	if (rc == NBV_OK && r->selected >= 0 && r->motion.n_legs > 0) {
		struct rosser s = {msg, sizeof msg, 0, false};
		bagrec_put_path(&s, (uint32_t)count[BAGREC_PATH], last, r->pose, &r->motion);
		rc = emit(BAGREC_PATH, last, &s);
	}
	if (rc == NBV_OK)
		rc = bagw_flush(&W);
	return rc == NBV_OK ? NBV_OK : werr("writing", rc);
}

static int step_err; /* first failure of a mission step */

/*
 * --resume records into a new bag; the one recorded before the stop is kept beside it as
 * STEM.N.bag (the first free N; killed, it is unindexed: `rosbag reindex` repairs it),
 * never replaced. Fails (the mission does not start) when it cannot be kept.
 */
static int keep_previous(const char *bag)
{
	static char kept[sizeof path_ + 16];
	size_t n = strlen(bag);
	int stem = n > 4 && strcmp(bag + n - 4, ".bag") == 0 ? (int)(n - 4) : (int)n;
	for (unsigned k = 1; k < 1000; k++) {
		snprintf(kept, sizeof kept, "%.*s.%u.bag", stem, bag, k);
		if (access(kept, F_OK) == 0)
			continue;
		if (rename(bag, kept) != 0) {
			snprintf(err, sizeof err, "%.400s: cannot keep the bag recorded so far: %s",
				 bag, strerror(errno));
			return NBV_EIO;
		}
		fprintf(stderr,
			"nbvmap explore: --resume: the bag recorded so far is kept as %s; "
			"recording goes on in %s\n",
			kept, bag);
		return NBV_OK;
	}
	snprintf(err, sizeof err, "%.400s: cannot keep the bag recorded so far: 999 kept already",
		 bag);
	return NBV_EIO;
}

int bagrec_mission_open(const struct nbv_config *cfg, const struct scanner *sc)
{
	step_err = NBV_OK;
	if (!cfg->bag[0])
		return NBV_OK;
	if (cfg->resume && access(cfg->bag, F_OK) == 0) {
		int rc = keep_previous(cfg->bag);
		if (rc != NBV_OK)
			return rc;
	}
	struct scanner_info si;
	return bagrec_open(cfg->bag, scanner_info(sc, &si) == NBV_OK ? &si : NULL);
}

void bagrec_mission_step(const struct mapper *mp, const struct mapper_step_result *r,
			 const struct scan *const scans[MAPPER_SCANS],
			 const struct pose2 odom[MAPPER_SCANS])
{
	if (!open_ || step_err != NBV_OK)
		return;
	step_err = bagrec_step(mp, r, scans, odom);
	if (step_err != NBV_OK)
		fprintf(stderr, "nbvmap explore: warning: %s; bag recording stopped\n", err);
}

uint64_t bagrec_count(enum bagrec_topic t)
{
	return (unsigned)t < BAGREC_N_TOPICS ? count[t] : 0;
}

int bagrec_close(void)
{
	if (!open_)
		return NBV_OK;
	open_ = false;
	int rc = bagw_close(&W);
	if (rc != NBV_OK)
		return werr("closing", rc);
	return step_err; /* err still says why */
}

const char *bagrec_error(void)
{
	return err;
}
