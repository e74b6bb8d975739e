/*
 * A strict JSON (RFC 8259) validator for tests: one value, optional surrounding
 * whitespace, no trailing commas, no NaN/Infinity, strings with valid escapes and no
 * raw control characters. Used to check every run.jsonl line and summary.json.
 */
#ifndef NBV_TEST_JSON_CHECK_H
#define NBV_TEST_JSON_CHECK_H

#include <stdbool.h>
#include <stddef.h>

/* True when s[0..len) is exactly one valid JSON value. */
bool json_check(const char *s, size_t len);

/*
 * Find the value of "key" in the top-level object s (a valid JSON text). Returns a
 * pointer to the value's first character, or NULL. *vlen gets the value's length.
 */
const char *json_find_key(const char *s, size_t len, const char *key, size_t *vlen);

#endif
