/* slcan transport over a byte link (see drivers/slcan.h). */
#include "drivers/slcan.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"

static const char hexu[] = "0123456789ABCDEF";

static int hexval(char c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	if (c >= 'A' && c <= 'F')
		return c - 'A' + 10;
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	return -1;
}

/* n hex digits at s; -1 if any is not hex. */
static long hexn(const char *s, size_t n)
{
	long v = 0;
	for (size_t i = 0; i < n; i++) {
		int h = hexval(s[i]);
		if (h < 0)
			return -1;
		v = v << 4 | h;
	}
	return v;
}

int slcan_bitrate_code(unsigned bitrate)
{
	switch (bitrate) {
	case 10000: return 0;
	case 20000: return 1;
	case 50000: return 2;
	case 100000: return 3;
	case 125000: return 4;
	case 250000: return 5;
	case 500000: return 6;
	case 750000: /* CANable's S7 */
	case 800000: return 7;
	case 1000000: return 8;
	case 83300: return 9; /* python-can's extension */
	default: return -1;
	}
}

static struct canlink_frame err_frame(uint32_t cls, uint8_t crtl)
{
	struct canlink_frame f;
	memset(&f, 0, sizeof f);
	f.err = true;
	f.id = cls;
	f.dlc = 8;
	f.data[1] = crtl;
	return f;
}

static int parse_frame(const char *s, size_t n, struct canlink_frame *out)
{
	memset(out, 0, sizeof *out);
	char k = s[0];
	bool ext = k == 'T' || k == 'R';
	bool rtr = k == 'r' || k == 'R';
	size_t idn = ext ? 8 : 3;
	if (n < 1 + idn)
		return NBV_EPARSE;
	long id = hexn(s + 1, idn);
	if (id < 0 || (unsigned long)id > (ext ? CANLINK_EFF_MASK : CANLINK_SFF_MASK))
		return NBV_EPARSE;
	size_t i = 1 + idn;
	unsigned len = 0;
	if (i < n) {
		if (s[i] < '0' || s[i] > '8')
			return NBV_EPARSE;
		len = (unsigned)(s[i] - '0');
		i++;
	} else if (!rtr) {
		return NBV_EPARSE; /* data frames need the length digit; "rIII" is tolerated */
	}
	size_t data_chars = rtr ? 0 : 2u * len;
	size_t rest = n - i;
	if (rest != data_chars && rest != data_chars + 4)
		return NBV_EPARSE; /* with or without a Z1 timestamp */
	for (unsigned b = 0; b < (rtr ? 0u : len); b++) {
		long v = hexn(s + i + 2 * b, 2);
		if (v < 0)
			return NBV_EPARSE;
		out->data[b] = (uint8_t)v;
	}
	if (rest == data_chars + 4) {
		long ts = hexn(s + i + data_chars, 4);
		if (ts < 0 || ts > 0xEA5F)
			return NBV_EPARSE;
	}
	out->id = (uint32_t)id;
	out->ext = ext;
	out->rtr = rtr;
	out->dlc = (uint8_t)len;
	return SLCAN_LINE_FRAME;
}

int slcan_parse_line(const char *s, size_t n, char term, struct canlink_frame *out)
{
	struct canlink_frame tmp;
	if (!out)
		out = &tmp;
	if (!s && n)
		return NBV_EINVAL;
	if (term == '\a')
		return SLCAN_LINE_NACK; /* whatever preceded it */
	if (n == 0)
		return SLCAN_LINE_ACK;
	switch (s[0]) {
	case 'z':
	case 'Z':
		/* "z"/"Z" alone; some adapters echo the frame after it ("z" + "\r"). */
		return n == 1 ? SLCAN_LINE_ACK : NBV_EPARSE;
	case 't':
	case 'T':
	case 'r':
	case 'R': return parse_frame(s, n, out);
	case 'F': {
		if (n != 3)
			return NBV_EPARSE;
		long v = hexn(s + 1, 2);
		if (v < 0)
			return NBV_EPARSE;
		/* Lawicel flags: 0x04 error warning, 0x08 data overrun, 0x20 error passive,
		 * 0x80 bus error; 0x01/0x02 RX/TX FIFO full. */
		uint8_t crtl = 0;
		if (v & 0x04)
			crtl |= CANLINK_ERR_CRTL_RX_WARNING | CANLINK_ERR_CRTL_TX_WARNING;
		if (v & 0x20)
			crtl |= CANLINK_ERR_CRTL_RX_PASSIVE | CANLINK_ERR_CRTL_TX_PASSIVE;
		if (v & 0x09)
			crtl |= CANLINK_ERR_CRTL_RX_OVERFLOW;
		if (v & 0x02)
			crtl |= CANLINK_ERR_CRTL_TX_OVERFLOW;
		uint32_t cls = crtl ? CANLINK_ERR_CRTL : 0;
		if (v & 0x80)
			cls |= CANLINK_ERR_BUSERROR;
		if (!cls)
			cls = CANLINK_ERR_CRTL; /* "F00": all clear */
		*out = err_frame(cls, crtl ? crtl : CANLINK_ERR_CRTL_ACTIVE);
		return SLCAN_LINE_STATUS;
	}
	case 's': {
		/* sXYYYZZZ: state a/w/p/b, RX and TX error counters (3 decimal digits). */
		if (n < 2)
			return NBV_EPARSE;
		struct canlink_frame f;
		switch (s[1]) {
		case 'a': f = err_frame(CANLINK_ERR_CRTL, CANLINK_ERR_CRTL_ACTIVE); break;
		case 'w':
			f = err_frame(CANLINK_ERR_CRTL,
				      CANLINK_ERR_CRTL_RX_WARNING | CANLINK_ERR_CRTL_TX_WARNING);
			break;
		case 'p':
			f = err_frame(CANLINK_ERR_CRTL,
				      CANLINK_ERR_CRTL_RX_PASSIVE | CANLINK_ERR_CRTL_TX_PASSIVE);
			break;
		case 'b': f = err_frame(CANLINK_ERR_BUSOFF, 0); break;
		default: return NBV_EPARSE;
		}
		if (n == 8) {
			unsigned rx = 0, tx = 0;
			for (size_t i = 2; i < 8; i++)
				if (s[i] < '0' || s[i] > '9')
					return NBV_EPARSE;
			rx = (unsigned)((s[2] - '0') * 100 + (s[3] - '0') * 10 + (s[4] - '0'));
			tx = (unsigned)((s[5] - '0') * 100 + (s[6] - '0') * 10 + (s[7] - '0'));
			f.id |= CANLINK_ERR_CNT;
			f.data[6] = (uint8_t)(tx > 255 ? 255 : tx);
			f.data[7] = (uint8_t)(rx > 255 ? 255 : rx);
		} else if (n != 2) {
			return NBV_EPARSE;
		}
		*out = f;
		return SLCAN_LINE_STATUS;
	}
	case 'e':
		*out = err_frame(CANLINK_ERR_PROT | CANLINK_ERR_BUSERROR, 0);
		return SLCAN_LINE_STATUS;
	case 'V':
	case 'v':
	case 'N': return SLCAN_LINE_OTHER;
	default: return NBV_EPARSE;
	}
}

int slcan_format_frame(const struct canlink_frame *f, char *buf, size_t size)
{
	if (!f || !buf || canlink_frame_check(f))
		return NBV_EINVAL;
	char tmp[SLCAN_MTU];
	size_t o = 0;
	tmp[o++] = f->ext ? (f->rtr ? 'R' : 'T') : (f->rtr ? 'r' : 't');
	unsigned idn = f->ext ? 8u : 3u;
	for (unsigned i = 0; i < idn; i++)
		tmp[o++] = hexu[(f->id >> (4 * (idn - 1 - i))) & 0xFu];
	tmp[o++] = (char)('0' + f->dlc);
	if (!f->rtr)
		for (unsigned b = 0; b < f->dlc; b++) {
			tmp[o++] = hexu[f->data[b] >> 4];
			tmp[o++] = hexu[f->data[b] & 0xFu];
		}
	tmp[o++] = '\r';
	if (o + 1 > size)
		return NBV_EFULL;
	memcpy(buf, tmp, o);
	buf[o] = '\0';
	return (int)o;
}

/* ---- transport -------------------------------------------------------------------- */

static double mono_ms(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

void slcan_init(struct slcan *s)
{
	memset(s, 0, sizeof *s);
	s->port.tio.fd = -1;
	s->state = CANLINK_STATE_CLOSED;
}

struct canlink slcan_link(struct slcan *s)
{
	return (struct canlink){.ops = &slcan_ops, .ctx = s, .owned = false};
}

static int put(struct slcan *s, const char *text, size_t n)
{
	int rc = serlink_write(&s->link, (const uint8_t *)text, n, 100);
	if (rc < 0) {
		snprintf(s->err, sizeof s->err, "slcan: write failed: %s (%s)", nbv_strerror(rc),
			 serlink_last_error(&s->link));
		return rc == NBV_ECLOSED ? NBV_ECLOSED : NBV_EIO;
	}
	return NBV_OK;
}

static void note_status(struct slcan *s, const struct canlink_frame *f)
{
	s->st.err_frames++;
	if (f->id & CANLINK_ERR_BUSOFF)
		s->state = CANLINK_STATE_BUSOFF;
	else if (f->id & CANLINK_ERR_CRTL) {
		uint8_t d = f->data[1];
		if (d & (CANLINK_ERR_CRTL_RX_PASSIVE | CANLINK_ERR_CRTL_TX_PASSIVE))
			s->state = CANLINK_STATE_PASSIVE;
		else if (d & (CANLINK_ERR_CRTL_RX_WARNING | CANLINK_ERR_CRTL_TX_WARNING))
			s->state = CANLINK_STATE_WARNING;
		else if (d & CANLINK_ERR_CRTL_ACTIVE)
			s->state = CANLINK_STATE_ACTIVE;
	}
}

/*
 * Feed received bytes through the line assembler; stops at the first complete frame
 * or status line (returned in *f with 1), else 0 when the bytes are used up. *used
 * tells how many bytes were consumed.
 */
static int feed(struct slcan *s, const uint8_t *b, size_t n, size_t *used, struct canlink_frame *f)
{
	for (size_t i = 0; i < n; i++) {
		char c = (char)b[i];
		if (c != '\r' && c != '\a') {
			if (s->line_len + 1 >= sizeof s->line) {
				s->line_overflow = true; /* keep discarding until the terminator */
				continue;
			}
			if (c == '\n' && s->line_len == 0)
				continue; /* CRLF from some adapters */
			s->line[s->line_len++] = c;
			continue;
		}
		size_t len = s->line_len;
		bool over = s->line_overflow;
		s->line_len = 0;
		s->line_overflow = false;
		if (over) {
			s->st.rx_dropped++;
			continue;
		}
		int k = slcan_parse_line(s->line, len, c, f);
		switch (k) {
		case SLCAN_LINE_ACK: s->acks++; break;
		case SLCAN_LINE_NACK:
			s->nacks++;
			s->nack_pending = true;
			break;
		case SLCAN_LINE_FRAME:
			*used = i + 1;
			s->st.rx_frames++;
			return 1;
		case SLCAN_LINE_STATUS:
			*used = i + 1;
			note_status(s, f);
			s->st.rx_frames++;
			return 1;
		case SLCAN_LINE_OTHER: break;
		default: s->st.rx_dropped++; break;
		}
	}
	*used = n;
	return 0;
}

static int sl_recv(void *ctx, struct canlink_frame *f, uint32_t timeout_ms)
{
	struct slcan *s = ctx;
	if (!s->link.ops)
		return NBV_ESTATE;
	double deadline = mono_ms() + timeout_ms;
	/* Bounded: each pass consumes buffered bytes or waits for more; a timeout's worth of
	 * bytes at 1 Mbit/s never needs 4096 reads of up to SLCAN_RXBUF bytes. */
	for (unsigned pass = 0; pass < 4096; pass++) {
		if (s->rx_off < s->rx_len) {
			size_t used;
			int got = feed(s, s->rxbuf + s->rx_off, s->rx_len - s->rx_off, &used, f);
			s->rx_off += used;
			if (got)
				return NBV_OK;
			continue;
		}
		double left = deadline - mono_ms();
		uint32_t w = left > 0 ? (uint32_t)left : 0u;
		int rc = serlink_read(&s->link, s->rxbuf, sizeof s->rxbuf, w);
		if (rc == NBV_ETIMEDOUT)
			return NBV_ETIMEDOUT;
		if (rc < 0) {
			snprintf(s->err, sizeof s->err, "slcan: read failed: %s (%s)",
				 nbv_strerror(rc), serlink_last_error(&s->link));
			if (rc == NBV_ECLOSED)
				s->state = CANLINK_STATE_CLOSED;
			return rc == NBV_ECLOSED ? NBV_ECLOSED : NBV_EIO;
		}
		s->rx_off = 0;
		s->rx_len = (size_t)rc;
		if (rc == 0 && w == 0)
			return NBV_ETIMEDOUT;
	}
	return NBV_ETIMEDOUT;
}

/* Send a command and wait for its reply (CR ok, BEL refused, silence tolerated). */
static int command(struct slcan *s, const char *cmd, bool *refused)
{
	*refused = false;
	int rc = put(s, cmd, strlen(cmd));
	if (rc)
		return rc;
	uint32_t acks = s->acks, nacks = s->nacks;
	double deadline = mono_ms() + SLCAN_CMD_TIMEOUT_MS;
	for (unsigned k = 0; k < 64 && s->acks == acks && s->nacks == nacks; k++) {
		double left = deadline - mono_ms();
		if (left <= 0)
			break;
		struct canlink_frame f;
		rc = sl_recv(s, &f, (uint32_t)left + 1);
		if (rc == NBV_ETIMEDOUT)
			break;
		if (rc && rc != NBV_OK)
			return rc;
	}
	if (s->nacks != nacks) {
		*refused = true;
		s->nack_pending = false;
	}
	return NBV_OK;
}

int slcan_open_link(struct slcan *s, struct serlink link, unsigned bitrate, bool listen_only)
{
	if (!s)
		return NBV_EINVAL;
	int code = slcan_bitrate_code(bitrate);
	if (code < 0) {
		snprintf(s->err, sizeof s->err, "slcan: no S command for %u bit/s", bitrate);
		return NBV_EINVAL;
	}
	s->link = link;
	s->bitrate = bitrate;
	s->listen_only = listen_only;
	s->line_len = 0;
	s->rx_off = s->rx_len = 0;
	/* Empty lines clear whatever a previous session left in the adapter's buffer. */
	int rc = put(s, "\r\r\r", 3);
	if (rc)
		return rc;
	(void)serlink_flush(&s->link, SERLINK_BUF_INPUT);
	bool refused;
	rc = command(s, "C\r", &refused); /* may be refused if already closed: fine */
	if (rc)
		return rc;
	char sc[4] = {'S', (char)('0' + code), '\r', '\0'};
	rc = command(s, sc, &refused);
	if (rc)
		return rc;
	if (refused) {
		snprintf(s->err, sizeof s->err, "slcan: adapter refused bitrate %u (S%d)", bitrate,
			 code);
		return NBV_EPROTO;
	}
	rc = command(s, listen_only ? "L\r" : "O\r", &refused);
	if (rc)
		return rc;
	if (refused) {
		snprintf(s->err, sizeof s->err, "slcan: adapter refused to open the channel");
		return NBV_EPROTO;
	}
	s->is_open = true;
	s->state = CANLINK_STATE_ACTIVE;
	s->nack_pending = false;
	return NBV_OK;
}

static int sl_open(void *ctx, const char *arg)
{
	struct slcan *s = ctx;
	if (!arg || !arg[0]) {
		snprintf(s->err, sizeof s->err, "slcan: missing device");
		return NBV_EINVAL;
	}
	char path[SERLINK_PATH_LEN + 32];
	unsigned bitrate = SLCAN_DEFAULT_BITRATE;
	const char *at = strrchr(arg, '@');
	size_t pl = at ? (size_t)(at - arg) : strlen(arg);
	if (pl == 0 || pl >= sizeof path) {
		snprintf(s->err, sizeof s->err, "slcan: bad device '%s'", arg);
		return NBV_EINVAL;
	}
	memcpy(path, arg, pl);
	path[pl] = '\0';
	if (at) {
		char *end;
		unsigned long b = strtoul(at + 1, &end, 10);
		if (*end || b == 0 || b > 1000000) {
			snprintf(s->err, sizeof s->err, "slcan: bad bitrate '%s'", at + 1);
			return NBV_EINVAL;
		}
		bitrate = (unsigned)b;
	}
	if (slcan_bitrate_code(bitrate) < 0) {
		snprintf(s->err, sizeof s->err,
			 "slcan: bitrate %u has no S command (10k 20k 50k 100k 125k 250k 500k "
			 "750k/800k 1M)",
			 bitrate);
		return NBV_EINVAL;
	}
	int rc = serlink_open(&s->port, path, SLCAN_DEFAULT_BAUD, NULL, NULL);
	if (rc) {
		snprintf(s->err, sizeof s->err, "slcan: cannot open %s: %s", path, s->port.err);
		return rc;
	}
	s->own_port = true;
	rc = slcan_open_link(s, s->port.link, bitrate, false);
	if (rc) {
		serlink_close(&s->port.link);
		s->own_port = false;
	}
	return rc;
}

static int sl_send(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms)
{
	(void)timeout_ms;
	struct slcan *s = ctx;
	char buf[SLCAN_MTU];
	int n = slcan_format_frame(f, buf, sizeof buf);
	if (n < 0)
		return n;
	if (!s->is_open)
		return NBV_ESTATE;
	if (s->listen_only) {
		snprintf(s->err, sizeof s->err, "slcan: channel opened listen-only");
		return NBV_ESTATE;
	}
	if (s->nack_pending) {
		s->nack_pending = false;
		s->st.tx_errors++;
		snprintf(s->err, sizeof s->err,
			 "slcan: adapter refused a frame (BEL): TX buffer full or bus closed");
		return NBV_EPROTO;
	}
	int rc = put(s, buf, (size_t)n);
	if (rc) {
		s->st.tx_errors++;
		return rc;
	}
	s->sends++;
	s->st.tx_frames++;
	return NBV_OK;
}

static int sl_status(void *ctx, struct canlink_status *out)
{
	struct slcan *s = ctx;
	*out = s->st;
	out->state = s->state;
	return NBV_OK;
}

static int sl_close(void *ctx)
{
	struct slcan *s = ctx;
	if (s->is_open && s->link.ops)
		(void)put(s, "C\r", 2);
	s->is_open = false;
	if (s->own_port)
		serlink_close(&s->port.link);
	s->own_port = false;
	s->state = CANLINK_STATE_CLOSED;
	return NBV_OK;
}

static const char *sl_last_error(void *ctx)
{
	struct slcan *s = ctx;
	return s->err;
}

const struct canlink_ops slcan_ops = {
	.name = "slcan",
	.open = sl_open,
	.send = sl_send,
	.recv = sl_recv,
	.status = sl_status,
	.close = sl_close,
	.last_error = sl_last_error,
};
