#include "sim/textio.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"

#define POINTS_LINE_MAX 1024u

static void set_diag(struct sim_diag *d, const char *file, unsigned line, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));

static void set_diag(struct sim_diag *d, const char *file, unsigned line, const char *fmt, ...)
{
	if (!d)
		return;
	snprintf(d->file, sizeof(d->file), "%s", file ? file : "<buffer>");
	d->line = line;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(d->reason, sizeof(d->reason), fmt, ap);
	va_end(ap);
}

int sim_flaser_angles(unsigned n, double *start_rad, double *step_rad)
{
	if (n == 0 || n > SCAN_MAX_BEAMS || !start_rad || !step_rad)
		return NBV_EINVAL;
	double step_deg;
	if (n == 101 || n == 201 || n == 401)
		step_deg = 100.0 / (double)(n - 1);
	else if (n % 2 == 0)
		step_deg = 180.0 / (double)n;
	else
		step_deg = n > 1 ? 180.0 / (double)(n - 1) : 0.0;
	*step_rad = geom_deg2rad(step_deg);
	*start_rad = -0.5 * (double)(n - 1) * *step_rad;
	return NBV_OK;
}

int sim_flaser_format(char *buf, size_t len, const struct scan *s, double nodata_m,
		      struct pose2 laser, struct pose2 odom, double t_s, const char *host)
{
	if (!buf || !s || s->n_beams == 0 || s->n_beams > SCAN_MAX_BEAMS || len == 0)
		return NBV_EINVAL;
	int k = snprintf(buf, len, "FLASER %u", (unsigned)s->n_beams);
	if (k < 0 || (size_t)k >= len)
		return NBV_EFULL;
	size_t pos = (size_t)k;
	for (unsigned i = 0; i < s->n_beams; i++) {
		bool has = s->status[i] == SCAN_BEAM_OK || s->status[i] == SCAN_BEAM_OUT_OF_RANGE;
		k = snprintf(buf + pos, len - pos, " %.3f", has ? s->range_m[i] : nodata_m);
		if (k < 0 || (size_t)k >= len - pos)
			return NBV_EFULL;
		pos += (size_t)k;
	}
	k = snprintf(buf + pos, len - pos, " %.6f %.6f %.6f %.6f %.6f %.6f %.6f %s %.6f\n", laser.x,
		     laser.y, laser.theta, odom.x, odom.y, odom.theta, t_s,
		     host && *host ? host : "nbv", t_s);
	if (k < 0 || (size_t)k >= len - pos)
		return NBV_EFULL;
	return (int)(pos + (size_t)k);
}

/* Next whitespace-separated token of [p, end), or NULL. */
static const char *next_tok(const char **p, const char *end, size_t *tlen)
{
	const char *s = *p;
	while (s < end && (*s == ' ' || *s == '\t' || *s == '\r' || *s == '\n'))
		s++;
	if (s >= end)
		return NULL;
	const char *e = s;
	while (e < end && *e != ' ' && *e != '\t' && *e != '\r' && *e != '\n')
		e++;
	*tlen = (size_t)(e - s);
	*p = e;
	return s;
}

/* A finite decimal number filling the whole token. */
static int tok_num(const char *t, size_t n, double *v)
{
	char tmp[64];
	if (n == 0 || n >= sizeof(tmp))
		return -1;
	memcpy(tmp, t, n);
	tmp[n] = '\0';
	char *end;
	errno = 0;
	double x = strtod(tmp, &end);
	if (*end != '\0' || errno == ERANGE || !isfinite(x))
		return -1;
	*v = x;
	return 0;
}

int sim_flaser_parse(const char *line, size_t len, double r_max_m, double nodata_m,
		     struct sim_flaser *out, struct sim_diag *diag)
{
	if (!line || !out || !(r_max_m > 0.0) || !(nodata_m > 0.0)) {
		set_diag(diag, NULL, 0, "bad arguments");
		return NBV_EINVAL;
	}
	if (len > SIM_FLASER_LINE_MAX) {
		set_diag(diag, NULL, 0, "line longer than %u bytes", SIM_FLASER_LINE_MAX);
		return NBV_EPARSE;
	}
	if (memchr(line, '\0', len)) {
		set_diag(diag, NULL, 0, "NUL byte in line");
		return NBV_EPARSE;
	}
	const char *p = line, *end = line + len;
	size_t tl;
	const char *t = next_tok(&p, end, &tl);
	if (!t || tl != 6 || memcmp(t, "FLASER", 6) != 0) {
		set_diag(diag, NULL, 0, "not a FLASER line");
		return NBV_EUNSUP;
	}
	double v;
	t = next_tok(&p, end, &tl);
	if (!t || tok_num(t, tl, &v) || v != floor(v) || v < 1.0 || v > (double)SCAN_MAX_BEAMS) {
		set_diag(diag, NULL, 0, "beam count missing or not in 1..%u", SCAN_MAX_BEAMS);
		return NBV_EPARSE;
	}
	unsigned n = (unsigned)v;
	memset(out, 0, sizeof(*out));
	struct scan *s = &out->scan;
	s->n_beams = (uint16_t)n;
	sim_flaser_angles(n, &s->start_rad, &s->step_rad);
	s->r_max_m = r_max_m;
	memset(s->status, SCAN_BEAM_NO_ECHO, sizeof(s->status));
	for (unsigned i = 0; i < n; i++) {
		t = next_tok(&p, end, &tl);
		if (!t || tok_num(t, tl, &v)) {
			set_diag(diag, NULL, 0,
				 t ? "range %u is not a number" : "only %u of the ranges",
				 i + (t ? 1u : 0u));
			return NBV_EPARSE;
		}
		if (v >= nodata_m - 1e-9) {
			s->status[i] = SCAN_BEAM_NO_ECHO;
		} else if (v <= 0.0) {
			s->status[i] = SCAN_BEAM_ERROR;
		} else {
			s->range_m[i] = v;
			s->status[i] = v > r_max_m ? SCAN_BEAM_OUT_OF_RANGE : SCAN_BEAM_OK;
		}
	}
	double f[7];
	for (int k = 0; k < 7; k++) {
		t = next_tok(&p, end, &tl);
		if (!t || tok_num(t, tl, &f[k])) {
			set_diag(diag, NULL, 0, "pose/time field %d missing or not a number",
				 k + 1);
			return NBV_EPARSE;
		}
	}
	out->laser = pose_make(f[0], f[1], f[2]);
	out->odom = pose_make(f[3], f[4], f[5]);
	out->ipc_t_s = f[6];
	t = next_tok(&p, end, &tl);
	if (!t) {
		set_diag(diag, NULL, 0, "host name missing");
		return NBV_EPARSE;
	}
	size_t hl = tl < SIM_FLASER_HOST_MAX - 1 ? tl : SIM_FLASER_HOST_MAX - 1;
	memcpy(out->host, t, hl);
	out->host[hl] = '\0';
	t = next_tok(&p, end, &tl);
	if (!t || tok_num(t, tl, &out->logger_t_s)) {
		set_diag(diag, NULL, 0, "logger timestamp missing or not a number");
		return NBV_EPARSE;
	}
	if (next_tok(&p, end, &tl)) {
		set_diag(diag, NULL, 0, "extra fields after the logger timestamp");
		return NBV_EPARSE;
	}
	s->t_s = out->logger_t_s;
	return NBV_OK;
}

int sim_points_parse(const char *buf, size_t len, const char *file, struct vec2 *xy, double *third,
		     size_t cap, size_t *n, struct sim_diag *diag)
{
	if (!buf || !n || (cap && !xy)) {
		set_diag(diag, file, 0, "bad arguments");
		return NBV_EINVAL;
	}
	*n = 0;
	unsigned lineno = 0;
	size_t pos = 0;
	while (pos < len) {
		lineno++;
		size_t e = pos;
		while (e < len && buf[e] != '\n')
			e++;
		const char *p = buf + pos, *end = buf + e;
		pos = e + 1;
		if ((size_t)(end - p) > POINTS_LINE_MAX) {
			set_diag(diag, file, lineno, "line longer than %u bytes", POINTS_LINE_MAX);
			return NBV_EPARSE;
		}
		if (memchr(p, '\0', (size_t)(end - p))) {
			set_diag(diag, file, lineno, "NUL byte in line");
			return NBV_EPARSE;
		}
		const char *hash = memchr(p, '#', (size_t)(end - p));
		if (hash)
			end = hash;
		double col[3] = {0.0, 0.0, 0.0};
		int nc = 0;
		size_t tl;
		const char *t;
		while ((t = next_tok(&p, end, &tl)) != NULL) {
			double v;
			if (tok_num(t, tl, &v)) {
				set_diag(diag, file, lineno, "column %d is not a number", nc + 1);
				return NBV_EPARSE;
			}
			if (nc < 3)
				col[nc] = v;
			nc++;
		}
		if (nc == 0)
			continue;
		if (nc < 2) {
			set_diag(diag, file, lineno, "expected at least 2 numbers, got %d", nc);
			return NBV_EPARSE;
		}
		if (*n >= cap) {
			set_diag(diag, file, lineno, "more than %zu points", cap);
			return NBV_EFULL;
		}
		xy[*n].x = col[0];
		xy[*n].y = col[1];
		if (third)
			third[*n] = col[2];
		(*n)++;
	}
	return NBV_OK;
}
