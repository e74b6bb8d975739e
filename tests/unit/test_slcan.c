/*
 * slcan: line codec (table-driven), and the transport over a pty against a fake adapter
 * thread that answers like an original Lawicel (z/Z), a CANable (bare CR) or not at all,
 * and can refuse a bitrate or a frame.
 */
#include <poll.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/slcan.h"

struct line_case {
	const char *in;
	char term;
	int kind;
	uint32_t id;
	bool ext, rtr;
	uint8_t dlc;
	const char *data;
};

static const struct line_case cases[] = {
	{"t1232AABB", '\r', SLCAN_LINE_FRAME, 0x123, false, false, 2, "\xAA\xBB"},
	{"t1230", '\r', SLCAN_LINE_FRAME, 0x123, false, false, 0, ""},
	{"t7FF81122334455667788", '\r', SLCAN_LINE_FRAME, 0x7FF, false, false, 8,
	 "\x11\x22\x33\x44\x55\x66\x77\x88"},
	{"t1232aabbEA5F", '\r', SLCAN_LINE_FRAME, 0x123, false, false, 2, "\xAA\xBB"},
	{"T1234567810A", '\r', SLCAN_LINE_FRAME, 0x12345678, true, false, 1, "\x0A"},
	{"T1FFFFFFF0", '\r', SLCAN_LINE_FRAME, 0x1FFFFFFF, true, false, 0, ""},
	{"r1238", '\r', SLCAN_LINE_FRAME, 0x123, false, true, 8, ""},
	{"r123", '\r', SLCAN_LINE_FRAME, 0x123, false, true, 0, ""}, /* no length: tolerated */
	{"R123456783", '\r', SLCAN_LINE_FRAME, 0x12345678, true, true, 3, ""},
	{"r12310000", '\r', SLCAN_LINE_FRAME, 0x123, false, true, 1, ""}, /* with timestamp */
	{"", '\r', SLCAN_LINE_ACK, 0, false, false, 0, NULL},
	{"z", '\r', SLCAN_LINE_ACK, 0, false, false, 0, NULL},
	{"Z", '\r', SLCAN_LINE_ACK, 0, false, false, 0, NULL},
	{"", '\a', SLCAN_LINE_NACK, 0, false, false, 0, NULL},
	{"t123", '\a', SLCAN_LINE_NACK, 0, false, false, 0, NULL},
	{"F00", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_CRTL, false, false, 8, NULL},
	{"F20", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_CRTL, false, false, 8, NULL},
	{"F80", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_BUSERROR, false, false, 8, NULL},
	{"sb", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_BUSOFF, false, false, 8, NULL},
	{"sp128127", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_CRTL | CANLINK_ERR_CNT, false, false, 8,
	 NULL},
	{"ea", '\r', SLCAN_LINE_STATUS, CANLINK_ERR_PROT | CANLINK_ERR_BUSERROR, false, false, 8,
	 NULL},
	{"V1013", '\r', SLCAN_LINE_OTHER, 0, false, false, 0, NULL},
	{"N4242", '\r', SLCAN_LINE_OTHER, 0, false, false, 0, NULL},
	/* Malformed. */
	{"t800", '\r', NBV_EPARSE, 0, false, false, 0, NULL},  /* too short */
	{"t8000", '\r', NBV_EPARSE, 0, false, false, 0, NULL}, /* id > 0x7FF */
	{"t1239", '\r', NBV_EPARSE, 0, false, false, 0, NULL}, /* length 9 */
	{"t1232AA", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"t1232AABBC", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"t1232AAGG", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"t1232AABBEA60", '\r', NBV_EPARSE, 0, false, false, 0, NULL}, /* timestamp > 59999 */
	{"t123", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"T2000000000", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"zz", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"F2", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"sx", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"s", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"sp12812", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
	{"?", '\r', NBV_EPARSE, 0, false, false, 0, NULL},
};

static void test_line_table(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
		const struct line_case *c = &cases[k];
		struct canlink_frame f;
		int rc = slcan_parse_line(c->in, strlen(c->in), c->term, &f);
		if (rc != c->kind)
			print_error("'%s': %d want %d\n", c->in, rc, c->kind);
		assert_int_equal(rc, c->kind);
		if (rc == SLCAN_LINE_FRAME) {
			assert_int_equal(f.id, c->id);
			assert_int_equal(f.ext, c->ext);
			assert_int_equal(f.rtr, c->rtr);
			assert_int_equal(f.dlc, c->dlc);
			assert_false(f.err);
			if (!c->rtr)
				assert_memory_equal(f.data, c->data, c->dlc);
			/* Format and parse back (timestamp dropped, hex uppercase). */
			char buf[SLCAN_MTU];
			int n = slcan_format_frame(&f, buf, sizeof buf);
			assert_true(n > 0 && buf[n - 1] == '\r');
			struct canlink_frame g;
			assert_int_equal(slcan_parse_line(buf, (size_t)n - 1, '\r', &g),
					 SLCAN_LINE_FRAME);
			assert_true(canlink_frame_equal(&f, &g));
		}
		if (rc == SLCAN_LINE_STATUS) {
			assert_true(f.err);
			assert_int_equal(f.id, c->id);
		}
	}
	struct canlink_frame f = canlink_frame_make(0x123, (const uint8_t *)"\xAA\xBB", 2);
	char buf[SLCAN_MTU];
	assert_int_equal(slcan_format_frame(&f, buf, sizeof buf), 10);
	assert_string_equal(buf, "t1232AABB\r");
	f = canlink_frame_make(0x12345678, NULL, 0);
	f.rtr = true;
	f.dlc = 4;
	slcan_format_frame(&f, buf, sizeof buf);
	assert_string_equal(buf, "R123456784\r");
	assert_int_equal(slcan_format_frame(&f, buf, 5), NBV_EFULL);
	f.err = true;
	assert_int_equal(slcan_format_frame(&f, buf, sizeof buf), NBV_EINVAL);
	assert_int_equal(slcan_bitrate_code(500000), 6);
	assert_int_equal(slcan_bitrate_code(800000), 7);
	assert_int_equal(slcan_bitrate_code(750000), 7);
	assert_int_equal(slcan_bitrate_code(1000000), 8);
	assert_int_equal(slcan_bitrate_code(123456), -1);
}

/* ---- fake adapter --------------------------------------------------------------------- */

enum fake_mode { FAKE_LAWICEL, FAKE_CANABLE, FAKE_SILENT };

struct fake {
	int fd;
	enum fake_mode mode;
	atomic_bool refuse_bitrate;
	atomic_bool refuse_frames;
	atomic_bool stop;
	pthread_mutex_t mu;
	char lines[64][SLCAN_MTU];
	unsigned n_lines;
	char out[1024]; /* bytes to send to the host, appended by the test */
	size_t out_len;
	pthread_t th;
};

static void fake_reply(struct fake *f, const char *line)
{
	const char *r = "\r";
	char c = line[0];
	if (f->mode == FAKE_SILENT)
		return;
	if (c == 'S' && f->refuse_bitrate)
		r = "\a";
	else if ((c == 't' || c == 'r' || c == 'T' || c == 'R') && f->refuse_frames)
		r = "\a";
	else if (f->mode == FAKE_LAWICEL && (c == 't' || c == 'r'))
		r = "z\r";
	else if (f->mode == FAKE_LAWICEL && (c == 'T' || c == 'R'))
		r = "Z\r";
	if (write(f->fd, r, strlen(r)) < 0)
		return;
}

static void *fake_run(void *arg)
{
	struct fake *f = arg;
	char line[SLCAN_MTU];
	size_t len = 0;
	while (!f->stop) {
		pthread_mutex_lock(&f->mu);
		if (f->out_len) {
			if (write(f->fd, f->out, f->out_len) > 0)
				f->out_len = 0;
		}
		pthread_mutex_unlock(&f->mu);
		struct pollfd p = {.fd = f->fd, .events = POLLIN};
		if (poll(&p, 1, 2) <= 0)
			continue;
		char buf[128];
		ssize_t n = read(f->fd, buf, sizeof buf);
		for (ssize_t i = 0; i < n; i++) {
			if (buf[i] != '\r') {
				if (len + 1 < sizeof line)
					line[len++] = buf[i];
				continue;
			}
			line[len] = '\0';
			len = 0;
			if (!line[0])
				continue; /* the host's empty lines */
			pthread_mutex_lock(&f->mu);
			if (f->n_lines < 64)
				strcpy(f->lines[f->n_lines++], line);
			pthread_mutex_unlock(&f->mu);
			fake_reply(f, line);
		}
	}
	return NULL;
}

static void fake_send(struct fake *f, const char *bytes)
{
	pthread_mutex_lock(&f->mu);
	size_t n = strlen(bytes);
	memcpy(f->out + f->out_len, bytes, n);
	f->out_len += n;
	pthread_mutex_unlock(&f->mu);
}

static struct serlink_pty pty;
static struct fake fk;
static struct serlink_termios tio;

static void fake_start(enum fake_mode mode)
{
	memset(&fk, 0, sizeof fk);
	assert_int_equal(serlink_pty_open(&pty), NBV_OK);
	fk.fd = pty.master_fd;
	fk.mode = mode;
	pthread_mutex_init(&fk.mu, NULL);
	pthread_create(&fk.th, NULL, fake_run, &fk);
}

static void fake_stop(void)
{
	fk.stop = true;
	pthread_join(fk.th, NULL);
	pthread_mutex_destroy(&fk.mu);
	serlink_pty_close(&pty);
}

static int open_on_pty(struct slcan *s, unsigned bitrate)
{
	slcan_init(s);
	assert_int_equal(serlink_termios_attach(&tio, pty.slave_fd, 115200), NBV_OK);
	return slcan_open_link(s, serlink_termios_link(&tio), bitrate, false);
}

/* Wait (bounded, real time) until the fake recorded n lines. */
static unsigned wait_lines(unsigned n)
{
	for (int i = 0; i < 500; i++) {
		pthread_mutex_lock(&fk.mu);
		unsigned k = fk.n_lines;
		pthread_mutex_unlock(&fk.mu);
		if (k >= n)
			return k;
		usleep(2000);
	}
	return fk.n_lines;
}

static void exchange(enum fake_mode mode)
{
	fake_start(mode);
	struct slcan s;
	assert_int_equal(open_on_pty(&s, 500000), NBV_OK);
	struct canlink l = slcan_link(&s);
	/* The init sequence: close, bitrate, open. */
	assert_true(wait_lines(3) >= 3);
	assert_string_equal(fk.lines[0], "C");
	assert_string_equal(fk.lines[1], "S6");
	assert_string_equal(fk.lines[2], "O");
	/* Host -> bus. */
	uint8_t d[3] = {0xDE, 0xAD, 0x01};
	struct canlink_frame f = canlink_frame_make(0x601, d, 3);
	assert_int_equal(canlink_send(&l, &f, 100), NBV_OK);
	struct canlink_frame e = canlink_frame_make(0x1ABCDEF0, d, 2);
	assert_int_equal(canlink_send(&l, &e, 100), NBV_OK);
	assert_true(wait_lines(5) >= 5);
	assert_string_equal(fk.lines[3], "t6013DEAD01");
	assert_string_equal(fk.lines[4], "T1ABCDEF02DEAD");
	/* Bus -> host, with a timestamp, a status line and garbage in between. */
	fake_send(&fk, "t1812AABB1234\rgarbage\rF20\r\nT000007011\x05\rt7FF0\r");
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&l, &g, 1000), NBV_OK);
	assert_int_equal(g.id, 0x181);
	assert_int_equal(g.dlc, 2);
	assert_int_equal(g.data[1], 0xBB);
	assert_int_equal(canlink_recv(&l, &g, 1000), NBV_OK);
	assert_true(g.err); /* F20: error passive */
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_int_equal(st.state, CANLINK_STATE_PASSIVE);
	assert_true(st.rx_dropped >= 1); /* "garbage" */
	/* "T00000701" + "1" + "\x05": a data byte that is not hex, dropped. */
	assert_int_equal(canlink_recv(&l, &g, 1000), NBV_OK);
	assert_int_equal(g.id, 0x7FF);
	assert_int_equal(g.dlc, 0);
	assert_int_equal(canlink_recv(&l, &g, 30), NBV_ETIMEDOUT);
	if (mode != FAKE_SILENT)
		assert_true(s.acks >= 4); /* commands and frames were acknowledged */
	canlink_close(&l);
	assert_true(wait_lines(6) >= 6);
	assert_string_equal(fk.lines[5], "C");
	fake_stop();
}

static void test_lawicel(void **state)
{
	(void)state;
	exchange(FAKE_LAWICEL);
}

static void test_canable(void **state)
{
	(void)state;
	exchange(FAKE_CANABLE);
}

static void test_silent_adapter(void **state)
{
	(void)state;
	exchange(FAKE_SILENT);
}

static void test_refusals(void **state)
{
	(void)state;
	fake_start(FAKE_LAWICEL);
	fk.refuse_bitrate = true;
	struct slcan s;
	assert_int_equal(open_on_pty(&s, 250000), NBV_EPROTO);
	assert_non_null(strstr(s.err, "refused bitrate 250000 (S5)"));
	fk.refuse_bitrate = false;
	assert_int_equal(open_on_pty(&s, 1000000), NBV_OK);
	struct canlink l = slcan_link(&s);
	fk.refuse_frames = true;
	struct canlink_frame f = canlink_frame_make(0x080, NULL, 0), g;
	assert_int_equal(canlink_send(&l, &f, 100), NBV_OK);
	/* The BEL arrives on the receive path; the next send reports it. (Wait for it up to
	 * 2 s: the fake adapter is a thread, on a loaded machine a late one.) */
	for (int i = 0; i < 40 && !s.nack_pending; i++)
		(void)canlink_recv(&l, &g, 50);
	assert_int_equal(canlink_send(&l, &f, 100), NBV_EPROTO);
	assert_non_null(strstr(canlink_last_error(&l), "refused a frame"));
	assert_int_equal(open_on_pty(&s, 123456), NBV_EINVAL);
	fake_stop();
}

static void test_open_by_spec(void **state)
{
	(void)state;
	fake_start(FAKE_CANABLE);
	char spec[200], why[256];
	snprintf(spec, sizeof spec, "slcan:%s@800000", pty.path);
	struct canlink l;
	int rc = canlink_open_spec(&l, spec, why, sizeof why);
	if (rc)
		print_error("%s\n", why);
	assert_int_equal(rc, NBV_OK);
	assert_true(wait_lines(3) >= 3);
	assert_string_equal(fk.lines[1], "S7");
	fake_send(&fk, "t0801FF\r");
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&l, &g, 1000), NBV_OK);
	assert_int_equal(g.id, 0x080);
	canlink_free(&l);
	snprintf(spec, sizeof spec, "slcan:%s@12345", pty.path);
	assert_int_equal(canlink_open_spec(&l, spec, why, sizeof why), NBV_EINVAL);
	assert_non_null(strstr(why, "12345"));
	assert_int_equal(canlink_open_spec(&l, "slcan:/dev/nonexistent-tty", why, sizeof why),
			 NBV_ENOENT);
	fake_stop();
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_line_table), cmocka_unit_test(test_lawicel),
		cmocka_unit_test(test_canable),    cmocka_unit_test(test_silent_adapter),
		cmocka_unit_test(test_refusals),   cmocka_unit_test(test_open_by_spec),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
