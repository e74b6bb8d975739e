/* SICK LMS 2xx telegram codec: CRC, frames, streaming parser, reply decoders. */
#include "drivers/lms_proto.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"

uint16_t lms_crc16(const uint8_t *buf, size_t n)
{
	/* TL p.107 CreateCRC: not a table CRC; each step mixes the previous byte too. */
	uint16_t crc = 0;
	uint8_t prev = 0;
	for (size_t i = 0; i < n; i++) {
		if (crc & 0x8000u)
			crc = (uint16_t)(((crc & 0x7FFFu) << 1) ^ 0x8005u);
		else
			crc = (uint16_t)(crc << 1);
		crc ^= (uint16_t)(((unsigned)prev << 8) | buf[i]);
		prev = buf[i];
	}
	return crc;
}

int lms_frame_build(uint8_t *out, size_t cap, uint8_t addr, const uint8_t *payload, size_t plen)
{
	if (!out || !payload || plen == 0 || plen > LMS_LEN_MAX)
		return NBV_EINVAL;
	size_t total = plen + LMS_FRAME_OVH;
	if (cap < total)
		return NBV_EFULL;
	out[0] = LMS_STX;
	out[1] = addr;
	out[2] = (uint8_t)(plen & 0xFFu);
	out[3] = (uint8_t)(plen >> 8);
	memmove(out + 4, payload, plen);
	uint16_t crc = lms_crc16(out, plen + 4);
	out[plen + 4] = (uint8_t)(crc & 0xFFu);
	out[plen + 5] = (uint8_t)(crc >> 8);
	return (int)total;
}

int lms_build_request(uint8_t *out, size_t cap, uint8_t addr, uint8_t cmd, const uint8_t *data,
		      size_t n)
{
	if (!out || (n > 0 && !data) || n + 1 > LMS_LEN_MAX || addr > 0x7Fu)
		return NBV_EINVAL;
	size_t total = n + 1 + LMS_FRAME_OVH;
	if (cap < total)
		return NBV_EFULL;
	/* Build in place: payload at out + 4. */
	if (n > 0)
		memmove(out + 5, data, n);
	out[4] = cmd;
	return lms_frame_build(out, cap, addr, out + 4, n + 1);
}

int lms_build_response(uint8_t *out, size_t cap, uint8_t addr, uint8_t code, const uint8_t *data,
		       size_t n, uint8_t status)
{
	if (!out || (n > 0 && !data) || n + 2 > LMS_LEN_MAX || addr > 0x7Fu)
		return NBV_EINVAL;
	size_t total = n + 2 + LMS_FRAME_OVH;
	if (cap < total)
		return NBV_EFULL;
	if (n > 0)
		memmove(out + 5, data, n);
	out[4] = code;
	out[5 + n] = status;
	return lms_frame_build(out, cap, (uint8_t)(0x80u | addr), out + 4, n + 2);
}

/* ---- parser ------------------------------------------------------------------------- */

void lms_parser_init(struct lms_parser *p, enum lms_parse_dir dir, uint8_t address)
{
	memset(p, 0, sizeof(*p));
	p->dir = dir;
	p->address = (uint8_t)(address & 0x7Fu);
	p->len_max = LMS_LEN_MAX;
	p->gap_ms = LMS_INTERBYTE_MS;
}

void lms_parser_set_gap(struct lms_parser *p, uint32_t gap_ms)
{
	if (!p)
		return;
	p->gap_ms = gap_ms < 1u                     ? 1u
		    : gap_ms > LMS_INTERBYTE_MAX_MS ? LMS_INTERBYTE_MAX_MS
						    : gap_ms;
}

void lms_parser_reset(struct lms_parser *p)
{
	p->pos += (uint64_t)p->n;
	p->head = p->n = p->stale = p->pending = 0;
}

static void consume(struct lms_parser *p, uint16_t k)
{
	if (k > p->n)
		k = p->n;
	p->head = (uint16_t)(p->head + k);
	p->n = (uint16_t)(p->n - k);
	p->pos += k;
	p->stale = p->stale > k ? (uint16_t)(p->stale - k) : 0;
	if (p->n == 0)
		p->head = 0;
}

static void apply_silence(struct lms_parser *p, uint64_t now_ms)
{
	if (p->have_time && p->n > 0 && now_ms >= p->last_ms && now_ms - p->last_ms >= p->gap_ms)
		p->stale = p->n;
}

size_t lms_parser_feed(struct lms_parser *p, const uint8_t *in, size_t n, uint64_t now_ms)
{
	if (!p || !in || n == 0)
		return 0;
	if (p->pending) {
		consume(p, p->pending);
		p->pending = 0;
	}
	apply_silence(p, now_ms);
	p->have_time = 1;
	p->last_ms = now_ms;
	if (p->head + p->n + n > LMS_PARSER_BUF && p->head > 0) {
		memmove(p->buf, p->buf + p->head, p->n);
		p->head = 0;
	}
	size_t room = LMS_PARSER_BUF - (size_t)p->head - (size_t)p->n;
	size_t k = n < room ? n : room;
	memcpy(p->buf + p->head + p->n, in, k);
	p->n = (uint16_t)(p->n + k);
	return k;
}

void lms_parser_tick(struct lms_parser *p, uint64_t now_ms)
{
	if (p->pending) {
		consume(p, p->pending);
		p->pending = 0;
	}
	apply_silence(p, now_ms);
}

static int addr_ok(const struct lms_parser *p, uint8_t a)
{
	switch (p->dir) {
	case LMS_PARSE_RESPONSES: return a == (0x80u | p->address);
	case LMS_PARSE_REQUESTS: return a == 0 || a == p->address;
	default: return 1;
	}
}

static int cmd_ok(const struct lms_parser *p, uint8_t addr, uint8_t cmd)
{
	int response = (addr & 0x80u) != 0;
	(void)p;
	return response ? cmd >= 0x80u : cmd < 0x80u;
}

static enum lms_event_kind stray(struct lms_parser *p, struct lms_event *ev,
				 enum lms_stray_reason why)
{
	ev->kind = LMS_EV_STRAY;
	ev->byte = p->buf[p->head];
	ev->reason = why;
	ev->offset = p->pos;
	p->stats.stray++;
	consume(p, 1);
	return LMS_EV_STRAY;
}

static void fill_frame(const struct lms_parser *p, struct lms_frame *f, uint16_t len)
{
	const uint8_t *b = p->buf + p->head;
	f->raw = b;
	f->raw_len = (uint16_t)(len + LMS_FRAME_OVH);
	f->addr = b[1];
	f->len = len;
	f->cmd = b[4];
	f->data = b + 5;
	f->has_status = (b[1] & 0x80u) != 0 && len >= 2;
	f->data_len = (uint16_t)(len - 1 - (f->has_status ? 1 : 0));
	f->status = f->has_status ? b[4 + len - 1] : 0;
	f->crc_rx = (uint16_t)(b[len + 4] | (b[len + 5] << 8));
	f->crc_calc = lms_crc16(b, (size_t)len + 4);
}

enum lms_event_kind lms_parser_next(struct lms_parser *p, struct lms_event *ev)
{
	memset(ev, 0, sizeof(*ev));
	if (p->pending) {
		consume(p, p->pending);
		p->pending = 0;
	}
	/* Each pass consumes a byte or returns; the buffer bounds the passes. */
	for (unsigned pass = 0; pass <= LMS_PARSER_BUF; pass++) {
		if (p->n == 0)
			return LMS_EV_NONE;
		const uint8_t *b = p->buf + p->head;
		if (b[0] != LMS_STX) {
			if (b[0] == LMS_ACK || b[0] == LMS_NAK) {
				ev->kind = b[0] == LMS_ACK ? LMS_EV_ACK : LMS_EV_NAK;
				ev->byte = b[0];
				ev->offset = p->pos;
				if (b[0] == LMS_ACK)
					p->stats.acks++;
				else
					p->stats.naks++;
				consume(p, 1);
				return ev->kind;
			}
			return stray(p, ev, LMS_STRAY_NOISE);
		}
		/*
		 * need(k): the candidate needs its first k bytes. If they straddle a >= 14 ms
		 * silence (k > stale) the frame was cut: drop its STX, resume at STX + 1.
		 */
#define NEED(k)                                                                                    \
	do {                                                                                       \
		if (p->stale > 0 && (k) > p->stale) {                                              \
			p->stats.timeouts++;                                                       \
			return stray(p, ev, LMS_STRAY_TIMEOUT);                                    \
		}                                                                                  \
		if (p->n < (k))                                                                    \
			return LMS_EV_NONE;                                                        \
	} while (0)
		NEED(2u);
		if (!addr_ok(p, b[1])) {
			p->stats.addr_errors++;
			return stray(p, ev, LMS_STRAY_ADDR);
		}
		NEED(4u);
		uint16_t len = (uint16_t)(b[2] | (b[3] << 8));
		uint16_t len_min = (b[1] & 0x80u) ? 2u : 1u;
		if (len < len_min || len > p->len_max) {
			p->stats.len_errors++;
			return stray(p, ev, LMS_STRAY_LEN);
		}
		NEED(5u);
		if (!cmd_ok(p, b[1], b[4]))
			return stray(p, ev, LMS_STRAY_CMD);
		uint16_t total = (uint16_t)(len + LMS_FRAME_OVH);
		NEED(total);
#undef NEED
		fill_frame(p, &ev->frame, len);
		ev->offset = p->pos;
		if (ev->frame.crc_rx != ev->frame.crc_calc) {
			/* Resume at STX + 1: the real frame may start inside this one. */
			p->stats.crc_errors++;
			ev->kind = LMS_EV_BAD_CRC;
			ev->byte = LMS_STX;
			p->pending = 1;
			return LMS_EV_BAD_CRC;
		}
		p->stats.frames++;
		ev->kind = LMS_EV_FRAME;
		p->pending = total;
		return LMS_EV_FRAME;
	}
	return LMS_EV_NONE;
}

/* ---- decoding ----------------------------------------------------------------------- */

int lms_mode_info(uint8_t meas_mode, struct lms_mode_info *out)
{
	struct lms_mode_info m = {0, 0, 1, 0.0};
	switch (meas_mode) {
	case 0x00:
	case 0x01:
	case 0x02: m.mask = 0x1FFF, m.shift = 13; break;
	case 0x03:
	case 0x04: m.mask = 0x3FFF, m.shift = 14; break;
	/* Mode 05: TL is ambiguous; 32 m needs 15 bits, so 0x7FFF as STB (reference 3.5). */
	case 0x05:
	case 0x06: m.mask = 0x7FFF, m.shift = 15; break;
	/* 0F: 16 bits, no flags; special codes as for the 32 m modes [UNCERTAIN]. */
	case 0x0F: m.mask = 0x7FFF, m.shift = 16; break;
	case 0x3F: m.mask = 0xFFFF, m.shift = 16, m.ranges = 0; break;
	default: return NBV_EUNSUP;
	}
	m.max_mm = (double)(m.mask - 8u);
	*out = m;
	return NBV_OK;
}

uint8_t lms_value_status(uint16_t value, uint16_t mask)
{
	if (value > mask)
		return SCAN_BEAM_ERROR; /* only in mode 0F: beyond the code space */
	if (value < (uint16_t)(mask - 8u))
		return SCAN_BEAM_OK;
	/* TL p.124-125 Tables 10-13..10-15, as offsets below the mask. */
	switch (mask - value) {
	case 0: return SCAN_BEAM_OVERFLOW;   /* not valid (no stop signal) */
	case 1: return SCAN_BEAM_DAZZLE;     /* dazzling */
	case 2: return SCAN_BEAM_OVERFLOW;   /* operation overflow */
	case 4: return SCAN_BEAM_SIGNAL_LOW; /* signal-to-noise too small */
	case 5: return SCAN_BEAM_ERROR;      /* error reading channel 1 */
	case 8: return SCAN_BEAM_NO_ECHO;    /* value > maximum */
	default: return SCAN_BEAM_ERROR;     /* reserved codes */
	}
}

int lms_b0_decode(const uint8_t *data, size_t n, uint8_t meas_mode, struct lms_b0 *out)
{
	if (!data || !out)
		return NBV_EINVAL;
	struct lms_mode_info mi;
	int rc = lms_mode_info(meas_mode, &mi);
	if (rc != NBV_OK)
		return rc;
	if (n < 2)
		return NBV_EPROTO;
	uint16_t cw = (uint16_t)(data[0] | (data[1] << 8));
	uint16_t count = (uint16_t)(cw & 0x3FFu);
	if (count > SCAN_MAX_BEAMS)
		return NBV_EPROTO;
	size_t base = 2u + 2u * (size_t)count;
	int idx;
	if (n == base)
		idx = 0;
	else if (n == base + 2u)
		idx = 1;
	else
		return NBV_EPROTO;
	unsigned unit = (unsigned)(cw >> 14);
	if (unit > 1u)
		return NBV_EPROTO; /* 1x reserved (TL p.50) */
	out->count = count;
	out->unit = (uint8_t)unit;
	out->partial = (uint8_t)((cw >> 13) & 1u);
	out->raster = (uint8_t)((cw >> 11) & 3u);
	out->has_indices = (uint8_t)idx;
	out->scan_index = idx ? data[base] : 0;
	out->telegram_index = idx ? data[base + 1] : 0;
	out->meas_mode = meas_mode;
	for (uint16_t i = 0; i < count; i++) {
		uint16_t w = (uint16_t)(data[2 + 2 * i] | (data[3 + 2 * i] << 8));
		out->raw[i] = w;
		if (!mi.ranges) {
			out->value[i] = w;
			out->flags[i] = 0;
			out->beam[i] = SCAN_BEAM_ERROR; /* reflectivity, not a range */
			continue;
		}
		uint16_t v = meas_mode == 0x0F ? w : (uint16_t)(w & mi.mask);
		out->value[i] = v;
		out->flags[i] = (uint8_t)(mi.shift < 16 ? (unsigned)w >> mi.shift : 0u);
		out->beam[i] = lms_value_status(v, mi.mask);
	}
	return NBV_OK;
}

static int res_code(double res_deg, unsigned *k)
{
	/* k = beams per degree */
	if (res_deg == 1.0)
		*k = 1;
	else if (res_deg == 0.5)
		*k = 2;
	else if (res_deg == 0.25)
		*k = 4;
	else
		return NBV_EINVAL;
	return NBV_OK;
}

int lms_b0_to_scan(const struct lms_b0 *b, unsigned fov_deg, double res_deg, double r_cap_m,
		   double t_s, struct scan *out)
{
	unsigned k;
	if (!b || !out || res_code(res_deg, &k) != NBV_OK)
		return NBV_EINVAL;
	struct lms_mode_info mi;
	if (lms_mode_info(b->meas_mode, &mi) != NBV_OK || !mi.ranges)
		return NBV_EPROTO;
	double unit_m = b->unit ? 0.001 : 0.01;
	double r_dev = mi.max_mm * unit_m;
	double r_max = r_cap_m > 0.0 && r_cap_m < r_dev ? r_cap_m : r_dev;
	if (scan_init_lms(out, fov_deg, res_deg, r_max) != NBV_OK)
		return NBV_EINVAL;
	unsigned first = 0, stride = 1;
	if (b->partial) {
		/* Raster r is at x + r/4 deg: beam r*k/4 + i*k, if it lands on the grid. */
		if ((b->raster * k) % 4u != 0)
			return NBV_EPROTO;
		first = b->raster * k / 4u;
		stride = k;
		memset(out->status, SCAN_BEAM_MISSING, sizeof(out->status));
		if (b->count == 0 || first + (unsigned)(b->count - 1) * stride >= out->n_beams)
			return NBV_EPROTO;
	} else if (b->count != out->n_beams) {
		return NBV_EPROTO;
	}
	out->t_s = t_s;
	for (unsigned i = 0; i < b->count; i++) {
		unsigned j = first + i * stride;
		uint8_t st = b->beam[i];
		double r = (double)b->value[i] * unit_m;
		if (st == SCAN_BEAM_OK && r > r_max)
			st = SCAN_BEAM_OUT_OF_RANGE;
		out->status[j] = st;
		out->range_m[j] = st == SCAN_BEAM_OK ? r : 0.0;
	}
	return NBV_OK;
}

int lms_status_decode(const uint8_t *data, size_t n, struct lms_status_info *out)
{
	/* Offsets of reference 3.3 count the B1 code as 0; data[] starts after it. */
	if (!data || !out)
		return NBV_EINVAL;
	if (n < 124)
		return NBV_EPROTO;
	memset(out, 0, sizeof(*out));
	for (size_t i = 0; i < 7; i++)
		out->version[i] = (data[i] >= 0x20 && data[i] < 0x7F) ? (char)data[i] : '?';
	out->op_mode = data[7];
	out->dev_status = data[8];
	out->meas_mode = data[101];
	out->angle_deg = (uint16_t)(data[106] | (data[107] << 8));
	out->res_cdeg = (uint16_t)(data[108] | (data[109] << 8));
	out->baud_word = (uint16_t)(data[115] | (data[116] << 8));
	out->baud = lms_baud_from_word(out->baud_word);
	out->address = data[119];
	out->unit = data[121];
	return NBV_OK;
}

uint16_t lms_baud_word(unsigned baud)
{
	/* TL p.56 block B2: 0x8000 | (1 MHz / baud - 1). */
	switch (baud) {
	case 9600: return 0x8067;
	case 19200: return 0x8033;
	case 38400: return 0x8019;
	case 500000: return 0x8001;
	default: return 0;
	}
}

unsigned lms_baud_from_word(uint16_t word)
{
	static const unsigned rates[] = {9600, 19200, 38400, 500000};
	for (size_t i = 0; i < sizeof(rates) / sizeof(rates[0]); i++)
		if (lms_baud_word(rates[i]) == word)
			return rates[i];
	return 0;
}

int lms_baud_mode(unsigned baud)
{
	switch (baud) {
	case 9600: return LMS_MODE_9600;
	case 19200: return LMS_MODE_19200;
	case 38400: return LMS_MODE_38400;
	case 500000: return LMS_MODE_500000;
	default: return NBV_EUNSUP;
	}
}

const char *lms_cmd_name(uint8_t cmd)
{
	switch (cmd) {
	case 0x10: return "reset";
	case 0x20: return "operating mode";
	case 0x30: return "request values";
	case 0x31: return "status";
	case 0x32: return "errors";
	case 0x3A: return "type";
	case 0x3B: return "variant";
	case 0x66: return "power-on baud";
	case 0x74: return "read config";
	case 0x77: return "write config";
	case 0x90: return "power-on";
	case 0x91: return "reset confirm";
	case 0x92: return "logical NAK";
	case 0xA0: return "mode reply";
	case 0xB0: return "measured values";
	case 0xB1: return "status reply";
	case 0xB2: return "errors reply";
	case 0xBA: return "type reply";
	case 0xBB: return "variant reply";
	case 0xE6: return "power-on baud reply";
	case 0xF4: return "config";
	case 0xF7: return "config written";
	default: return "unknown";
	}
}

static const char *mode_name(uint8_t m)
{
	switch (m) {
	case LMS_MODE_INSTALL: return "installation";
	case LMS_MODE_DIAG: return "diagnostic";
	case LMS_MODE_STREAM: return "stream all";
	case LMS_MODE_ON_REQUEST: return "on request";
	case LMS_MODE_38400: return "38400 Bd";
	case LMS_MODE_19200: return "19200 Bd";
	case LMS_MODE_9600: return "9600 Bd";
	case LMS_MODE_500000: return "500000 Bd";
	default: return "other";
	}
}

/* Append to a bounded string; keeps *len the would-be length like snprintf. */
static void cat(char *out, size_t cap, size_t *len, const char *fmt, ...)
	__attribute__((format(printf, 4, 5)));

static void cat(char *out, size_t cap, size_t *len, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	size_t off = *len < cap ? *len : (cap > 0 ? cap - 1 : 0);
	int r = vsnprintf(cap > off ? out + off : NULL, cap > off ? cap - off : 0, fmt, ap);
	va_end(ap);
	if (r > 0)
		*len += (size_t)r;
}

static void ascii(char *out, size_t cap, size_t *len, const uint8_t *d, size_t n)
{
	char s[LMS_TYPE_MAX + 1];
	size_t k = 0;
	for (size_t i = 0; i < n && k < LMS_TYPE_MAX; i++)
		s[k++] = (d[i] >= 0x20 && d[i] < 0x7F) ? (char)d[i] : '.';
	s[k] = 0;
	cat(out, cap, len, " \"%s\"", s);
}

static void summary_b0(char *out, size_t cap, size_t *len, const struct lms_frame *f,
		       uint8_t meas_mode)
{
	struct lms_b0 b; /* 2.4 kB on the stack; summaries are for logs and the decoder */
	int rc = lms_b0_decode(f->data, f->data_len, meas_mode, &b);
	if (rc != NBV_OK) {
		cat(out, cap, len, " undecodable (%s)", nbv_strerror(rc));
		return;
	}
	unsigned ok = 0, spec[8] = {0};
	uint16_t vmin = 0xFFFF, vmax = 0;
	for (unsigned i = 0; i < b.count; i++) {
		if (b.beam[i] == SCAN_BEAM_OK) {
			ok++;
			vmin = b.value[i] < vmin ? b.value[i] : vmin;
			vmax = b.value[i] > vmax ? b.value[i] : vmax;
		} else if (b.beam[i] < 8) {
			spec[b.beam[i]]++;
		}
	}
	cat(out, cap, len, " %u values %s mode %02X%s", b.count, b.unit ? "mm" : "cm", meas_mode,
	    b.partial ? " partial" : "");
	if (b.partial)
		cat(out, cap, len, " raster .%02u", b.raster * 25u);
	if (ok)
		cat(out, cap, len, " range %u..%u", vmin, vmax);
	cat(out, cap, len, " valid %u", ok);
	static const char *const sn[8] = {"",    "noecho", "dazzle", "overflow",
					  "snr", "error",  "range",  "missing"};
	for (unsigned s = 1; s < 8; s++)
		if (spec[s])
			cat(out, cap, len, " %s %u", sn[s], spec[s]);
	if (b.has_indices)
		cat(out, cap, len, " scan# %u tel# %u", b.scan_index, b.telegram_index);
}

int lms_frame_summary(const struct lms_frame *f, uint8_t meas_mode, char *out, size_t cap)
{
	size_t len = 0;
	if (!f || !out || cap == 0)
		return NBV_EINVAL;
	out[0] = 0;
	int resp = (f->addr & 0x80u) != 0;
	cat(out, cap, &len, "%s addr %02X %02X %s len %u", resp ? "LMS->host" : "host->LMS",
	    f->addr & 0x7Fu, f->cmd, lms_cmd_name(f->cmd), f->len);
	const uint8_t *d = f->data;
	size_t n = f->data_len;
	switch (f->cmd) {
	case 0x20:
		if (n >= 1)
			cat(out, cap, &len, ": %02X %s", d[0], mode_name(d[0]));
		if (n == 9 && d[0] == LMS_MODE_INSTALL)
			ascii(out, cap, &len, d + 1, 8);
		break;
	case 0x30:
		if (n >= 1)
			cat(out, cap, &len, ": %02X%s", d[0], d[0] == 1 ? " one scan" : "");
		break;
	case 0x3B:
		if (n == 4)
			cat(out, cap, &len, ": %u deg %.2f deg", d[0] | (d[1] << 8),
			    (double)(d[2] | (d[3] << 8)) / 100.0);
		break;
	case 0x77:
		if (n >= 7)
			cat(out, cap, &len, ": %zu bytes, avail %02X mode %02X unit %02X", n, d[4],
			    d[5], d[6]);
		break;
	case 0xA0:
		if (n >= 1)
			cat(out, cap, &len, ": %s",
			    d[0] == 0   ? "ok"
			    : d[0] == 1 ? "wrong password"
					: "fault");
		break;
	case 0xB0: summary_b0(out, cap, &len, f, meas_mode); break;
	case 0xB1: {
		struct lms_status_info si;
		if (lms_status_decode(d, n, &si) == NBV_OK)
			cat(out, cap, &len,
			    ": fw %.7s op %02X mode %02X %u deg %.2f deg %u Bd unit %s", si.version,
			    si.op_mode, si.meas_mode, si.angle_deg, (double)si.res_cdeg / 100.0,
			    si.baud, si.unit ? "mm" : "cm");
		break;
	}
	case 0x90:
	case 0xBA: ascii(out, cap, &len, d, n); break;
	case 0xBB:
		if (n == 5)
			cat(out, cap, &len, ": %s %u deg %.2f deg",
			    d[0] == 1 ? "accepted" : "aborted", d[1] | (d[2] << 8),
			    (double)(d[3] | (d[4] << 8)) / 100.0);
		break;
	case 0xF4:
		if (n >= 7)
			cat(out, cap, &len, ": %zu bytes, avail %02X mode %02X unit %02X", n, d[4],
			    d[5], d[6]);
		break;
	case 0xF7:
		if (n >= 1)
			cat(out, cap, &len, ": %s", d[0] == 1 ? "accepted" : "refused");
		break;
	default: break;
	}
	if (f->has_status)
		cat(out, cap, &len, " status %02X", f->status);
	if (f->crc_rx == f->crc_calc)
		cat(out, cap, &len, " CRC ok");
	else
		cat(out, cap, &len, " CRC BAD (got %04X want %04X)", f->crc_rx, f->crc_calc);
	return (int)(len < (size_t)INT32_MAX ? len : (size_t)INT32_MAX);
}
