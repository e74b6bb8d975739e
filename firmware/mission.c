/* The mission loop (see mission.h). */
#include "firmware/mission.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "core/explore.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/reach.h"
#include "firmware/atomic.h"
#include "firmware/bag_rec.h"
#include "firmware/checkpoint.h"
#include "firmware/cmd.h"
#include "firmware/gridmap.h"
#include "firmware/jsonw.h"
#include "firmware/motion.h"
#include "firmware/outputs.h"
#include "firmware/report.h"
#include "firmware/track.h"

static volatile sig_atomic_t stop_flag;

const double mission_cov_marks[MISSION_COV_MARKS] = {0.90, 0.95};

volatile sig_atomic_t *mission_stop_flag(void)
{
	return &stop_flag;
}

static void on_signal(int sig)
{
	(void)sig;
	stop_flag = 1;
}

void mission_install_signals(void)
{
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = on_signal;
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
}

/* Wall-clock phase timings of one step (ms). */
struct step_times {
	double scans_ms, partial_ms, localize_ms, fuse_ms, score_ms, move_ms, output_ms;
};

/* Everything the loop shares; one static instance (mission.h: one mission a process). */
struct mission {
	const struct nbv_config *cfg;
	struct nbv_devices *dev;
	struct mission_summary *sum;
	struct motion_limits lim;
	char path_txt[ATOMIC_PATH_MAX], path_svg[ATOMIC_PATH_MAX];
	char path_jsonl[ATOMIC_PATH_MAX], path_summary[ATOMIC_PATH_MAX];
	struct pose2 odom[MAPPER_SCANS];
	struct pose2 truth_at_scan; /* true pose at the last scan of the step */
	bool have_truth;
	double t_first_s, t_last_s; /* base clock */
	bool have_t;
	double wall0_s;
	struct mapper_step_result res; /* the last step's */
	bool have_res;
	bool mapper_ready; /* mapper_init succeeded: mp holds this run's maps */
	size_t n_est, n_true, n_obs, n_walls;
	uint32_t blocked_run; /* consecutive blocked moves (blocked = continue) */
};

static struct mission M;
static struct mapper mp;
static struct scan scans[MAPPER_SCANS];
static struct atomic_file af;
static struct linelog runlog;
static char rec[MISSION_RECORD_MAX];
static struct vec2 est_path[MISSION_PATH_CAP], true_path[MISSION_PATH_CAP];
static struct vec2 obs_pos[MISSION_PATH_CAP];
static struct vec2 wall_a[MISSION_WALLS_CAP], wall_b[MISSION_WALLS_CAP];
static struct out_cand ocand[EXPLORE_MAX_CANDS];
static size_t n_ocand;
static uint32_t ocand_step; /* the step (from 1) whose candidates ocand holds, 0: none */
static struct out_scene scene;
/* The driven path (firmware/track.h) and where blocked moves stopped (map.svg, report). */
static struct track trk;
static struct vec2 blocked_pos[MISSION_BLOCKED_MARKS];
static size_t n_blocked;
/* Checkpoints (firmware/checkpoint.h): the state view, its path, the coverage bits. */
static struct ckpt_state ck;
static char path_ckpt[ATOMIC_PATH_MAX];
static uint8_t ck_seen[CKPT_SEEN_BYTES];
static bool ck_warned, ck_resumed_ended;
static struct pose2 ck_odom; /* the latest odometry pose (note_odom) */

/*
 * Driving with eyes open (issue 13): the watch over one move (motion_follow_watch). The
 * scanner streams while the robot drives; every scan is checked against the path ahead
 * (the protective field) and a few times a second localized against the global map,
 * which corrects the odometry-to-world transform and so the remaining leg points.
 */
struct eyes {
	struct pose2 o2w;                   /* odometry -> world */
	struct vec2 goal_w[REACH_MAX_LEGS]; /* the legs' points, world frame */
	size_t n;
	double next_loc_s;      /* base clock of the next localization */
	double field_m;         /* robot_radius + margin */
	size_t leg;             /* the leg being driven ... */
	bool driving;           /* ... and whether it is driving (not turning) */
	struct pose2 leg_start; /* odometry pose where the current straight leg began */
	double leg_heading;     /* its odometry heading */
	double leg_travel_m;    /* distance driven along it so far */
	bool stop;              /* a protective stop was asked */
	struct vec2 obstacle;   /* the point that asked for it (world) */
	double obstacle_path_m; /* how far along the path ahead it was */
};
static struct eyes E;
/* Odometry as the mapper gets it: C * raw odometry, where C carries the corrections the
 * localization while driving found (identity until the first one), so the mapper's guess
 * for the next step starts from the corrected pose. */
static struct pose2 odo_corr;
static struct scan mv_scan;
static struct vec2 mv_pts[SCAN_MAX_BEAMS];

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void push(struct vec2 *arr, size_t *n, struct vec2 p)
{
	if (*n < MISSION_PATH_CAP)
		arr[(*n)++] = p;
}

/* mkdir -p: every component of dir (bounded by its length). */
static int make_dirs(const char *dir)
{
	char buf[ATOMIC_PATH_MAX];
	size_t n = strlen(dir);
	if (n == 0 || n >= sizeof buf)
		return NBV_EINVAL;
	memcpy(buf, dir, n + 1);
	for (size_t i = 1; i <= n; i++) {
		if (buf[i] != '/' && buf[i] != '\0')
			continue;
		char saved = buf[i];
		buf[i] = '\0';
		if (mkdir(buf, 0755) != 0 && errno != EEXIST)
			return NBV_EIO;
		buf[i] = saved;
	}
	struct stat st;
	return stat(dir, &st) == 0 && S_ISDIR(st.st_mode) ? NBV_OK : NBV_EIO;
}

/* Bounded copy that always terminates (messages may be cut, never overrun). */
static void copy_text(char *dst, size_t cap, const char *src)
{
	size_t n = strlen(src);
	if (n >= cap)
		n = cap - 1;
	memcpy(dst, src, n);
	dst[n] = '\0';
}

static void set_end(const char *end, int status, int exit_code, const char *msg)
{
	struct mission_summary *s = M.sum;
	copy_text(s->end, sizeof s->end, end);
	s->status = status;
	s->exit_code = exit_code;
	copy_text(s->message, sizeof s->message, msg);
}

static void note_odom(const struct motion_stats *st)
{
	if (st->cycles == 0)
		return;
	if (!M.have_t) {
		M.t_first_s = st->t_start_s;
		M.have_t = true;
	}
	M.t_last_s = st->t_end_s;
	ck_odom = st->last.pose; /* the latest odometry, for the checkpoint */
	M.sum->distance_m += st->path_m;
	M.sum->turned_rad += st->turned_rad;
}

static void note_truth(void)
{
	struct pose2 t;
	if (dev_truth_pose(M.dev, &t)) {
		M.truth_at_scan = t;
		M.have_truth = true;
		push(true_path, &M.n_true, (struct vec2){t.x, t.y});
	}
}

/* A device error as the summary reports it. */
static void device_failure(const char *what, int rc, const char *detail)
{
	char msg[256];
	snprintf(msg, sizeof msg, "%s: %s%s%s", what, nbv_strerror(rc),
		 detail && detail[0] ? ": " : "", detail ? detail : "");
	if (rc == NBV_ESAFETY)
		set_end(stop_flag ? "interrupted" : "safety_stop", rc,
			stop_flag ? NBV_EXIT_STOPPED : NBV_EXIT_SAFETY, msg);
	else
		set_end("device_failure", rc, NBV_EXIT_DEVICE, msg);
}

/* Why a move failed, in words: the motion's reason, or the base's own message. */
static const char *motion_detail(const struct motion_stats *st, const struct base *b)
{
	if (st->why == MOTION_BASE_ERROR)
		return base_last_error(b);
	if (st->why == MOTION_STALLED)
		return "stalled: commanded to move but not moving (blocked?)";
	if (st->why == MOTION_TIMEOUT)
		return "the move did not finish within move_timeout_s";
	return motion_why_name(st->why);
}

/* Restrict a scan to the mission's range cap (a driver reports its device range). */
static void cap_scan(struct scan *s, double r_max_m)
{
	if (s->r_max_m > r_max_m || s->r_max_m <= 0)
		s->r_max_m = r_max_m;
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS; i++)
		if (s->status[i] == SCAN_BEAM_OK && s->range_m[i] > s->r_max_m)
			s->status[i] = SCAN_BEAM_OUT_OF_RANGE;
}

/* Four scans 90 degrees apart, rotating in place (counter-clockwise) between them. */
static int take_scans(void)
{
	const struct base *b = &M.dev->base;
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		struct motion_stats st;
		int rc = i == 0 ? motion_halt(b, &M.lim, &st)
				: motion_rotate_by(b, &M.lim, GEOM_PI / 2.0, &st);
		note_odom(&st);
		if (rc != NBV_OK) {
			device_failure(i == 0 ? "stopping before the scans"
					      : "turning between scans",
				       rc, motion_detail(&st, b));
			return rc;
		}
		M.odom[i] = pose_compose(odo_corr, st.last.pose);
		for (long d = 0; d <= M.cfg->scan_discard; d++) {
			rc = scanner_read(&M.dev->scanner, &scans[i],
					  (uint32_t)M.cfg->scan_timeout_ms);
			if (rc != NBV_OK) {
				if (base_quick_stop(b) != NBV_OK)
					(void)base_set_velocity(b, 0, 0);
				device_failure("reading a scan", rc,
					       scanner_last_error(&M.dev->scanner));
				return rc;
			}
		}
		cap_scan(&scans[i], M.cfg->r_max_m);
	}
	note_truth();
	return NBV_OK;
}

static void pose_json(struct jsonw *w, const char *key, struct pose2 p)
{
	jw_obj(w, key);
	jw_fixed(w, "x", p.x, 4);
	jw_fixed(w, "y", p.y, 4);
	jw_fixed(w, "theta", p.theta, 5);
	jw_end(w);
}

static void match_json(struct jsonw *w, const char *key, const struct mapper_match *m)
{
	jw_obj(w, key);
	jw_bool(w, "ran", m->ran);
	jw_bool(w, "ok", m->ok);
	jw_bool(w, "rejected", m->rejected);
	jw_num(w, "chi2", m->chi2);
	jw_bool(w, "corr", m->corr);
	if (m->corr_checked) {
		jw_num(w, "corr_ratio", m->corr_ratio);
		jw_arr(w, "corr_cov");
		for (int i = 0; i < 3; i++)
			jw_num(w, NULL, m->corr_cov[i]);
		jw_end(w);
	}
	jw_bool(w, "inconsistent", m->inconsistent);
	jw_int(w, "iterations", m->iterations);
	jw_int(w, "pairs", m->pairs);
	jw_num(w, "residual_m", m->residual_m);
	jw_int(w, "icp_status", m->status);
	pose_json(w, "guess", m->guess);
	pose_json(w, "result", m->result);
	jw_arr(w, "cov");
	jw_num(w, NULL, m->cov_xx);
	jw_num(w, NULL, m->cov_yy);
	jw_num(w, NULL, m->cov_tt);
	jw_end(w);
	jw_end(w);
}

static void cand_json(struct jsonw *w, const struct explore_cand *c, int i, bool chosen)
{
	jw_obj(w, NULL);
	jw_int(w, "i", i);
	jw_fixed(w, "x", c->q.x, 3);
	jw_fixed(w, "y", c->q.y, 3);
	jw_bool(w, "reachable", c->reachable);
	jw_bool(w, "eligible", c->eligible);
	jw_bool(w, "chosen", chosen);
	jw_str(w, "verdict", reach_verdict_name(c->verdict));
	jw_int(w, "legs", c->n_legs);
	jw_num(w, "C_m", c->c_m);
	jw_num(w, "d_m", c->d_m);
	jw_int(w, "A", c->n_a);
	jw_num(w, "N", c->n_new);
	jw_num(w, "sigma_unc_m", c->sigma_unc_m);
	jw_num(w, "s_m", c->s_m);
	jw_num(w, "h_nats", c->h_nats);
	jw_num(w, "gain_new_nats", c->gain_new_nats);
	jw_num(w, "gain_seen_nats", c->gain_seen_nats);
	jw_num(w, "EdH_nats", c->gain_nats);
	jw_num(w, "a_m", c->a_m);
	jw_num(w, "J", c->j);
	if (c->viewed) {
		jw_num(w, "unknown_m2", c->unknown_m2);
		jw_int(w, "rays_unknown", c->rays_unknown);
		jw_int(w, "rays_frontier", c->rays_frontier);
	}
	jw_num(w, "score", c->score);
	jw_end(w);
}

static int append_record(struct jsonw *w)
{
	if (!M.cfg->outputs)
		return NBV_OK;
	long n = jw_finish(w);
	if (n < 0 || (size_t)n + 2 > sizeof rec)
		return n < 0 ? (int)n : NBV_EFULL;
	rec[n] = '\n';
	return linelog_append(&runlog, rec, (size_t)n + 1);
}

/* The step's record: poses, alignments, every candidate, the plan, the move, timings. */
static int record_step(const struct mapper_step_result *r, const struct step_times *tm, int move_rc,
		       const struct motion_stats *mv, bool moved, const char *on_block)
{
	if (!M.cfg->outputs)
		return NBV_OK;
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "step");
	jw_int(&w, "step", r->step + 1); /* from 1, as stderr and the pictures */
	jw_num(&w, "t_s", M.t_last_s - M.t_first_s);
	jw_num(&w, "wall_s", now_s() - M.wall0_s);
	jw_int(&w, "status", r->status);
	pose_json(&w, "odom", M.odom[MAPPER_SCANS - 1]);
	pose_json(&w, "pose", r->pose);
	if (M.have_truth) {
		pose_json(&w, "true_pose", M.truth_at_scan);
		jw_num(&w, "pose_err_m",
		       hypot(r->pose.x - M.truth_at_scan.x, r->pose.y - M.truth_at_scan.y));
		jw_num(&w, "pose_err_rad",
		       fabs(geom_angle_diff(r->pose.theta, M.truth_at_scan.theta)));
	} else {
		jw_null(&w, "true_pose");
	}
	jw_arr(&w, "partial");
	for (unsigned i = 0; i < MAPPER_SCANS - 1; i++)
		match_json(&w, NULL, &r->partial[i]);
	jw_end(&w);
	jw_int(&w, "partial_points", r->partial_points);
	jw_num(&w, "a_m", r->a_m);
	match_json(&w, "global", &r->global);
	jw_bool(&w, "fuse_skipped", r->fuse_skipped);
	jw_int(&w, "fused", r->fused);
	jw_int(&w, "added", r->added);
	jw_int(&w, "merged", r->merged);
	jw_int(&w, "dropped", r->dropped);
	jw_int(&w, "raster_dropped", mp.ras.n_dropped);
	jw_int(&w, "map_points", r->map_points);
	jw_num(&w, "free_area_m2", r->free_area_m2);
	/* the observation graph (core/obsgraph.h) */
	jw_obj(&w, "loop");
	jw_bool(&w, "node", r->loop.added);
	jw_bool(&w, "seq", r->loop.seq_ok);
	jw_int(&w, "anchor", r->loop.anchor + 1u);
	jw_bool(&w, "loc_closed", r->loop.loc_closed);
	jw_bool(&w, "tried", r->loop.loop_tried);
	jw_bool(&w, "ambiguous", r->loop.loop_ambiguous);
	jw_bool(&w, "closed", r->loop.loop_added);
	jw_int(&w, "why", r->loop.loop_why);
	jw_num(&w, "score", r->loop.loop_score);
	if (r->loop.loop_added) {
		jw_int(&w, "to", r->loop.loop_to + 1u);
		pose_json(&w, "z", r->loop.loop_z);
	}
	jw_bool(&w, "rebuilt", r->loop.rebuilt);
	jw_num(&w, "max_move_m", r->loop.max_move_m);
	jw_int(&w, "downweighted", r->loop.downweighted);
	jw_end(&w);
	if (M.dev->simulated) {
		struct dev_truth_metrics t;
		if (dev_truth_metrics(M.dev, NULL, &t) == NBV_OK)
			jw_num(&w, "coverage", t.coverage);
	}
	jw_int(&w, "n_cands", r->n_cands);
	jw_int(&w, "n_reachable", r->n_reachable);
	jw_int(&w, "n_eligible", r->n_eligible);
	jw_arr(&w, "candidates");
	for (uint32_t i = 0; i < r->n_cands && r->cands; i++)
		cand_json(&w, &r->cands[i], (int)i, (int)i == r->selected);
	jw_end(&w);
	if (r->selected >= 0)
		jw_int(&w, "selected", r->selected);
	else
		jw_null(&w, "selected");
	jw_str(&w, "end", explore_end_name(r->end));
	jw_obj(&w, "plan");
	jw_num(&w, "length_m", r->motion.length_m);
	jw_arr(&w, "legs");
	for (unsigned i = 0; i < r->motion.n_legs && i < REACH_MAX_LEGS; i++) {
		const struct mapper_leg *l = &r->motion.legs[i];
		jw_obj(&w, NULL);
		jw_fixed(&w, "turn_rad", l->turn_rad, 5);
		jw_fixed(&w, "dist_m", l->dist_m, 4);
		jw_fixed(&w, "x", l->to.x, 4);
		jw_fixed(&w, "y", l->to.y, 4);
		jw_end(&w);
	}
	jw_end(&w);
	jw_end(&w);
	if (moved) {
		jw_obj(&w, "move");
		jw_str(&w, "status", nbv_strerror(move_rc));
		jw_str(&w, "why", motion_why_name(mv->why));
		if (on_block)
			jw_str(&w, "blocked", on_block);
		jw_num(&w, "path_m", mv->path_m);
		jw_num(&w, "turned_rad", mv->turned_rad);
		jw_num(&w, "duration_s", mv->t_end_s - mv->t_start_s);
		jw_int(&w, "cycles", mv->cycles);
		pose_json(&w, "odom_end", mv->last.pose);
		struct pose2 t;
		if (dev_truth_pose(M.dev, &t))
			pose_json(&w, "true_end", t);
		jw_end(&w);
	} else {
		jw_null(&w, "move");
	}
	jw_obj(&w, "times_ms");
	jw_fixed(&w, "scans", tm->scans_ms, 3);
	jw_fixed(&w, "partial", tm->partial_ms, 3);
	jw_fixed(&w, "localize", tm->localize_ms, 3);
	jw_fixed(&w, "fuse", tm->fuse_ms, 3);
	jw_fixed(&w, "score", tm->score_ms, 3);
	jw_fixed(&w, "move", tm->move_ms, 3);
	jw_end(&w);
	jw_end(&w);
	return append_record(&w);
}

static int record_start(void)
{
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "start");
	jw_str(&w, "devices", M.dev->desc);
	jw_bool(&w, "simulated", M.dev->simulated);
	struct scanner_info si;
	if (scanner_info(&M.dev->scanner, &si) == NBV_OK) {
		jw_obj(&w, "scanner");
		jw_str(&w, "model", si.model);
		jw_int(&w, "fov_deg", si.fov_deg);
		jw_num(&w, "res_deg", si.res_deg);
		jw_int(&w, "n_beams", si.n_beams);
		jw_num(&w, "unit_m", si.unit_m);
		jw_num(&w, "r_max_m", si.r_max_m);
		jw_end(&w);
	}
	jw_obj(&w, "config");
	for (size_t i = 0; i < cfg_table_len; i++) {
		char val[CFG_STR_MAX];
		cfg_format_value(M.cfg, &cfg_table[i], val, sizeof val);
		jw_str(&w, cfg_table[i].name, val);
	}
	jw_end(&w);
	jw_end(&w);
	return append_record(&w);
}

/* The candidates of the last step that scored any: a step that ends the mission
 * (cannot_turn, step_limit) has none, and the picture shows the last ones. */
static void keep_candidates(const struct mapper_step_result *r)
{
	if (!r->cands || r->n_cands == 0)
		return;
	size_t nc = 0;
	for (uint32_t i = 0; i < r->n_cands && i < EXPLORE_MAX_CANDS; i++) {
		const struct explore_cand *c = &r->cands[i];
		ocand[nc++] = (struct out_cand){
			c->q,         c->reachable, (int)i == r->selected,
			c->n_a,       c->n_new,     c->c_m,
			c->gain_nats, c->j,         reach_verdict_name(c->verdict)};
	}
	n_ocand = nc;
	ocand_step = r->step + 1;
}

static void build_scene(void)
{
	const struct mapper_step_result *r = M.have_res ? &M.res : NULL;
	memset(&scene, 0, sizeof scene);
	scene.map = &mp.global;
	scene.wall_a = wall_a;
	scene.wall_b = wall_b;
	scene.n_walls = M.n_walls;
	scene.path = est_path;
	scene.n_path = M.n_est;
	scene.true_path = true_path;
	scene.n_true_path = M.n_true;
	scene.obs = obs_pos;
	scene.n_obs = M.n_obs;
	scene.blocked = blocked_pos;
	scene.n_blocked = n_blocked;
	scene.robot = mp.pose;
	scene.robot_radius_m = M.cfg->robot_radius_m;
	scene.cands = ocand;
	scene.n_cands = n_ocand;
	scene.cand_step = ocand_step;
	const struct nbv_config *c = M.cfg;
	const struct mission_summary *s = M.sum;
	size_t k = 0;
	snprintf(scene.legend[k++], OUT_LEGEND_CHARS,
		 "nbvmap: %.60s; strategy %s, %s candidates, %s",
		 M.dev->simulated ? M.cfg->world : M.dev->desc, /* as given: no host paths */
		 explore_strategy_name((enum explore_strategy)c->strategy),
		 explore_generator_name((enum explore_generator)c->generator),
		 mapper_motion_name((enum mapper_motion_model)c->motion));
	snprintf(scene.legend[k++], OUT_LEGEND_CHARS,
		 "%u positions, %u map points, %.1f m travelled, known free %.1f m2", s->steps,
		 (unsigned)mp.global.n, s->distance_m, r ? r->free_area_m2 : 0.0);
	if (M.dev->simulated) {
		struct dev_truth_metrics t;
		if (dev_truth_metrics(M.dev, &mp.global, &t) == NBV_OK)
			snprintf(scene.legend[k++], OUT_LEGEND_CHARS,
				 "coverage %.1f %%, map error mean %.1f mm rms %.1f mm, "
				 "completeness "
				 "%.1f %%",
				 100.0 * t.coverage, 1000.0 * t.map_err_mean_m,
				 1000.0 * t.map_err_rms_m, 100.0 * t.completeness);
	}
	if (r && r->selected >= 0 && r->cands) {
		const struct explore_cand *sc = &r->cands[r->selected];
		snprintf(scene.legend[k++], OUT_LEGEND_CHARS,
			 "step %u: %u/%u reachable, chose #%d: J %.1f, E[dH] %.0f nats, C %.2f m",
			 r->step + 1, r->n_reachable, r->n_cands, r->selected, sc->j, sc->gain_nats,
			 sc->c_m);
	} else if (r) {
		snprintf(scene.legend[k++], OUT_LEGEND_CHARS, "step %u: %u/%u reachable; ended: %s",
			 r->step + 1, r->n_reachable, r->n_cands,
			 s->end[0] ? s->end : explore_end_name(r->end));
	}
	scene.n_legend = k;
}

static int write_snapshot(uint32_t step)
{
	if (!M.cfg->outputs)
		return NBV_OK;
	int rc = out_map_txt(&af, M.path_txt, &mp.global, M.cfg, step);
	if (rc != NBV_OK)
		return rc;
	build_scene();
	rc = out_svg(&af, M.path_svg, &scene);
	return rc != NBV_OK ? rc : gridmap_save_mapper(&af, M.cfg->out, &mp);
}

static void progress(const struct mapper_step_result *r)
{
	if (M.cfg->quiet)
		return;
	char cov[32] = "";
	struct dev_truth_metrics t;
	if (M.dev->simulated && dev_truth_metrics(M.dev, NULL, &t) == NBV_OK)
		snprintf(cov, sizeof cov, ", cov %.1f%%", 100.0 * t.coverage);
	char go[96];
	if (r->selected >= 0 && r->cands && M.cfg->strategy == EXPLORE_STRAT_J)
		snprintf(go, sizeof go, "-> #%d J %.1f (C %.2f m)", r->selected,
			 r->cands[r->selected].j, r->cands[r->selected].c_m);
	else if (r->selected >= 0 && r->cands)
		snprintf(go, sizeof go, "-> #%d score %.1f, J %.1f (C %.2f m)", r->selected,
			 r->cands[r->selected].score, r->cands[r->selected].j,
			 r->cands[r->selected].c_m);
	else
		snprintf(go, sizeof go, "end: %s", explore_end_name(r->end));
	fprintf(stderr, "step %u/%ld: %u pts, free %.1f m2%s, %u/%u reachable, %s, %.2f s\n",
		r->step + 1, M.cfg->step_limit, r->map_points, r->free_area_m2, cov, r->n_reachable,
		r->n_cands, go, now_s() - M.wall0_s);
}

static int output_paths(const char *dir)
{
	struct {
		char *dst;
		const char *name;
	} files[] = {{M.path_txt, "map.txt"},
		     {M.path_svg, "map.svg"},
		     {M.path_jsonl, "run.jsonl"},
		     {M.path_summary, "summary.json"},
		     {path_ckpt, CKPT_NAME}};
	for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
		int n = snprintf(files[i].dst, ATOMIC_PATH_MAX, "%s/%s", dir, files[i].name);
		if (n < 0 || (size_t)n >= ATOMIC_PATH_MAX)
			return NBV_EINVAL;
	}
	return NBV_OK;
}

/*
 * After every step: the checkpoint (firmware/checkpoint.h). ended says the mapper ended the mission
 * at this step. A failure is reported once on stderr and the mission goes on (the checkpoint
 * protects the mission; it must not end it).
 */
static void save_checkpoint(const struct mapper_step_result *r, bool ended)
{
	if (!M.cfg->outputs)
		return;
	ck.mp = &mp;
	ck.est = est_path;
	ck.tru = true_path;
	ck.obs = obs_pos;
	ck.path_cap = MISSION_PATH_CAP;
	ck.n_est = (uint32_t)M.n_est;
	ck.n_true = (uint32_t)M.n_true;
	ck.n_obs = (uint32_t)M.n_obs;
	ck.steps = M.sum->steps;
	ck.distance_m = M.sum->distance_m;
	ck.turned_rad = M.sum->turned_rad;
	ck.t_first_s = M.t_first_s;
	ck.t_last_s = M.t_last_s;
	ck.have_t = M.have_t;
	ck.have_truth = M.have_truth;
	ck.truth_at_scan = M.truth_at_scan;
	/* simulated: exactly the odometry the saved simulator state will report */
	ck.odom_now = pose_compose(odo_corr, M.dev->sim ? sim_odom_pose(M.dev->sim) : ck_odom);
	ck.blocked_run = M.blocked_run;
	ck.blocked_moves = M.sum->blocked_moves;
	ck.log_size = runlog.size;
	ck.log_lines = runlog.lines;
	ck.ended = ended;
	ck.status = r->status;
	ck.exit_code = NBV_EXIT_OK;
	copy_text(ck.end, sizeof ck.end, ended ? explore_end_name(r->end) : "");
	snprintf(ck.message, sizeof ck.message, "mission complete: %s", ck.end);
	int rc = ckpt_save(path_ckpt, &af, &ck, M.dev->sim, NULL);
	if (rc != NBV_OK && !ck_warned) {
		ck_warned = true;
		fprintf(stderr, "nbvmap explore: warning: cannot write %s: %s (%s)\n", path_ckpt,
			nbv_strerror(rc), af.sys_errno ? strerror(af.sys_errno) : "");
	}
}

/*
 * --resume: the mapper (just initialised), the bookkeeping, the simulator and run.jsonl
 * from the checkpoint. odom is the odometry pose now. NBV_OK or an error with the
 * summary set.
 */
static int resume_mission(struct pose2 odom)
{
	static char msg[ATOMIC_PATH_MAX + 512];
	ck.mp = &mp;
	ck.est = est_path;
	ck.tru = true_path;
	ck.obs = obs_pos;
	ck.path_cap = MISSION_PATH_CAP;
	ck.seen = ck_seen;
	int rc = ckpt_load(path_ckpt, &ck, msg, sizeof msg);
	if (rc == NBV_OK && M.dev->sim && (rc = ckpt_apply_sim(&ck, M.dev->sim)) != NBV_OK)
		snprintf(msg, sizeof msg, "%.4000s: not a checkpoint of this simulated world",
			 path_ckpt);
	if (rc == NBV_OK &&
	    (rc = ckpt_reopen_log(&runlog, M.path_jsonl, ck.log_size, ck.log_lines)) != NBV_OK)
		snprintf(msg, sizeof msg, "%.4000s: cannot continue: %s", M.path_jsonl,
			 runlog.sys_errno ? strerror(runlog.sys_errno)
					  : "shorter than the checkpoint says");
	if (rc != NBV_OK) {
		set_end("error", rc, NBV_EXIT_USAGE, msg);
		return rc;
	}
	ckpt_rebase_odom(&ck, M.dev->sim ? sim_odom_pose(M.dev->sim) : odom);
	M.sum->steps = ck.steps;
	M.sum->distance_m = ck.distance_m;
	M.sum->turned_rad = ck.turned_rad;
	M.sum->map_points = mp.global.n;
	M.sum->free_area_m2 = (double)mp.ras.n_free * mp.ras.cell_m * mp.ras.cell_m;
	M.t_first_s = ck.t_first_s;
	M.t_last_s = ck.t_last_s;
	M.have_t = ck.have_t;
	M.have_truth = ck.have_truth;
	M.truth_at_scan = ck.truth_at_scan;
	M.n_est = ck.n_est;
	M.n_true = ck.n_true;
	M.n_obs = ck.n_obs;
	memset(&M.res, 0, sizeof M.res);
	M.res.step = ck.steps > 0 ? ck.steps - 1 : 0;
	M.res.pose = mp.pose;
	M.res.selected = -1;
	M.res.map_points = mp.global.n;
	M.res.free_area_m2 = M.sum->free_area_m2;
	M.have_res = ck.steps > 0;
	M.blocked_run = ck.blocked_run;
	M.sum->blocked_moves = ck.blocked_moves;
	ck_resumed_ended = ck.ended;
	if (ck.ended)
		set_end(ck.end, ck.status, ck.exit_code, ck.message);
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "resume");
	jw_int(&w, "steps", ck.steps);
	jw_str(&w, "devices", M.dev->desc);
	jw_end(&w);
	rc = append_record(&w);
	if (rc != NBV_OK)
		set_end("error", rc, NBV_EXIT_ERROR, "cannot append to run.jsonl");
	return rc;
}

/* After a step's mapper phases: what a capacity refused, counted and said once on stderr
 * (also with --quiet: a limit reached is never silent). */
static void note_capacity(const struct mapper_step_result *r)
{
	struct mission_summary *s = M.sum;
	if (r->dropped && !s->points_dropped)
		fprintf(stderr,
			"nbvmap explore: warning: step %u: the point map is full (%u points: "
			"map_points_max, at most PMAP_CAPACITY): %u new points dropped; the "
			"mission "
			"ends (map_full)\n",
			r->step + 1, mp.global.cap, r->dropped);
	s->points_dropped += r->dropped;
	if (mp.ras.n_dropped && !s->raster_dropped)
		fprintf(stderr,
			"nbvmap explore: warning: step %u: the map reached the raster's extent "
			"(%u x %u cells of %.2f m, %.1f m a side, centred on the start): free "
			"space beyond it is not recorded and not explored (summary.json: "
			"capacity)\n",
			r->step + 1, RASTER_DIM, RASTER_DIM, mp.ras.cell_m,
			RASTER_DIM * mp.ras.cell_m);
	s->raster_dropped = mp.ras.n_dropped;
}

/* After a step's scans and mapper phases: the ground-truth record of the summary. */
static void note_step_truth(const struct mapper_step_result *r)
{
	struct mission_summary *s = M.sum;
	if (r->global.ran && !r->global.ok)
		s->icp_fallbacks++;
	struct dev_truth_metrics t;
	if (!M.dev->simulated || dev_truth_metrics(M.dev, NULL, &t) != NBV_OK)
		return;
	if (s->n_trace < MISSION_TRACE_CAP)
		s->trace[s->n_trace++] = (struct mission_trace_pt){t.distance_m, t.coverage};
	for (unsigned i = 0; i < MISSION_COV_MARKS; i++)
		if (s->dist_to_cov_m[i] < 0.0 && t.coverage >= mission_cov_marks[i])
			s->dist_to_cov_m[i] = t.distance_m;
	if (M.have_truth) {
		double e = hypot(r->pose.x - M.truth_at_scan.x, r->pose.y - M.truth_at_scan.y);
		if (e > s->max_pose_err_m)
			s->max_pose_err_m = e;
	}
}

/* Squared distance from q to the path ahead, from p through goal_w[leg..n), cut at len_m;
 * *along gets the path distance of the nearest point. */
static double path_dist2(struct vec2 p, size_t leg, struct vec2 q, double len_m, double *along)
{
	double best = INFINITY, run = 0.0;
	struct vec2 a = p;
	for (size_t i = leg; i < E.n && run < len_m; i++) {
		struct vec2 b = E.goal_w[i];
		double l = vec2_dist(a, b);
		if (l > len_m - run && l > 0.0) { /* the last piece, cut */
			double f = (len_m - run) / l;
			b = (struct vec2){a.x + f * (b.x - a.x), a.y + f * (b.y - a.y)};
			l = len_m - run;
		}
		double d2 = geom_seg_dist2(q, a, b);
		if (d2 < best) {
			best = d2;
			double t =
				l > 0.0 ? ((q.x - a.x) * (b.x - a.x) + (q.y - a.y) * (b.y - a.y)) /
						  (l * l)
					: 0.0;
			*along = run + l * fmin(1.0, fmax(0.0, t));
		}
		run += l;
		a = b;
	}
	return best;
}

static enum motion_watch_verdict watch(void *ctx, const struct base_odom *od, size_t leg,
				       bool driving, struct vec2 *pts, size_t n)
{
	(void)ctx;
	const struct nbv_config *c = M.cfg;
	if (driving && (!E.driving || leg != E.leg)) {
		E.leg_start = od->pose;
		E.leg_heading = od->pose.theta;
	}
	E.driving = driving;
	E.leg = leg;
	E.leg_travel_m =
		driving ? hypot(od->pose.x - E.leg_start.x, od->pose.y - E.leg_start.y) : 0.0;
	if (scanner_read(&M.dev->scanner, &mv_scan, 0) != NBV_OK)
		return MOTION_WATCH_GO; /* no new scan this cycle (or none streamed) */
	M.sum->drive_scans++;
	cap_scan(&mv_scan, c->r_max_m);
	struct pose2 est = pose_compose(E.o2w, od->pose);
	if (c->drive_localize_hz > 0.0 && od->t_s >= E.next_loc_s && mp.global.n > 0) {
		E.next_loc_s = od->t_s + 1.0 / c->drive_localize_hz;
		struct mapper_match mm;
		if (mapper_localize_scan(&mp, &mv_scan, est, MISSION_DRIVE_MAX_DXY_M,
					 MISSION_DRIVE_MAX_DTH_RAD, &mm) == NBV_OK) {
			E.o2w = pose_compose(mm.result, pose_inverse(od->pose));
			est = mm.result;
			M.sum->drive_localized++;
			struct pose2 w2o = pose_inverse(E.o2w);
			for (size_t i = leg; i < n && i < E.n; i++)
				pts[i] = pose_apply(w2o, E.goal_w[i]);
		} else {
			M.sum->drive_loc_failed++;
		}
	}
	if (!driving || !c->protect)
		return MOTION_WATCH_GO;
	/* the protective field: a point the map does not have, within radius + margin of
	 * the path ahead (braking distance plus MISSION_FIELD_AHEAD_M) */
	double v = fabs(od->v_mps);
	double ahead = v * v / (2.0 * c->acc_max_mps2) + E.field_m + MISSION_FIELD_AHEAD_M;
	size_t np = scan_to_points(&mv_scan, &est, mv_pts, SCAN_MAX_BEAMS, NULL);
	struct vec2 p = {est.x, est.y};
	double f2 = E.field_m * E.field_m;
	for (size_t i = 0; i < np; i++) {
		double along = 0.0;
		if (path_dist2(p, leg, mv_pts[i], ahead, &along) >= f2)
			continue;
		if (pmap_nearest(&mp.global, mv_pts[i].x, mv_pts[i].y, MISSION_KNOWN_M, PMAP_NIL,
				 NULL) >= 0)
			continue;
		E.stop = true;
		E.obstacle = mv_pts[i];
		E.obstacle_path_m = along;
		return MOTION_WATCH_STOP;
	}
	return MOTION_WATCH_GO;
}

/* ---- the frontiers left (issue 13: the mission ends only when none is reachable) ---- */

/* planner cells around a frontier cell where a robot sees across it (0.5 m at 0.05 m, as the
 * mapper's far goals: a cell next to unknown space is not entered, see free_halfwidth) */
#define MISSION_FRONTIER_NEAR 10
static int32_t fr_x[MISSION_FRONTIER_CELLS], fr_y[MISSION_FRONTIER_CELLS];
static uint32_t fr_label[MISSION_FRONTIER_CELLS], fr_stack[MISSION_FRONTIER_CELLS];
static struct vec2 tried[MISSION_FRONTIER_GOALS], unplanned[MISSION_FRONTIER_GOALS];
static uint32_t n_tried, n_unplanned;

/* Index of cell (x, y) in the row-ordered list, or -1 (binary search). */
static int64_t fr_find(size_t n, int32_t x, int32_t y)
{
	size_t lo = 0, hi = n;
	while (lo < hi) {
		size_t mid = lo + (hi - lo) / 2;
		if (fr_y[mid] < y || (fr_y[mid] == y && fr_x[mid] < x))
			lo = mid + 1;
		else
			hi = mid;
	}
	return lo < n && fr_x[lo] == x && fr_y[lo] == y ? (int64_t)lo : -1;
}

static bool near_any(struct vec2 g, const struct vec2 *list, uint32_t n)
{
	for (uint32_t i = 0; i < n; i++)
		if (vec2_dist(g, list[i]) < MISSION_FRONTIER_SEP_M)
			return true;
	return false;
}

static bool was_tried(struct vec2 g)
{
	return near_any(g, tried, n_tried) || near_any(g, unplanned, n_unplanned);
}

/* The coarse planner cell next to frontier cell c with the shortest path (the cell
 * holding it and its 8 neighbours: a robot there sees across it), its length in *d
 * (INFINITY: none), its centre in *g. */
static void fr_goal(struct vec2 c, double *d, struct vec2 *g)
{
	*d = INFINITY;
	int32_t cx, cy;
	if (!cspace_cell(&mp.plan, c, &cx, &cy))
		return;
	for (int32_t dy = -MISSION_FRONTIER_NEAR; dy <= MISSION_FRONTIER_NEAR; dy++)
		for (int32_t dx = -MISSION_FRONTIER_NEAR; dx <= MISSION_FRONTIER_NEAR; dx++) {
			double v = cspace_cell_cost(&mp.plan, cx + dx, cy + dy);
			if (v < *d) {
				*d = v;
				*g = cspace_centre(&mp.plan, cx + dx, cy + dy);
			}
		}
}

/*
 * The frontier clusters of the map now, with the robot at p: 8-connected sets of
 * frontier cells, each judged by the planner (one search from p): reachable (with the
 * path length to the nearest traversable cell next to it), no_path (inside the planner's
 * window but no clear way: an opening narrower than robot + margin, or closed off),
 * outside_window, or tried (the mission drove there already). Fills the summary's list;
 * *goal gets the nearest reachable untried cluster's goal and the return is true when
 * there is one.
 */
static bool survey_frontiers(struct vec2 p, const struct reach_params *rp,
			     const struct cspace_params *cp, struct vec2 *goal, uint32_t *n_no_path)
{
	struct mission_summary *s = M.sum;
	s->n_frontiers = s->frontiers_total = 0;
	size_t n = raster_frontiers(&mp.ras, fr_x, fr_y, MISSION_FRONTIER_CELLS);
	s->frontier_cells = (uint32_t)n;
	if (n > MISSION_FRONTIER_CELLS)
		n = MISSION_FRONTIER_CELLS;
	(void)cspace_plan(&mp.plan, &mp.global, &mp.ras, rp, cp, p, INFINITY);
	mp.planned_ok = false; /* the flood is the survey's now, not the step's */
	double half = 0.5 * (double)CSPACE_DIM * mp.plan.cell_m;
	for (size_t i = 0; i < n; i++)
		fr_label[i] = UINT32_MAX;
	bool have_goal = false;
	double goal_d = INFINITY;
	uint32_t label = 0;
	for (size_t i = 0; i < n; i++) {
		if (fr_label[i] != UINT32_MAX)
			continue;
		/* flood the cluster (explicit stack: every cell is pushed once) */
		size_t top = 0, cells = 0;
		double sx = 0, sy = 0, best_d = INFINITY, new_d = INFINITY;
		struct vec2 best_g = {0, 0}, new_g = {0, 0};
		bool inside = false;
		fr_label[i] = label;
		fr_stack[top++] = (uint32_t)i;
		size_t first = i;
		while (top > 0) {
			uint32_t k = fr_stack[--top];
			cells++;
			struct vec2 c = raster_cell_centre(&mp.ras, fr_x[k], fr_y[k]);
			sx += c.x;
			sy += c.y;
			inside = inside || (fabs(c.x - p.x) < half && fabs(c.y - p.y) < half);
			double d;
			struct vec2 g = c;
			fr_goal(c, &d, &g);
			if (d < best_d) {
				best_d = d;
				best_g = g;
			}
			/* the cheapest goal not driven to yet: a long cluster is not done when
			 * one end of it was visited */
			if (d < new_d && !was_tried(g)) {
				new_d = d;
				new_g = g;
			}
			for (int32_t dy = -1; dy <= 1; dy++)
				for (int32_t dx = -1; dx <= 1; dx++) {
					int64_t j = fr_find(n, fr_x[k] + dx, fr_y[k] + dy);
					if (j >= 0 && fr_label[j] == UINT32_MAX) {
						fr_label[j] = label;
						fr_stack[top++] = (uint32_t)j;
					}
				}
		}
		label++;
		if (cells < MISSION_FRONTIER_MIN)
			continue;
		s->frontiers_total++;
		struct vec2 cen = {sx / (double)cells, sy / (double)cells};
		/* the member cell nearest the centroid stands for the cluster */
		struct vec2 at = raster_cell_centre(&mp.ras, fr_x[first], fr_y[first]);
		for (size_t k = first; k < n; k++)
			if (fr_label[k] == label - 1) {
				struct vec2 c = raster_cell_centre(&mp.ras, fr_x[k], fr_y[k]);
				if (vec2_dist2(c, cen) < vec2_dist2(at, cen))
					at = c;
			}
		/* a goal only when the frontier is as long as the opening the robot passes
		 * (2 (r + m)): shorter clusters are pockets in clutter and gaps a scan did not
		 * close, seen but not behind (measured: at full coverage the mission went on
		 * to 3-7 cell clusters in the cluttered hall) */
		bool small =
			(double)cells * mp.ras.cell_m < 2.0 * (rp->robot_radius_m + rp->margin_m);
		const char *verdict = !isfinite(best_d) ? (inside ? "no_path" : "outside_window")
				      : small           ? "small"
				      : isfinite(new_d) ? "reachable"
				      : near_any(best_g, unplanned, n_unplanned) ? "plan_failed"
										 : "tried";
		if (n_no_path && !isfinite(best_d) && inside && !small)
			(*n_no_path)++;
		if (isfinite(new_d) && !small && new_d < goal_d) {
			goal_d = new_d;
			*goal = new_g;
			have_goal = true;
		}
		/* keep the largest clusters */
		uint32_t slot = s->n_frontiers;
		if (slot == MISSION_FRONTIERS_MAX) {
			slot = 0;
			for (uint32_t q = 1; q < MISSION_FRONTIERS_MAX; q++)
				if (s->frontiers[q].cells < s->frontiers[slot].cells)
					slot = q;
			if (s->frontiers[slot].cells >= cells)
				continue;
		} else {
			s->n_frontiers++;
		}
		struct mission_frontier *f = &s->frontiers[slot];
		f->at = at;
		f->cells = (uint32_t)cells;
		copy_text(f->verdict, sizeof f->verdict, verdict);
		f->path_m = isfinite(best_d) ? best_d : -1.0;
	}
	/* largest first (insertion sort: at most MISSION_FRONTIERS_MAX) */
	for (uint32_t a = 1; a < s->n_frontiers; a++)
		for (uint32_t b = a; b > 0 && s->frontiers[b].cells > s->frontiers[b - 1].cells;
		     b--) {
			struct mission_frontier t = s->frontiers[b];
			s->frontiers[b] = s->frontiers[b - 1];
			s->frontiers[b - 1] = t;
		}
	return have_goal;
}

/*
 * The mapper found nothing worth its criterion (low gain, no candidate): if a frontier is
 * reachable, plan the way there into r (as if the mapper had chosen it) and return true.
 *
 * Tight pass: a door the robot came through can close in the map behind it. A wall end
 * seen once from a badly localized pose (along a corridor, ICP is weak along its axis)
 * leaves a point a few cm inside the opening, and a 0.9 m door, 0.1 m wider than 2 (r +
 * m), is then narrower than the planner passes (measured in the office at r_max 4: points
 * 6-8 cm inside a jamb, sigma 1 cm, i.e. seen once and never fused again). When no
 * frontier is reachable with the full margin but some inside the window have no path,
 * the survey is repeated with tight cells (cspace_params.tight_share): cells clear by r +
 * MISSION_TIGHT_MARGIN x m may be passed at a high cost a metre, but every goal is a full
 * cell, so a path spends only a door's width below the full margin. The summary counts
 * such goals (tight_goals).
 */
static bool frontier_goal(struct mapper_step_result *r)
{
	struct vec2 p = {mp.pose.x, mp.pose.y}, g = p;
	struct vec2 legs[REACH_MAX_LEGS];
	double len = 0.0;
	int nl = 0;
	struct reach_params tight_rp = mp.rprm;
	tight_rp.margin_m *= MISSION_TIGHT_MARGIN;
	struct cspace_params tight_cp = mp.cprm;
	tight_cp.tight_share = MISSION_TIGHT_MARGIN;
	bool tight = false;
	/* a goal whose path cannot be pulled into legs is no reason to end: the next nearest
	 * reachable cluster is tried (each survey leaves the failed goals out) */
	for (unsigned tries = 0; nl <= 0; tries++) {
		uint32_t no_path = 0;
		if (tries >= MISSION_FRONTIER_TRIES ||
		    M.sum->frontier_goals >= MISSION_FRONTIER_GOALS)
			return false;
		if (!survey_frontiers(p, &mp.rprm, tight ? &tight_cp : &mp.cprm, &g, &no_path)) {
			if (tight || no_path == 0 || !(mp.rprm.margin_m > 0.0))
				return false;
			tight = true; /* nothing with the full margin: the tight pass */
			continue;
		}
		nl = cspace_path(&mp.plan, &mp.global, &mp.ras, tight ? &tight_rp : &mp.rprm, g,
				 legs, REACH_MAX_LEGS, &len);
		if (nl <= 0) /* a path the planner cannot pull into REACH_MAX_LEGS legs */
			unplanned[n_unplanned < MISSION_FRONTIER_GOALS
					  ? n_unplanned++
					  : MISSION_FRONTIER_GOALS - 1] = g;
	}
	if (tight)
		M.sum->tight_goals++;
	tried[n_tried < MISSION_FRONTIER_GOALS ? n_tried++ : MISSION_FRONTIER_GOALS - 1] = g;
	memset(&r->motion, 0, sizeof r->motion);
	struct vec2 from = p;
	double heading = mp.pose.theta;
	for (int i = 0; i < nl && i < (int)REACH_MAX_LEGS; i++) {
		struct mapper_leg *l = &r->motion.legs[i];
		double bearing = atan2(legs[i].y - from.y, legs[i].x - from.x);
		l->dist_m = vec2_dist(from, legs[i]);
		l->turn_rad = l->dist_m > 0.0 ? geom_angle_diff(bearing, heading) : 0.0;
		l->to = legs[i];
		l->to_odom = mapper_world_to_odom(&mp, legs[i]);
		if (l->dist_m > 0.0)
			heading = bearing;
		from = legs[i];
		r->motion.length_m += l->dist_m;
		r->motion.n_legs++;
	}
	M.sum->frontier_goals++;
	if (!M.cfg->quiet)
		fprintf(stderr,
			"step %u: %s, but a frontier is reachable: going to (%.2f, %.2f), %.1f "
			"m%s\n",
			r->step + 1, explore_end_name(r->end), g.x, g.y, len,
			tight ? " (tight door)" : "");
	return true;
}

/* Set up the watch for the step's plan r. */
static void eyes_begin(const struct mapper_step_result *r)
{
	memset(&E, 0, sizeof E);
	E.o2w = pose_compose(pose_compose(mp.pose, pose_inverse(mp.odom_last)), odo_corr);
	for (unsigned i = 0; i < r->motion.n_legs && i < REACH_MAX_LEGS; i++)
		E.goal_w[i] = r->motion.legs[i].to;
	E.n = r->motion.n_legs;
	E.field_m = M.cfg->robot_radius_m + M.cfg->margin_m;
	E.next_loc_s = -INFINITY;
}

/*
 * Recovery: back off along the travelled path. heading is the odometry heading of the
 * last straight leg, dist how far it went along it: the robot turns to that heading (it
 * may have turned for the scans since) and drives back min(backoff_m, dist). NBV_OK
 * (also when there is nothing to back off), or the move's error (summary set).
 */
static int back_off(double heading, double *dist, struct motion_stats *mv)
{
	const struct base *b = &M.dev->base;
	double d = fmin(M.cfg->backoff_m, *dist);
	memset(mv, 0, sizeof *mv);
	if (!(d > M.lim.pos_tol_m))
		return NBV_OK;
	struct motion_stats st;
	int rc = motion_rotate_to(b, &M.lim, heading, &st);
	note_odom(&st);
	if (rc == NBV_OK) {
		rc = motion_drive(b, &M.lim, -d, mv);
		note_odom(mv);
	}
	if (rc != NBV_OK) {
		device_failure("backing off", rc, motion_detail(rc == NBV_OK ? mv : &st, b));
		return rc;
	}
	M.sum->recoveries++;
	*dist -= d;
	if (!M.cfg->quiet)
		fprintf(stderr, "recovery: backed off %.2f m along the travelled path\n", d);
	return NBV_OK;
}

/* A move that a stall or the move timeout ended (the base is quick-stopped). */
static bool move_blocked(int move_rc, const struct motion_stats *mv)
{
	return move_rc == NBV_ESAFETY && (mv->why == MOTION_STALLED || mv->why == MOTION_TIMEOUT);
}

/*
 * blocked = continue: the move has quick-stopped the base (motion.c). Wait until it is
 * at rest, check that no drive reports a fault, and bring the drives back to operation,
 * so that the next step scans where the robot stands and the mapper replans from there.
 * NBV_OK, or the error (summary set; the base is stopped).
 */
static int recover_blocked(void)
{
	const struct base *b = &M.dev->base;
	struct motion_stats st;
	int rc = motion_wait_rest(b, &M.lim, MISSION_REST_WAIT_S, &st);
	note_odom(&st);
	if (rc != NBV_OK) {
		(void)base_quick_stop(b);
		device_failure("coming to rest after a blocked move",
			       rc == NBV_ETIMEDOUT ? NBV_ESAFETY : rc,
			       rc == NBV_ETIMEDOUT ? "still moving after the quick stop"
						   : base_last_error(b));
		return rc;
	}
	struct base_status bs;
	if (base_status(b, &bs) == NBV_OK && bs.fault) {
		(void)base_quick_stop(b);
		device_failure("after a blocked move", NBV_EFAULT, bs.text);
		return NBV_EFAULT;
	}
	rc = base_enable(b);
	if (rc != NBV_OK) {
		(void)base_quick_stop(b);
		device_failure("re-enabling the base after a blocked move", rc, base_last_error(b));
		return rc;
	}
	return NBV_OK;
}

/* The loop proper; returns when the mission ends for any reason (summary set). */
static void loop(void)
{
	const struct nbv_config *c = M.cfg;
	/* the last straight leg driven (odometry heading, distance): recovery backs along it */
	double last_heading = 0.0, last_travel = 0.0;
	bool have_last = false;
	uint32_t protect_run = 0, turn_run = 0;
	for (long k = (long)mp.step; k < c->step_limit; k++) { /* mp.step > 0 on --resume */
		if (stop_flag) {
			set_end("interrupted", NBV_ESAFETY, NBV_EXIT_STOPPED,
				"interrupted by a signal: base stopped");
			return;
		}
		struct step_times tm;
		memset(&tm, 0, sizeof tm);
		double t = now_s();
		if (take_scans() != NBV_OK)
			return;
		tm.scans_ms = 1e3 * (now_s() - t);

		struct mapper_step_result *r = &M.res;
		memset(r, 0, sizeof *r);
		r->step = (uint32_t)k; /* the mapper sets the same; kept if a phase fails early */
		r->selected = -1;
		const struct scan *const sp[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2],
							     &scans[3]};
		int rc;
		t = now_s();
		rc = mapper_build_partial(&mp, sp, M.odom, r);
		tm.partial_ms = 1e3 * (now_s() - t);
		if (rc == NBV_OK) {
			t = now_s();
			rc = mapper_localize(&mp, r);
			tm.localize_ms = 1e3 * (now_s() - t);
		}
		if (rc == NBV_OK) {
			t = now_s();
			rc = mapper_fuse(&mp, r);
			tm.fuse_ms = 1e3 * (now_s() - t);
		}
		if (rc == NBV_OK) {
			t = now_s();
			rc = mapper_score(&mp, r);
			tm.score_ms = 1e3 * (now_s() - t);
		}
		r->status = rc;
		if (rc != NBV_OK && r->end == EXPLORE_END_NONE)
			r->end = rc == NBV_EFULL ? EXPLORE_END_MAP_FULL : EXPLORE_END_ERROR;
		if (rc != NBV_OK)
			r->selected = -1;
		M.have_res = true;
		M.sum->steps = (uint32_t)k + 1;
		M.sum->map_points = mp.global.n;
		M.sum->free_area_m2 = r->free_area_m2;
		note_step_truth(r);
		note_capacity(r);
		/* the mission ends only when no reachable frontier is left (issue 13) */
		bool to_frontier = false;
		if (rc == NBV_OK && r->selected < 0 &&
		    (r->end == EXPLORE_END_LOW_GAIN || r->end == EXPLORE_END_NO_CANDIDATE))
			to_frontier = frontier_goal(r);
		push(obs_pos, &M.n_obs, (struct vec2){r->pose.x, r->pose.y});
		push(est_path, &M.n_est, (struct vec2){r->pose.x, r->pose.y});
		progress(r);
		keep_candidates(r);

		double dist_at_scan = M.sum->distance_m; /* the report's x axis */
		struct pose2 corr_scan = odo_corr;       /* M.odom[] = corr_scan * raw odometry */
		struct motion_stats mv;
		memset(&mv, 0, sizeof mv);
		int move_rc = NBV_OK;
		bool moved = false;
		if ((r->selected >= 0 || to_frontier) && r->motion.n_legs > 0) {
			struct vec2 pts[REACH_MAX_LEGS];
			eyes_begin(r);
			struct pose2 w2o = pose_inverse(E.o2w); /* world -> raw odometry */
			for (unsigned i = 0; i < r->motion.n_legs && i < REACH_MAX_LEGS; i++)
				pts[i] = pose_apply(w2o, r->motion.legs[i].to);
			t = now_s();
			track_begin(&trk);
			struct motion_watch mw = {watch, NULL};
			move_rc = motion_follow_watch(&M.dev->base, &M.lim, pts, r->motion.n_legs,
						      &mw, &mv);
			/* what the localization while driving learnt, for the mapper's next guess
			 */
			odo_corr = pose_compose(
				pose_inverse(pose_compose(mp.pose, pose_inverse(mp.odom_last))),
				E.o2w);
			last_heading = E.driving ? E.leg_heading : mv.last.pose.theta;
			last_travel = E.driving ? E.leg_travel_m : 0.0;
			have_last = true;
			tm.move_ms = 1e3 * (now_s() - t);
			note_odom(&mv);
			moved = true;
		}
		/* the path as driven (a blocked move ends where it stopped), the true one sampled
		 */
		size_t est0 = M.n_est, tru0 = M.n_true;
		if (moved)
			track_end(&trk, r->pose,
				  pose_compose(pose_inverse(corr_scan), M.odom[MAPPER_SCANS - 1]),
				  est_path, &M.n_est, true_path, &M.n_true, MISSION_PATH_CAP);
		/* A blocked move continues the mission (blocked = continue) unless too many
		 * came in a row; any other move failure ends it. */
		bool protective = moved && move_rc == NBV_ESAFETY && mv.why == MOTION_PROTECTIVE;
		bool blocked = moved && !protective && move_blocked(move_rc, &mv);
		bool go_on = blocked && c->blocked == NBV_BLOCKED_CONTINUE &&
			     M.blocked_run < MISSION_BLOCKED_RUN_MAX;
		if (protective) {
			M.sum->protective_stops++;
			protect_run++;
			go_on = protect_run <= 2u * MISSION_BLOCKED_RUN_MAX;
			if (!c->quiet)
				fprintf(stderr,
					"step %u: protective stop: new obstacle at (%.2f, %.2f), "
					"%.2f m ahead on the path; replanning\n",
					r->step + 1, E.obstacle.x, E.obstacle.y, E.obstacle_path_m);
		} else if (moved && move_rc == NBV_OK) {
			protect_run = 0;
		}
		rc = record_step(r, &tm, move_rc, &mv, moved,
				 blocked || protective ? (go_on ? "continue" : "abort") : NULL);
		if (blocked && M.n_est > est0 && n_blocked < MISSION_BLOCKED_MARKS)
			blocked_pos[n_blocked++] = est_path[M.n_est - 1];
		struct report_trace rt = {r->step + 1,    dist_at_scan,     est_path + est0,
					  M.n_est - est0, true_path + tru0, M.n_true - tru0,
					  blocked};
		if (rc == NBV_OK && M.cfg->outputs)
			rc = report_log_trace(&runlog, &rt, &mp, M.dev);
		if (rc != NBV_OK) {
			(void)base_quick_stop(&M.dev->base);
			char msg[256];
			snprintf(msg, sizeof msg, "%.160s: cannot append: %s", M.path_jsonl,
				 strerror(runlog.sys_errno));
			set_end("error", rc, NBV_EXIT_ERROR, msg);
			return;
		}
		bagrec_mission_step(&mp, r, sp, M.odom); /* --bag: warns once on failure */
		bool ended = r->selected < 0 && !to_frontier && r->end != EXPLORE_END_ERROR;
		if (move_rc != NBV_OK && !go_on) {
			save_checkpoint(r, ended);
			device_failure(blocked && c->blocked == NBV_BLOCKED_CONTINUE
					       ? "driving to the next position (blocked too often)"
					       : "driving to the next position",
				       move_rc, motion_detail(&mv, &M.dev->base));
			return;
		}
		if (go_on && blocked) {
			if (recover_blocked() != NBV_OK)
				return;
			M.blocked_run++;
			M.sum->blocked_moves++;
			if (!c->quiet)
				fprintf(stderr, "step %u: move blocked (%s), backing off\n",
					r->step + 1, motion_why_name(mv.why));
			struct motion_stats bo;
			if (back_off(last_heading, &last_travel, &bo) != NBV_OK)
				return;
		} else if (moved && !protective) {
			M.blocked_run = 0;
		}
		/* the robot disc is not clear where it stands (a map point inside it): back off
		 * along the last leg and look again, instead of ending the mission */
		if (r->end == EXPLORE_END_CANNOT_TURN && have_last && c->backoff_m > 0.0 &&
		    turn_run < MISSION_BLOCKED_RUN_MAX && k + 1 < c->step_limit) {
			turn_run++;
			struct motion_stats bo;
			if (back_off(last_heading, &last_travel, &bo) != NBV_OK)
				return;
			save_checkpoint(r, false);
			continue;
		}
		if (r->selected >= 0 || to_frontier)
			turn_run = 0;
		save_checkpoint(r, ended);
		if (r->selected < 0 && !to_frontier) {
			const char *end = explore_end_name(r->end);
			if (r->end == EXPLORE_END_ERROR) {
				char msg[128];
				snprintf(msg, sizeof msg, "mapper step failed: %s",
					 nbv_strerror(r->status));
				set_end("error", r->status, NBV_EXIT_ERROR, msg);
			} else if (r->end == EXPLORE_END_MAP_FULL) {
				char msg[160];
				snprintf(msg, sizeof msg,
					 "mission complete: map_full: the point map holds its %u "
					 "points (map_points_max), %u new points were dropped",
					 mp.global.cap, M.sum->points_dropped);
				set_end(end, r->status, NBV_EXIT_OK, msg);
			} else {
				char msg[128];
				snprintf(msg, sizeof msg, "mission complete: %s", end);
				set_end(end, r->status, NBV_EXIT_OK, msg);
			}
			return;
		}
		if (c->snapshot_every > 0 && (k + 1) % c->snapshot_every == 0) {
			rc = write_snapshot(r->step + 1);
			if (rc != NBV_OK) {
				(void)base_quick_stop(&M.dev->base);
				set_end("error", rc, NBV_EXIT_ERROR,
					"cannot write map.txt / map.svg");
				return;
			}
		}
	}
	set_end("step_limit", NBV_OK, NBV_EXIT_OK, "mission complete: step_limit");
}

/* The compile-time capacities and how much of each the mission used (issue 18). */
static void capacity_json(struct jsonw *w)
{
	const struct mission_summary *s = M.sum;
	const struct raster *ras = &mp.ras;
	double side = RASTER_DIM * ras->cell_m;
	jw_obj(w, "capacity");
	jw_int(w, "map_points", M.mapper_ready ? mp.global.n : 0);
	jw_int(w, "map_capacity", M.mapper_ready ? mp.global.cap : PMAP_CAPACITY);
	jw_int(w, "points_dropped", s->points_dropped);
	jw_int(w, "raster_dim", RASTER_DIM);
	jw_num(w, "raster_cell_m", ras->cell_m);
	jw_arr(w, "raster_extent_m"); /* x0, y0, x1, y1 */
	jw_num(w, NULL, ras->origin_x);
	jw_num(w, NULL, ras->origin_y);
	jw_num(w, NULL, ras->origin_x + side);
	jw_num(w, NULL, ras->origin_y + side);
	jw_end(w);
	if (M.mapper_ready && ras->bb_x0 <= ras->bb_x1) {
		jw_arr(w, "raster_known_m"); /* box of the known cells */
		jw_num(w, NULL, ras->origin_x + ras->bb_x0 * ras->cell_m);
		jw_num(w, NULL, ras->origin_y + ras->bb_y0 * ras->cell_m);
		jw_num(w, NULL, ras->origin_x + (ras->bb_x1 + 1) * ras->cell_m);
		jw_num(w, NULL, ras->origin_y + (ras->bb_y1 + 1) * ras->cell_m);
		jw_end(w);
	} else {
		jw_null(w, "raster_known_m");
	}
	jw_int(w, "raster_dropped", s->raster_dropped);
	jw_end(w);
}

static int write_summary(void)
{
	if (!M.cfg->outputs)
		return NBV_OK;
	static char buf[65536];
	const struct mission_summary *s = M.sum;
	struct jsonw w;
	jw_init(&w, buf, sizeof buf - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "end", s->end);
	jw_str(&w, "message", s->message);
	jw_int(&w, "exit_code", s->exit_code);
	jw_int(&w, "steps", s->steps);
	jw_num(&w, "distance_m", s->distance_m);
	jw_num(&w, "turned_rad", s->turned_rad);
	jw_num(&w, "mission_s", s->mission_s);
	jw_num(&w, "wall_s", s->wall_s);
	jw_int(&w, "map_points", s->map_points);
	jw_num(&w, "free_area_m2", s->free_area_m2);
	jw_int(&w, "blocked_moves", s->blocked_moves);
	jw_int(&w, "icp_fallbacks", s->icp_fallbacks);
	jw_int(&w, "protective_stops", s->protective_stops);
	jw_int(&w, "recoveries", s->recoveries);
	jw_int(&w, "frontier_goals", s->frontier_goals);
	jw_int(&w, "tight_goals", s->tight_goals);
	jw_obj(&w, "frontiers");
	jw_int(&w, "cells", s->frontier_cells);
	jw_int(&w, "clusters", s->frontiers_total);
	jw_arr(&w, "largest");
	for (uint32_t i = 0; i < s->n_frontiers; i++) {
		const struct mission_frontier *f = &s->frontiers[i];
		jw_obj(&w, NULL);
		jw_fixed(&w, "x", f->at.x, 3);
		jw_fixed(&w, "y", f->at.y, 3);
		jw_int(&w, "cells", f->cells);
		jw_str(&w, "verdict", f->verdict);
		if (f->path_m >= 0.0)
			jw_num(&w, "path_m", f->path_m);
		jw_end(&w);
	}
	jw_end(&w);
	jw_end(&w);
	jw_obj(&w, "drive_scans");
	jw_int(&w, "streamed", s->drive_scans);
	jw_int(&w, "localized", s->drive_localized);
	jw_int(&w, "localize_failed", s->drive_loc_failed);
	jw_end(&w);
	capacity_json(&w);
	jw_str(&w, "devices", M.dev->desc);
	if (s->truth) {
		jw_obj(&w, "truth");
		jw_num(&w, "coverage", s->tm.coverage);
		jw_num(&w, "distance_m", s->true_distance_m);
		for (unsigned i = 0; i < MISSION_COV_MARKS; i++) {
			char key[32];
			snprintf(key, sizeof key, "dist_to_%02.0f_m", 100.0 * mission_cov_marks[i]);
			if (s->dist_to_cov_m[i] >= 0.0)
				jw_num(&w, key, s->dist_to_cov_m[i]);
			else
				jw_null(&w, key);
		}
		jw_num(&w, "max_pose_err_m", s->max_pose_err_m);
		jw_num(&w, "reachable_area_m2", s->tm.reachable_area_m2);
		jw_num(&w, "map_err_mean_m", s->tm.map_err_mean_m);
		jw_num(&w, "map_err_rms_m", s->tm.map_err_rms_m);
		jw_num(&w, "map_err_max_m", s->tm.map_err_max_m);
		jw_num(&w, "completeness", s->tm.completeness);
		jw_num(&w, "pose_err_m", s->pose_err_m);
		jw_num(&w, "pose_err_rad", s->pose_err_rad);
		jw_int(&w, "collisions", s->tm.collisions);
		jw_int(&w, "scans", s->tm.scans);
		jw_end(&w);
	} else {
		jw_null(&w, "truth");
	}
	jw_end(&w);
	long n = jw_finish(&w);
	if (n < 0)
		return (int)n;
	buf[n] = '\n';
	return atomic_write_file(&af, M.path_summary, buf, (size_t)n + 1);
}

static void finish(void)
{
	struct mission_summary *s = M.sum;
	const struct base *b = &M.dev->base;
	/* Leave the base stopped whatever happened (a quick stop has already been given on
	 * the error paths; a controlled stop is harmless after it). */
	if (base_stop(b) != NBV_OK)
		(void)base_quick_stop(b);
	/* ... and wait until it is at rest, so the end pose is final (bounded; odometry
	 * may be what failed, then there is nothing more to learn). */
	struct motion_stats st;
	if (motion_wait_rest(b, &M.lim, MISSION_REST_WAIT_S, &st) == NBV_OK)
		note_odom(&st);
	(void)scanner_stop(&M.dev->scanner);
	if (M.mapper_ready && mp.step > 0) {
		struct vec2 g;
		(void)survey_frontiers((struct vec2){mp.pose.x, mp.pose.y}, &mp.rprm, &mp.cprm, &g,
				       NULL);
	}
	s->mission_s = M.have_t ? M.t_last_s - M.t_first_s : 0.0;
	s->wall_s = now_s() - M.wall0_s;
	s->map_points = M.mapper_ready ? mp.global.n : 0;
	if (M.mapper_ready && M.dev->simulated &&
	    dev_truth_metrics(M.dev, &mp.global, &s->tm) == NBV_OK) {
		s->truth = true;
		s->true_distance_m = s->tm.distance_m;
		struct pose2 t;
		if (dev_truth_pose(M.dev, &t) && M.have_res) {
			/* mp.pose is the estimate at the last scan; the robot has not moved
			 * since unless the last move failed, so compare at the last scan. */
			s->pose_err_m =
				hypot(mp.pose.x - M.truth_at_scan.x, mp.pose.y - M.truth_at_scan.y);
			s->pose_err_rad =
				fabs(geom_angle_diff(mp.pose.theta, M.truth_at_scan.theta));
		}
	}
	struct jsonw w;
	jw_init(&w, rec, sizeof rec - 1);
	jw_obj(&w, NULL);
	jw_str(&w, "type", "end");
	jw_str(&w, "end", s->end);
	jw_int(&w, "exit_code", s->exit_code);
	jw_int(&w, "steps", s->steps);
	jw_num(&w, "distance_m", s->distance_m);
	jw_int(&w, "blocked_moves", s->blocked_moves);
	jw_end(&w);
	int rc1 = runlog.fd >= 0 ? append_record(&w) : NBV_OK;
	int rc2 = M.mapper_ready ? write_snapshot(s->steps) : NBV_OK;
	int rc3 = write_summary();
	(void)linelog_close(&runlog);
	if (bagrec_close() != NBV_OK && s->exit_code == NBV_EXIT_OK) {
		s->exit_code = NBV_EXIT_ERROR;
		snprintf(s->message, sizeof s->message, "%.250s", bagrec_error());
	}
	int rc4 = M.cfg->outputs ? report_write(&af, M.cfg->out) : NBV_OK;
	if (rc4 != NBV_OK && rc4 != NBV_ENOENT)
		fprintf(stderr, "nbvmap explore: warning: cannot write %s/report.html: %s\n",
			M.cfg->out, nbv_strerror(rc4));
	if ((rc1 != NBV_OK || rc2 != NBV_OK || rc3 != NBV_OK) && s->exit_code == NBV_EXIT_OK) {
		s->exit_code = NBV_EXIT_ERROR;
		snprintf(s->message, sizeof s->message, "cannot write the outputs in %.160s: %s",
			 M.cfg->out,
			 nbv_strerror(rc2 != NBV_OK   ? rc2
				      : rc3 != NBV_OK ? rc3
						      : rc1));
	}
}

int mission_run(const struct nbv_config *cfg, struct nbv_devices *dev, struct mission_summary *out)
{
	memset(out, 0, sizeof *out);
	for (unsigned i = 0; i < MISSION_COV_MARKS; i++)
		out->dist_to_cov_m[i] = -1.0;
	memset(&M, 0, sizeof M);
	M.cfg = cfg;
	M.dev = dev;
	M.sum = out;
	M.wall0_s = now_s();
	runlog.fd = -1;
	ck_warned = false;
	ck_resumed_ended = false;
	odo_corr = pose_identity();
	n_tried = n_unplanned = 0;
	set_end("error", NBV_EINVAL, NBV_EXIT_ERROR, "not started");

	motion_limits_default(&M.lim);
	M.lim.v_max_mps = cfg->v_max_mps;
	M.lim.omega_max_radps = cfg->omega_max_radps;
	M.lim.acc_max_mps2 = cfg->acc_max_mps2;
	M.lim.alpha_max_radps2 = cfg->alpha_max_radps2;
	M.lim.pos_tol_m = cfg->pos_tol_m;
	M.lim.heading_tol_rad = cfg->heading_tol_rad;
	M.lim.timeout_s = cfg->move_timeout_s;
	M.lim.stall_s = cfg->stall_s;
	M.lim.odom_timeout_ms = (uint32_t)cfg->odom_timeout_ms;
	M.lim.stop_request = &stop_flag;

	char msg[ATOMIC_PATH_MAX + 64];
	if (cfg->resume && !cfg->outputs) {
		set_end("error", NBV_EINVAL, NBV_EXIT_USAGE,
			"--resume needs the outputs (outputs = true)");
		return out->exit_code;
	}
	if (cfg->outputs && (output_paths(cfg->out) != NBV_OK || make_dirs(cfg->out) != NBV_OK)) {
		snprintf(msg, sizeof msg, "cannot create the output directory %s: %s", cfg->out,
			 strerror(errno));
		set_end("error", NBV_EIO, NBV_EXIT_ERROR, msg);
		return out->exit_code;
	}
	/* --resume: run.jsonl is reopened from the checkpoint below, not replaced. */
	int rc = cfg->resume || !cfg->outputs ? NBV_OK : linelog_create(&runlog, &af, M.path_jsonl);
	if (rc != NBV_OK) {
		snprintf(msg, sizeof msg, "cannot create %s: %s", M.path_jsonl,
			 strerror(runlog.sys_errno));
		set_end("error", rc, NBV_EXIT_ERROR, msg);
		return out->exit_code;
	}
	struct mapper_params prm;
	rc = cfg_mapper_params(cfg, &prm, msg, sizeof msg);
	if (rc != NBV_OK) {
		set_end("error", rc, NBV_EXIT_USAGE, msg);
		(void)linelog_close(&runlog);
		return out->exit_code;
	}
	M.n_walls = dev_truth_walls(dev, wall_a, wall_b, MISSION_WALLS_CAP);

	if ((rc = scanner_start(&dev->scanner)) != NBV_OK) {
		device_failure("starting the scanner", rc, scanner_last_error(&dev->scanner));
		finish();
		return out->exit_code;
	}
	if ((rc = base_enable(&dev->base)) != NBV_OK) {
		device_failure("enabling the base", rc, base_last_error(&dev->base));
		finish();
		return out->exit_code;
	}
	ck.config_len = 0;
	long cl = ckpt_config_text(cfg, ck.config, sizeof ck.config);
	if (cl >= 0)
		ck.config_len = (uint32_t)cl;
	if ((rc = cfg->resume ? NBV_OK : record_start()) != NBV_OK ||
	    (!cfg->resume && cfg->outputs && M.dev->simulated &&
	     (rc = report_log_world(&runlog, wall_a, wall_b, M.n_walls)) != NBV_OK)) {
		set_end("error", rc, NBV_EXIT_ERROR, "cannot write run.jsonl");
		finish();
		return out->exit_code;
	}
	if ((rc = bagrec_mission_open(cfg, &dev->scanner)) != NBV_OK) {
		set_end("error", rc, NBV_EXIT_ERROR, bagrec_error());
		finish();
		return out->exit_code;
	}
	/* The world frame: the simulator's (so the map overlays the true walls), or on a
	 * robot the odometry frame at the start. */
	struct motion_stats st;
	rc = motion_halt(&dev->base, &M.lim, &st);
	note_odom(&st);
	if (rc != NBV_OK) {
		device_failure("reading odometry", rc, base_last_error(&dev->base));
		finish();
		return out->exit_code;
	}
	struct pose2 start = st.last.pose;
	struct pose2 start_odom = st.last.pose;
	if (dev_truth_pose(dev, &start))
		M.have_truth = true;
	rc = mapper_init(&mp, &prm, start);
	if (rc == NBV_OK) /* the budget set at start-up (the config range keeps it valid) */
		rc = pmap_set_capacity(&mp.global, (uint32_t)cfg->map_points_max);
	M.mapper_ready = rc == NBV_OK;
	if (rc != NBV_OK) {
		snprintf(msg, sizeof msg, "the mapper refuses to start: %s%s", nbv_strerror(rc),
			 rc == NBV_EUNSUP && prm.icp_enable
				 ? " (ICP not in this build: --icp false)"
				 : "");
		set_end("error", rc, NBV_EXIT_ERROR, msg);
		finish();
		return out->exit_code;
	}
	if (cfg->resume && resume_mission(start_odom) != NBV_OK) {
		/* Leave every output as it was: nothing of this run is worth writing. */
		(void)base_stop(&dev->base);
		(void)scanner_stop(&dev->scanner);
		(void)linelog_close(&runlog);
		return out->exit_code;
	}
	struct base inner = dev->base;
	dev->base = track_wrap(&trk, inner, dev);
	n_blocked = 0;
	n_ocand = 0;
	ocand_step = 0;
	if (!ck_resumed_ended)
		loop();
	finish();
	dev->base = inner;
	return out->exit_code;
}

int mission_run_config(const struct nbv_config *cfg, struct mission_summary *out)
{
	static struct nbv_devices dev;
	char err[256];
	int rc = dev_open(cfg, &dev, err, sizeof err);
	if (rc != NBV_OK) {
		memset(out, 0, sizeof *out);
		bool real = cfg->lms[0] || cfg->can[0];
		out->status = rc;
		out->exit_code = real ? NBV_EXIT_DEVICE : NBV_EXIT_USAGE;
		copy_text(out->end, sizeof out->end, "error");
		copy_text(out->message, sizeof out->message, err);
		dev_close(&dev);
		return out->exit_code;
	}
	int code = mission_run(cfg, &dev, out);
	dev_close(&dev);
	return code;
}

struct mapper *mission_mapper(void)
{
	return &mp;
}
