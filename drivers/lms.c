/* SICK LMS 2xx driver: transactions, bring-up, scans (see drivers/lms.h). */
#include "drivers/lms.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"

#define RX_CHUNK 512u /* bytes per read: > one 500 kBd rotation's 508 bytes (TL p.22) */

static uint64_t mono_ms(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (uint64_t)t.tv_sec * 1000u + (uint64_t)t.tv_nsec / 1000000u;
}

static double mono_s(void)
{
	struct timespec t;
	clock_gettime(CLOCK_MONOTONIC, &t);
	return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

static void sleep_us(unsigned us)
{
	struct timespec t = {(time_t)(us / 1000000u), (long)(us % 1000000u) * 1000L};
	for (int i = 0; i < 100 && nanosleep(&t, &t) != 0; i++)
		;
}

static void note(struct lms_dev *d, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void note(struct lms_dev *d, const char *fmt, ...)
{
	if (!d->log)
		return;
	char line[256];
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(line, sizeof(line), fmt, ap);
	va_end(ap);
	d->log(d->log_ctx, line);
}

static int seterr(struct lms_dev *d, int code, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static int seterr(struct lms_dev *d, int code, const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(d->err, sizeof(d->err), fmt, ap);
	va_end(ap);
	return code;
}

void lms_params_default(struct lms_params *p)
{
	memset(p, 0, sizeof(*p));
	p->baud = 38400;
	p->fov_deg = 180;
	p->res_deg = 1.0;
	p->unit = LMS_UNIT_MM;
	p->meas_mode = 0;
	p->streaming = 1;
	p->baud_settle_ms = 250;
	p->stall_ms = 2000;
	p->interbyte_ms = LMS_INTERBYTE_HOST_MS;
	p->fresh = 1;
	memcpy(p->password, "SICK_LMS", 9);
	p->rates[0] = 9600;
	p->rates[1] = 38400;
	p->rates[2] = 19200;
	p->rates[3] = 500000;
}

static int params_ok(const struct lms_params *p)
{
	struct lms_mode_info mi;
	if (lms_baud_mode(p->baud) < 0 || p->unit > LMS_UNIT_MM || p->address > 0x7F ||
	    p->interbyte_ms < 1u || p->interbyte_ms > LMS_INTERBYTE_MAX_MS)
		return 0;
	if (lms_mode_info(p->meas_mode, &mi) != NBV_OK || !mi.ranges)
		return 0;
	if (p->fov_deg == 180)
		return p->res_deg == 1.0 || p->res_deg == 0.5;
	if (p->fov_deg == 100)
		return p->res_deg == 1.0 || p->res_deg == 0.5 || p->res_deg == 0.25;
	return 0;
}

int lms_init(struct lms_dev *d, struct serlink link, const struct lms_params *p,
	     void (*log)(void *log_ctx, const char *line), void *log_ctx)
{
	if (!d || !p || !link.ops || !params_ok(p))
		return NBV_EINVAL;
	memset(d, 0, sizeof(*d));
	d->link = link;
	d->prm = *p;
	for (unsigned i = 0; i < LMS_N_RATES; i++)
		if (d->prm.rates[i] && lms_baud_mode(d->prm.rates[i]) < 0)
			return NBV_EINVAL;
	d->log = log;
	d->log_ctx = log_ctx;
	lms_parser_init(&d->parser, LMS_PARSE_RESPONSES, p->address);
	lms_parser_set_gap(&d->parser, p->interbyte_ms);
	d->baud = 0;
	return NBV_OK;
}

/* ---- byte level ----------------------------------------------------------------------- */

static int link_err(struct lms_dev *d, int rc, const char *what)
{
	return seterr(d, rc, "%s: %s (%s)", what, nbv_strerror(rc), serlink_last_error(&d->link));
}

static int send_frame(struct lms_dev *d, const uint8_t *f, size_t n)
{
	if (d->baud > 38400u) {
		/*
		 * 500 kBd: the LMS wants >= 55 us between host bytes (TL p.24); a byte lasts
		 * 20 us, so pace per byte (STB, PLAYER). The device cuts a request at a
		 * silence of LMS_INTERBYTE_MS: a host thread preempted between two bytes for
		 * longer than half that (a loaded machine, no real-time priority) may have
		 * lost its request, so it waits until the device has certainly dropped the
		 * part it got and sends the request again from its start, at most
		 * LMS_LATE_RESENDS times; after that the request goes out as it comes and
		 * the caller's tries (LMS_TRIES) handle a lost one.
		 */
		unsigned resends = 0;
		double prev = 0.0;
		for (size_t i = 0; i < n; i++) {
			double now = mono_s();
			if (i > 0 && resends < LMS_LATE_RESENDS &&
			    now - prev > LMS_INTERBYTE_MS * 0.5e-3) {
				resends++;
				d->stats.late_resends++;
				sleep_us(2u * LMS_INTERBYTE_MS * 1000u);
				i = 0;
			}
			int rc = serlink_write(&d->link, f + i, 1, 100);
			if (rc < 0)
				return link_err(d, rc, "write");
			rc = serlink_drain(&d->link);
			if (rc < 0)
				return link_err(d, rc, "drain");
			prev = mono_s();
			sleep_us(LMS_BYTE_GAP_US);
		}
		return NBV_OK;
	}
	int rc = serlink_write(&d->link, f, n, 1000);
	if (rc < 0)
		return link_err(d, rc, "write");
	rc = serlink_drain(&d->link);
	return rc < 0 ? link_err(d, rc, "drain") : NBV_OK;
}

/*
 * Read once and feed the parser. The parser's silence rule needs the time between
 * bytes on the line, not the time between our reads (a descheduled host would see
 * old bytes as late), so the clock passed to it only advances by the time a read
 * actually waited with nothing to read.
 */
static int pump(struct lms_dev *d, uint32_t wait_ms)
{
	uint8_t buf[RX_CHUNK];
	/*
	 * Read no more than the parser can take: pump only runs when the parser has no
	 * event left, so it holds at most one partial frame (< LMS_FRAME_MAX) and the
	 * room is >= LMS_PARSER_BUF - LMS_FRAME_MAX > 0; nothing is ever dropped here.
	 */
	size_t used = (size_t)d->parser.n - (size_t)d->parser.pending;
	size_t room = LMS_PARSER_BUF - used;
	size_t cap = room < sizeof(buf) ? room : sizeof(buf);
	uint32_t gap = d->parser.gap_ms;
	uint32_t w = wait_ms < gap ? wait_ms : gap;
	uint64_t t0 = mono_ms();
	int rc = serlink_read(&d->link, buf, cap, w);
	uint64_t el = mono_ms() - t0;
	if (rc == NBV_ETIMEDOUT) {
		/* Only a wait that ended with nothing to read is silence on the line: a read
		 * that returns bytes late (the host was descheduled) says nothing of when they
		 * arrived, so it must not cut the telegram they belong to. */
		d->line_ms += el;
		lms_parser_tick(&d->parser, d->line_ms);
		return 0;
	}
	if (rc < 0)
		return link_err(d, rc, "read");
	d->stats.bytes_rx += (uint64_t)rc;
	size_t fed = lms_parser_feed(&d->parser, buf, (size_t)rc, d->line_ms);
	if (fed != (size_t)rc)
		return seterr(d, NBV_EFULL, "lms: parser full (internal error)");
	return rc;
}

/* Next parser event before deadline (LMS_EV_NONE on timeout); *err set on link error. */
static enum lms_event_kind next_event(struct lms_dev *d, struct lms_event *ev, uint64_t deadline,
				      int *err)
{
	*err = NBV_OK;
	bool looked = false;
	for (unsigned g = 0; g < 1000000u; g++) {
		enum lms_event_kind k = lms_parser_next(&d->parser, ev);
		if (k != LMS_EV_NONE)
			return k;
		uint64_t now = mono_ms();
		if (now >= deadline) {
			/* Judged on arrival: bytes that came while this thread was not
			 * scheduled count; take what is waiting once before giving up. */
			if (looked)
				return LMS_EV_NONE;
			looked = true;
			int rc = pump(d, 0);
			if (rc < 0) {
				*err = rc;
				return LMS_EV_NONE;
			}
			continue;
		}
		int rc = pump(d, (uint32_t)(deadline - now));
		if (rc < 0) {
			*err = rc;
			return LMS_EV_NONE;
		}
	}
	return LMS_EV_NONE;
}

static void flush_input(struct lms_dev *d)
{
	serlink_flush(&d->link, SERLINK_BUF_INPUT);
	lms_parser_reset(&d->parser);
}

static void keep_reply(struct lms_dev *d, const struct lms_frame *f)
{
	memcpy(d->reply, f->raw, f->raw_len);
	d->rsp = *f;
	d->rsp.raw = d->reply;
	d->rsp.data = d->reply + 5;
}

/* ---- transactions ---------------------------------------------------------------------- */

static int transact(struct lms_dev *d, uint8_t cmd, const uint8_t *data, size_t n, uint8_t expect,
		    uint32_t reply_ms, unsigned tries)
{
	int len = lms_build_request(d->tx, sizeof(d->tx), d->prm.address, cmd, data, n);
	if (len < 0)
		return seterr(d, len, "request %02X: cannot build", cmd);
	int last = NBV_ETIMEDOUT;
	seterr(d, NBV_ETIMEDOUT, "request %02X (%s): no answer", cmd, lms_cmd_name(cmd));
	for (unsigned t = 0; t < tries; t++) {
		if (t > 0)
			d->stats.retries++;
		/* Stale bytes (stream leftovers) must not pass for this reply (STB, PLAYER). */
		flush_input(d);
		int rc = send_frame(d, d->tx, (size_t)len);
		if (rc < 0)
			return rc;
		struct lms_event ev;
		int err, acked = 0, replied = 0;
		uint64_t deadline = mono_ms() + LMS_ACK_TIMEOUT_MS;
		while (!acked && !replied) {
			enum lms_event_kind k = next_event(d, &ev, deadline, &err);
			if (err < 0)
				return err;
			if (k == LMS_EV_NONE)
				break;
			if (k == LMS_EV_ACK)
				acked = 1;
			else if (k == LMS_EV_NAK)
				break;
			else if (k == LMS_EV_FRAME &&
				 (ev.frame.cmd == expect || ev.frame.cmd == LMS_RSP_NAK))
				replied = 1; /* the ACK was lost; the reply says enough */
			else if (k == LMS_EV_FRAME && ev.frame.cmd == LMS_RSP_POWER_ON)
				d->saw_power_on = 1;
		}
		if (!acked && !replied) {
			if (ev.kind == LMS_EV_NAK) {
				d->stats.naks++;
				last = seterr(d, NBV_EPROTO,
					      "request %02X: NAK (bad CRC at device)", cmd);
				sleep_us(LMS_NAK_WAIT_MS * 1000u);
			} else {
				d->stats.ack_timeouts++;
				last = seterr(d, NBV_ETIMEDOUT, "request %02X (%s): no ACK", cmd,
					      lms_cmd_name(cmd));
			}
			continue;
		}
		deadline = mono_ms() + reply_ms;
		while (!replied) {
			enum lms_event_kind k = next_event(d, &ev, deadline, &err);
			if (err < 0)
				return err;
			if (k == LMS_EV_NONE)
				break;
			if (k != LMS_EV_FRAME)
				continue;
			if (ev.frame.cmd == expect || ev.frame.cmd == LMS_RSP_NAK)
				replied = 1;
			else if (ev.frame.cmd == LMS_RSP_POWER_ON)
				d->saw_power_on = 1;
		}
		if (!replied) {
			last = seterr(d, NBV_ETIMEDOUT, "request %02X (%s): ACK but no %02X reply",
				      cmd, lms_cmd_name(cmd), expect);
			continue;
		}
		keep_reply(d, &ev.frame);
		if (d->rsp.cmd == LMS_RSP_NAK) {
			d->stats.logical_naks++;
			return seterr(d, NBV_EPROTO, "request %02X (%s): logical NAK (92h)", cmd,
				      lms_cmd_name(cmd));
		}
		unsigned sev = LMS_STATUS_SEVERITY(d->rsp.status);
		if (sev >= LMS_SEVERITY_ERROR && sev <= 4u)
			return seterr(d, NBV_EFAULT,
				      "request %02X: device status %02X (severity %u)", cmd,
				      d->rsp.status, sev);
		if (sev >= 1u && sev <= 4u)
			d->stats.status_warnings++;
		d->err[0] = 0;
		return NBV_OK;
	}
	return last;
}

int lms_command(struct lms_dev *d, uint8_t cmd, const uint8_t *data, size_t n, uint8_t expect,
		uint32_t reply_ms)
{
	if (!d)
		return NBV_EINVAL;
	return transact(d, cmd, data, n, expect, reply_ms, LMS_TRIES);
}

static int mode_cmd(struct lms_dev *d, const uint8_t *data, size_t n)
{
	int rc = transact(d, LMS_CMD_MODE, data, n, 0xA0, LMS_MODE_MS, LMS_TRIES);
	if (rc != NBV_OK)
		return rc;
	if (d->rsp.data_len < 1 || d->rsp.data[0] != 0)
		return seterr(d, NBV_EPROTO, "mode %02X refused (A0 %02X: %s)", data[0],
			      d->rsp.data_len ? d->rsp.data[0] : 0xFF,
			      d->rsp.data_len && d->rsp.data[0] == 1 ? "wrong password" : "fault");
	return NBV_OK;
}

static int set_host_baud(struct lms_dev *d, unsigned baud)
{
	int rc = serlink_set_baud(&d->link, baud);
	if (rc < 0)
		return link_err(d, rc, "set host baud");
	d->baud = baud;
	return NBV_OK;
}

static int read_status(struct lms_dev *d)
{
	int rc = transact(d, LMS_CMD_STATUS, NULL, 0, 0xB1, LMS_REPLY_MS, LMS_TRIES);
	if (rc != NBV_OK)
		return rc;
	if (lms_status_decode(d->rsp.data, d->rsp.data_len, &d->status) != NBV_OK)
		return seterr(d, NBV_EPROTO, "B1 status reply too short (%u bytes)",
			      d->rsp.data_len);
	return NBV_OK;
}

int lms_detect_baud(struct lms_dev *d)
{
	static const uint8_t probe = LMS_MODE_ON_REQUEST; /* also stops a leftover stream */
	for (unsigned round = 0; round < 2; round++) {
		for (unsigned i = 0; i < LMS_N_RATES; i++) {
			unsigned r = d->prm.rates[i];
			if (r == 0)
				continue;
			int rc = serlink_set_baud(&d->link, r);
			if (rc == NBV_EUNSUP) {
				note(d, "lms: host cannot set %u Bd, skipped", r);
				continue;
			}
			if (rc < 0)
				return link_err(d, rc, "set host baud");
			d->baud = r;
			rc = transact(d, LMS_CMD_MODE, &probe, 1, 0xA0, 500, 1);
			if (rc == NBV_OK) {
				d->streaming = 0;
				note(d, "lms: device answers at %u Bd", r);
				return (int)r;
			}
			if (rc != NBV_ETIMEDOUT && rc != NBV_EPROTO)
				return rc;
		}
	}
	return seterr(d, NBV_ETIMEDOUT, "lms: no answer at any rate (9600/19200/38400/500000)");
}

int lms_set_baud(struct lms_dev *d, unsigned baud)
{
	int mode = lms_baud_mode(baud);
	if (!d || mode < 0)
		return NBV_EINVAL;
	uint8_t m = (uint8_t)mode;
	/* A0 comes at the old rate (TL p.44); then both sides use the new one. */
	int rc = mode_cmd(d, &m, 1);
	if (rc != NBV_OK)
		return rc;
	rc = set_host_baud(d, baud);
	if (rc != NBV_OK)
		return rc;
	if (d->prm.baud_settle_ms)
		sleep_us(d->prm.baud_settle_ms * 1000u);
	rc = read_status(d);
	if (rc != NBV_OK)
		return rc;
	if (d->status.baud != baud)
		return seterr(d, NBV_EPROTO, "baud switch: device reports %u Bd, wanted %u",
			      d->status.baud, baud);
	note(d, "lms: switched to %u Bd", baud);
	return NBV_OK;
}

int lms_stream(struct lms_dev *d, int on)
{
	uint8_t m = on ? LMS_MODE_STREAM : LMS_MODE_ON_REQUEST;
	int rc = mode_cmd(d, &m, 1);
	if (rc == NBV_OK)
		d->streaming = on;
	return rc;
}

static int read_config(struct lms_dev *d)
{
	int rc = transact(d, LMS_CMD_CONFIG_READ, NULL, 0, 0xF4, LMS_REPLY_MS, LMS_TRIES);
	if (rc != NBV_OK)
		return rc;
	uint16_t n = d->rsp.data_len;
	if (n != LMS_CONFIG_LEN && n != LMS_CONFIG_LEN_OLD)
		return seterr(d, NBV_EPROTO, "F4 config: %u bytes (want 34 or 32)", n);
	memcpy(d->config, d->rsp.data, n);
	d->config_len = n;
	return NBV_OK;
}

static int set_variant(struct lms_dev *d)
{
	unsigned res_cdeg = (unsigned)(d->prm.res_deg * 100.0 + 0.5);
	if (d->status.angle_deg == d->prm.fov_deg && d->status.res_cdeg == res_cdeg)
		return NBV_OK;
	uint8_t v[4] = {(uint8_t)d->prm.fov_deg, (uint8_t)(d->prm.fov_deg >> 8), (uint8_t)res_cdeg,
			(uint8_t)(res_cdeg >> 8)};
	int rc = transact(d, LMS_CMD_VARIANT, v, 4, 0xBB, LMS_MODE_MS, LMS_TRIES);
	if (rc != NBV_OK)
		return rc;
	const uint8_t *r = d->rsp.data;
	if (d->rsp.data_len < 5 || r[0] != 1 || (r[1] | (r[2] << 8)) != (int)d->prm.fov_deg ||
	    (r[3] | (r[4] << 8)) != (int)res_cdeg)
		return seterr(d, NBV_EUNSUP, "variant %u deg / %.2f deg refused", d->prm.fov_deg,
			      d->prm.res_deg);
	note(d, "lms: variant set to %u deg / %.2f deg", d->prm.fov_deg, d->prm.res_deg);
	return NBV_OK;
}

static int set_config(struct lms_dev *d)
{
	uint8_t want[LMS_CONFIG_LEN];
	memcpy(want, d->config, d->config_len);
	want[5] = d->prm.meas_mode;
	want[6] = d->prm.unit;
	want[4] = (uint8_t)(d->prm.indices ? (want[4] | 0x02u) : (want[4] & ~0x02u));
	if (memcmp(want, d->config, d->config_len) == 0) {
		note(d, "lms: configuration unchanged, not written (EPROM cycles)");
		return NBV_OK;
	}
	uint8_t pw[9];
	pw[0] = LMS_MODE_INSTALL;
	memcpy(pw + 1, d->prm.password, 8);
	int rc = mode_cmd(d, pw, 9);
	if (rc != NBV_OK)
		return rc;
	d->stats.config_writes++;
	rc = transact(d, LMS_CMD_CONFIG_WRITE, want, d->config_len, 0xF7, LMS_CONFIG_WRITE_MS,
		      LMS_TRIES);
	if (rc != NBV_OK)
		return rc;
	if (d->rsp.data_len < 1 || d->rsp.data[0] != 1)
		return seterr(d, NBV_EPROTO, "77 config write refused (F7 %02X)",
			      d->rsp.data_len ? d->rsp.data[0] : 0xFF);
	static const uint8_t on_req = LMS_MODE_ON_REQUEST;
	rc = mode_cmd(d, &on_req, 1);
	if (rc != NBV_OK)
		return rc;
	rc = read_config(d);
	if (rc != NBV_OK)
		return rc;
	if (memcmp(want, d->config, d->config_len) != 0)
		return seterr(d, NBV_EPROTO, "config read back differs from what was written");
	note(d, "lms: configuration written (mode %02X, unit %s, indices %s)", want[5],
	     want[6] ? "mm" : "cm", d->prm.indices ? "on" : "off");
	return NBV_OK;
}

static int wait_power_on(struct lms_dev *d)
{
	int rc = set_host_baud(d, 9600);
	if (rc != NBV_OK)
		return rc;
	uint64_t deadline = mono_ms() + d->prm.power_on_wait_ms;
	struct lms_event ev;
	int err;
	/* Never flush here: the 90h may already be waiting. */
	for (unsigned g = 0; g < 1000000u; g++) {
		enum lms_event_kind k = next_event(d, &ev, deadline, &err);
		if (err < 0)
			return err;
		if (k == LMS_EV_NONE)
			break;
		if (k == LMS_EV_FRAME && ev.frame.cmd == LMS_RSP_POWER_ON) {
			size_t n =
				ev.frame.data_len < LMS_TYPE_MAX ? ev.frame.data_len : LMS_TYPE_MAX;
			memcpy(d->type, ev.frame.data, n);
			d->type[n] = 0;
			note(d, "lms: power-on telegram \"%s\"", d->type);
			return NBV_OK;
		}
	}
	note(d, "lms: no power-on telegram within %u ms; probing", d->prm.power_on_wait_ms);
	return NBV_OK;
}

int lms_bringup(struct lms_dev *d)
{
	if (!d)
		return NBV_EINVAL;
	d->started = 0;
	d->streaming = 0;
	d->saw_power_on = 0;
	int rc;
	if (d->prm.power_on_wait_ms && (rc = wait_power_on(d)) != NBV_OK)
		return rc;
	rc = lms_detect_baud(d);
	if (rc < 0)
		return rc;
	if ((unsigned)rc != d->prm.baud && (rc = lms_set_baud(d, d->prm.baud)) != NBV_OK)
		return rc;
	if ((rc = transact(d, LMS_CMD_TYPE, NULL, 0, 0xBA, LMS_REPLY_MS, LMS_TRIES)) != NBV_OK)
		return rc;
	size_t n = d->rsp.data_len < LMS_TYPE_MAX ? d->rsp.data_len : LMS_TYPE_MAX;
	memcpy(d->type, d->rsp.data, n);
	while (n > 0 && (d->rsp.data[n - 1] == ' ' || d->rsp.data[n - 1] == 0))
		n--;
	d->type[n] = 0;
	if ((rc = read_status(d)) != NBV_OK)
		return rc;
	if (d->status.dev_status != 0)
		return seterr(d, NBV_EFAULT, "device reports status %02X (defective)",
			      d->status.dev_status);
	if ((rc = read_config(d)) != NBV_OK)
		return rc;
	if ((rc = set_variant(d)) != NBV_OK)
		return rc;
	if ((rc = set_config(d)) != NBV_OK)
		return rc;
	if ((rc = read_status(d)) != NBV_OK)
		return rc;
	if (d->prm.streaming && (rc = lms_stream(d, 1)) != NBV_OK)
		return rc;
	d->saw_power_on = 0;
	d->started = 1;
	d->stall_acc_ms = 0;
	d->last_read_ms = 0;
	note(d, "lms: %s ready at %u Bd, %u deg / %.2f deg, %s, %s", d->type, d->baud,
	     d->prm.fov_deg, d->prm.res_deg, d->prm.unit ? "mm" : "cm",
	     d->prm.streaming ? "streaming" : "polled");
	return NBV_OK;
}

/* ---- scans -------------------------------------------------------------------------- */

static int deliver(struct lms_dev *d, const struct lms_frame *f, struct scan *out)
{
	if (LMS_STATUS_SEVERITY(f->status) >= LMS_SEVERITY_ERROR &&
	    LMS_STATUS_SEVERITY(f->status) <= 4u)
		return seterr(d, NBV_EFAULT, "B0 with device status %02X", f->status);
	if (lms_b0_decode(f->data, f->data_len, d->prm.meas_mode, &d->b0) != NBV_OK ||
	    d->b0.unit != d->prm.unit || d->b0.has_indices != (d->prm.indices ? 1 : 0) ||
	    lms_b0_to_scan(&d->b0, d->prm.fov_deg, d->prm.res_deg, d->prm.r_cap_m, mono_s(), out) !=
		    NBV_OK) {
		d->stats.bad_scans++;
		return NBV_EPROTO;
	}
	d->stats.scans++;
	return NBV_OK;
}

static int recover_reset(struct lms_dev *d, const char *why)
{
	d->stats.resets++;
	note(d, "lms: %s; bringing the device up again", why);
	int rc = lms_bringup(d);
	return rc == NBV_OK ? NBV_OK : rc;
}

static double scan_rate_hz(const struct lms_dev *d, double frame_bytes);

static double frame_bytes(const struct lms_dev *d)
{
	double beams = (double)d->prm.fov_deg / d->prm.res_deg + 1.0;
	return 6.0 + 1.0 + 2.0 + 2.0 * beams + (d->prm.indices ? 2.0 : 0.0) + 1.0;
}

/* Streaming read; t_in is when the caller asked. */
static int read_stream(struct lms_dev *d, struct scan *out, uint32_t timeout_ms);

int lms_read_scan(struct lms_dev *d, struct scan *out, uint32_t timeout_ms)
{
	if (!d || !out)
		return NBV_EINVAL;
	if (!d->started)
		return seterr(d, NBV_ESTATE, "lms: not started");
	if (d->saw_power_on) {
		int rc = recover_reset(d, "unsolicited power-on telegram (device reset)");
		if (rc != NBV_OK)
			return rc;
	}
	if (d->prm.streaming && d->prm.stall_ms && d->stall_acc_ms > d->prm.stall_ms) {
		int rc = recover_reset(d, "stream stalled (device reset or unplugged?)");
		if (rc != NBV_OK)
			return rc;
	}
	if (!d->prm.streaming) {
		static const uint8_t one = 0x01;
		/* the reply starts within 60 ms but then takes its time on the line: a 0.25 deg
		 * B0 (812 bytes) needs 846 ms at 9600 Bd */
		unsigned beams = (unsigned)((double)d->prm.fov_deg / d->prm.res_deg + 1.0);
		uint32_t line_ms = (uint32_t)((LMS_FRAME_OVH + 6u + 2u * beams) * 10000u / d->baud);
		int rc = transact(d, LMS_CMD_SCAN, &one, 1, 0xB0, LMS_SCAN_POLL_MS + line_ms,
				  LMS_TRIES);
		if (rc != NBV_OK) {
			if (d->saw_power_on)
				return recover_reset(d, "unsolicited power-on telegram") == NBV_OK
					       ? NBV_ETIMEDOUT
					       : rc;
			return rc;
		}
		return deliver(d, &d->rsp, out);
	}
	int rc = read_stream(d, out, timeout_ms);
	d->last_read_ms = mono_ms();
	return rc;
}

static int read_stream(struct lms_dev *d, struct scan *out, uint32_t timeout_ms)
{
	uint64_t t_in = mono_ms(), deadline = t_in + timeout_ms;
	if (d->prm.fresh && d->last_read_ms) {
		double period_ms = 1000.0 / scan_rate_hz(d, frame_bytes(d));
		double stale_ms = 2.0 * period_ms > 50.0 ? 2.0 * period_ms : 50.0;
		if ((double)(t_in - d->last_read_ms) > stale_ms)
			flush_input(d); /* a backlog of old scans: wait for a new one */
	}
	struct lms_event ev;
	int err;
	for (unsigned g = 0; g < 1000000u; g++) {
		enum lms_event_kind k = next_event(d, &ev, deadline, &err);
		if (err < 0 || k == LMS_EV_NONE) {
			d->stall_acc_ms += mono_ms() - t_in;
			if (err < 0)
				return err;
			return seterr(d, NBV_ETIMEDOUT, "lms: no scan within %u ms", timeout_ms);
		}
		if (k != LMS_EV_FRAME)
			continue;
		d->stall_acc_ms = 0; /* a good frame: the device is there, at this rate */
		t_in = mono_ms();
		if (ev.frame.cmd == LMS_RSP_POWER_ON) {
			int rc = recover_reset(d, "unsolicited power-on telegram (device reset)");
			if (rc != NBV_OK)
				return rc;
			continue;
		}
		if (ev.frame.cmd != 0xB0)
			continue;
		int rc = deliver(d, &ev.frame, out);
		if (rc == NBV_EPROTO)
			continue; /* never deliver a scan that failed its checks */
		return rc;
	}
	return NBV_ETIMEDOUT;
}

int lms_shutdown(struct lms_dev *d)
{
	if (!d)
		return NBV_EINVAL;
	int rc = NBV_OK;
	if (d->streaming)
		rc = lms_stream(d, 0);
	if (rc == NBV_OK && d->baud != 9600)
		rc = lms_set_baud(d, 9600);
	d->started = 0;
	return rc;
}

static double scan_rate_hz(const struct lms_dev *d, double frame_bytes)
{
	/* One rotation per 13.32 ms; 0.5 deg takes 2, 0.25 deg 4 (TL p.19). */
	double rot = d->prm.res_deg == 1.0 ? 1.0 : d->prm.res_deg == 0.5 ? 2.0 : 4.0;
	double dev = 1000.0 / (13.32 * rot);
	double line = (double)d->baud / 10.0 / frame_bytes;
	return line < dev ? line : dev;
}

int lms_info(const struct lms_dev *d, struct scanner_info *out)
{
	if (!d || !out)
		return NBV_EINVAL;
	if (!d->started)
		return NBV_ESTATE;
	memset(out, 0, sizeof(*out));
	snprintf(out->model, sizeof(out->model), "%.39s", d->type);
	out->fov_deg = d->prm.fov_deg;
	out->res_deg = d->prm.res_deg;
	out->n_beams = (unsigned)((double)d->prm.fov_deg / d->prm.res_deg + 1.0);
	out->unit_m = d->prm.unit ? 0.001 : 0.01;
	struct lms_mode_info mi;
	lms_mode_info(d->prm.meas_mode, &mi);
	double r = mi.max_mm * out->unit_m;
	out->r_max_m = d->prm.r_cap_m > 0.0 && d->prm.r_cap_m < r ? d->prm.r_cap_m : r;
	out->baud = d->baud;
	out->scan_rate_hz = scan_rate_hz(d, frame_bytes(d));
	return NBV_OK;
}

const char *lms_last_error(const struct lms_dev *d)
{
	return d ? d->err : "";
}

/* ---- scanner interface ---------------------------------------------------------------- */

static int op_start(void *ctx)
{
	return lms_bringup(ctx);
}
static int op_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	return lms_read_scan(ctx, out, timeout_ms);
}
static int op_stop(void *ctx)
{
	return lms_shutdown(ctx);
}
static int op_info(void *ctx, struct scanner_info *out)
{
	return lms_info(ctx, out);
}
static const char *op_last_error(void *ctx)
{
	return lms_last_error(ctx);
}

static const struct scanner_ops lms_scanner_ops = {
	.start = op_start,
	.read = op_read,
	.stop = op_stop,
	.info = op_info,
	.last_error = op_last_error,
};

struct scanner lms_scanner(struct lms_dev *d)
{
	struct scanner s = {&lms_scanner_ops, d};
	return s;
}
