/* Tag-balance and syntax checker for SVG output (see xml_check.h). */
#include "tests/support/xml_check.h"

#include <string.h>

#define XML_MAX_DEPTH 64
#define XML_NAME_MAX  64

static bool name_start(char c)
{
	return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':';
}

static bool name_char(char c)
{
	return name_start(c) || (c >= '0' && c <= '9') || c == '-' || c == '.';
}

static bool space(char c)
{
	return c == ' ' || c == '\t' || c == '\n' || c == '\r';
}

/* An entity at s[i] == '&'; advances *i past ';'. */
static bool entity(const char *s, size_t n, size_t *i)
{
	static const char *const named[] = {"&amp;", "&lt;", "&gt;", "&quot;", "&apos;"};
	for (size_t k = 0; k < 5; k++) {
		size_t l = strlen(named[k]);
		if (n - *i >= l && memcmp(s + *i, named[k], l) == 0) {
			*i += l;
			return true;
		}
	}
	size_t j = *i + 1;
	if (j < n && s[j] == '#') {
		j++;
		size_t d = 0;
		while (j < n && ((s[j] >= '0' && s[j] <= '9') || s[j] == 'x') && d < 8) {
			j++;
			d++;
		}
		if (d > 0 && j < n && s[j] == ';') {
			*i = j + 1;
			return true;
		}
	}
	return false;
}

static bool read_name(const char *s, size_t n, size_t *i, char *out)
{
	size_t k = 0;
	if (*i >= n || !name_start(s[*i]))
		return false;
	while (*i < n && name_char(s[*i])) {
		if (k + 1 >= XML_NAME_MAX)
			return false;
		out[k++] = s[(*i)++];
	}
	out[k] = '\0';
	return true;
}

bool xml_check(const char *s, size_t n, size_t *n_elements)
{
	char stack[XML_MAX_DEPTH][XML_NAME_MAX];
	int depth = 0;
	size_t count = 0, i = 0;
	bool root_done = false;
	while (i < n) {
		char c = s[i];
		if (c != '<') {
			if (c == '&') {
				if (!entity(s, n, &i))
					return false;
				continue;
			}
			if (c == '>' || (depth == 0 && !space(c)))
				return false;
			i++;
			continue;
		}
		if (n - i >= 4 && memcmp(s + i, "<!--", 4) == 0) {
			const char *end = NULL;
			for (size_t j = i + 4; j + 3 <= n; j++)
				if (memcmp(s + j, "-->", 3) == 0) {
					end = s + j;
					break;
				}
			if (!end)
				return false;
			i = (size_t)(end - s) + 3;
			continue;
		}
		if (n - i >= 5 && memcmp(s + i, "<?xml", 5) == 0) {
			if (i != 0)
				return false;
			const char *end = NULL;
			for (size_t j = i + 5; j + 2 <= n; j++)
				if (s[j] == '?' && s[j + 1] == '>') {
					end = s + j;
					break;
				}
			if (!end)
				return false;
			i = (size_t)(end - s) + 2;
			continue;
		}
		i++;
		if (i < n && s[i] == '/') {
			i++;
			char name[XML_NAME_MAX];
			if (!read_name(s, n, &i, name) || depth == 0 ||
			    strcmp(name, stack[depth - 1]) != 0)
				return false;
			while (i < n && space(s[i]))
				i++;
			if (i >= n || s[i] != '>')
				return false;
			i++;
			depth--;
			if (depth == 0)
				root_done = true;
			continue;
		}
		if (root_done)
			return false; /* a second root element */
		char name[XML_NAME_MAX];
		if (!read_name(s, n, &i, name))
			return false;
		count++;
		bool self_close = false;
		for (;;) {
			bool had_space = false;
			while (i < n && space(s[i])) {
				i++;
				had_space = true;
			}
			if (i >= n)
				return false;
			if (s[i] == '>') {
				i++;
				break;
			}
			if (s[i] == '/') {
				if (i + 1 >= n || s[i + 1] != '>')
					return false;
				i += 2;
				self_close = true;
				break;
			}
			char attr[XML_NAME_MAX];
			if (!had_space || !read_name(s, n, &i, attr))
				return false;
			if (i >= n || s[i] != '=')
				return false;
			i++;
			if (i >= n || (s[i] != '"' && s[i] != '\''))
				return false;
			char q = s[i++];
			while (i < n && s[i] != q) {
				if (s[i] == '<')
					return false;
				if (s[i] == '&') {
					if (!entity(s, n, &i))
						return false;
					continue;
				}
				i++;
			}
			if (i >= n)
				return false;
			i++;
		}
		if (self_close) {
			if (depth == 0)
				root_done = true;
			continue;
		}
		if (depth >= XML_MAX_DEPTH)
			return false;
		memcpy(stack[depth++], name, XML_NAME_MAX);
	}
	if (n_elements)
		*n_elements = count;
	return depth == 0 && root_done;
}

size_t xml_count(const char *s, size_t n, const char *tag)
{
	size_t k = strlen(tag), count = 0;
	for (size_t i = 0; i + k + 1 < n; i++)
		if (s[i] == '<' && memcmp(s + i + 1, tag, k) == 0 &&
		    (space(s[i + k + 1]) || s[i + k + 1] == '>' || s[i + k + 1] == '/'))
			count++;
	return count;
}
