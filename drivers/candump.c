/*
 * can-utils frame strings and candump logs (see drivers/candump.h for the grammar).
 * The compat parser follows can-utils lib.c parse_canframe() @ 95aae6b step by step,
 * with every index guarded (the original reads cs[5] and cs[8] past the NUL of a short
 * string); the strict parser adds the checks listed in the header.
 */
#include "drivers/candump.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

/* Character at i, or NUL past the end: the original's view of a C string. */
static char at(const char *s, size_t n, size_t i)
{
	return i < n ? s[i] : '\0';
}

/* Hex digit value, or 16 for anything else (can-utils asc2nibble). */
static unsigned nib(char c)
{
	if (c >= '0' && c <= '9')
		return (unsigned)(c - '0');
	if (c >= 'A' && c <= 'F')
		return (unsigned)(c - 'A' + 10);
	if (c >= 'a' && c <= 'f')
		return (unsigned)(c - 'a' + 10);
	return 16u;
}

static bool fd_len_valid(unsigned len)
{
	static const unsigned ok[] = {12, 16, 20, 24, 32, 48, 64};
	if (len <= 8)
		return true;
	for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++)
		if (ok[i] == len)
			return true;
	return false;
}

int candump_parse_frame(const char *s, size_t n, enum candump_mode mode, struct candump_frame *out)
{
	if (!s || !out)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	const bool strict = mode == CANDUMP_STRICT;
	/* A NUL ends the string, as for the original. */
	const char *nul = memchr(s, '\0', n);
	if (nul)
		n = (size_t)(nul - s);
	if (n < 4)
		return NBV_EPARSE;

	size_t idx;
	uint32_t id = 0;
	if (s[3] == '#') {
		for (size_t i = 0; i < 3; i++) {
			unsigned v = nib(s[i]);
			if (v > 15)
				return NBV_EPARSE;
			id |= (uint32_t)v << ((2 - i) * 4);
		}
		if (strict && id > CANLINK_SFF_MASK)
			return NBV_EPARSE;
		idx = 4;
	} else if (at(s, n, 5) == '#') {
		/* CAN XL <vcid><prio>#<flags>:<sdt>:<af>#<data>: not carried by this project. */
		return NBV_EUNSUP;
	} else if (at(s, n, 8) == '#') {
		for (size_t i = 0; i < 8; i++) {
			unsigned v = nib(s[i]);
			if (v > 15)
				return NBV_EPARSE;
			id |= (uint32_t)v << ((7 - i) * 4);
		}
		if (!(id & CANDUMP_ERR_FLAG))
			id |= CANDUMP_EFF_FLAG;
		else if (strict && (id & (CANDUMP_EFF_FLAG | CANDUMP_RTR_FLAG)))
			return NBV_EPARSE;
		if (strict && (id & CANDUMP_RTR_FLAG))
			return NBV_EPARSE; /* RTR belongs after '#', not in the id digits */
		idx = 9;
	} else {
		return NBV_EPARSE;
	}
	out->can_id = id;

	char c = at(s, n, idx);
	if (c == 'R' || c == 'r') {
		if (strict && (id & CANDUMP_ERR_FLAG))
			return NBV_EPARSE; /* an error frame is never a remote frame */
		out->can_id |= CANDUMP_RTR_FLAG;
		idx++;
		if (idx < n) {
			unsigned v = nib(s[idx++]);
			if (v <= CANLINK_MAX_DLEN) {
				out->len = (uint8_t)v;
				if (v == CANLINK_MAX_DLEN && at(s, n, idx) == '_') {
					idx++;
					unsigned d = nib(at(s, n, idx));
					if (d > 8 && d <= 15) {
						out->len8_dlc = (uint8_t)d;
						idx++;
					} else if (strict) {
						return NBV_EPARSE;
					}
				}
			} else if (strict) {
				return NBV_EPARSE; /* "123#R9": compat silently gives len 0 */
			}
		}
		if (strict && idx < n)
			return NBV_EPARSE;
		return NBV_OK;
	}

	unsigned maxdlen = CANLINK_MAX_DLEN;
	if (c == '#') {
		unsigned v = nib(at(s, n, idx + 1));
		if (v > 15)
			return NBV_EPARSE;
		if (strict && (v & 0x08u))
			return NBV_EPARSE;
		out->fd = true;
		out->fd_flags = (uint8_t)(v | CANDUMP_FD_FDF);
		maxdlen = CANDUMP_FD_MAX_DLEN;
		idx += 2;
	}

	unsigned dlen = 0;
	for (unsigned i = 0; i < maxdlen; i++) {
		if (at(s, n, idx) == '.') {
			idx++;
			if (strict && idx >= n)
				return NBV_EPARSE; /* dangling separator */
		}
		if (idx >= n)
			break;
		unsigned hi = nib(s[idx++]);
		if (hi > 15)
			return NBV_EPARSE;
		unsigned lo = nib(at(s, n, idx++));
		if (lo > 15)
			return NBV_EPARSE;
		out->data[i] = (uint8_t)(hi << 4 | lo);
		dlen++;
	}
	out->len = (uint8_t)dlen;

	if (!out->fd && dlen == CANLINK_MAX_DLEN && at(s, n, idx) == '_') {
		idx++;
		unsigned d = nib(at(s, n, idx));
		if (d > 8 && d <= 15) {
			out->len8_dlc = (uint8_t)d;
			idx++;
		} else if (strict) {
			return NBV_EPARSE;
		}
	}
	if (strict) {
		if (idx < n)
			return NBV_EPARSE; /* more than 8 (64) bytes, or junk */
		if (out->fd && !fd_len_valid(dlen))
			return NBV_EPARSE;
	}
	return NBV_OK;
}

static const char hexu[] = "0123456789ABCDEF";

int candump_format_frame(char *buf, size_t size, const struct candump_frame *f)
{
	if (!buf || !f)
		return NBV_EINVAL;
	char tmp[CANDUMP_FRAME_STR_MAX];
	size_t o = 0;
	uint32_t id;
	unsigned digits;
	if (f->can_id & CANDUMP_ERR_FLAG) {
		id = f->can_id & (CANLINK_EFF_MASK | CANDUMP_ERR_FLAG);
		digits = 8;
	} else if (f->can_id & CANDUMP_EFF_FLAG) {
		id = f->can_id & CANLINK_EFF_MASK;
		digits = 8;
	} else {
		id = f->can_id & CANLINK_SFF_MASK;
		digits = 3;
	}
	for (unsigned i = 0; i < digits; i++)
		tmp[o++] = hexu[(id >> ((digits - 1 - i) * 4)) & 0xFu];
	tmp[o++] = '#';
	unsigned len = f->len;
	if (!f->fd && (f->can_id & CANDUMP_RTR_FLAG)) {
		tmp[o++] = 'R';
		if (len && len <= CANLINK_MAX_DLEN) {
			tmp[o++] = hexu[len];
			if (len == CANLINK_MAX_DLEN && f->len8_dlc > 8 && f->len8_dlc <= 15) {
				tmp[o++] = '_';
				tmp[o++] = hexu[f->len8_dlc];
			}
		}
	} else {
		unsigned maxlen = f->fd ? CANDUMP_FD_MAX_DLEN : CANLINK_MAX_DLEN;
		if (f->fd) {
			tmp[o++] = '#';
			tmp[o++] = hexu[f->fd_flags & 0xFu];
		}
		if (len > maxlen)
			len = maxlen;
		for (unsigned i = 0; i < len; i++) {
			tmp[o++] = hexu[f->data[i] >> 4];
			tmp[o++] = hexu[f->data[i] & 0xFu];
		}
		if (!f->fd && len == CANLINK_MAX_DLEN && f->len8_dlc > 8 && f->len8_dlc <= 15) {
			tmp[o++] = '_';
			tmp[o++] = hexu[f->len8_dlc];
		}
	}
	if (o + 1 > size)
		return NBV_EFULL;
	memcpy(buf, tmp, o);
	buf[o] = '\0';
	return (int)o;
}

static bool is_space(char c)
{
	return c == ' ' || c == '\t';
}

/* Unsigned decimal digits at s[*i..); at most max_digits; value in *v. Count or -1. */
static int digits_u64(const char *s, size_t n, size_t *i, unsigned max_digits, uint64_t *v)
{
	unsigned k = 0;
	uint64_t x = 0;
	while (*i < n && s[*i] >= '0' && s[*i] <= '9') {
		if (k == max_digits)
			return -1;
		x = x * 10u + (uint64_t)(s[*i] - '0');
		(*i)++;
		k++;
	}
	*v = x;
	return (int)k;
}

int candump_parse_line(const char *s, size_t n, enum candump_mode mode, struct candump_line *out)
{
	if (!s || !out)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	const char *nul = memchr(s, '\0', n);
	if (nul)
		n = (size_t)(nul - s);
	/* Strip the line end: "\n", "\r\n" (a CR alone is harmless to canplayer's %s too). */
	if (n && s[n - 1] == '\n')
		n--;
	if (n && s[n - 1] == '\r')
		n--;
	if (n == 0 || s[0] != '(')
		return 0;
	const bool strict = mode == CANDUMP_STRICT;
	size_t i = 1;
	if (!strict)
		while (i < n && is_space(s[i]))
			i++; /* %llu skips white space */
	uint64_t sec, frac;
	/* 19 digits always fit a uint64_t (10^19 - 1 < 2^64). */
	if (digits_u64(s, n, &i, 19, &sec) <= 0)
		return NBV_EPARSE;
	if (i >= n || s[i] != '.')
		return NBV_EPARSE;
	i++;
	int fd = digits_u64(s, n, &i, 9, &frac);
	if (fd != 6 && fd != 9)
		return NBV_EPARSE; /* canplayer: ')' must be 7 or 10 characters after '.' */
	if (i >= n || s[i] != ')')
		return NBV_EPARSE;
	i++;
	out->sec = sec;
	out->frac = (uint32_t)frac;
	out->frac_digits = (uint8_t)fd;
	out->t_s = (double)sec + (double)frac * (fd == 6 ? 1e-6 : 1e-9);

	/* Interface: white space (none needed in compat), then 1..15 non-space chars. */
	size_t ws = i;
	while (i < n && is_space(s[i]))
		i++;
	if (strict && i == ws)
		return NBV_EPARSE;
	size_t b = i;
	while (i < n && !is_space(s[i]))
		i++;
	size_t ifl = i - b;
	if (ifl == 0 || ifl >= CANDUMP_IFNAMSIZ)
		return NBV_EPARSE;
	memcpy(out->ifname, s + b, ifl);
	out->ifname[ifl] = '\0';

	ws = i;
	while (i < n && is_space(s[i]))
		i++;
	if (i == ws)
		return NBV_EPARSE;
	b = i;
	while (i < n && !is_space(s[i]))
		i++;
	if (i == b)
		return NBV_EPARSE;
	int rc = candump_parse_frame(s + b, i - b, mode, &out->frame);
	if (rc < 0)
		return rc;

	/* Optional direction. Compat: canplayer's sscanf stops after the frame. */
	while (i < n && is_space(s[i]))
		i++;
	if (i < n && (s[i] == 'R' || s[i] == 'T') && (i + 1 == n || is_space(s[i + 1]))) {
		out->dir = s[i];
		i++;
		while (i < n && is_space(s[i]))
			i++;
	}
	if (strict && i < n)
		return NBV_EPARSE;
	return 1;
}

int candump_format_line(char *buf, size_t size, const struct candump_line *l)
{
	if (!buf || !l || !l->ifname[0])
		return NBV_EINVAL;
	char fr[CANDUMP_FRAME_STR_MAX];
	int rc = candump_format_frame(fr, sizeof fr, &l->frame);
	if (rc < 0)
		return rc;
	char dir[3] = "";
	if (l->dir == 'R' || l->dir == 'T') {
		dir[0] = ' ';
		dir[1] = l->dir;
	}
	int k;
	if (l->frac_digits == 9)
		k = snprintf(buf, size, "(%010" PRIu64 ".%09" PRIu32 ") %s %s%s\n", l->sec,
			     l->frac % 1000000000u, l->ifname, fr, dir);
	else
		k = snprintf(buf, size, "(%010" PRIu64 ".%06" PRIu32 ") %s %s%s\n", l->sec,
			     l->frac % 1000000u, l->ifname, fr, dir);
	if (k < 0)
		return NBV_EINVAL;
	if ((size_t)k >= size)
		return NBV_EFULL;
	return k;
}

int candump_to_canlink(const struct candump_frame *in, struct canlink_frame *out)
{
	if (!in || !out)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	if (in->fd || in->len > CANLINK_MAX_DLEN)
		return NBV_EUNSUP;
	out->err = (in->can_id & CANDUMP_ERR_FLAG) != 0;
	out->ext = !out->err && (in->can_id & CANDUMP_EFF_FLAG) != 0;
	out->rtr = !out->err && (in->can_id & CANDUMP_RTR_FLAG) != 0;
	if (out->err)
		out->id = in->can_id & CANLINK_EFF_MASK;
	else if (out->ext)
		out->id = in->can_id & CANLINK_EFF_MASK;
	else
		out->id = in->can_id & CANLINK_SFF_MASK; /* compat "fff#" -> 0x7FF, as printed */
	out->dlc = in->len;
	if (!out->rtr)
		memcpy(out->data, in->data, in->len);
	return NBV_OK;
}

void candump_from_canlink(const struct canlink_frame *in, struct candump_frame *out)
{
	memset(out, 0, sizeof *out);
	if (in->err)
		out->can_id = CANDUMP_ERR_FLAG | (in->id & CANLINK_EFF_MASK);
	else if (in->ext)
		out->can_id = CANDUMP_EFF_FLAG | (in->id & CANLINK_EFF_MASK);
	else
		out->can_id = in->id & CANLINK_SFF_MASK;
	if (in->rtr && !in->err)
		out->can_id |= CANDUMP_RTR_FLAG;
	out->len = in->dlc > CANLINK_MAX_DLEN ? CANLINK_MAX_DLEN : in->dlc;
	if (!in->rtr)
		memcpy(out->data, in->data, out->len);
}

/* ---- reader transport ---------------------------------------------------------- */

int candump_reader_init_fp(struct candump_reader *r, FILE *fp, enum candump_mode mode)
{
	if (!r || !fp)
		return NBV_EINVAL;
	memset(r, 0, sizeof *r);
	r->fp = fp;
	r->mode = mode;
	r->st.state = CANLINK_STATE_UNKNOWN;
	return NBV_OK;
}

int candump_reader_open(struct candump_reader *r, const char *path, enum candump_mode mode)
{
	if (!r || !path)
		return NBV_EINVAL;
	memset(r, 0, sizeof *r);
	FILE *fp = fopen(path, "r");
	if (!fp) {
		int e = errno;
		r->st.last_errno = e;
		snprintf(r->err, sizeof r->err, "candump: cannot open %s: %s", path, strerror(e));
		return e == ENOENT ? NBV_ENOENT : NBV_EIO;
	}
	int rc = candump_reader_init_fp(r, fp, mode);
	r->own_fp = true;
	return rc;
}

static int reader_open(void *ctx, const char *arg)
{
	struct candump_reader *r = ctx;
	enum candump_mode m = r->mode;
	return candump_reader_open(r, arg, m);
}

static int reader_recv(void *ctx, struct canlink_frame *f, uint32_t timeout_ms)
{
	(void)timeout_ms; /* a log has no real time: frames come as fast as asked */
	struct candump_reader *r = ctx;
	if (!r->fp)
		return NBV_ECLOSED;
	char buf[CANDUMP_LINE_MAX];
	/* Bounded by the file: each iteration consumes one line. */
	for (;;) {
		if (!fgets(buf, sizeof buf, r->fp)) {
			if (ferror(r->fp)) {
				r->st.last_errno = errno;
				snprintf(r->err, sizeof r->err, "candump: read error: %s",
					 strerror(errno));
				return NBV_EIO;
			}
			r->st.state = CANLINK_STATE_CLOSED;
			return NBV_ECLOSED;
		}
		r->line_no++;
		size_t len = strlen(buf);
		if (len == sizeof buf - 1 && buf[len - 1] != '\n' && !feof(r->fp)) {
			/* Overlong line: consume all of it (bounded by the file: every pass
			 * takes a byte), so nothing hidden in its tail passes for a line of
			 * its own; only XL frames are that long. */
			int ch;
			while ((ch = fgetc(r->fp)) != EOF && ch != '\n')
				;
			if (r->mode == CANDUMP_STRICT) {
				snprintf(r->err, sizeof r->err,
					 "candump: line %" PRIu32 " too long", r->line_no);
				return NBV_EPARSE;
			}
			r->st.rx_dropped++;
			continue;
		}
		int rc = candump_parse_line(buf, len, r->mode, &r->line);
		if (rc == 0)
			continue;
		if (rc == NBV_EUNSUP) {
			r->st.rx_dropped++;
			continue;
		}
		if (rc < 0) {
			snprintf(r->err, sizeof r->err, "candump: line %" PRIu32 ": malformed (%s)",
				 r->line_no, nbv_strerror(rc));
			return NBV_EPARSE;
		}
		if (r->only_if[0] && strcmp(r->only_if, r->line.ifname) != 0) {
			r->st.rx_dropped++; /* another interface of a multi-interface log */
			continue;
		}
		if (candump_to_canlink(&r->line.frame, f) != NBV_OK) {
			r->st.rx_dropped++; /* CAN FD: not carried by the classic transport */
			continue;
		}
		double t = r->line.t_s;
		if (!r->have_t) {
			r->have_t = true;
			r->t0_s = t;
			r->clock_s = 0;
		} else if (t > r->last_ts_s) {
			r->clock_s += t - r->last_ts_s;
		}
		/* A backward jump re-syncs (as canplayer does) and adds no time. */
		r->last_ts_s = t;
		r->st.rx_frames++;
		if (f->err)
			r->st.err_frames++;
		return NBV_OK;
	}
}

static int reader_send(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms)
{
	(void)timeout_ms;
	struct candump_reader *r = ctx;
	int rc = canlink_frame_check(f);
	if (rc)
		return rc;
	r->st.tx_frames++;
	return NBV_OK;
}

static int reader_status(void *ctx, struct canlink_status *out)
{
	struct candump_reader *r = ctx;
	*out = r->st;
	return NBV_OK;
}

static int reader_close(void *ctx)
{
	struct candump_reader *r = ctx;
	if (r->fp && r->own_fp)
		fclose(r->fp);
	r->fp = NULL;
	r->st.state = CANLINK_STATE_CLOSED;
	return NBV_OK;
}

static const char *reader_last_error(void *ctx)
{
	struct candump_reader *r = ctx;
	return r->err;
}

const struct canlink_ops candump_reader_ops = {
	.name = "candump",
	.open = reader_open,
	.send = reader_send,
	.recv = reader_recv,
	.status = reader_status,
	.close = reader_close,
	.last_error = reader_last_error,
};

struct canlink candump_reader_link(struct candump_reader *r)
{
	return (struct canlink){.ops = &candump_reader_ops, .ctx = r, .owned = false};
}

int candump_reader_only_iface(struct candump_reader *r, const char *ifname)
{
	if (!r || (ifname && strlen(ifname) >= sizeof r->only_if))
		return NBV_EINVAL;
	snprintf(r->only_if, sizeof r->only_if, "%s", ifname ? ifname : "");
	return NBV_OK;
}

double candump_reader_clock(void *reader)
{
	const struct candump_reader *r = reader;
	return r->clock_s;
}

/* ---- writer -------------------------------------------------------------------- */

int candump_writer_init_fp(struct candump_writer *w, FILE *fp, const char *ifname)
{
	if (!w || !fp || !ifname || !ifname[0] || strlen(ifname) >= CANDUMP_IFNAMSIZ)
		return NBV_EINVAL;
	memset(w, 0, sizeof *w);
	w->fp = fp;
	memcpy(w->ifname, ifname, strlen(ifname) + 1);
	return NBV_OK;
}

int candump_writer_open(struct candump_writer *w, const char *path, const char *ifname)
{
	if (!w || !path || !ifname || !ifname[0] || strlen(ifname) >= CANDUMP_IFNAMSIZ)
		return NBV_EINVAL;
	FILE *fp = fopen(path, "w");
	if (!fp) {
		memset(w, 0, sizeof *w);
		w->last_errno = errno;
		return NBV_EIO;
	}
	int rc = candump_writer_init_fp(w, fp, ifname);
	w->own_fp = true;
	return rc;
}

int candump_writer_write(struct candump_writer *w, double t_s, const struct canlink_frame *f,
			 char dir)
{
	if (!w || !w->fp || !f || !(t_s >= 0.0) || t_s > 1e15)
		return NBV_EINVAL;
	struct candump_line l;
	memset(&l, 0, sizeof l);
	double whole = floor(t_s);
	uint64_t sec = (uint64_t)whole;
	uint64_t us = (uint64_t)llround((t_s - whole) * 1e6);
	if (us >= 1000000u) {
		sec++;
		us -= 1000000u;
	}
	l.sec = sec;
	l.frac = (uint32_t)us;
	l.frac_digits = 6;
	memcpy(l.ifname, w->ifname, sizeof l.ifname);
	candump_from_canlink(f, &l.frame);
	l.dir = dir;
	char buf[CANDUMP_LINE_MAX];
	int k = candump_format_line(buf, sizeof buf, &l);
	if (k < 0)
		return k;
	if (fwrite(buf, 1, (size_t)k, w->fp) != (size_t)k) {
		w->last_errno = errno;
		return NBV_EIO;
	}
	w->lines++;
	return NBV_OK;
}

int candump_writer_close(struct candump_writer *w)
{
	if (!w || !w->fp)
		return NBV_OK;
	int rc = NBV_OK;
	if (fflush(w->fp) != 0) {
		w->last_errno = errno;
		rc = NBV_EIO;
	}
	if (w->own_fp && fclose(w->fp) != 0 && rc == NBV_OK) {
		w->last_errno = errno;
		rc = NBV_EIO;
	}
	w->fp = NULL;
	return rc;
}

/* ---- recording tee --------------------------------------------------------------- */

static void tee_log(struct candump_tee *t, const struct canlink_frame *f, char dir)
{
	double now = t->clock ? t->clock(t->clock_user) : 0.0;
	int rc = candump_writer_write(t->w, now, f, dir);
	if (rc && !t->write_err)
		t->write_err = rc;
}

static int tee_open(void *ctx, const char *arg)
{
	(void)ctx;
	(void)arg;
	return NBV_EUNSUP; /* built by candump_tee_link around an open link */
}

static int tee_send(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms)
{
	struct candump_tee *t = ctx;
	int rc = canlink_send(&t->inner, f, timeout_ms);
	if (rc == NBV_OK || rc == NBV_EFULL)
		tee_log(t, f, 'T');
	return rc;
}

static int tee_recv(void *ctx, struct canlink_frame *f, uint32_t timeout_ms)
{
	struct candump_tee *t = ctx;
	int rc = canlink_recv(&t->inner, f, timeout_ms);
	if (rc == NBV_OK)
		tee_log(t, f, 'R');
	return rc;
}

static int tee_status(void *ctx, struct canlink_status *out)
{
	struct candump_tee *t = ctx;
	int rc = canlink_status(&t->inner, out);
	if (t->write_err)
		out->tx_errors++;
	return rc;
}

static int tee_close(void *ctx)
{
	struct candump_tee *t = ctx;
	int rc = canlink_close(&t->inner);
	int wc = candump_writer_close(t->w);
	return rc ? rc : wc;
}

static const char *tee_last_error(void *ctx)
{
	struct candump_tee *t = ctx;
	if (t->write_err)
		return "candump: writing the record failed";
	return canlink_last_error(&t->inner);
}

const struct canlink_ops candump_tee_ops = {
	.name = "record",
	.open = tee_open,
	.send = tee_send,
	.recv = tee_recv,
	.status = tee_status,
	.close = tee_close,
	.last_error = tee_last_error,
};

struct canlink candump_tee_link(struct candump_tee *t, struct canlink inner,
				struct candump_writer *w, double (*clock)(void *user),
				void *clock_user)
{
	memset(t, 0, sizeof *t);
	t->inner = inner;
	t->w = w;
	t->clock = clock;
	t->clock_user = clock_user;
	return (struct canlink){.ops = &candump_tee_ops, .ctx = t, .owned = false};
}
