/* Byte link over a pty: open-by-path fallback, raw bytes both ways, timeouts, baud. */
#include <fcntl.h>
#include <poll.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/serlink.h"

struct fixture {
	struct serlink_pty pty;
	struct serlink_port port;
	int log_calls;
	char log_line[SERLINK_NOTE_LEN];
};

static void log_cb(void *ctx, const char *line)
{
	struct fixture *f = ctx;
	f->log_calls++;
	strncpy(f->log_line, line, sizeof(f->log_line) - 1);
}

static struct fixture fx;

static int setup(void **state)
{
	memset(&fx, 0, sizeof(fx));
	if (serlink_pty_open(&fx.pty) != NBV_OK)
		return -1;
	if (serlink_open(&fx.port, fx.pty.path, 9600, log_cb, &fx) != NBV_OK)
		return -1;
	*state = &fx;
	return 0;
}

static int teardown(void **state)
{
	struct fixture *f = *state;
	serlink_close(&f->port.link);
	serlink_pty_close(&f->pty);
	return 0;
}

/* Read from the master until n bytes arrived or 1 s passed. */
static size_t master_read(int fd, uint8_t *buf, size_t n)
{
	size_t got = 0;
	for (int i = 0; i < 1000 && got < n; i++) {
		struct pollfd p = {.fd = fd, .events = POLLIN};
		if (poll(&p, 1, 10) <= 0)
			continue;
		ssize_t r = read(fd, buf + got, n - got);
		if (r > 0)
			got += (size_t)r;
	}
	return got;
}

static void test_open_falls_back_to_termios(void **state)
{
	struct fixture *f = *state;
	assert_int_equal(f->port.backend, SERLINK_TERMIOS);
	/* The note says why and is what the log callback received. */
	assert_non_null(strstr(f->port.note, "libserialport"));
	assert_non_null(strstr(f->port.note, "termios"));
	assert_int_equal(f->log_calls, 1);
	assert_string_equal(f->log_line, f->port.note);
	/* libserialport alone refuses a pty. */
	struct serlink_sp sp;
	int rc = serlink_sp_open(&sp, f->pty.path, 9600);
	assert_true(rc == NBV_ENOENT || rc == NBV_EUNSUP);
	assert_true(strlen(sp.err) > 0);
}

static void test_open_errors(void **state)
{
	(void)state;
	struct serlink_port p;
	assert_int_equal(serlink_open(&p, "/nonexistent/tty", 9600, NULL, NULL), NBV_ENOENT);
	assert_non_null(strstr(p.err, "termios"));
	struct serlink_termios t;
	assert_int_equal(serlink_termios_open(&t, "/dev/null", 9600), NBV_EUNSUP);
	assert_non_null(strstr(t.err, "not a tty"));
	assert_int_equal(serlink_termios_open(&t, "/dev/null", 0), NBV_EINVAL);
	struct serlink none = {NULL, NULL};
	assert_int_equal(serlink_read(&none, NULL, 0, 0), NBV_EINVAL);
}

static void test_bytes_both_ways(void **state)
{
	struct fixture *f = *state;
	const struct serlink *l = &f->port.link;
	uint8_t all[256], back[256];
	for (int i = 0; i < 256; i++)
		all[i] = (uint8_t)i; /* includes XON/XOFF, CR, NL, ^C: raw mode must keep them */
	assert_int_equal(serlink_write(l, all, sizeof(all), 1000), 256);
	assert_int_equal(serlink_drain(l), NBV_OK);
	assert_int_equal(master_read(f->pty.master_fd, back, sizeof(back)), 256);
	assert_memory_equal(all, back, 256);

	assert_int_equal(write(f->pty.master_fd, all, sizeof(all)), 256);
	memset(back, 0, sizeof(back));
	size_t got = 0;
	assert_int_equal(serlink_read_exact(l, back, 256, 1000, &got), 256);
	assert_int_equal(got, 256);
	assert_memory_equal(all, back, 256);
}

static void test_timeouts(void **state)
{
	struct fixture *f = *state;
	const struct serlink *l = &f->port.link;
	uint8_t b[8];
	assert_int_equal(serlink_read(l, b, sizeof(b), 0), NBV_ETIMEDOUT);
	assert_int_equal(serlink_read(l, b, sizeof(b), 20), NBV_ETIMEDOUT);
	/* A short read_exact reports the bytes it did get. */
	assert_int_equal(write(f->pty.master_fd, "abc", 3), 3);
	size_t got = 99;
	assert_int_equal(serlink_read_exact(l, b, 5, 50, &got), NBV_ETIMEDOUT);
	assert_int_equal(got, 3);
	assert_memory_equal(b, "abc", 3);
	/* read returns as soon as something is there, not when the buffer is full. */
	assert_int_equal(write(f->pty.master_fd, "x", 1), 1);
	assert_int_equal(serlink_read(l, b, sizeof(b), 1000), 1);
	assert_int_equal(b[0], 'x');
}

static void test_flush_input(void **state)
{
	struct fixture *f = *state;
	const struct serlink *l = &f->port.link;
	assert_int_equal(write(f->pty.master_fd, "stale", 5), 5);
	usleep(20000);
	assert_int_equal(serlink_flush(l, SERLINK_BUF_INPUT), NBV_OK);
	uint8_t b[8];
	assert_int_equal(serlink_read(l, b, sizeof(b), 20), NBV_ETIMEDOUT);
	assert_int_equal(serlink_flush(l, 77), NBV_EINVAL);
}

static void test_baud_readback_on_master(void **state)
{
	struct fixture *f = *state;
	const struct serlink *l = &f->port.link;
	struct termios tio;
	static const struct {
		unsigned baud;
		speed_t code;
	} std[] = {{9600, B9600}, {19200, B19200}, {38400, B38400}, {115200, B115200}};
	for (size_t i = 0; i < sizeof(std) / sizeof(std[0]); i++) {
		assert_int_equal(serlink_set_baud(l, std[i].baud), NBV_OK);
		assert_int_equal(tcgetattr(f->pty.master_fd, &tio), 0);
		assert_int_equal(cfgetospeed(&tio), std[i].code);
		assert_int_equal(serlink_fd_get_baud(f->pty.master_fd), (long)std[i].baud);
	}
	/* 500000 goes through termios2/BOTHER and reads back exactly. */
	assert_int_equal(serlink_set_baud(l, 500000), NBV_OK);
	assert_int_equal(serlink_fd_get_baud(f->pty.master_fd), 500000L);
	assert_int_equal(tcgetattr(f->pty.master_fd, &tio), 0);
	assert_int_not_equal(cfgetospeed(&tio), B38400);
	/* and back to a standard rate, which must clear BOTHER */
	assert_int_equal(serlink_set_baud(l, 9600), NBV_OK);
	assert_int_equal(tcgetattr(f->pty.master_fd, &tio), 0);
	assert_int_equal(cfgetospeed(&tio), B9600);
	assert_int_equal(serlink_fd_get_baud(f->pty.master_fd), 9600L);
	assert_true(serlink_baud_is_standard(38400));
	assert_false(serlink_baud_is_standard(500000));
	assert_int_equal(serlink_set_baud(l, 0), NBV_EINVAL);
}

static void test_hangup_and_close(void **state)
{
	(void)state;
	struct serlink_pty pty;
	assert_int_equal(serlink_pty_open(&pty), NBV_OK);
	struct serlink_termios t;
	assert_int_equal(serlink_termios_attach(&t, pty.slave_fd, 38400), NBV_OK);
	struct serlink l = serlink_termios_link(&t);
	assert_int_equal(serlink_fd_get_baud(pty.master_fd), 38400L);
	/* The device side goes away: the host sees a closed link, not a timeout. */
	close(pty.master_fd);
	pty.master_fd = -1;
	uint8_t b[4];
	assert_int_equal(serlink_read(&l, b, sizeof(b), 200), NBV_ECLOSED);
	serlink_close(&l); /* attach: does not close the slave */
	assert_int_equal(serlink_read(&l, b, sizeof(b), 0), NBV_ECLOSED);
	assert_int_equal(serlink_write(&l, b, 1, 0), NBV_ECLOSED);
	serlink_close(&l); /* twice is fine */
	assert_true(fcntl(pty.slave_fd, F_GETFD) >= 0);
	serlink_pty_close(&pty);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_open_falls_back_to_termios, setup, teardown),
		cmocka_unit_test(test_open_errors),
		cmocka_unit_test_setup_teardown(test_bytes_both_ways, setup, teardown),
		cmocka_unit_test_setup_teardown(test_timeouts, setup, teardown),
		cmocka_unit_test_setup_teardown(test_flush_input, setup, teardown),
		cmocka_unit_test_setup_teardown(test_baud_readback_on_master, setup, teardown),
		cmocka_unit_test(test_hangup_and_close),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
