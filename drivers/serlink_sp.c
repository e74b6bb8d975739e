/*
 * Byte link over libserialport (real ports and USB adapters). The only file of the
 * project that includes <libserialport.h>. sp_return codes and libserialport's message
 * are translated here and kept in the state for the caller to print.
 */
#include <libserialport.h>
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/serlink.h"

/* Translate an sp_return < 0, keeping the detail. */
static int fail(struct serlink_sp *s, enum sp_return rc, const char *what)
{
	s->sp_code = (int)rc;
	s->sys_errno = 0;
	const char *msg = "";
	char *owned = NULL;
	switch (rc) {
	case SP_ERR_ARG: msg = "invalid argument or unknown port"; break;
	case SP_ERR_MEM: msg = "out of memory"; break;
	case SP_ERR_SUPP: msg = "not supported"; break;
	case SP_ERR_FAIL:
		s->sys_errno = sp_last_error_code();
		owned = sp_last_error_message();
		msg = owned ? owned : "OS error";
		break;
	default: msg = "unknown libserialport error"; break;
	}
	snprintf(s->err, sizeof(s->err), "libserialport: %s: %s", what, msg);
	if (owned)
		sp_free_error_message(owned);
	switch (rc) {
	case SP_ERR_ARG: return NBV_ENOENT;
	case SP_ERR_SUPP: return NBV_EUNSUP;
	default: return NBV_EIO;
	}
}

static int configure(struct serlink_sp *s, unsigned baud)
{
	enum sp_return rc;
	if ((rc = sp_set_baudrate(s->port, (int)baud)) != SP_OK)
		return fail(s, rc, "set baud");
	if ((rc = sp_set_bits(s->port, 8)) != SP_OK)
		return fail(s, rc, "set bits");
	if ((rc = sp_set_parity(s->port, SP_PARITY_NONE)) != SP_OK)
		return fail(s, rc, "set parity");
	if ((rc = sp_set_stopbits(s->port, 1)) != SP_OK)
		return fail(s, rc, "set stop bits");
	if ((rc = sp_set_flowcontrol(s->port, SP_FLOWCONTROL_NONE)) != SP_OK)
		return fail(s, rc, "set flow control");
	s->baud = baud;
	return NBV_OK;
}

int serlink_sp_open(struct serlink_sp *s, const char *path, unsigned baud)
{
	if (!s || !path || baud == 0 || baud > (unsigned)INT32_MAX)
		return NBV_EINVAL;
	memset(s, 0, sizeof(*s));
	struct sp_port *port = NULL;
	enum sp_return rc = sp_get_port_by_name(path, &port);
	if (rc != SP_OK)
		return fail(s, rc, "port lookup");
	rc = sp_open(port, SP_MODE_READ_WRITE);
	if (rc != SP_OK) {
		int code = fail(s, rc, "open");
		sp_free_port(port);
		/* Opened by name but not configurable (a pty: no TIOCMGET): unsupported. */
		return code == NBV_EIO ? NBV_EUNSUP : code;
	}
	s->port = port;
	int code = configure(s, baud);
	if (code != NBV_OK) {
		sp_close(port);
		sp_free_port(port);
		s->port = NULL;
	}
	return code;
}

static int sp_read_op(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_ms)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return NBV_ECLOSED;
	if (!buf || cap == 0)
		return NBV_EINVAL;
	if (cap > (size_t)INT32_MAX)
		cap = (size_t)INT32_MAX;
	/* libserialport treats a timeout of 0 as "forever": poll instead. */
	enum sp_return rc = timeout_ms == 0 ? sp_nonblocking_read(s->port, buf, cap)
					    : sp_blocking_read_next(s->port, buf, cap, timeout_ms);
	if (rc < 0)
		return fail(s, rc, "read");
	if (rc == 0)
		return NBV_ETIMEDOUT;
	return (int)rc;
}

static int sp_write_op(void *ctx, const uint8_t *buf, size_t n, uint32_t timeout_ms)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return NBV_ECLOSED;
	if ((!buf && n > 0) || n > (size_t)INT32_MAX)
		return NBV_EINVAL;
	if (n == 0)
		return 0;
	/* A zero timeout would block forever in libserialport; give it one tick. */
	enum sp_return rc = sp_blocking_write(s->port, buf, n, timeout_ms ? timeout_ms : 1u);
	if (rc < 0)
		return fail(s, rc, "write");
	if ((size_t)rc != n) {
		snprintf(s->err, sizeof(s->err), "libserialport: write: timeout after %d of %zu",
			 (int)rc, n);
		return NBV_ETIMEDOUT;
	}
	return (int)n;
}

static int sp_drain_op(void *ctx)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return NBV_ECLOSED;
	enum sp_return rc = sp_drain(s->port);
	return rc == SP_OK ? NBV_OK : fail(s, rc, "drain");
}

static int sp_flush_op(void *ctx, unsigned which)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return NBV_ECLOSED;
	enum sp_buffer b;
	switch (which) {
	case SERLINK_BUF_INPUT: b = SP_BUF_INPUT; break;
	case SERLINK_BUF_OUTPUT: b = SP_BUF_OUTPUT; break;
	case SERLINK_BUF_BOTH: b = SP_BUF_BOTH; break;
	default: return NBV_EINVAL;
	}
	enum sp_return rc = sp_flush(s->port, b);
	return rc == SP_OK ? NBV_OK : fail(s, rc, "flush");
}

static int sp_set_baud_op(void *ctx, unsigned baud)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return NBV_ECLOSED;
	if (baud == 0 || baud > (unsigned)INT32_MAX)
		return NBV_EINVAL;
	enum sp_return rc = sp_set_baudrate(s->port, (int)baud);
	if (rc != SP_OK)
		return fail(s, rc, "set baud");
	s->baud = baud;
	return NBV_OK;
}

static void sp_close_op(void *ctx)
{
	struct serlink_sp *s = ctx;
	if (!s->port)
		return;
	sp_close(s->port);
	sp_free_port(s->port);
	s->port = NULL;
}

static const char *sp_last_error_op(void *ctx)
{
	const struct serlink_sp *s = ctx;
	return s->err;
}

static const struct serlink_ops sp_ops = {
	.read = sp_read_op,
	.write = sp_write_op,
	.drain = sp_drain_op,
	.flush = sp_flush_op,
	.set_baud = sp_set_baud_op,
	.close = sp_close_op,
	.last_error = sp_last_error_op,
};

struct serlink serlink_sp_link(struct serlink_sp *s)
{
	struct serlink l = {&sp_ops, s};
	return l;
}
