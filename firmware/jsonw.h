/*
 * A tiny JSON writer into a caller-provided buffer (run.jsonl records, summary.json).
 * Commas and nesting are tracked, strings are escaped (RFC 8259), non-finite numbers
 * become null (JSON has no NaN). Overflow is sticky: once the buffer is full every call
 * is a no-op and jw_finish() reports NBV_EFULL, so a record is never cut silently.
 *
 * Usage: jw_init(&w, buf, cap); jw_obj(&w, NULL); jw_num(&w, "x", 1.5); jw_end(&w);
 * Keys are given with each value inside an object and must be NULL inside an array.
 */
#ifndef NBV_JSONW_H
#define NBV_JSONW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define JSONW_MAX_DEPTH 16u /* deepest nesting of our records: step > candidates > item */

struct jsonw {
	char *buf;
	size_t cap, len;
	int err; /* NBV_OK, NBV_EFULL or NBV_EINVAL (misuse) */
	uint32_t depth;
	bool first[JSONW_MAX_DEPTH + 1]; /* no value yet at this level */
	char close[JSONW_MAX_DEPTH + 1]; /* '}' or ']' */
};

void jw_init(struct jsonw *w, char *buf, size_t cap);
void jw_obj(struct jsonw *w, const char *key);           /* begin an object */
void jw_arr(struct jsonw *w, const char *key);           /* begin an array */
void jw_end(struct jsonw *w);                            /* end the innermost object or array */
void jw_num(struct jsonw *w, const char *key, double v); /* %.10g, null if !finite */
void jw_fixed(struct jsonw *w, const char *key, double v, int decimals); /* %.*f */
void jw_int(struct jsonw *w, const char *key, long long v);
void jw_bool(struct jsonw *w, const char *key, bool v);
void jw_str(struct jsonw *w, const char *key, const char *s); /* NULL writes null */
void jw_null(struct jsonw *w, const char *key);

/*
 * Check that every container is closed and NUL-terminate. Returns the length (>= 0),
 * NBV_EFULL (buffer too small) or NBV_EINVAL (unbalanced or misused).
 */
long jw_finish(struct jsonw *w);

#endif
