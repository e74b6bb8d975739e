/* Byte link wrappers and open-by-path with the libserialport -> termios fallback. */
#include "drivers/serlink.h"

#include <stdio.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"

#define HAS_OP(l, op) ((l) && (l)->ops && (l)->ops->op)

int serlink_read(const struct serlink *l, uint8_t *buf, size_t cap, uint32_t timeout_ms)
{
	return HAS_OP(l, read) ? l->ops->read(l->ctx, buf, cap, timeout_ms) : NBV_EINVAL;
}

int serlink_write(const struct serlink *l, const uint8_t *buf, size_t n, uint32_t timeout_ms)
{
	return HAS_OP(l, write) ? l->ops->write(l->ctx, buf, n, timeout_ms) : NBV_EINVAL;
}

int serlink_drain(const struct serlink *l)
{
	return HAS_OP(l, drain) ? l->ops->drain(l->ctx) : NBV_EINVAL;
}

int serlink_flush(const struct serlink *l, unsigned which)
{
	return HAS_OP(l, flush) ? l->ops->flush(l->ctx, which) : NBV_EINVAL;
}

int serlink_set_baud(const struct serlink *l, unsigned baud)
{
	return HAS_OP(l, set_baud) ? l->ops->set_baud(l->ctx, baud) : NBV_EINVAL;
}

void serlink_close(const struct serlink *l)
{
	if (HAS_OP(l, close))
		l->ops->close(l->ctx);
}

const char *serlink_last_error(const struct serlink *l)
{
	return HAS_OP(l, last_error) ? l->ops->last_error(l->ctx) : "";
}

static long ms_since(const struct timespec *t0)
{
	struct timespec now;
	clock_gettime(CLOCK_MONOTONIC, &now);
	return (long)(now.tv_sec - t0->tv_sec) * 1000L +
	       (long)(now.tv_nsec - t0->tv_nsec) / 1000000L;
}

int serlink_read_exact(const struct serlink *l, uint8_t *buf, size_t n, uint32_t timeout_ms,
		       size_t *got)
{
	if (got)
		*got = 0;
	if (!buf || n > (size_t)INT32_MAX)
		return NBV_EINVAL;
	struct timespec t0;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	size_t done = 0;
	/* Each pass reads >= 1 byte or ends on timeout, so n + 1 passes suffice. */
	for (size_t pass = 0; done < n && pass <= n; pass++) {
		long left = (long)timeout_ms - ms_since(&t0);
		int rc = serlink_read(l, buf + done, n - done, left > 0 ? (uint32_t)left : 0u);
		if (rc < 0) {
			if (got)
				*got = done;
			return rc;
		}
		done += (size_t)rc;
	}
	if (got)
		*got = done;
	return done == n ? (int)n : NBV_ETIMEDOUT;
}

int serlink_open(struct serlink_port *p, const char *path, unsigned baud, serlink_log_fn log,
		 void *log_ctx)
{
	if (!p || !path || baud == 0)
		return NBV_EINVAL;
	memset(p, 0, sizeof(*p));
	p->tio.fd = -1;
	int rc = serlink_sp_open(&p->sp, path, baud);
	if (rc == NBV_OK) {
		p->backend = SERLINK_SP;
		p->link = serlink_sp_link(&p->sp);
		return NBV_OK;
	}
	/*
	 * libserialport 0.1.1 rejects ptys (no sysfs entry, TIOCMGET -> ENOTTY) and
	 * anything else it cannot describe; plain termios works on every tty.
	 */
	int rc2 = serlink_termios_open(&p->tio, path, baud);
	if (rc2 != NBV_OK) {
		snprintf(p->err, sizeof(p->err), "%s; termios: %s", p->sp.err, p->tio.err);
		return rc2;
	}
	p->backend = SERLINK_TERMIOS;
	p->link = serlink_termios_link(&p->tio);
	snprintf(p->note, sizeof(p->note), "%s: libserialport refused (%s); using POSIX termios",
		 path, p->sp.err);
	if (log)
		log(log_ctx, p->note);
	return NBV_OK;
}
