/* SICK LMS 2xx emulator on a pty master (see sim/lms_emu.h). */
#include "sim/lms_emu.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "drivers/rt_mutex.h"
#include "drivers/serlink.h"
#include "sim/emu_thread.h"

#define ROTATION_S  0.01332 /* mirror: 13.32 ms per rotation (TL p.19) */
#define LOOP_MS     1       /* emulator tick while bytes go out */
#define IDLE_MS     20      /* longest sleep on the fd while the line is idle */
#define RESET_GAP_S 0.010   /* TL p.39: reset ~10 ms after the ACK */

/* TL p.102 Table 7-123: the 77 example (mode 00, unit 01 mm). */
static const uint8_t default_config[LMS_CONFIG_LEN] = {
	0x00, 0x00, 0x46, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x02, 0x02, 0x02,
	0x00, 0x00, 0x0A, 0x0A, 0x50, 0x64, 0x00, 0x0A, 0x0A, 0x50, 0x80, 0x00,
	0x0A, 0x0A, 0x50, 0x64, 0x00, 0x00, 0x00, 0x00, 0x02, 0x00};

/* Counters are read by other threads (lms_emu_get_stats): update them under the lock. */
#define STAT_ADD(e, field, v)                                                                      \
	do {                                                                                       \
		pthread_mutex_lock(&(e)->mu);                                                      \
		(e)->stats.field += (v);                                                           \
		pthread_mutex_unlock(&(e)->mu);                                                    \
	} while (0)

static double now_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

void lms_emu_params_default(struct lms_emu_params *p)
{
	memset(p, 0, sizeof(*p));
	p->power_on_baud = 9600;
	p->initial_baud = 9600;
	p->send_power_on = 1;
	p->power_on_delay_ms = 50;
	memcpy(p->type, "LMS200;301063;V02.10 ", 22);
	p->fov_deg = 180;
	p->res_cdeg = 100;
	memcpy(p->config, default_config, sizeof(default_config));
	p->speedup = 1.0;
	p->seed = 1;
}

static int variant_ok(unsigned fov, unsigned res_cdeg)
{
	if (fov == 180)
		return res_cdeg == 100 || res_cdeg == 50;
	if (fov == 100)
		return res_cdeg == 100 || res_cdeg == 50 || res_cdeg == 25;
	return 0;
}

/* ---- encoding --------------------------------------------------------------------------- */

static uint16_t special_code(uint8_t status, uint16_t mask)
{
	switch (status) {
	case SCAN_BEAM_DAZZLE: return (uint16_t)(mask - 1u);
	case SCAN_BEAM_OVERFLOW: return (uint16_t)(mask - 2u);
	case SCAN_BEAM_SIGNAL_LOW: return (uint16_t)(mask - 4u);
	case SCAN_BEAM_ERROR: return (uint16_t)(mask - 5u);
	case SCAN_BEAM_MISSING: return mask;   /* not valid, no stop signal */
	default: return (uint16_t)(mask - 8u); /* NO_ECHO, OUT_OF_RANGE: value > maximum */
	}
}

int lms_emu_encode(const struct scan *src, unsigned fov_deg, unsigned res_cdeg, uint8_t meas_mode,
		   uint8_t unit, uint16_t *words, size_t cap)
{
	struct lms_mode_info mi;
	if (!words || !variant_ok(fov_deg, res_cdeg) || unit > 1)
		return NBV_EINVAL;
	if (lms_mode_info(meas_mode, &mi) != NBV_OK)
		return NBV_EUNSUP;
	size_t n = (size_t)fov_deg * 100u / res_cdeg + 1u;
	if (n > cap)
		return NBV_EFULL;
	double unit_m = unit ? 0.001 : 0.01;
	double res_rad = (double)res_cdeg / 100.0 * M_PI / 180.0;
	double start = -(double)fov_deg / 2.0 * M_PI / 180.0;
	for (size_t j = 0; j < n; j++) {
		uint8_t st = SCAN_BEAM_MISSING;
		double r = 0.0;
		if (src && src->n_beams > 0 && src->step_rad > 0.0) {
			double a = start + (double)j * res_rad;
			double fi = (a - src->start_rad) / src->step_rad;
			long i = lround(fi);
			if (i >= 0 && i < (long)src->n_beams &&
			    fabs(fi - (double)i) <= 0.5 + 1e-6) {
				st = src->status[i];
				r = src->range_m[i];
			}
		}
		if (st == SCAN_BEAM_OK && !(r > 0.0))
			st = SCAN_BEAM_MISSING;
		uint16_t v;
		if (st == SCAN_BEAM_OK) {
			double q = floor(r / unit_m + 0.5);
			v = q > (double)(mi.mask - 9u) ? (uint16_t)(mi.mask - 8u) : (uint16_t)q;
		} else {
			v = special_code(st, mi.mask);
		}
		words[j] = v;
	}
	return (int)n;
}

/* ---- transmit queue --------------------------------------------------------------------- */

static void q_put(struct lms_emu *e, const uint8_t *b, size_t n)
{
	for (size_t i = 0; i < n && e->tx_n < LMS_EMU_TXQ; i++) {
		e->txq[(e->tx_head + e->tx_n) % LMS_EMU_TXQ] = b[i];
		e->tx_n++;
		e->tx_enq++;
	}
	if (e->tx_ends_n < LMS_EMU_ENDS) {
		e->tx_ends[(e->tx_ends_head + e->tx_ends_n) % LMS_EMU_ENDS] = e->tx_enq;
		e->tx_ends_n++;
	}
}

/*
 * Bytes that may go out now: whole telegrams only, up to avail (their line time has
 * passed), so a late emulator thread never leaves a pause inside a telegram (the host's
 * silence rule would rightly cut it; a real LMS does not pause mid-telegram). A
 * telegram longer than avail waits for more credit; without boundaries (too many
 * queued) bytes go out as they are due.
 */
static size_t whole_telegrams(struct lms_emu *e, size_t avail)
{
	while (e->tx_ends_n && e->tx_ends[e->tx_ends_head] <= e->tx_sent) {
		e->tx_ends_head = (e->tx_ends_head + 1) % LMS_EMU_ENDS;
		e->tx_ends_n--;
	}
	if (!e->tx_ends_n)
		return avail;
	size_t take = 0;
	for (unsigned i = 0; i < e->tx_ends_n; i++) {
		uint64_t end = e->tx_ends[(e->tx_ends_head + i) % LMS_EMU_ENDS];
		if (end - e->tx_sent > avail)
			break;
		take = (size_t)(end - e->tx_sent);
	}
	return take;
}

/* Drop what is queued (a request interrupts the LMS; a reset). Counted as consumed so
 * the switch/reset markers, which are positions in the byte stream, stay aligned. */
static void q_clear(struct lms_emu *e)
{
	e->tx_sent += e->tx_n;
	e->tx_n = 0;
	e->tx_head = 0;
	e->tx_ends_n = 0;
}

static size_t q_room(const struct lms_emu *e)
{
	return LMS_EMU_TXQ - e->tx_n;
}

/* Queue a frame with the frame-level faults (garbage before, truncation). */
static void q_frame(struct lms_emu *e, const uint8_t *f, size_t n)
{
	pthread_mutex_lock(&e->mu);
	struct lms_emu_faults fl = e->prm.faults;
	pthread_mutex_unlock(&e->mu);
	if (fl.garbage > 0.0 && rng_uniform(&e->rng) < fl.garbage) {
		uint8_t g[LMS_EMU_BURST];
		size_t k = 1 + rng_below(&e->rng, LMS_EMU_BURST);
		for (size_t i = 0; i < k; i++)
			g[i] = (uint8_t)rng_below(&e->rng, 256);
		q_put(e, g, k);
	}
	if (fl.truncate > 0.0 && rng_uniform(&e->rng) < fl.truncate)
		n = 1 + rng_below(&e->rng, (uint32_t)(n - 1));
	if (fl.flip > 0.0 && n <= sizeof e->flip_buf && rng_uniform(&e->rng) < fl.flip) {
		memcpy(e->flip_buf, f, n);
		size_t at = rng_below(&e->rng, (uint32_t)n);
		e->flip_buf[at] ^= (uint8_t)(1u << rng_below(&e->rng, 8));
		f = e->flip_buf;
	}
	q_put(e, f, n);
}

static void respond(struct lms_emu *e, uint8_t code, const uint8_t *d, size_t n)
{
	pthread_mutex_lock(&e->mu);
	uint8_t status = e->prm.faults.status ? e->prm.faults.status : 0x10; /* TL: healthy */
	pthread_mutex_unlock(&e->mu);
	int len = lms_build_response(e->frame, sizeof(e->frame), 0, code, d, n, status);
	if (len > 0)
		q_frame(e, e->frame, (size_t)len);
}

static void logical_nak(struct lms_emu *e)
{
	STAT_ADD(e, logical_naks, 1);
	respond(e, LMS_RSP_NAK, NULL, 0);
}

/* ---- scans -------------------------------------------------------------------------------- */

static unsigned rotations(unsigned res_cdeg)
{
	return res_cdeg == 100 ? 1u : res_cdeg == 50 ? 2u : 4u;
}

static int send_scan(struct lms_emu *e)
{
	uint16_t words[SCAN_MAX_BEAMS];
	const struct scan *src = NULL;
	if (e->prm.source.ops && scanner_read(&e->prm.source, &e->ws, 100) == NBV_OK)
		src = &e->ws;
	uint8_t mode = e->config[5], unit = e->config[6];
	int n = lms_emu_encode(src, e->fov_deg, e->res_cdeg, mode, unit, words, SCAN_MAX_BEAMS);
	if (n < 0)
		return n;
	struct lms_emu_rec r;
	uint16_t cw = (uint16_t)((unsigned)n | ((unsigned)unit << 14));
	r.payload[0] = (uint8_t)cw;
	r.payload[1] = (uint8_t)(cw >> 8);
	for (int i = 0; i < n; i++) {
		r.payload[2 + 2 * i] = (uint8_t)words[i];
		r.payload[3 + 2 * i] = (uint8_t)(words[i] >> 8);
	}
	size_t len = 2 + 2 * (size_t)n;
	if (e->config[4] & 0x02u) {
		r.payload[len++] = e->scan_index;
		r.payload[len++] = e->tel_index++;
	}
	e->scan_index++;
	r.len = (uint16_t)len;
	r.meas_mode = mode;
	pthread_mutex_lock(&e->mu);
	r.seq = ++e->seq;
	e->rec[r.seq % LMS_EMU_REC] = r;
	e->stats.scans_sent++;
	uint32_t after = e->prm.faults.reset_after_scans;
	if (after && e->stats.scans_sent == after)
		e->inject_reset = 1;
	pthread_mutex_unlock(&e->mu);
	respond(e, 0xB0, r.payload, len);
	return NBV_OK;
}

/* ---- device state changes --------------------------------------------------------------- */

static void do_reset(struct lms_emu *e, double t)
{
	/* A power cycle: the configured rate is not kept (no 66 01), nor the mode. */
	e->baud = e->prm.power_on_baud;
	e->op_mode = LMS_MODE_ON_REQUEST;
	q_clear(e);
	e->switch_at = e->reset_at = 0;
	e->power_on_at_s = t + (double)e->prm.power_on_delay_ms / 1000.0 / e->prm.speedup;
	if (e->power_on_at_s <= t)
		e->power_on_at_s = t + 1e-6;
	lms_parser_reset(&e->rxp);
	STAT_ADD(e, resets, 1);
}

static void status_reply(struct lms_emu *e)
{
	uint8_t s[LMS_STATUS_LEN];
	memset(s, 0, sizeof(s));
	/* reference 3.3 offsets, minus one (the B1 code is offset 0 there) */
	const char *v = strchr(e->prm.type, ';');
	v = v ? strchr(v + 1, ';') : NULL;
	memcpy(s, v && strlen(v + 1) >= 7 ? v + 1 : "V02.10 ", 7);
	s[7] = e->op_mode;
	s[8] = 0;
	s[17] = 0x01; /* variant/type byte: LMS200 */
	s[101] = e->config[5];
	s[106] = (uint8_t)e->fov_deg, s[107] = (uint8_t)(e->fov_deg >> 8);
	s[108] = (uint8_t)e->res_cdeg, s[109] = (uint8_t)(e->res_cdeg >> 8);
	uint16_t bw = lms_baud_word(e->baud);
	s[115] = (uint8_t)bw, s[116] = (uint8_t)(bw >> 8);
	s[119] = 0;
	s[121] = e->config[6];
	s[122] = 1; /* laser on */
	respond(e, 0xB1, s, sizeof(s));
}

static void handle_mode(struct lms_emu *e, const uint8_t *d, size_t n)
{
	uint8_t ok = 0;
	switch (d[0]) {
	case LMS_MODE_INSTALL:
		if (n != 9) {
			logical_nak(e);
			return;
		}
		if (memcmp(d + 1, "SICK_LMS", 8) == 0)
			e->op_mode = LMS_MODE_INSTALL;
		else
			ok = 1; /* wrong password */
		break;
	case LMS_MODE_DIAG:
	case LMS_MODE_STREAM:
	case LMS_MODE_ON_REQUEST: e->op_mode = d[0]; break;
	case LMS_MODE_38400:
	case LMS_MODE_19200:
	case LMS_MODE_9600:
	case LMS_MODE_500000: {
		static const unsigned rate[] = {38400, 19200, 9600};
		unsigned b = d[0] == LMS_MODE_500000 ? 500000u : rate[d[0] - LMS_MODE_38400];
		respond(e, 0xA0, &ok, 1);
		/* A0 goes out at the old rate; switch once it has left (TL p.44). */
		e->switch_at = e->tx_enq;
		e->switch_to = b;
		return;
	}
	default: logical_nak(e); return;
	}
	respond(e, 0xA0, &ok, 1);
	if (e->op_mode == LMS_MODE_STREAM)
		e->next_scan_s = e->last_s;
}

static void handle_request(struct lms_emu *e, const struct lms_frame *f, double t)
{
	STAT_ADD(e, requests, 1);
	/* A host request interrupts whatever the LMS was sending (TL p.24). */
	if (e->op_mode == LMS_MODE_STREAM && !e->switch_at && !e->reset_at)
		q_clear(e);
	pthread_mutex_lock(&e->mu);
	struct lms_emu_faults fl = e->prm.faults;
	pthread_mutex_unlock(&e->mu);
	if (fl.ack_delay_ms)
		e->hold_until_s = t + (double)fl.ack_delay_ms / 1000.0;
	if (!(fl.ack_drop > 0.0 && rng_uniform(&e->rng) < fl.ack_drop)) {
		static const uint8_t ack = LMS_ACK;
		q_put(e, &ack, 1);
	}
	const uint8_t *d = f->data;
	size_t n = f->data_len;
	switch (f->cmd) {
	case LMS_CMD_RESET:
		respond(e, LMS_RSP_RESET, NULL, 0);
		e->reset_at = e->tx_enq;
		return;
	case LMS_CMD_MODE:
		if (n < 1) {
			logical_nak(e);
			return;
		}
		handle_mode(e, d, n);
		return;
	case LMS_CMD_SCAN:
		if (n == 1 && d[0] == 0x01) {
			send_scan(e);
			return;
		}
		logical_nak(e);
		return;
	case LMS_CMD_STATUS: status_reply(e); return;
	case LMS_CMD_ERRORS: respond(e, 0xB2, NULL, 0); return;
	case LMS_CMD_TYPE:
		respond(e, 0xBA, (const uint8_t *)e->prm.type, strlen(e->prm.type));
		return;
	case LMS_CMD_VARIANT: {
		if (n != 4 || e->op_mode == LMS_MODE_INSTALL) {
			logical_nak(e);
			return;
		}
		unsigned a = (unsigned)(d[0] | (d[1] << 8)), r = (unsigned)(d[2] | (d[3] << 8));
		uint8_t rep[5];
		rep[0] = 0;
		if (variant_ok(a, r)) {
			e->fov_deg = a;
			e->res_cdeg = r;
			rep[0] = 1;
			STAT_ADD(e, variant_sets, 1);
		}
		rep[1] = (uint8_t)e->fov_deg, rep[2] = (uint8_t)(e->fov_deg >> 8);
		rep[3] = (uint8_t)e->res_cdeg, rep[4] = (uint8_t)(e->res_cdeg >> 8);
		respond(e, 0xBB, rep, sizeof(rep));
		return;
	}
	case LMS_CMD_PERM_BAUD: {
		if (n != 1 || d[0] > 2) {
			logical_nak(e);
			return;
		}
		respond(e, 0xE6, d, 1);
		return;
	}
	case LMS_CMD_CONFIG_READ: respond(e, 0xF4, e->config, sizeof(e->config)); return;
	case LMS_CMD_CONFIG_WRITE: {
		struct lms_mode_info mi;
		if (e->op_mode != LMS_MODE_INSTALL ||
		    (n != LMS_CONFIG_LEN && n != LMS_CONFIG_LEN_OLD)) {
			logical_nak(e);
			return;
		}
		uint8_t rep[1 + LMS_CONFIG_LEN];
		rep[0] = 0;
		if (lms_mode_info(d[5], &mi) == NBV_OK && d[6] <= 1) {
			memcpy(e->config, d, n); /* "missing extensions are ignored" (TL 4.4) */
			rep[0] = 1;
			STAT_ADD(e, config_writes, 1);
		}
		memcpy(rep + 1, e->config, sizeof(e->config));
		respond(e, 0xF7, rep, sizeof(rep));
		return;
	}
	default: logical_nak(e); return;
	}
}

/* ---- the loop ------------------------------------------------------------------------------ */

static uint8_t garble(struct lms_emu *e)
{
	return (uint8_t)rng_below(&e->rng, 256);
}

static void rx_bytes(struct lms_emu *e, uint8_t *b, size_t n, long host_baud, double t)
{
	pthread_mutex_lock(&e->mu);
	double rxc = e->prm.faults.rx_corrupt;
	pthread_mutex_unlock(&e->mu);
	size_t k = 0;
	if (host_baud != (long)e->baud)
		STAT_ADD(e, garbled_rx, n);
	for (size_t i = 0; i < n; i++) {
		if (host_baud != (long)e->baud) {
			/* a UART at the wrong rate: framing errors, wrong bytes, fewer of them */
			if (rng_below(&e->rng, 2) == 0)
				continue;
			b[k++] = garble(e);
			continue;
		}
		uint8_t c = b[i];
		if (rxc > 0.0 && rng_uniform(&e->rng) < rxc)
			c ^= (uint8_t)(1u << rng_below(&e->rng, 8));
		b[k++] = c;
	}
	size_t fed = 0;
	uint64_t ms = (uint64_t)(t * 1000.0);
	struct lms_event ev;
	for (unsigned g = 0; fed < k && g < 4u * LMS_PARSER_BUF; g++) {
		fed += lms_parser_feed(&e->rxp, b + fed, k - fed, ms);
		for (unsigned h = 0; h < LMS_PARSER_BUF; h++) {
			enum lms_event_kind kind = lms_parser_next(&e->rxp, &ev);
			if (kind == LMS_EV_NONE)
				break;
			if (kind == LMS_EV_FRAME) {
				handle_request(e, &ev.frame, t);
			} else if (kind == LMS_EV_BAD_CRC) {
				static const uint8_t nak = LMS_NAK;
				STAT_ADD(e, naks_sent, 1);
				q_put(e, &nak, 1);
			}
		}
	}
}

static void tx_pump(struct lms_emu *e, long host_baud, double t, double dt)
{
	double rate = (double)e->baud / 10.0 * e->prm.speedup; /* bytes per second */
	e->tx_credit += dt * rate;
	/* No catch-up bursts beyond 4 ms of line time, but room for one whole telegram. */
	double cap = rate * 0.004 > (double)LMS_FRAME_MAX + LMS_EMU_BURST
			     ? rate * 0.004
			     : (double)LMS_FRAME_MAX + LMS_EMU_BURST;
	if (e->tx_credit > cap)
		e->tx_credit = cap;
	if (t < e->hold_until_s)
		return;
	pthread_mutex_lock(&e->mu);
	double cor = e->prm.faults.tx_corrupt, drop = e->prm.faults.tx_drop;
	uint32_t burst_ms = e->prm.faults.burst_ms;
	pthread_mutex_unlock(&e->mu);
	if (e->lat_n > 0 && (t >= e->lat_flush_s || burst_ms == 0)) {
		ssize_t r = write(e->fd, e->lat, e->lat_n);
		size_t wr = r > 0 ? (size_t)r : 0;
		if (wr < e->lat_n) /* no flow control: what the host cannot take is lost */
			STAT_ADD(e, tx_overflow, e->lat_n - wr);
		e->lat_n = 0;
	}
	uint8_t out[4096];
	size_t k = 0, take = 0;
	/* With a bursting USB adapter in front (faults.burst_ms) the adapter decides when
	 * the host sees bytes, and it may split a telegram: the line paces bytes as due. */
	size_t avail = burst_ms ? (size_t)e->tx_credit : whole_telegrams(e, (size_t)e->tx_credit);
	/* stop at a pending switch/reset point so it happens exactly after that byte */
	uint64_t limit = UINT64_MAX;
	if (e->switch_at)
		limit = e->switch_at;
	if (e->reset_at && e->reset_at < limit)
		limit = e->reset_at;
	while (take < e->tx_n && take < avail && k < sizeof(out) && e->tx_sent + take < limit) {
		uint8_t c = e->txq[(e->tx_head + take) % LMS_EMU_TXQ];
		take++;
		if (host_baud != (long)e->baud) {
			if (rng_below(&e->rng, 2) == 0)
				continue;
			c = garble(e);
		} else {
			if (drop > 0.0 && rng_uniform(&e->rng) < drop)
				continue;
			if (cor > 0.0 && rng_uniform(&e->rng) < cor)
				c ^= (uint8_t)(1u << rng_below(&e->rng, 8));
		}
		out[k++] = c;
	}
	if (take == 0)
		goto markers;
	size_t w = 0;
	if (k > 0 && burst_ms > 0) {
		/* the adapter takes what the line delivers and releases it in bursts */
		w = k <= sizeof(e->lat) - e->lat_n ? k : sizeof(e->lat) - e->lat_n;
		if (e->lat_n == 0)
			e->lat_flush_s = t + (double)burst_ms / 1000.0 / e->prm.speedup;
		memcpy(e->lat + e->lat_n, out, w);
		e->lat_n += w;
	} else if (k > 0) {
		ssize_t r = write(e->fd, out, k);
		if (r < 0 && errno != EAGAIN)
			return;
		w = r > 0 ? (size_t)r : 0;
	}
	/*
	 * The LMS has no flow control: what the host's buffer cannot take is lost, as on a
	 * real UART whose receive buffer overflows (a host that reads seldom sees broken
	 * frames, then fresh ones, never a backlog of old scans).
	 */
	if (w < k)
		STAT_ADD(e, tx_overflow, k - w);
	e->tx_head = (e->tx_head + take) % LMS_EMU_TXQ;
	e->tx_n -= take;
	e->tx_sent += take;
	e->tx_credit -= (double)take;
	STAT_ADD(e, bytes_tx, w);
markers:
	if (e->switch_at && e->tx_sent >= e->switch_at) {
		e->baud = e->switch_to;
		e->switch_at = 0;
		STAT_ADD(e, baud_switches, 1);
		e->tx_credit = 0;
	}
	if (e->reset_at && e->tx_sent >= e->reset_at) {
		e->reset_at = 0;
		do_reset(e, t + RESET_GAP_S);
	}
}

/*
 * How long the thread may sleep on the fd: LOOP_MS while bytes are paced out (the line
 * rate), else until the next scan or power-on telegram is due, at most IDLE_MS (a stop
 * or an injected reset is seen that fast); a host request wakes it at once.
 */
static int next_wait_ms(const struct lms_emu *e, double t)
{
	if (e->tx_n > 0 || t < e->hold_until_s || e->reset_at || e->switch_at)
		return LOOP_MS;
	double next = t + IDLE_MS * 1e-3;
	if (e->op_mode == LMS_MODE_STREAM && e->next_scan_s < next)
		next = e->next_scan_s;
	if (e->power_on_at_s > 0.0 && e->power_on_at_s < next)
		next = e->power_on_at_s;
	double ms = ceil((next - t) * 1e3);
	return ms < LOOP_MS ? LOOP_MS : ms > IDLE_MS ? IDLE_MS : (int)ms;
}

static void *emu_main(void *arg)
{
	struct lms_emu *e = arg;
	emu_thread_boost();
	e->last_s = now_s();
	if (e->prm.send_power_on)
		e->power_on_at_s = e->last_s +
				   (double)e->prm.power_on_delay_ms / 1000.0 / e->prm.speedup +
				   1e-6;
	if (e->op_mode == LMS_MODE_STREAM)
		e->next_scan_s = e->last_s;
	uint8_t buf[512];
	while (!atomic_load(&e->stop)) {
		struct pollfd p = {.fd = e->fd, .events = POLLIN};
		int pr = poll(&p, 1, next_wait_ms(e, now_s()));
		double t = now_s();
		double dt = t - e->last_s;
		e->last_s = t;
		long host_baud = serlink_fd_get_baud(e->fd);
		if (pr > 0 && (p.revents & POLLIN)) {
			ssize_t r = read(e->fd, buf, sizeof(buf));
			if (r > 0)
				rx_bytes(e, buf, (size_t)r, host_baud, t);
			else
				pr = -1; /* readable but nothing read (EIO: no slave) */
		}
		if (pr < 0 || (pr > 0 && !(p.revents & POLLIN))) {
			/* A pty master without a slave polls POLLHUP (or EIO) at once: sleep a
			 * tick, or this thread (SCHED_FIFO, sim/emu_thread.h) would spin. */
			struct timespec ts = {0, LOOP_MS * 1000000L};
			nanosleep(&ts, NULL);
		}
		pthread_mutex_lock(&e->mu);
		int inj = e->inject_reset;
		e->inject_reset = 0;
		pthread_mutex_unlock(&e->mu);
		if (inj)
			do_reset(e, t);
		if (e->power_on_at_s > 0.0 && t >= e->power_on_at_s && e->tx_n == 0) {
			e->power_on_at_s = 0.0;
			respond(e, LMS_RSP_POWER_ON, (const uint8_t *)e->prm.type,
				strlen(e->prm.type));
		}
		if (e->op_mode == LMS_MODE_STREAM && t >= e->next_scan_s) {
			double period = ROTATION_S * rotations(e->res_cdeg) / e->prm.speedup;
			/* one scan per period while the line keeps up; lost rotations otherwise */
			if (e->tx_n == 0 && q_room(e) > LMS_FRAME_MAX + LMS_EMU_BURST) {
				send_scan(e);
				e->next_scan_s += period;
				if (e->next_scan_s < t) {
					double lag = floor((t - e->next_scan_s) / period) + 1.0;
					STAT_ADD(e, scans_skipped, (uint32_t)lag);
					e->next_scan_s += lag * period;
				}
			}
		}
		tx_pump(e, host_baud, t, dt);
	}
	return NULL;
}

int lms_emu_start(struct lms_emu *e, int master_fd, const struct lms_emu_params *p)
{
	if (!e || !p || master_fd < 0 || lms_baud_mode(p->initial_baud) < 0 ||
	    lms_baud_mode(p->power_on_baud) < 0 || !variant_ok(p->fov_deg, p->res_cdeg) ||
	    !(p->speedup > 0.0))
		return NBV_EINVAL;
	memset(e, 0, sizeof(*e));
	e->prm = *p;
	e->fd = master_fd;
	int fl = fcntl(master_fd, F_GETFL);
	if (fl < 0 || fcntl(master_fd, F_SETFL, fl | O_NONBLOCK) != 0)
		return NBV_EIO;
	e->baud = p->initial_baud;
	e->op_mode = p->streaming_at_start ? LMS_MODE_STREAM : LMS_MODE_ON_REQUEST;
	e->fov_deg = p->fov_deg;
	e->res_cdeg = p->res_cdeg;
	memcpy(e->config, p->config, sizeof(e->config));
	lms_parser_init(&e->rxp, LMS_PARSE_REQUESTS, 0);
	rng_seed(&e->rng, p->seed);
	atomic_store(&e->stop, 0);
	if (rt_mutex_init(&e->mu) != 0)
		return NBV_EIO;
	if (pthread_create(&e->thread, NULL, emu_main, e) != 0) {
		pthread_mutex_destroy(&e->mu);
		return NBV_EIO;
	}
	e->running = 1;
	return NBV_OK;
}

void lms_emu_stop(struct lms_emu *e)
{
	if (!e || !e->running)
		return;
	atomic_store(&e->stop, 1);
	pthread_join(e->thread, NULL);
	pthread_mutex_destroy(&e->mu);
	e->running = 0;
}

int lms_emu_sent(struct lms_emu *e, uint32_t seq, struct lms_emu_rec *out)
{
	int rc = NBV_ENOENT;
	pthread_mutex_lock(&e->mu);
	const struct lms_emu_rec *r = &e->rec[seq % LMS_EMU_REC];
	if (seq > 0 && r->seq == seq) {
		*out = *r;
		rc = NBV_OK;
	}
	pthread_mutex_unlock(&e->mu);
	return rc;
}

void lms_emu_get_stats(struct lms_emu *e, struct lms_emu_stats *out)
{
	pthread_mutex_lock(&e->mu);
	*out = e->stats;
	pthread_mutex_unlock(&e->mu);
}

void lms_emu_set_faults(struct lms_emu *e, const struct lms_emu_faults *f)
{
	pthread_mutex_lock(&e->mu);
	e->prm.faults = *f;
	pthread_mutex_unlock(&e->mu);
}

void lms_emu_inject_reset(struct lms_emu *e)
{
	pthread_mutex_lock(&e->mu);
	e->inject_reset = 1;
	pthread_mutex_unlock(&e->mu);
}
