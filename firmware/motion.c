/* Closed-loop motion on odometry (see motion.h). */
#include "firmware/motion.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

#define MOTION_DT_GUESS_S 0.02 /* first cycle's period before one is measured (50 Hz) */

/* State of one move. */
struct mctx {
	const struct base *b;
	const struct motion_limits *lim;
	struct motion_stats *st;
	struct base_odom od;  /* last sample */
	double heading_u;     /* unwrapped odometry heading (rad) */
	double v_cmd, w_cmd;  /* last command */
	double dt_s;          /* last measured cycle period */
	uint32_t cycle_cap;   /* iteration bound derived from the timeout */
	double stall_since_s; /* base clock when the current stall began, < 0: none */
	/* motion_follow_watch: */
	const struct motion_watch *watch;
	struct vec2 *pts;
	size_t n, leg;
	bool driving;
	bool protect; /* the watch asked for a protective stop */
};

const char *motion_why_name(enum motion_why w)
{
	switch (w) {
	case MOTION_DONE: return "done";
	case MOTION_TIMEOUT: return "timeout";
	case MOTION_STALLED: return "stalled";
	case MOTION_STOP_REQUEST: return "stop_request";
	case MOTION_BASE_ERROR: return "base_error";
	case MOTION_BAD_ARGS: return "bad_args";
	case MOTION_PROTECTIVE: return "protective_stop";
	default: return "unknown";
	}
}

void motion_limits_default(struct motion_limits *lim)
{
	memset(lim, 0, sizeof *lim);
	lim->v_max_mps = 0.5;
	lim->omega_max_radps = 1.0;
	lim->acc_max_mps2 = 0.5;
	lim->alpha_max_radps2 = 1.5;
	lim->pos_tol_m = 0.01;
	lim->heading_tol_rad = 0.005;
	lim->timeout_s = 120.0;
	lim->stall_s = 2.0;
	lim->odom_timeout_ms = 200;
	lim->stop_request = NULL;
}

static bool limits_ok(const struct motion_limits *l)
{
	return l && l->v_max_mps > 0 && l->omega_max_radps > 0 && l->acc_max_mps2 > 0 &&
	       l->alpha_max_radps2 > 0 && l->pos_tol_m > 0 && l->heading_tol_rad > 0 &&
	       l->timeout_s > 0 && l->odom_timeout_ms > 0 && isfinite(l->timeout_s) &&
	       l->stall_s >= 0 && isfinite(l->stall_s);
}

static double clampd(double v, double lo, double hi)
{
	return v < lo ? lo : v > hi ? hi : v;
}

/* Quick stop (the safest reaction we have), remember why, return the reason. */
static int abort_move(struct mctx *m, int rc, enum motion_why why)
{
	if (base_quick_stop(m->b) != NBV_OK)
		(void)base_set_velocity(m->b, 0.0, 0.0); /* a base without quick stop */
	m->v_cmd = m->w_cmd = 0.0;
	m->st->stopped_by = rc;
	m->st->why = why;
	return rc;
}

/*
 * Blocked wheels: the command asks for motion, the odometry shows (almost) none. The
 * command of the previous cycle is compared, so a ramp that has just started is not a
 * stall; the condition must last stall_s.
 */
static bool stalled(struct mctx *m)
{
	const struct base_odom *od = &m->od;
	bool asked = fabs(m->v_cmd) > MOTION_STALL_MPS || fabs(m->w_cmd) > MOTION_STALL_RADPS;
	bool moving =
		(fabs(m->v_cmd) > MOTION_STALL_MPS && fabs(od->v_mps) > 0.2 * fabs(m->v_cmd)) ||
		(fabs(m->w_cmd) > MOTION_STALL_RADPS &&
		 fabs(od->omega_radps) > 0.2 * fabs(m->w_cmd));
	if (!asked || moving || m->lim->stall_s <= 0) {
		m->stall_since_s = -1.0;
		return false;
	}
	if (m->stall_since_s < 0)
		m->stall_since_s = od->t_s;
	return od->t_s - m->stall_since_s >= m->lim->stall_s;
}

/* Take one odometry sample and run the per-cycle safety checks. */
static int sample(struct mctx *m)
{
	struct base_odom od;
	int rc = base_read_odom(m->b, &od, m->lim->odom_timeout_ms);
	if (rc != NBV_OK)
		return abort_move(m, rc, MOTION_BASE_ERROR);
	if (!isfinite(od.pose.x) || !isfinite(od.pose.y) || !isfinite(od.pose.theta) ||
	    !isfinite(od.t_s))
		return abort_move(m, NBV_EPROTO, MOTION_BASE_ERROR);
	struct motion_stats *st = m->st;
	if (st->cycles == 0) {
		st->t_start_s = od.t_s;
		m->heading_u = od.pose.theta;
		m->v_cmd = od.v_mps;
		m->w_cmd = od.omega_radps;
	} else {
		double dt = od.t_s - m->od.t_s;
		if (dt > 0 && dt < 1.0)
			m->dt_s = dt;
		double dth = geom_angle_diff(od.pose.theta, m->od.pose.theta);
		m->heading_u += dth;
		st->turned_rad += fabs(dth);
		st->path_m += hypot(od.pose.x - m->od.pose.x, od.pose.y - m->od.pose.y);
	}
	m->od = od;
	st->last = od;
	st->t_end_s = od.t_s;
	st->cycles++;
	if (m->lim->stop_request && *m->lim->stop_request)
		return abort_move(m, NBV_ESAFETY, MOTION_STOP_REQUEST);
	if (od.t_s - st->t_start_s > m->lim->timeout_s || st->cycles > m->cycle_cap)
		return abort_move(m, NBV_ESAFETY, MOTION_TIMEOUT);
	if (stalled(m))
		return abort_move(m, NBV_ESAFETY, MOTION_STALLED);
	if (m->watch && m->watch->fn && !m->protect &&
	    m->watch->fn(m->watch->ctx, &od, m->leg, m->driving, m->pts, m->n) == MOTION_WATCH_STOP)
		m->protect = true;
	return NBV_OK;
}

/* Send (v, w) after the speed and acceleration limits. */
static int command(struct mctx *m, double v_des, double w_des)
{
	const struct motion_limits *l = m->lim;
	double dt = m->dt_s > 0 ? m->dt_s : MOTION_DT_GUESS_S;
	double v = clampd(v_des, -l->v_max_mps, l->v_max_mps);
	double w = clampd(w_des, -l->omega_max_radps, l->omega_max_radps);
	v = clampd(v, m->v_cmd - l->acc_max_mps2 * dt, m->v_cmd + l->acc_max_mps2 * dt);
	w = clampd(w, m->w_cmd - l->alpha_max_radps2 * dt, m->w_cmd + l->alpha_max_radps2 * dt);
	int rc = base_set_velocity(m->b, v, w);
	if (rc != NBV_OK)
		return abort_move(m, rc, MOTION_BASE_ERROR);
	m->v_cmd = v;
	m->w_cmd = w;
	return NBV_OK;
}

/* Speed towards a goal rem away: braking-limited, proportional near the goal. */
static double profile(double rem, double vmax, double acc, double kp)
{
	double a = fabs(rem);
	double v = fmin(vmax, fmin(sqrt(2.0 * acc * a), kp * a));
	return rem < 0 ? -v : v;
}

static bool at_rest(const struct mctx *m)
{
	return fabs(m->od.v_mps) < MOTION_REST_MPS && fabs(m->od.omega_radps) < MOTION_REST_RADPS &&
	       m->v_cmd == 0.0 && m->w_cmd == 0.0;
}

static int begin_w(struct mctx *m, const struct base *b, const struct motion_limits *lim,
		   struct motion_stats *st, const struct mctx *w);

static int begin(struct mctx *m, const struct base *b, const struct motion_limits *lim,
		 struct motion_stats *st)
{
	return begin_w(m, b, lim, st, NULL);
}

/* begin, carrying the watch fields of w (NULL: no watch). */
static int begin_w(struct mctx *m, const struct base *b, const struct motion_limits *lim,
		   struct motion_stats *st, const struct mctx *w)
{
	memset(m, 0, sizeof *m);
	if (w) {
		m->watch = w->watch;
		m->pts = w->pts;
		m->n = w->n;
		m->leg = w->leg;
		m->driving = w->driving;
	}
	memset(st, 0, sizeof *st);
	m->b = b;
	m->lim = lim;
	m->st = st;
	m->stall_since_s = -1.0;
	if (!b || !limits_ok(lim)) {
		st->why = MOTION_BAD_ARGS;
		return NBV_EINVAL;
	}
	double cap = lim->timeout_s * MOTION_MAX_RATE_HZ + 16.0;
	m->cycle_cap = cap > 4e9 ? 4000000000u : (uint32_t)cap;
	return sample(m);
}

/* The watch saw something: brake within the limits to rest (the base stays enabled). */
static int protective_stop(struct mctx *m)
{
	int rc;
	const struct motion_watch *w = m->watch;
	m->watch = NULL; /* braking is not watched: nothing would change it */
	for (;;) {
		if (at_rest(m)) {
			m->st->stopped_by = NBV_ESAFETY;
			m->st->why = MOTION_PROTECTIVE;
			m->watch = w;
			return NBV_ESAFETY;
		}
		if ((rc = command(m, 0.0, 0.0)) != NBV_OK)
			return rc;
		if ((rc = sample(m)) != NBV_OK)
			return rc;
	}
}

/*
 * Turn in place to the unwrapped heading target_u. Bounded by sample(): the move
 * timeout and the cycle cap end it. A watched move brakes when its watch asks.
 */
static int rotate_loop(struct mctx *m, double target_u)
{
	const struct motion_limits *lim = m->lim;
	int rc;
	for (;;) {
		if (m->protect)
			return protective_stop(m);
		double err = target_u - m->heading_u;
		double w = 0.0;
		if (fabs(err) > lim->heading_tol_rad)
			w = profile(err, lim->omega_max_radps, lim->alpha_max_radps2,
				    MOTION_KP_ANG);
		else if (at_rest(m))
			return NBV_OK;
		if ((rc = command(m, 0.0, w)) != NBV_OK)
			return rc;
		if ((rc = sample(m)) != NBV_OK)
			return rc;
	}
}

int motion_rotate_by(const struct base *b, const struct motion_limits *lim, double delta_rad,
		     struct motion_stats *st)
{
	struct motion_stats local;
	struct mctx m;
	if (!st)
		st = &local;
	if (!isfinite(delta_rad)) {
		memset(st, 0, sizeof *st);
		return NBV_EINVAL;
	}
	int rc = begin(&m, b, lim, st);
	if (rc != NBV_OK)
		return rc;
	return rotate_loop(&m, m.heading_u + delta_rad);
}

/* One odometry sample between moves; on failure stop the base and say why in st. */
static int read_or_stop(const struct base *b, const struct motion_limits *lim, struct base_odom *od,
			struct motion_stats *st)
{
	int rc = base_read_odom(b, od, lim->odom_timeout_ms);
	if (rc != NBV_OK) {
		if (base_quick_stop(b) != NBV_OK)
			(void)base_set_velocity(b, 0.0, 0.0); /* a base without quick stop */
		st->stopped_by = rc;
		st->why = MOTION_BASE_ERROR;
	}
	return rc;
}

int motion_rotate_to(const struct base *b, const struct motion_limits *lim, double heading_rad,
		     struct motion_stats *st)
{
	struct motion_stats local;
	if (!st)
		st = &local;
	memset(st, 0, sizeof *st);
	if (!b || !limits_ok(lim) || !isfinite(heading_rad))
		return NBV_EINVAL;
	/* One sample to know where we are; rotate_by then closes the loop. */
	struct base_odom od;
	int rc = read_or_stop(b, lim, &od, st);
	if (rc != NBV_OK)
		return rc;
	return motion_rotate_by(b, lim, geom_angle_diff(heading_rad, od.pose.theta), st);
}

/*
 * Drive along a line from p0 and hold it: heading back to the line's, and steering against
 * the lateral offset in the direction of travel. to_point: the line ends at m->pts[m->leg],
 * re-read every cycle (the watch may move it); otherwise it runs dist_m along p0's heading
 * (negative: backwards). Bounded by sample(); a watched move brakes when its watch asks.
 */
static int line_loop(struct mctx *m, bool to_point, double dist_m)
{
	const struct motion_limits *lim = m->lim;
	const struct pose2 p0 = m->od.pose;
	int rc;
	for (;;) {
		if (m->protect)
			return protective_stop(m);
		double ux = cos(p0.theta), uy = sin(p0.theta), len = dist_m, ref = p0.theta;
		if (to_point) {
			struct vec2 t = m->pts[m->leg];
			double lx = t.x - p0.x, ly = t.y - p0.y;
			len = hypot(lx, ly);
			if (len > 1e-9) {
				ux = lx / len;
				uy = ly / len;
			}
			ref = atan2(uy, ux);
		}
		double dx = m->od.pose.x - p0.x, dy = m->od.pose.y - p0.y;
		double along = dx * ux + dy * uy;
		double lateral = -dx * uy + dy * ux; /* left of the line is positive */
		double rem = len - along;
		double v = 0.0, w = 0.0;
		if (fabs(rem) > lim->pos_tol_m) {
			v = profile(rem, lim->v_max_mps, lim->acc_max_mps2, MOTION_KP_LIN);
			double sgn = v >= 0 ? 1.0 : -1.0;
			w = MOTION_K_HEADING * geom_angle_diff(ref, m->od.pose.theta) -
			    MOTION_K_LATERAL * lateral * sgn;
		} else if (at_rest(m)) {
			return NBV_OK;
		}
		if ((rc = command(m, v, w)) != NBV_OK)
			return rc;
		if ((rc = sample(m)) != NBV_OK)
			return rc;
	}
}

int motion_drive(const struct base *b, const struct motion_limits *lim, double dist_m,
		 struct motion_stats *st)
{
	struct motion_stats local;
	struct mctx m;
	if (!st)
		st = &local;
	if (!isfinite(dist_m)) {
		memset(st, 0, sizeof *st);
		return NBV_EINVAL;
	}
	int rc = begin(&m, b, lim, st);
	if (rc != NBV_OK)
		return rc;
	return line_loop(&m, false, dist_m);
}

/* Rotate in place to the odometry heading, watched (turning). */
static int rotate_watched(const struct base *b, const struct motion_limits *lim, double heading_rad,
			  const struct mctx *w, struct motion_stats *st)
{
	struct mctx m;
	struct mctx wc = *w;
	wc.driving = false;
	int rc = begin_w(&m, b, lim, st, &wc);
	if (rc != NBV_OK)
		return rc;
	return rotate_loop(&m, m.heading_u + geom_angle_diff(heading_rad, m.od.pose.theta));
}

/* Drive along the line from where the leg starts to pts[leg] (line_loop). */
static int drive_leg(const struct base *b, const struct motion_limits *lim, const struct mctx *w,
		     struct motion_stats *st)
{
	struct mctx m;
	struct mctx wc = *w;
	wc.driving = true;
	int rc = begin_w(&m, b, lim, st, &wc);
	if (rc != NBV_OK)
		return rc;
	return line_loop(&m, true, 0.0);
}

/* Accumulate a sub-move's stats into the whole move's. */
static void add_stats(struct motion_stats *sum, const struct motion_stats *part, bool first)
{
	if (first)
		sum->t_start_s = part->t_start_s;
	sum->cycles += part->cycles;
	sum->t_end_s = part->t_end_s;
	sum->path_m += part->path_m;
	sum->turned_rad += part->turned_rad;
	sum->last = part->last;
	sum->stopped_by = part->stopped_by;
	sum->why = part->why;
}

int motion_goto(const struct base *b, const struct motion_limits *lim, struct vec2 target,
		struct motion_stats *st)
{
	return motion_follow(b, lim, &target, 1, st);
}

int motion_follow_watch(const struct base *b, const struct motion_limits *lim, struct vec2 *pts,
			size_t n, const struct motion_watch *w, struct motion_stats *st)
{
	struct motion_stats local, part;
	if (!st)
		st = &local;
	memset(st, 0, sizeof *st);
	if (!b || !limits_ok(lim) || (!pts && n) || n > MOTION_MAX_LEGS || (w && !w->fn))
		return NBV_EINVAL;
	struct mctx wc;
	memset(&wc, 0, sizeof wc);
	wc.watch = w;
	wc.pts = pts;
	wc.n = n;
	bool first = true;
	for (size_t i = 0; i < n; i++) {
		if (!isfinite(pts[i].x) || !isfinite(pts[i].y))
			return NBV_EINVAL;
		wc.leg = i;
		struct base_odom od;
		int rc = read_or_stop(b, lim, &od, st);
		if (rc != NBV_OK)
			return rc;
		double dx = pts[i].x - od.pose.x, dy = pts[i].y - od.pose.y;
		if (hypot(dx, dy) <= lim->pos_tol_m)
			continue;
		rc = rotate_watched(b, lim, atan2(dy, dx), &wc, &part);
		add_stats(st, &part, first);
		first = false;
		if (rc != NBV_OK)
			return rc;
		rc = drive_leg(b, lim, &wc, &part);
		add_stats(st, &part, false);
		if (rc != NBV_OK)
			return rc;
	}
	return NBV_OK;
}

int motion_follow(const struct base *b, const struct motion_limits *lim, const struct vec2 *pts,
		  size_t n, struct motion_stats *st)
{
	/* Without a watch nothing moves the points; the loop takes a copy it may own. */
	struct vec2 copy[MOTION_MAX_LEGS];
	if (pts && n <= MOTION_MAX_LEGS)
		memcpy(copy, pts, n * sizeof *pts);
	return motion_follow_watch(b, lim, pts ? copy : NULL, n, NULL, st);
}

int motion_halt(const struct base *b, const struct motion_limits *lim, struct motion_stats *st)
{
	struct motion_stats local;
	struct mctx m;
	if (!st)
		st = &local;
	int rc = begin(&m, b, lim, st);
	if (rc != NBV_OK)
		return rc;
	for (;;) {
		if (m.v_cmd == 0.0 && m.w_cmd == 0.0 && at_rest(&m))
			return NBV_OK;
		if ((rc = command(&m, 0.0, 0.0)) != NBV_OK)
			return rc;
		if ((rc = sample(&m)) != NBV_OK)
			return rc;
	}
}

int motion_wait_rest(const struct base *b, const struct motion_limits *lim, double max_s,
		     struct motion_stats *st)
{
	struct motion_stats local;
	if (!st)
		st = &local;
	memset(st, 0, sizeof *st);
	if (!b || !limits_ok(lim) || !(max_s > 0) || !isfinite(max_s))
		return NBV_EINVAL;
	double cap = max_s * MOTION_MAX_RATE_HZ + 16.0;
	uint32_t cycles = cap > 4e9 ? 4000000000u : (uint32_t)cap;
	struct base_odom od, prev;
	for (uint32_t k = 0; k < cycles; k++) {
		int rc = base_read_odom(b, &od, lim->odom_timeout_ms);
		if (rc != NBV_OK)
			return rc;
		if (k == 0)
			st->t_start_s = od.t_s;
		else
			st->path_m += hypot(od.pose.x - prev.pose.x, od.pose.y - prev.pose.y);
		prev = od;
		st->cycles++;
		st->last = od;
		st->t_end_s = od.t_s;
		if (fabs(od.v_mps) < MOTION_REST_MPS && fabs(od.omega_radps) < MOTION_REST_RADPS)
			return NBV_OK;
		if (od.t_s - st->t_start_s > max_s)
			break;
	}
	return NBV_ETIMEDOUT;
}
