/* Captured LMS byte streams: hex dump lines in, printable telegram lines out. */
#include "drivers/lms_capture.h"

#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"

static int hexval(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	return -1;
}

static int is_sep(char c)
{
	return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == ',' || c == '\v' ||
	       c == '\f';
}

int lms_hex_parse_line(const char *text, uint8_t *out, size_t cap, size_t *err_col)
{
	if (!text || (!out && cap > 0))
		return NBV_EINVAL;
	size_t n = 0, i = 0;
	if (err_col)
		*err_col = 0;
	/* Each pass consumes at least one character; the string bounds the loop. */
	while (text[i] != 0) {
		char c = text[i];
		if (is_sep(c)) {
			i++;
			continue;
		}
		if (c == '#')
			break;
		size_t tok = i;
		if (c == '0' && (text[i + 1] == 'x' || text[i + 1] == 'X'))
			i += 2;
		size_t digits = 0;
		while (hexval(text[i]) >= 0) {
			i++;
			digits++;
		}
		/* a token ends at a separator, a comment or the end of the line */
		int ends = text[i] == 0 || is_sep(text[i]) || text[i] == '#';
		if (!ends) {
			if (err_col)
				*err_col = i + 1; /* the first character that is not a hex digit */
			return NBV_EPARSE;
		}
		if (digits == 0 || (digits & 1u)) {
			if (err_col)
				*err_col = tok + 1; /* "0x" alone, or half a byte */
			return NBV_EPARSE;
		}
		for (size_t k = i - digits; k < i; k += 2) {
			if (n >= cap)
				return NBV_EFULL;
			out[n++] = (uint8_t)(hexval(text[k]) * 16 + hexval(text[k + 1]));
		}
	}
	return n > (size_t)INT32_MAX ? NBV_EFULL : (int)n;
}

void lms_capture_init(struct lms_capture *c, uint8_t meas_mode,
		      void (*emit)(void *ctx, const char *line), void *ctx)
{
	memset(c, 0, sizeof(*c));
	lms_parser_init(&c->parser, LMS_PARSE_ANY, 0);
	c->meas_mode = meas_mode;
	c->emit = emit;
	c->ctx = ctx;
}

static void flush_stray(struct lms_capture *c)
{
	if (c->n_stray == 0)
		return;
	char line[LMS_CAPTURE_LINE];
	int len = snprintf(line, sizeof(line),
			   "@%-6llu stray %zu byte%s:", (unsigned long long)c->stray_off,
			   c->n_stray, c->n_stray == 1 ? "" : "s");
	size_t show = c->n_stray < LMS_CAPTURE_STRAY_SHOW ? c->n_stray : LMS_CAPTURE_STRAY_SHOW;
	for (size_t i = 0; i < show && len > 0 && (size_t)len < sizeof(line) - 4; i++)
		len += snprintf(line + len, sizeof(line) - (size_t)len, " %02X", c->stray[i]);
	if (show < c->n_stray && len > 0 && (size_t)len < sizeof(line) - 5)
		snprintf(line + len, sizeof(line) - (size_t)len, " ...");
	c->emit(c->ctx, line);
	c->n_stray = 0;
}

static void add_stray(struct lms_capture *c, uint8_t b, uint64_t off)
{
	if (c->n_stray > 0 && off != c->stray_off + c->n_stray)
		flush_stray(c);
	if (c->n_stray == 0)
		c->stray_off = off;
	if (c->n_stray < LMS_CAPTURE_STRAY_SHOW)
		c->stray[c->n_stray] = b;
	c->n_stray++;
	c->stats.stray++;
}

static void drain(struct lms_capture *c)
{
	struct lms_event ev;
	char line[LMS_CAPTURE_LINE], sum[LMS_CAPTURE_LINE - 64]; /* room for the offset and note */
	for (unsigned g = 0; g < 4u * LMS_PARSER_BUF; g++) {
		enum lms_event_kind k = lms_parser_next(&c->parser, &ev);
		if (k == LMS_EV_NONE)
			return;
		if (k == LMS_EV_STRAY) {
			if (ev.reason == LMS_STRAY_TIMEOUT) {
				flush_stray(c);
				c->stats.incomplete++;
				snprintf(line, sizeof(line),
					 "@%-6llu incomplete frame (capture ends inside it)",
					 (unsigned long long)ev.offset);
				c->emit(c->ctx, line);
			}
			add_stray(c, ev.byte, ev.offset);
			continue;
		}
		flush_stray(c);
		switch (k) {
		case LMS_EV_ACK:
			c->stats.acks++;
			snprintf(line, sizeof(line), "@%-6llu 06 ACK",
				 (unsigned long long)ev.offset);
			break;
		case LMS_EV_NAK:
			c->stats.naks++;
			snprintf(line, sizeof(line), "@%-6llu 15 NAK",
				 (unsigned long long)ev.offset);
			break;
		default:
			if (k == LMS_EV_FRAME)
				c->stats.frames++;
			else
				c->stats.bad_crc++;
			lms_frame_summary(&ev.frame, c->meas_mode, sum, sizeof(sum));
			snprintf(line, sizeof(line), "@%-6llu %s%s", (unsigned long long)ev.offset,
				 sum, k == LMS_EV_BAD_CRC ? " (resync at STX+1)" : "");
			break;
		}
		c->emit(c->ctx, line);
	}
}

int lms_capture_bytes(struct lms_capture *c, const uint8_t *b, size_t n)
{
	if (!c || (!b && n > 0))
		return NBV_EINVAL;
	c->stats.bytes += n;
	size_t fed = 0;
	/* No timing in a hex dump: time stands still, only the end of input cuts a frame. */
	for (size_t g = 0; fed < n && g <= n; g++) {
		fed += lms_parser_feed(&c->parser, b + fed, n - fed, 0);
		drain(c);
	}
	return NBV_OK;
}

void lms_capture_finish(struct lms_capture *c)
{
	lms_parser_tick(&c->parser, LMS_INTERBYTE_MS);
	drain(c);
	flush_stray(c);
}
