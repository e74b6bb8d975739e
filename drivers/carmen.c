#include "drivers/carmen.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"

#define CARMEN_MAX_TOKENS (SCAN_MAX_BEAMS + 12u) /* FLASER n ranges + 9 fields + slack */

struct tokens {
	const char *start[CARMEN_MAX_TOKENS];
	size_t len[CARMEN_MAX_TOKENS];
	unsigned n;
	int overflow;
};

static int is_blank(char c)
{
	return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}

static void tokenize(const char *line, size_t len, struct tokens *t)
{
	t->n = 0;
	t->overflow = 0;
	size_t i = 0;
	while (i < len) {
		while (i < len && is_blank(line[i]))
			i++;
		if (i >= len)
			break;
		size_t b = i;
		while (i < len && !is_blank(line[i]) && line[i] != '\0')
			i++;
		if (t->n == CARMEN_MAX_TOKENS) {
			t->overflow = 1;
			return;
		}
		t->start[t->n] = line + b;
		t->len[t->n] = i - b;
		t->n++;
		if (i < len && line[i] == '\0')
			break;
	}
}

static int tok_is(const struct tokens *t, unsigned k, const char *word)
{
	size_t n = strlen(word);
	return k < t->n && t->len[k] == n && memcmp(t->start[k], word, n) == 0;
}

/* A finite number filling the whole token. */
static int tok_num(const struct tokens *t, unsigned k, double *out)
{
	char buf[64];
	if (k >= t->n || t->len[k] == 0 || t->len[k] >= sizeof(buf))
		return 0;
	memcpy(buf, t->start[k], t->len[k]);
	buf[t->len[k]] = '\0';
	char *end = NULL;
	double v = strtod(buf, &end);
	if (end != buf + t->len[k] || !isfinite(v))
		return 0;
	*out = v;
	return 1;
}

static void tok_copy(const struct tokens *t, unsigned k, char *dst, size_t cap)
{
	size_t n = t->len[k] < cap - 1 ? t->len[k] : cap - 1;
	memcpy(dst, t->start[k], n);
	dst[n] = '\0';
}

/* Record why the line was refused; evaluates to NBV_EPARSE. */
#define FAIL(out, ...) (snprintf((out)->err, sizeof((out)->err), __VA_ARGS__), NBV_EPARSE)

static int parse_pose(const struct tokens *t, unsigned k, struct pose2 *p)
{
	double x, y, th;
	if (!tok_num(t, k, &x) || !tok_num(t, k + 1, &y) || !tok_num(t, k + 2, &th))
		return 0;
	*p = pose_make(x, y, th);
	return 1;
}

static int parse_flaser(const struct tokens *t, struct carmen_record *out)
{
	struct carmen_laser *l = &out->u.laser;
	double nd;
	if (!tok_num(t, 1, &nd) || nd != floor(nd) || nd < 1.0 || nd > (double)SCAN_MAX_BEAMS)
		return FAIL(out, "FLASER: beam count must be 1..%u", SCAN_MAX_BEAMS);
	unsigned n = (unsigned)nd;
	if (t->overflow || t->n != n + 11u)
		return FAIL(out, "FLASER: %u beams need %u fields", n, n + 11u);
	l->n_beams = n;
	for (unsigned i = 0; i < n; i++) {
		if (!tok_num(t, 2 + i, &l->range_m[i]))
			return FAIL(out, "FLASER: range %u of %u is not a number", i + 1, n);
	}
	unsigned k = 2 + n;
	if (!parse_pose(t, k, &l->pose) || !parse_pose(t, k + 3, &l->odom_pose))
		return FAIL(out, "FLASER: bad pose field after %u ranges", n);
	if (!tok_num(t, k + 6, &l->ipc_t_s) || !tok_num(t, k + 8, &l->logger_t_s))
		return FAIL(out, "FLASER: bad timestamp (field %u or %u)", k + 7, k + 9);
	tok_copy(t, k + 7, l->host, sizeof(l->host));
	return CARMEN_FLASER;
}

static int parse_odom(const struct tokens *t, struct carmen_record *out)
{
	struct carmen_odom *o = &out->u.odom;
	if (t->n != 10)
		return FAIL(out, "ODOM: needs 10 fields, got %u", t->n);
	if (!parse_pose(t, 1, &o->pose) || !tok_num(t, 4, &o->tv_mps) ||
	    !tok_num(t, 5, &o->rv_radps) || !tok_num(t, 6, &o->accel_mps2) ||
	    !tok_num(t, 7, &o->ipc_t_s) || !tok_num(t, 9, &o->logger_t_s))
		return FAIL(out, "ODOM: a numeric field is not a number");
	tok_copy(t, 8, o->host, sizeof(o->host));
	return CARMEN_ODOM;
}

int carmen_parse_line(const char *line, size_t len, struct carmen_record *out)
{
	struct tokens t; /* ~7 KB on the stack */
	out->err[0] = '\0';
	out->kind = CARMEN_OTHER;
	if (len > CARMEN_LINE_MAX)
		return FAIL(out, "line longer than %u bytes", CARMEN_LINE_MAX);
	tokenize(line, len, &t);
	if (t.n == 0 || t.start[0][0] == '#')
		return CARMEN_OTHER;
	int r = CARMEN_OTHER;
	if (tok_is(&t, 0, "FLASER"))
		r = parse_flaser(&t, out);
	else if (tok_is(&t, 0, "ODOM"))
		r = parse_odom(&t, out);
	if (r >= 0)
		out->kind = (enum carmen_kind)r;
	return r;
}

int carmen_laser_to_scan(const struct carmen_laser *l, double max_range_m, double r_max_m,
			 struct scan *s)
{
	if (l->n_beams < 2 || l->n_beams > SCAN_MAX_BEAMS || !(r_max_m > 0.0))
		return NBV_EINVAL;
	double span_deg = l->n_beams == 180 ? 179.0 : l->n_beams == 360 ? 179.5 : 180.0;
	memset(s, 0, sizeof(*s));
	s->n_beams = (uint16_t)l->n_beams;
	s->start_rad = -GEOM_PI / 2.0;
	s->step_rad = geom_deg2rad(span_deg) / (double)(l->n_beams - 1);
	s->r_max_m = r_max_m;
	s->t_s = l->logger_t_s;
	for (unsigned i = 0; i < l->n_beams; i++) {
		double r = l->range_m[i];
		s->range_m[i] = r;
		if (!(r > 0.0) || !isfinite(r) || r >= max_range_m)
			s->status[i] = SCAN_BEAM_NO_ECHO;
		else if (r > r_max_m)
			s->status[i] = SCAN_BEAM_OUT_OF_RANGE;
		else
			s->status[i] = SCAN_BEAM_OK;
	}
	return NBV_OK;
}

int carmen_format_flaser(const struct scan *s, struct pose2 pose, double t_s, double max_range_m,
			 const char *host, char *buf, size_t cap)
{
	size_t k = 0;
	int w = snprintf(buf, cap, "FLASER %u", (unsigned)s->n_beams);
	if (w < 0 || (size_t)w >= cap)
		return NBV_EFULL;
	k = (size_t)w;
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS; i++) {
		double r = scan_beam_valid(s, i) ? s->range_m[i] : max_range_m;
		w = snprintf(buf + k, cap - k, " %.3f", r);
		if (w < 0 || (size_t)w >= cap - k)
			return NBV_EFULL;
		k += (size_t)w;
	}
	w = snprintf(buf + k, cap - k, " %.6f %.6f %.6f %.6f %.6f %.6f %.6f %s %.6f", pose.x,
		     pose.y, pose.theta, pose.x, pose.y, pose.theta, t_s, host ? host : "nbvsim",
		     t_s);
	if (w < 0 || (size_t)w >= cap - k)
		return NBV_EFULL;
	return (int)(k + (size_t)w);
}
