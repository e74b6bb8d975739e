#include "firmware/match.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zlib.h>

#include "core/nbv_err.h"
#include "drivers/carmen.h"
#include "drivers/rosbag.h"
#include "firmware/atomic.h"

void match_params_default(struct match_params *p)
{
	memset(p, 0, sizeof(*p));
	p->r_max_m = 40.0;
	p->max_range_m = 80.0;
	icp_params_default(&p->icp, 8.0, 0.01); /* rejection from an 8 m scale: 0.8 m pairs */
}

void match_pose_error(struct pose2 e, struct pose2 r, double *err_m, double *err_rad)
{
	struct pose2 d = pose_between(r, e);
	*err_m = hypot(d.x, d.y);
	*err_rad = fabs(d.theta);
}

static double now_us(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec / 1e3;
}

/* Odometry motion of the robot expressed as motion of a laser mounted at (off, 0). */
static struct pose2 laser_motion(struct pose2 robot_rel, double off_m)
{
	struct pose2 l = pose_make(off_m, 0.0, 0.0);
	return pose_compose(pose_inverse(l), pose_compose(robot_rel, l));
}

static void match_one(struct match_run *run, struct pose2 guess, struct pose2 ref)
{
	struct match_pair *mp = &run->pair[run->n_pairs];
	struct icp_result res;
	/* the same match reps times, the fastest counts (the others lost the processor) */
	mp->time_us = INFINITY;
	for (unsigned r = 0; r < (run->p.reps > 0 ? run->p.reps : 1u); r++) {
		double t0 = now_us();
		icp_match_scans(&run->prev, &run->cur, guess, &run->p.icp, &run->ws, &res);
		double dt = now_us() - t0;
		mp->time_us = dt < mp->time_us ? dt : mp->time_us;
	}
	mp->odom = guess;
	mp->ref = ref;
	mp->valid = res.valid;
	mp->icp = res.valid ? res.t : guess;
	mp->iterations = res.iterations;
	mp->pairs = res.pairs;
	mp->residual_m = res.residual_m;
	run->n_pairs++;
}

/*
 * The reader-independent part of a run: odometry and laser records in log order. A
 * CARMEN log and a bag both come down to these (so `match --bag` on a converted log
 * gives the numbers `match --carmen` gives on the log).
 */
struct match_feed {
	struct pose2 odom, odom_prev, ref_prev;
	bool have_odom;
	double laser_off_m;
};

static void feed_init(struct match_run *run, struct match_feed *f)
{
	run->n_pairs = 0;
	run->n_scans = 0;
	run->err[0] = '\0';
	memset(f, 0, sizeof(*f));
	f->odom = f->odom_prev = f->ref_prev = pose_identity();
}

static void feed_odom(struct match_feed *f, struct pose2 odom)
{
	f->odom = odom;
	f->have_odom = true;
}

/*
 * One laser record; fan (may be NULL) overrides CARMEN's beam-angle convention with the
 * recorded one. NBV_OK, 1 when the pair limit is reached, NBV_EPARSE / NBV_EFULL with
 * run->err set ("where: why").
 */
static int feed_laser(struct match_run *run, struct match_feed *f, const struct carmen_laser *l,
		      const double fan[2], const char *where)
{
	struct pose2 odom_now = f->have_odom ? f->odom : l->odom_pose;
	struct scan *dst = run->n_scans == 0 ? &run->prev : &run->cur;
	if (carmen_laser_to_scan(l, run->p.max_range_m, run->p.r_max_m, dst) != NBV_OK) {
		snprintf(run->err, sizeof(run->err), "%s: laser scan with %u beams", where,
			 l->n_beams);
		return NBV_EPARSE;
	}
	if (fan) {
		dst->start_rad = fan[0];
		dst->step_rad = fan[1];
	}
	if (run->n_scans > 0) {
		if (run->n_pairs >= MATCH_MAX_PAIRS) {
			snprintf(run->err, sizeof(run->err),
				 "%s: more than %u scan pairs; the rest is ignored", where,
				 MATCH_MAX_PAIRS);
			return NBV_EFULL;
		}
		struct pose2 guess =
			laser_motion(pose_between(f->odom_prev, odom_now), f->laser_off_m);
		struct pose2 ref = pose_between(f->ref_prev, l->pose);
		match_one(run, guess, ref);
		unsigned k1 = run->n_pairs;
		run->traj[k1] = pose_compose(run->traj[k1 - 1], run->pair[k1 - 1].icp);
		run->traj_t[k1] = l->logger_t_s;
		run->prev = run->cur;
	} else {
		run->traj[0] = l->pose;
		run->traj_t[0] = l->logger_t_s;
	}
	run->n_scans++;
	f->odom_prev = odom_now;
	f->ref_prev = l->pose;
	return run->p.limit && run->n_pairs >= run->p.limit ? 1 : NBV_OK;
}

int match_reader_open(struct match_reader *r, const char *path, double max_range_m, double r_max_m)
{
	r->path = path;
	r->lineno = 0;
	r->odom = pose_identity();
	r->have_odom = false;
	r->laser_off_m = 0.0;
	r->max_range_m = max_range_m;
	r->r_max_m = r_max_m;
	r->err[0] = '\0';
	r->gz = gzopen(path, "rb");
	if (!r->gz) {
		snprintf(r->err, sizeof(r->err), "%s: cannot open", path);
		return NBV_ENOENT;
	}
	r->pos = (long)gztell((gzFile)r->gz);
	return NBV_OK;
}

void match_reader_close(struct match_reader *r)
{
	if (r->gz)
		gzclose((gzFile)r->gz);
	r->gz = NULL;
}

int match_reader_record(struct match_reader *r)
{
	char *line = r->line;
	while (gzgets((gzFile)r->gz, line, (int)sizeof(r->line))) {
		r->lineno++;
		size_t len = strlen(line);
		/* gzgets stops at a newline, never at a NUL: bytes beyond strlen are NULs. */
		long now = (long)gztell((gzFile)r->gz);
		if (r->pos >= 0 && now >= 0 && (size_t)(now - r->pos) != len) {
			snprintf(r->err, sizeof(r->err),
				 "%s:%u: NUL byte: binary data, not a CARMEN log", r->path,
				 r->lineno);
			return NBV_EPARSE;
		}
		r->pos = now;
		if (len == sizeof(r->line) - 1 && line[len - 1] != '\n') {
			snprintf(r->err, sizeof(r->err), "%s:%u: line longer than %u bytes",
				 r->path, r->lineno, CARMEN_LINE_MAX);
			return NBV_EPARSE;
		}
		if (strncmp(line, "PARAM robot_frontlaser_offset ", 30) == 0) {
			r->laser_off_m = strtod(line + 30, NULL);
			if (!isfinite(r->laser_off_m))
				r->laser_off_m = 0.0;
			continue;
		}
		int k = carmen_parse_line(line, len, &r->rec);
		if (k < 0) {
			snprintf(r->err, sizeof(r->err), "%s:%u: %s", r->path, r->lineno,
				 r->rec.err);
			return NBV_EPARSE;
		}
		if (k == CARMEN_ODOM) {
			r->odom = r->rec.u.odom.pose;
			r->have_odom = true;
		}
		if (k == CARMEN_ODOM || k == CARMEN_FLASER)
			return k;
	}
	/* the end, or a broken / cut gzip stream: never a silent partial log */
	int zerr = Z_OK;
	const char *msg = gzerror((gzFile)r->gz, &zerr);
	if (zerr != Z_OK && zerr != Z_STREAM_END) {
		snprintf(r->err, sizeof(r->err), "%s:%u: corrupt gzip stream: %s", r->path,
			 r->lineno, msg && msg[0] ? msg : "read error");
		return NBV_EPARSE;
	}
	return 0;
}

int match_reader_next(struct match_reader *r, struct scan *s, struct pose2 *odom, struct pose2 *ref,
		      double *t_s)
{
	for (;;) {
		int k = match_reader_record(r);
		if (k <= 0)
			return k;
		if (k != CARMEN_FLASER)
			continue;
		const struct carmen_laser *l = &r->rec.u.laser;
		if (carmen_laser_to_scan(l, r->max_range_m, r->r_max_m, s) != NBV_OK) {
			snprintf(r->err, sizeof(r->err), "%s:%u: FLASER with %u beams", r->path,
				 r->lineno, l->n_beams);
			return NBV_EPARSE;
		}
		struct pose2 o = r->have_odom ? r->odom : l->odom_pose;
		*odom = pose_compose(o, pose_make(r->laser_off_m, 0.0, 0.0));
		*ref = l->pose;
		*t_s = l->logger_t_s;
		return 1;
	}
}

int match_log(struct match_run *run, const char *path)
{
	static struct match_reader rd;
	struct match_feed f;
	feed_init(run, &f);
	int rc = match_reader_open(&rd, path, run->p.max_range_m, run->p.r_max_m);
	if (rc != NBV_OK) {
		snprintf(run->err, sizeof(run->err), "%s", rd.err);
		return rc;
	}
	for (;;) {
		int k = match_reader_record(&rd);
		if (k <= 0) {
			rc = k;
			if (k < 0)
				snprintf(run->err, sizeof(run->err), "%s", rd.err);
			break;
		}
		if (k == CARMEN_ODOM) {
			feed_odom(&f, rd.rec.u.odom.pose);
			continue;
		}
		f.laser_off_m = rd.laser_off_m;
		char where[200];
		snprintf(where, sizeof where, "%.180s:%u", path, rd.lineno);
		rc = feed_laser(run, &f, &rd.rec.u.laser, NULL, where);
		if (rc != NBV_OK) {
			rc = rc == 1 ? NBV_OK : rc;
			break;
		}
	}
	match_reader_close(&rd);
	return rc;
}

/* A LaserScan as the CARMEN laser record the pipeline takes: no echo as the logger's
 * maximum, errors as 0; the fan when it is not CARMEN's convention for that count. */
static bool scan_to_laser(const struct rosbag_scan *s, double max_range_m, struct carmen_laser *l,
			  double fan[2])
{
	memset(l, 0, sizeof(*l));
	l->n_beams = s->n;
	for (unsigned i = 0; i < s->n && i < SCAN_MAX_BEAMS; i++)
		l->range_m[i] = isnan(s->range_m[i])   ? 0.0
				: isinf(s->range_m[i]) ? max_range_m
						       : s->range_m[i];
	l->logger_t_s = l->ipc_t_s = rostime_s(s->stamp);
	double a0, da;
	if (carmen_beam_angles(s->n, &a0, &da) == NBV_OK && fabs(a0 - s->angle_min_rad) < 1e-6 &&
	    fabs(da - s->angle_inc_rad) < 1e-7)
		return false; /* float32 of CARMEN's fan: take it exactly */
	fan[0] = s->angle_min_rad;
	fan[1] = s->angle_inc_rad;
	return true;
}

int match_bag(struct match_run *run, const char *path, const struct match_topics *tp)
{
	static struct rosbag_reader rd;
	static struct rosbag_scan s;
	static struct carmen_laser l;
	struct match_feed f;
	feed_init(run, &f);
	int rc = rosbag_open(&rd, path, NULL, 0);
	if (rc != NBV_OK) {
		snprintf(run->err, sizeof(run->err), "%s", rd.err);
		return rc == NBV_ENOENT ? NBV_ENOENT : NBV_EPARSE;
	}
	struct pose2 ref = pose_identity(), tf_odom = pose_identity();
	bool have_ref = false, have_tf_odom = false;
	struct rosbag_msg m;
	uint64_t n = 0;
	while ((rc = rosbag_next(&rd, &m)) == 1) {
		n++;
		const char *topic = m.conn->topic, *type = m.conn->type;
		char where[160];
		snprintf(where, sizeof where, "%.80s: message %llu on %.50s", path,
			 (unsigned long long)n, topic);
		struct rostime t;
		struct pose2 p;
		int d = NBV_OK;
		if (strcmp(topic, tp->odom) == 0 || strcmp(topic, tp->ref) == 0) {
			bool is_odom = strcmp(topic, tp->odom) == 0;
			if (strcmp(type, "nav_msgs/Odometry") == 0)
				d = rosbag_decode_odom(m.data, m.len, &t, &p, NULL, 0);
			else if (strcmp(type, "geometry_msgs/PoseStamped") == 0)
				d = rosbag_decode_pose_stamped(m.data, m.len, &t, &p);
			else
				d = NBV_EUNSUP;
			if (d == NBV_EUNSUP) {
				snprintf(run->err, sizeof(run->err),
					 "%s: type %.40s, not Odometry/PoseStamped", where, type);
				rc = NBV_EPARSE;
				break;
			}
			if (d == NBV_OK && is_odom)
				feed_odom(&f, p);
			if (d == NBV_OK && !is_odom) {
				ref = p;
				have_ref = true;
			}
		} else if (strcmp(type, "tf2_msgs/TFMessage") == 0) {
			int k = rosbag_decode_tf(m.data, m.len, "base_link", "laser", &t, &p);
			if (k == 1)
				f.laser_off_m = p.x; /* a forward offset, as CARMEN's PARAM */
			k = k >= 0 ? rosbag_decode_tf(m.data, m.len, "odom", "base_link", &t, &p)
				   : k;
			if (k == 1) {
				tf_odom = p;
				have_tf_odom = true;
			}
			d = k < 0 ? k : NBV_OK;
		} else if (strcmp(topic, tp->scan) == 0) {
			if (strcmp(type, "sensor_msgs/LaserScan") != 0) {
				snprintf(run->err, sizeof(run->err),
					 "%s: type %.60s, not sensor_msgs/LaserScan", where, type);
				rc = NBV_EPARSE;
				break;
			}
			d = rosbag_decode_scan(m.data, m.len, &s);
			if (d == NBV_OK) {
				double fan[2];
				bool own = scan_to_laser(&s, run->p.max_range_m, &l, fan);
				if (!f.have_odom && have_tf_odom)
					l.odom_pose = tf_odom; /* odometry from tf */
				else if (!f.have_odom)
					l.odom_pose = have_ref ? ref : pose_identity();
				l.pose = have_ref ? ref : (f.have_odom ? f.odom : l.odom_pose);
				rc = feed_laser(run, &f, &l, own ? fan : NULL, where);
				if (rc != NBV_OK)
					break;
			}
		}
		if (d != NBV_OK) {
			snprintf(run->err, sizeof(run->err), "%s: malformed %.60s", where, type);
			rc = NBV_EPARSE;
			break;
		}
	}
	if (rc < 0 && rc != NBV_EFULL && !run->err[0])
		snprintf(run->err, sizeof(run->err), "%s", rd.err);
	rosbag_close(&rd);
	if (rc == 1 || rc == 0)
		rc = NBV_OK;
	if (rc == NBV_OK && run->n_scans == 0) {
		snprintf(run->err, sizeof(run->err), "%s: no sensor_msgs/LaserScan on %.100s", path,
			 tp->scan);
		return NBV_EPARSE;
	}
	return rc;
}

static int cmp_double(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

/* Quantile q of v[0..n) (sorts v). */
static double quantile(double *v, unsigned n, double q)
{
	if (n == 0)
		return NAN;
	qsort(v, n, sizeof(*v), cmp_double);
	double pos = q * (double)(n - 1);
	unsigned i = (unsigned)pos;
	double f = pos - (double)i;
	return i + 1 < n ? v[i] * (1.0 - f) + v[i + 1] * f : v[i];
}

static void error_stats(struct match_run *run, int use_icp, double *med_m, double *p95_m,
			double *med_deg, double *p95_deg, double *over)
{
	unsigned n = run->n_pairs, n_over = 0;
	for (unsigned i = 0; i < n; i++) {
		const struct match_pair *mp = &run->pair[i];
		match_pose_error(use_icp ? mp->icp : mp->odom, mp->ref, &run->err_m[i],
				 &run->err_rad[i]);
		n_over += run->err_m[i] > 0.1;
	}
	*over = n ? (double)n_over / (double)n : NAN;
	*med_m = quantile(run->err_m, n, 0.5);
	*p95_m = quantile(run->err_m, n, 0.95);
	*med_deg = geom_rad2deg(quantile(run->err_rad, n, 0.5));
	*p95_deg = geom_rad2deg(quantile(run->err_rad, n, 0.95));
}

void match_stats(struct match_run *run, struct match_stats *st)
{
	memset(st, 0, sizeof(*st));
	st->n_pairs = run->n_pairs;
	for (unsigned i = 0; i < run->n_pairs; i++)
		st->n_valid += run->pair[i].valid;
	error_stats(run, 1, &st->icp_med_m, &st->icp_p95_m, &st->icp_med_deg, &st->icp_p95_deg,
		    &st->icp_over_10cm);
	error_stats(run, 0, &st->odo_med_m, &st->odo_p95_m, &st->odo_med_deg, &st->odo_p95_deg,
		    &st->odo_over_10cm);
	double sum = 0.0;
	for (unsigned i = 0; i < run->n_pairs; i++) {
		run->err_m[i] = run->pair[i].time_us;
		sum += run->pair[i].time_us;
	}
	st->time_mean_us = run->n_pairs ? sum / run->n_pairs : NAN;
	st->time_med_us = quantile(run->err_m, run->n_pairs, 0.5);
	st->time_p95_us = quantile(run->err_m, run->n_pairs, 0.95);
}

int match_write_outputs(const struct match_run *run, const char *dir)
{
	static struct atomic_file f;
	char path[ATOMIC_PATH_MAX];
	snprintf(path, sizeof(path), "%s/traj.txt", dir);
	int rc = atomic_open(&f, path);
	if (rc != NBV_OK)
		return rc;
	atomic_printf(&f, "# nbvmap match: ICP trajectory of the laser\n# t_s x_m y_m theta_rad\n");
	for (unsigned i = 0; i <= run->n_pairs && run->n_scans > 0; i++)
		atomic_printf(&f, "%.6f %.6f %.6f %.6f\n", run->traj_t[i], run->traj[i].x,
			      run->traj[i].y, run->traj[i].theta);
	if ((rc = atomic_commit(&f)) != NBV_OK)
		return rc;
	snprintf(path, sizeof(path), "%s/pairs.txt", dir);
	if ((rc = atomic_open(&f, path)) != NBV_OK)
		return rc;
	atomic_printf(&f, "# nbvmap match: one line per consecutive scan pair (scan k in k-1)\n"
			  "# k valid iter pairs residual_m time_us odom_x odom_y odom_th icp_x "
			  "icp_y icp_th ref_x ref_y ref_th err_m err_deg\n");
	for (unsigned i = 0; i < run->n_pairs; i++) {
		const struct match_pair *mp = &run->pair[i];
		double em, er;
		match_pose_error(mp->icp, mp->ref, &em, &er);
		atomic_printf(&f,
			      "%u %d %u %u %.5f %.1f %.5f %.5f %.6f %.5f %.5f %.6f %.5f %.5f "
			      "%.6f %.5f %.4f\n",
			      i + 1, mp->valid, mp->iterations, mp->pairs, mp->residual_m,
			      mp->time_us, mp->odom.x, mp->odom.y, mp->odom.theta, mp->icp.x,
			      mp->icp.y, mp->icp.theta, mp->ref.x, mp->ref.y, mp->ref.theta, em,
			      geom_rad2deg(er));
	}
	return atomic_commit(&f);
}
