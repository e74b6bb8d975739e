#include "drivers/carmen.h"

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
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
	char buf[CARMEN_NUM_MAX + 1];
	if (k >= t->n || t->len[k] == 0 || t->len[k] > CARMEN_NUM_MAX)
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

/* " (N beams need M fields, got K)" or "" when the count is right, for the reasons. */
static const char *count_note(const struct tokens *t, unsigned n_beams, unsigned need, char *buf,
			      size_t cap)
{
	buf[0] = '\0';
	if (t->overflow)
		snprintf(buf, cap, " (%u beams need %u fields, got more than %u)", n_beams, need,
			 t->n);
	else if (t->n != need && n_beams)
		snprintf(buf, cap, " (%u beams need %u fields, got %u)", n_beams, need, t->n);
	else if (t->n != need)
		snprintf(buf, cap, " (needs %u fields, got %u)", need, t->n);
	return buf;
}

/*
 * The fixed fields after the ranges, in reading order: numbers except the hostname
 * (HOST_FIELD), which goes to host. The first problem found is the reason.
 */
#define HOST_FIELD 7u
#define N_FIXED    9u

static int parse_fixed(const struct tokens *t, unsigned k0, const char *kind,
		       const char *const names[N_FIXED], unsigned n_beams, double v[N_FIXED],
		       char host[CARMEN_HOST_LEN], struct carmen_record *out)
{
	char note[64];
	unsigned need = k0 + N_FIXED;
	for (unsigned f = 0; f < N_FIXED; f++) {
		unsigned k = k0 + f;
		if (k >= t->n)
			return FAIL(out, "%s: %s missing%s", kind, names[f],
				    count_note(t, n_beams, need, note, sizeof(note)));
		if (f == HOST_FIELD)
			tok_copy(t, k, host, CARMEN_HOST_LEN);
		else if (!tok_num(t, k, &v[f]))
			return FAIL(out, "%s: %s is not a number%s", kind, names[f],
				    count_note(t, n_beams, need, note, sizeof(note)));
	}
	if (t->n != need || t->overflow)
		return FAIL(out, "%s: extra fields after logger_timestamp%s", kind,
			    count_note(t, n_beams, need, note, sizeof(note)));
	return 1;
}

static int parse_flaser(const struct tokens *t, struct carmen_record *out)
{
	static const char *const names[N_FIXED] = {
		"x",
		"y",
		"theta",
		"odom_x",
		"odom_y",
		"odom_theta",
		"ipc_timestamp",
		"hostname",
		"logger_timestamp",
	};
	struct carmen_laser *l = &out->u.laser;
	double nd;
	if (t->n < 2)
		return FAIL(out, "FLASER: beam count missing");
	if (!tok_num(t, 1, &nd) || nd != floor(nd) || nd < 1.0 || nd > (double)SCAN_MAX_BEAMS)
		return FAIL(out, "FLASER: beam count is not an integer in 1..%u", SCAN_MAX_BEAMS);
	unsigned n = (unsigned)nd;
	char note[64];
	l->n_beams = n;
	for (unsigned i = 0; i < n; i++) {
		if (2 + i >= t->n)
			return FAIL(out, "FLASER: only %u of %u ranges", i, n);
		if (!tok_num(t, 2 + i, &l->range_m[i]))
			return FAIL(out, "FLASER: range %u of %u is not a number%s", i + 1, n,
				    count_note(t, n, n + 2 + N_FIXED, note, sizeof(note)));
	}
	double v[N_FIXED];
	int r = parse_fixed(t, 2 + n, "FLASER", names, n, v, l->host, out);
	if (r < 0)
		return r;
	l->pose = pose_make(v[0], v[1], v[2]);
	l->odom_pose = pose_make(v[3], v[4], v[5]);
	l->ipc_t_s = v[6];
	l->logger_t_s = v[8];
	return CARMEN_FLASER;
}

static int parse_odom(const struct tokens *t, struct carmen_record *out)
{
	static const char *const names[N_FIXED] = {
		"x",
		"y",
		"theta",
		"tv",
		"rv",
		"accel",
		"ipc_timestamp",
		"hostname",
		"logger_timestamp",
	};
	struct carmen_odom *o = &out->u.odom;
	double v[N_FIXED];
	int r = parse_fixed(t, 1, "ODOM", names, 0, v, o->host, out);
	if (r < 0)
		return r;
	o->pose = pose_make(v[0], v[1], v[2]);
	o->tv_mps = v[3];
	o->rv_radps = v[4];
	o->accel_mps2 = v[5];
	o->ipc_t_s = v[6];
	o->logger_t_s = v[8];
	return CARMEN_ODOM;
}

int carmen_parse_line(const char *line, size_t len, struct carmen_record *out)
{
	struct tokens t; /* ~7 KB on the stack */
	out->err[0] = '\0';
	out->kind = CARMEN_OTHER;
	if (len > CARMEN_LINE_MAX)
		return FAIL(out, "line longer than %u bytes", CARMEN_LINE_MAX);
	/* A CARMEN log is text: a control byte means binary data (an embedded NUL ends the
	 * line here; a reader that sees one in a file says so, firmware/match.c). */
	for (size_t i = 0; i < len && line[i]; i++) {
		unsigned char c = (unsigned char)line[i];
		if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r' && c != '\v' && c != '\f') ||
		    c == 0x7F)
			return FAIL(out, "byte 0x%02X at column %zu: binary data, not a CARMEN log",
				    c, i + 1);
	}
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

int carmen_beam_angles(unsigned n, double *start_rad, double *step_rad)
{
	if (n < 2 || n > SCAN_MAX_BEAMS || !start_rad || !step_rad)
		return NBV_EINVAL;
	if (n == 101 || n == 201 || n == 401) {
		/* the arithmetic of scan_init_lms(100, res), so the layouts are equal */
		*step_rad = geom_deg2rad(100.0 / (double)(n - 1));
		*start_rad = -geom_deg2rad(100.0 / 2.0);
		return NBV_OK;
	}
	double span_deg = n == 180 ? 179.0 : n == 360 ? 179.5 : 180.0;
	*start_rad = -GEOM_PI / 2.0;
	*step_rad = geom_deg2rad(span_deg) / (double)(n - 1);
	return NBV_OK;
}

int carmen_laser_to_scan(const struct carmen_laser *l, double max_range_m, double r_max_m,
			 struct scan *s)
{
	double start, step;
	if (!l || !s || !(r_max_m > 0.0) || !(max_range_m > 0.0) ||
	    carmen_beam_angles(l->n_beams, &start, &step) != NBV_OK)
		return NBV_EINVAL;
	memset(s, 0, sizeof(*s));
	s->n_beams = (uint16_t)l->n_beams;
	s->start_rad = start;
	s->step_rad = step;
	s->r_max_m = r_max_m;
	s->t_s = l->logger_t_s;
	for (unsigned i = 0; i < l->n_beams; i++) {
		double r = l->range_m[i];
		if (!(r > 0.0) || !isfinite(r)) {
			s->status[i] = SCAN_BEAM_ERROR;
		} else if (r >= max_range_m) {
			s->status[i] = SCAN_BEAM_NO_ECHO;
		} else {
			s->range_m[i] = r;
			s->status[i] = r > r_max_m ? SCAN_BEAM_OUT_OF_RANGE : SCAN_BEAM_OK;
		}
	}
	return NBV_OK;
}

static int pose_finite(struct pose2 p)
{
	return isfinite(p.x) && isfinite(p.y) && isfinite(p.theta);
}

/* Append to buf[*k..cap); 0, or NBV_EFULL when it does not fit. */
static int put(char *buf, size_t cap, size_t *k, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));

static int put(char *buf, size_t cap, size_t *k, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	int w = vsnprintf(buf + *k, cap - *k, fmt, ap);
	va_end(ap);
	if (w < 0 || (size_t)w >= cap - *k)
		return NBV_EFULL;
	*k += (size_t)w;
	return 0;
}

int carmen_format_flaser(const struct scan *s, struct pose2 laser, struct pose2 odom, double t_s,
			 double max_range_m, const char *host, char *buf, size_t cap)
{
	if (!s || !buf || cap == 0 || s->n_beams == 0 || s->n_beams > SCAN_MAX_BEAMS ||
	    !pose_finite(laser) || !pose_finite(odom) || !isfinite(t_s) || !isfinite(max_range_m) ||
	    !(max_range_m > 0.0))
		return NBV_EINVAL;
	if (!host || !*host)
		host = "nbv";
	for (const char *c = host; *c; c++) {
		if (is_blank(*c))
			return NBV_EINVAL;
	}
	/* what does not fit a line the reader accepts is not written */
	if (cap > CARMEN_LINE_MAX + 1u)
		cap = CARMEN_LINE_MAX + 1u;
	size_t k = 0;
	if (put(buf, cap, &k, "FLASER %u", (unsigned)s->n_beams))
		return NBV_EFULL;
	for (unsigned i = 0; i < s->n_beams; i++) {
		double r = s->range_m[i];
		bool has =
			(s->status[i] == SCAN_BEAM_OK || s->status[i] == SCAN_BEAM_OUT_OF_RANGE) &&
			isfinite(r) && r > 0.0;
		double w = has ? r : s->status[i] == SCAN_BEAM_ERROR ? 0.0 : max_range_m;
		if (put(buf, cap, &k, " %.3f", w))
			return NBV_EFULL;
	}
	if (put(buf, cap, &k, " %.6f %.6f %.6f %.6f %.6f %.6f %.6f %s %.6f\n", laser.x, laser.y,
		laser.theta, odom.x, odom.y, odom.theta, t_s, host, t_s))
		return NBV_EFULL;
	return (int)k;
}
