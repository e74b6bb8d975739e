/* Minimal JSON writer (see jsonw.h). */
#include "firmware/jsonw.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"

void jw_init(struct jsonw *w, char *buf, size_t cap)
{
	memset(w, 0, sizeof *w);
	w->buf = buf;
	w->cap = cap;
	w->first[0] = true;
	w->err = (buf && cap) ? NBV_OK : NBV_EFULL;
}

static void put(struct jsonw *w, const char *s, size_t n)
{
	if (w->err != NBV_OK)
		return;
	if (w->cap - w->len <= n) { /* keep one byte for the NUL */
		w->err = NBV_EFULL;
		return;
	}
	memcpy(w->buf + w->len, s, n);
	w->len += n;
}

static void putf(struct jsonw *w, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void putf(struct jsonw *w, const char *fmt, ...)
{
	if (w->err != NBV_OK)
		return;
	char tmp[64];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(tmp, sizeof tmp, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof tmp) {
		w->err = NBV_EINVAL;
		return;
	}
	put(w, tmp, (size_t)n);
}

static void put_string(struct jsonw *w, const char *s)
{
	put(w, "\"", 1);
	for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
		switch (*p) {
		case '"': put(w, "\\\"", 2); break;
		case '\\': put(w, "\\\\", 2); break;
		case '\n': put(w, "\\n", 2); break;
		case '\r': put(w, "\\r", 2); break;
		case '\t': put(w, "\\t", 2); break;
		default:
			if (*p < 0x20)
				putf(w, "\\u%04x", (unsigned)*p);
			else
				put(w, (const char *)p, 1);
		}
	}
	put(w, "\"", 1);
}

/* Comma and key before a value; checks that keys are used exactly inside objects. */
static void prefix(struct jsonw *w, const char *key)
{
	if (w->err != NBV_OK)
		return;
	bool in_obj = w->depth > 0 && w->close[w->depth] == '}';
	if (in_obj != (key != NULL) || (w->depth == 0 && !w->first[0])) {
		w->err = NBV_EINVAL;
		return;
	}
	if (!w->first[w->depth])
		put(w, ",", 1);
	w->first[w->depth] = false;
	if (key) {
		put_string(w, key);
		put(w, ":", 1);
	}
}

static void open_c(struct jsonw *w, const char *key, char open, char close)
{
	prefix(w, key);
	if (w->err != NBV_OK)
		return;
	if (w->depth >= JSONW_MAX_DEPTH) {
		w->err = NBV_EINVAL;
		return;
	}
	put(w, &open, 1);
	w->depth++;
	w->first[w->depth] = true;
	w->close[w->depth] = close;
}

void jw_obj(struct jsonw *w, const char *key)
{
	open_c(w, key, '{', '}');
}

void jw_arr(struct jsonw *w, const char *key)
{
	open_c(w, key, '[', ']');
}

void jw_end(struct jsonw *w)
{
	if (w->err != NBV_OK)
		return;
	if (w->depth == 0) {
		w->err = NBV_EINVAL;
		return;
	}
	put(w, &w->close[w->depth], 1);
	w->depth--;
}

void jw_num(struct jsonw *w, const char *key, double v)
{
	prefix(w, key);
	if (!isfinite(v))
		put(w, "null", 4);
	else
		putf(w, "%.10g", v);
}

void jw_fixed(struct jsonw *w, const char *key, double v, int decimals)
{
	prefix(w, key);
	if (!isfinite(v))
		put(w, "null", 4);
	else if (fabs(v) >= 1e15) /* %f would print every digit */
		putf(w, "%.10g", v);
	else
		putf(w, "%.*f", decimals < 0 ? 0 : decimals > 12 ? 12 : decimals, v);
}

void jw_int(struct jsonw *w, const char *key, long long v)
{
	prefix(w, key);
	putf(w, "%lld", v);
}

void jw_bool(struct jsonw *w, const char *key, bool v)
{
	prefix(w, key);
	put(w, v ? "true" : "false", v ? 4 : 5);
}

void jw_str(struct jsonw *w, const char *key, const char *s)
{
	prefix(w, key);
	if (s)
		put_string(w, s);
	else
		put(w, "null", 4);
}

void jw_null(struct jsonw *w, const char *key)
{
	prefix(w, key);
	put(w, "null", 4);
}

long jw_finish(struct jsonw *w)
{
	if (w->err == NBV_OK && (w->depth != 0 || w->first[0]))
		w->err = NBV_EINVAL;
	if (w->err != NBV_OK)
		return w->err;
	w->buf[w->len] = '\0';
	return (long)w->len;
}
