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
