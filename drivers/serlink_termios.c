/*
 * Byte link over POSIX termios on a file descriptor: any tty and pseudo-terminals.
 *
 * Rates the C library knows are set with cfsetspeed(); any other (the LMS's 500000)
 * with Linux termios2 and BOTHER (TCGETS2/TCSETS2), never the ASYNC_SPD_CUST divisor
 * trick (reference/lms2xx.md 5.1). The kernel header <asm/termbits.h> defines its own
 * struct termios, which collides with the C library's, so it is included under a
 * renamed tag; this is the only file in the project that touches it.
 */
#define termios nbv_kernel_termios
#include <asm/termbits.h>
#undef termios

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "drivers/serlink.h"

/*
 * Rates with a Bxxx constant, set with cfsetspeed(). The table ends at 460800 as
 * libserialport's does: glibc has a B500000, but many USB adapter drivers only honour
 * an arbitrary rate through BOTHER, so 500000 (the LMS's RS-422 rate) takes that path.
 */
static const struct {
	unsigned baud;
	speed_t code;
} std_rates[] = {
	{1200, B1200},   {2400, B2400},   {4800, B4800},     {9600, B9600},     {19200, B19200},
	{38400, B38400}, {57600, B57600}, {115200, B115200}, {230400, B230400}, {460800, B460800},
};
#define N_STD_RATES (sizeof(std_rates) / sizeof(std_rates[0]))

static int lookup_std(unsigned baud, speed_t *code)
{
	for (size_t i = 0; i < N_STD_RATES; i++) {
		if (std_rates[i].baud == baud) {
			*code = std_rates[i].code;
			return 1;
		}
	}
	return 0;
}

int serlink_baud_is_standard(unsigned baud)
{
	speed_t c;
	return lookup_std(baud, &c);
}

static int fail(struct serlink_termios *t, int code, const char *what)
{
	t->sys_errno = errno;
	snprintf(t->err, sizeof(t->err), "%s: %s: %s", t->path[0] ? t->path : "tty", what,
		 strerror(t->sys_errno));
	return code;
}

static int errno_code(int e)
{
	switch (e) {
	case ENOENT:
	case ENODEV:
	case ENXIO: return NBV_ENOENT;
	case ENOTTY:
	case EINVAL: return NBV_EUNSUP;
	default: return NBV_EIO;
	}
}

static int set_baud_fd(int fd, unsigned baud)
{
	speed_t code;
	if (lookup_std(baud, &code)) {
		struct termios tio;
		if (tcgetattr(fd, &tio) != 0)
			return -1;
		if (cfsetspeed(&tio, code) != 0)
			return -1;
		return tcsetattr(fd, TCSANOW, &tio);
	}
	struct termios2 t2;
	if (ioctl(fd, TCGETS2, &t2) != 0)
		return -1;
	t2.c_cflag &= ~(tcflag_t)(CBAUD | (CBAUD << IBSHIFT));
	t2.c_cflag |= BOTHER | (BOTHER << IBSHIFT);
	t2.c_ispeed = baud;
	t2.c_ospeed = baud;
	if (ioctl(fd, TCSETS2, &t2) != 0)
		return -1;
	/* The driver may round; read back and refuse a rate it did not take. */
	if (ioctl(fd, TCGETS2, &t2) != 0)
		return -1;
	if (t2.c_ospeed != baud) {
		errno = EINVAL;
		return -1;
	}
	return 0;
}

long serlink_fd_get_baud(int fd)
{
	struct termios2 t2;
	if (ioctl(fd, TCGETS2, &t2) != 0)
		return NBV_EIO;
	return (long)t2.c_ospeed;
}

static int make_raw(int fd)
{
	struct termios tio;
	if (tcgetattr(fd, &tio) != 0)
		return -1;
	cfmakeraw(&tio); /* 8 bits, no parity, no echo, no translation */
	tio.c_cflag &= ~(tcflag_t)(CSTOPB | CRTSCTS | HUPCL);
	tio.c_cflag |= CLOCAL | CREAD;
	tio.c_iflag &= ~(tcflag_t)(IXON | IXOFF | IXANY);
	tio.c_cc[VMIN] = 0;
	tio.c_cc[VTIME] = 0;
	return tcsetattr(fd, TCSANOW, &tio);
}

static int setup(struct serlink_termios *t, unsigned baud)
{
	int fl = fcntl(t->fd, F_GETFL);
	if (fl < 0 || fcntl(t->fd, F_SETFL, fl | O_NONBLOCK) != 0)
		return fail(t, NBV_EIO, "fcntl");
	if (!isatty(t->fd))
		return fail(t, NBV_EUNSUP, "not a tty");
	if (make_raw(t->fd) != 0)
		return fail(t, errno_code(errno), "raw mode");
	if (set_baud_fd(t->fd, baud) != 0)
		return fail(t, errno_code(errno), "set baud");
	t->baud = baud;
	return NBV_OK;
}

static void init_state(struct serlink_termios *t, const char *path)
{
	memset(t, 0, sizeof(*t));
	t->fd = -1;
	if (path)
		snprintf(t->path, sizeof(t->path), "%s", path);
}

int serlink_termios_open(struct serlink_termios *t, const char *path, unsigned baud)
{
	if (!t || !path || baud == 0)
		return NBV_EINVAL;
	init_state(t, path);
	t->fd = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
	if (t->fd < 0)
		return fail(t, errno_code(errno), "open");
	t->owns_fd = 1;
	int rc = setup(t, baud);
	if (rc != NBV_OK) {
		close(t->fd);
		t->fd = -1;
	}
	return rc;
}

int serlink_termios_attach(struct serlink_termios *t, int fd, unsigned baud)
{
	if (!t || fd < 0 || baud == 0)
		return NBV_EINVAL;
	init_state(t, "fd");
	t->fd = fd;
	int rc = setup(t, baud);
	if (rc != NBV_OK)
		t->fd = -1;
	return rc;
}

static int tio_read(void *ctx, uint8_t *buf, size_t cap, uint32_t timeout_ms)
{
	struct serlink_termios *t = ctx;
	if (t->fd < 0)
		return NBV_ECLOSED;
	if (!buf || cap == 0)
		return NBV_EINVAL;
	if (cap > (size_t)INT32_MAX)
		cap = (size_t)INT32_MAX;
	struct pollfd pfd = {.fd = t->fd, .events = POLLIN};
	struct timespec t0;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	/* Bounded: poll returns at least once per remaining millisecond slice. */
	for (unsigned iter = 0; iter < 100000u; iter++) {
		struct timespec now;
		clock_gettime(CLOCK_MONOTONIC, &now);
		long el_ms = (long)(now.tv_sec - t0.tv_sec) * 1000L +
			     (long)(now.tv_nsec - t0.tv_nsec) / 1000000L;
		long left = (long)timeout_ms - el_ms;
		if (left < 0)
			left = 0;
		int pr = poll(&pfd, 1, (int)left);
		if (pr < 0) {
			if (errno == EINTR)
				continue;
			return fail(t, NBV_EIO, "poll");
		}
		if (pr == 0)
			return NBV_ETIMEDOUT;
		ssize_t n = read(t->fd, buf, cap);
		if (n > 0)
			return (int)n;
		if (n == 0)
			return NBV_ECLOSED;
		if (errno == EAGAIN || errno == EINTR) {
			if (pfd.revents & POLLHUP)
				return NBV_ECLOSED;
			if (left == 0)
				return NBV_ETIMEDOUT;
			continue;
		}
		/* A pty whose other side has gone reads EIO: that is a hang-up. */
		if (errno == EIO && (pfd.revents & POLLHUP)) {
			fail(t, NBV_ECLOSED, "read (hang-up)");
			return NBV_ECLOSED;
		}
		return fail(t, NBV_EIO, "read");
	}
	return NBV_ETIMEDOUT;
}

static int tio_write(void *ctx, const uint8_t *buf, size_t n, uint32_t timeout_ms)
{
	struct serlink_termios *t = ctx;
	if (t->fd < 0)
		return NBV_ECLOSED;
	if ((!buf && n > 0) || n > (size_t)INT32_MAX)
		return NBV_EINVAL;
	size_t done = 0;
	struct timespec t0;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	for (unsigned iter = 0; done < n && iter < 1000000u; iter++) {
		ssize_t w = write(t->fd, buf + done, n - done);
		if (w > 0) {
			done += (size_t)w;
			continue;
		}
		if (w < 0 && errno != EAGAIN && errno != EINTR)
			return fail(t, errno == EIO ? NBV_ECLOSED : NBV_EIO, "write");
		struct timespec now;
		clock_gettime(CLOCK_MONOTONIC, &now);
		long el_ms = (long)(now.tv_sec - t0.tv_sec) * 1000L +
			     (long)(now.tv_nsec - t0.tv_nsec) / 1000000L;
		long left = (long)timeout_ms - el_ms;
		if (left <= 0) {
			snprintf(t->err, sizeof(t->err),
				 "%s: write: timeout after %zu of %zu bytes", t->path, done, n);
			return NBV_ETIMEDOUT;
		}
		struct pollfd pfd = {.fd = t->fd, .events = POLLOUT};
		if (poll(&pfd, 1, (int)left) < 0 && errno != EINTR)
			return fail(t, NBV_EIO, "poll");
	}
	return done == n ? (int)n : NBV_ETIMEDOUT;
}

static int tio_drain(void *ctx)
{
	struct serlink_termios *t = ctx;
	if (t->fd < 0)
		return NBV_ECLOSED;
	for (int i = 0; i < 100; i++) {
		if (tcdrain(t->fd) == 0)
			return NBV_OK;
		if (errno != EINTR)
			return fail(t, NBV_EIO, "tcdrain");
	}
	return NBV_EIO;
}

static int tio_flush(void *ctx, unsigned which)
{
	struct serlink_termios *t = ctx;
	if (t->fd < 0)
		return NBV_ECLOSED;
	int q;
	switch (which) {
	case SERLINK_BUF_INPUT: q = TCIFLUSH; break;
	case SERLINK_BUF_OUTPUT: q = TCOFLUSH; break;
	case SERLINK_BUF_BOTH: q = TCIOFLUSH; break;
	default: return NBV_EINVAL;
	}
	if (tcflush(t->fd, q) != 0)
		return fail(t, NBV_EIO, "tcflush");
	return NBV_OK;
}

static int tio_set_baud(void *ctx, unsigned baud)
{
	struct serlink_termios *t = ctx;
	if (t->fd < 0)
		return NBV_ECLOSED;
	if (baud == 0)
		return NBV_EINVAL;
	if (set_baud_fd(t->fd, baud) != 0) {
		char what[48];
		snprintf(what, sizeof(what), "set baud %u", baud);
		return fail(t, errno_code(errno), what);
	}
	t->baud = baud;
	return NBV_OK;
}

static void tio_close(void *ctx)
{
	struct serlink_termios *t = ctx;
	if (t->fd >= 0 && t->owns_fd)
		close(t->fd);
	t->fd = -1;
}

static const char *tio_last_error(void *ctx)
{
	const struct serlink_termios *t = ctx;
	return t->err;
}

static const struct serlink_ops tio_ops = {
	.read = tio_read,
	.write = tio_write,
	.drain = tio_drain,
	.flush = tio_flush,
	.set_baud = tio_set_baud,
	.close = tio_close,
	.last_error = tio_last_error,
};

struct serlink serlink_termios_link(struct serlink_termios *t)
{
	struct serlink l = {&tio_ops, t};
	return l;
}

/* ---- pty pair ---------------------------------------------------------------------- */

int serlink_pty_open(struct serlink_pty *p)
{
	if (!p)
		return NBV_EINVAL;
	memset(p, 0, sizeof(*p));
	p->master_fd = p->slave_fd = -1;
	int m, s;
	if (openpty(&m, &s, NULL, NULL, NULL) != 0)
		return NBV_EIO;
	if (fcntl(m, F_SETFD, FD_CLOEXEC) != 0 || fcntl(s, F_SETFD, FD_CLOEXEC) != 0 ||
	    make_raw(s) != 0 || set_baud_fd(s, 9600) != 0 ||
	    ttyname_r(s, p->path, sizeof(p->path)) != 0) {
		close(m);
		close(s);
		return NBV_EIO;
	}
	int fl = fcntl(m, F_GETFL);
	if (fl < 0 || fcntl(m, F_SETFL, fl | O_NONBLOCK) != 0) {
		close(m);
		close(s);
		return NBV_EIO;
	}
	p->master_fd = m;
	p->slave_fd = s;
	return NBV_OK;
}

void serlink_pty_close(struct serlink_pty *p)
{
	if (!p)
		return;
	if (p->master_fd >= 0)
		close(p->master_fd);
	if (p->slave_fd >= 0)
		close(p->slave_fd);
	p->master_fd = p->slave_fd = -1;
}
