/* Strict JSON validator (recursive descent, depth-bounded). */
#include "tests/support/json_check.h"

#include <string.h>

#define JSON_MAX_DEPTH 64

struct jp {
	const char *s;
	size_t n, i;
};

static void ws(struct jp *p)
{
	while (p->i < p->n && (p->s[p->i] == ' ' || p->s[p->i] == '\t' || p->s[p->i] == '\n' ||
			       p->s[p->i] == '\r'))
		p->i++;
}

static bool lit(struct jp *p, const char *w)
{
	size_t k = strlen(w);
	if (p->n - p->i < k || memcmp(p->s + p->i, w, k) != 0)
		return false;
	p->i += k;
	return true;
}

static bool digit(char c)
{
	return c >= '0' && c <= '9';
}

static bool number(struct jp *p)
{
	if (p->i < p->n && p->s[p->i] == '-')
		p->i++;
	if (p->i >= p->n)
		return false;
	if (p->s[p->i] == '0') {
		p->i++;
	} else if (digit(p->s[p->i])) {
		while (p->i < p->n && digit(p->s[p->i]))
			p->i++;
	} else {
		return false;
	}
	if (p->i < p->n && p->s[p->i] == '.') {
		p->i++;
		if (p->i >= p->n || !digit(p->s[p->i]))
			return false;
		while (p->i < p->n && digit(p->s[p->i]))
			p->i++;
	}
	if (p->i < p->n && (p->s[p->i] == 'e' || p->s[p->i] == 'E')) {
		p->i++;
		if (p->i < p->n && (p->s[p->i] == '+' || p->s[p->i] == '-'))
			p->i++;
		if (p->i >= p->n || !digit(p->s[p->i]))
			return false;
		while (p->i < p->n && digit(p->s[p->i]))
			p->i++;
	}
	return true;
}

static bool hex(char c)
{
	return digit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F');
}

static bool string(struct jp *p)
{
	if (p->i >= p->n || p->s[p->i] != '"')
		return false;
	p->i++;
	while (p->i < p->n) {
		unsigned char c = (unsigned char)p->s[p->i];
		if (c == '"') {
			p->i++;
			return true;
		}
		if (c < 0x20)
			return false;
		if (c == '\\') {
			p->i++;
			if (p->i >= p->n)
				return false;
			char e = p->s[p->i];
			if (e == 'u') {
				if (p->n - p->i < 5)
					return false;
				for (int k = 1; k <= 4; k++)
					if (!hex(p->s[p->i + (size_t)k]))
						return false;
				p->i += 5;
				continue;
			}
			if (!strchr("\"\\/bfnrt", e) || e == '\0')
				return false;
		}
		p->i++;
	}
	return false;
}

static bool value(struct jp *p, int depth);

static bool container(struct jp *p, int depth, char open, char close, bool obj)
{
	if (depth > JSON_MAX_DEPTH || p->i >= p->n || p->s[p->i] != open)
		return false;
	p->i++;
	ws(p);
	if (p->i < p->n && p->s[p->i] == close) {
		p->i++;
		return true;
	}
	for (;;) {
		ws(p);
		if (obj) {
			if (!string(p))
				return false;
			ws(p);
			if (p->i >= p->n || p->s[p->i] != ':')
				return false;
			p->i++;
		}
		if (!value(p, depth + 1))
			return false;
		ws(p);
		if (p->i >= p->n)
			return false;
		if (p->s[p->i] == close) {
			p->i++;
			return true;
		}
		if (p->s[p->i] != ',')
			return false;
		p->i++;
	}
}

static bool value(struct jp *p, int depth)
{
	ws(p);
	if (p->i >= p->n)
		return false;
	switch (p->s[p->i]) {
	case '{': return container(p, depth, '{', '}', true);
	case '[': return container(p, depth, '[', ']', false);
	case '"': return string(p);
	case 't': return lit(p, "true");
	case 'f': return lit(p, "false");
	case 'n': return lit(p, "null");
	default: return number(p);
	}
}

bool json_check(const char *s, size_t len)
{
	struct jp p = {s, len, 0};
	if (!s || !value(&p, 0))
		return false;
	ws(&p);
	return p.i == p.n;
}

const char *json_find_key(const char *s, size_t len, const char *key, size_t *vlen)
{
	struct jp p = {s, len, 0};
	ws(&p);
	if (p.i >= p.n || s[p.i] != '{')
		return NULL;
	p.i++;
	size_t klen = strlen(key);
	for (;;) {
		ws(&p);
		size_t ks = p.i;
		if (!string(&p))
			return NULL;
		bool match = p.i - ks == klen + 2 && memcmp(s + ks + 1, key, klen) == 0;
		ws(&p);
		if (p.i >= p.n || s[p.i] != ':')
			return NULL;
		p.i++;
		ws(&p);
		size_t vs = p.i;
		if (!value(&p, 1))
			return NULL;
		if (match) {
			if (vlen)
				*vlen = p.i - vs;
			return s + vs;
		}
		ws(&p);
		if (p.i >= p.n || s[p.i] != ',')
			return NULL;
		p.i++;
	}
}
