/*
 * can-utils frame strings and candump log lines: every edge case of reference/can.md
 * section 5, in both modes, table-driven; formatting round trips; the replay transport
 * and the writer.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"

#define EFF CANDUMP_EFF_FLAG
#define RTR CANDUMP_RTR_FLAG
#define ERR CANDUMP_ERR_FLAG

struct frame_case {
	const char *in;
	int rc_compat; /* NBV_OK or an error */
	int rc_strict;
	uint32_t can_id; /* expected for the compat parse, if OK */
	uint8_t len;
	uint8_t len8_dlc;
	bool fd;
	uint8_t fd_flags;
	const char *data;    /* hex of the payload, compat parse */
	const char *printed; /* candump_format_frame of the compat parse, NULL: same as in */
};

static const struct frame_case frames[] = {
	/* The tool examples (cansend usage). */
	{"5A1#11.2233.44556677.88", NBV_OK, NBV_OK, 0x5A1, 8, 0, false, 0, "1122334455667788",
	 "5A1#1122334455667788"},
	{"123#DEADBEEF", NBV_OK, NBV_OK, 0x123, 4, 0, false, 0, "DEADBEEF", NULL},
	{"5AA#", NBV_OK, NBV_OK, 0x5AA, 0, 0, false, 0, "", NULL},
	{"123#", NBV_OK, NBV_OK, 0x123, 0, 0, false, 0, "", NULL},
	{"1F334455#1122334455667788_B", NBV_OK, NBV_OK, 0x1F334455 | EFF, 8, 0xB, false, 0,
	 "1122334455667788", NULL},
	{"123#R", NBV_OK, NBV_OK, 0x123 | RTR, 0, 0, false, 0, "", NULL},
	{"00000123#R3", NBV_OK, NBV_OK, 0x123 | EFF | RTR, 3, 0, false, 0, "", NULL},
	{"333#R8_E", NBV_OK, NBV_OK, 0x333 | RTR, 8, 0xE, false, 0, "", NULL},
	{"123##1", NBV_OK, NBV_OK, 0x123, 0, 0, true, 0x05, "", "123##5"},
	{"213##311223344", NBV_OK, NBV_OK, 0x213, 4, 0, true, 0x07, "11223344", "213##711223344"},
	/* RTR edge cases. */
	{"123#r", NBV_OK, NBV_OK, 0x123 | RTR, 0, 0, false, 0, "", "123#R"},
	{"123#R0", NBV_OK, NBV_OK, 0x123 | RTR, 0, 0, false, 0, "", "123#R"},
	{"123#R9", NBV_OK, NBV_EPARSE, 0x123 | RTR, 0, 0, false, 0, "", "123#R"},
	{"123#R8x", NBV_OK, NBV_EPARSE, 0x123 | RTR, 8, 0, false, 0, "", "123#R8"},
	{"123#R1122", NBV_OK, NBV_EPARSE, 0x123 | RTR, 1, 0, false, 0, "", "123#R1"},
	{"123#R8_7", NBV_OK, NBV_EPARSE, 0x123 | RTR, 8, 0, false, 0, "", "123#R8"},
	/* Data length edge cases. */
	{"123#112233445566778899", NBV_OK, NBV_EPARSE, 0x123, 8, 0, false, 0, "1122334455667788",
	 "123#1122334455667788"},
	{"123#1122334455667788xx", NBV_OK, NBV_EPARSE, 0x123, 8, 0, false, 0, "1122334455667788",
	 "123#1122334455667788"},
	{"123#1122334455667788_7", NBV_OK, NBV_EPARSE, 0x123, 8, 0, false, 0, "1122334455667788",
	 "123#1122334455667788"},
	{"123#1122334455667788_G", NBV_OK, NBV_EPARSE, 0x123, 8, 0, false, 0, "1122334455667788",
	 "123#1122334455667788"},
	{"123#1122334455667788_", NBV_OK, NBV_EPARSE, 0x123, 8, 0, false, 0, "1122334455667788",
	 "123#1122334455667788"},
	{"123#11.", NBV_OK, NBV_EPARSE, 0x123, 1, 0, false, 0, "11", "123#11"},
	{"123#.11", NBV_OK, NBV_OK, 0x123, 1, 0, false, 0, "11", "123#11"},
	{"123#123", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123#11..22", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123#11 22", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123#11\n", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123#11_9", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	/* Identifier range and flags. */
	{"fff#00", NBV_OK, NBV_EPARSE, 0xFFF, 1, 0, false, 0, "00", "7FF#00"},
	{"abc#de", NBV_OK, NBV_EPARSE, 0xABC, 1, 0, false, 0, "DE", "2BC#DE"},
	{"800#00", NBV_OK, NBV_EPARSE, 0x800, 1, 0, false, 0, "00", "000#00"},
	{"7ff#00", NBV_OK, NBV_OK, 0x7FF, 1, 0, false, 0, "00", "7FF#00"},
	{"12345678#", NBV_OK, NBV_OK, 0x92345678u, 0, 0, false, 0, "", NULL},
	{"40000123#", NBV_OK, NBV_EPARSE, 0xC0000123u, 0, 0, false, 0, "", "00000123#R"},
	{"32345678#112233", NBV_OK, NBV_OK, 0x32345678u, 3, 0, false, 0, "112233", NULL},
	{"20000080#0000000000000000", NBV_OK, NBV_OK, 0x20000080u, 8, 0, false, 0,
	 "0000000000000000", NULL},
	{"20000040#R", NBV_OK, NBV_EPARSE, 0x60000040u, 0, 0, false, 0, "", NULL},
	{"A0000040#", NBV_OK, NBV_EPARSE, 0xA0000040u, 0, 0, false, 0, "", "20000040#"},
	/* CAN FD. */
	{"123##0112233", NBV_OK, NBV_OK, 0x123, 3, 0, true, 0x04, "112233", "123##4112233"},
	{"123##4112233", NBV_OK, NBV_OK, 0x123, 3, 0, true, 0x04, "112233", NULL},
	{"123##F", NBV_OK, NBV_EPARSE, 0x123, 0, 0, true, 0x0F, "", NULL},
	{"123##0112233445566778899", NBV_OK, NBV_EPARSE, 0x123, 9, 0, true, 0x04,
	 "112233445566778899", "123##4112233445566778899"},
	{"123##0112233445566778899AABBCC", NBV_OK, NBV_OK, 0x123, 12, 0, true, 0x04,
	 "112233445566778899AABBCC", "123##4112233445566778899AABBCC"},
	{"123##R", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123##", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	/* Malformed ids. */
	{"12#00", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"1234#00", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"123", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"12G#00", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"1234567#00", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	{"1234567G#00", NBV_EPARSE, NBV_EPARSE, 0, 0, 0, false, 0, NULL, NULL},
	/* CAN XL: recognised, not supported. */
	{"12345#80:00:11223344#11", NBV_EUNSUP, NBV_EUNSUP, 0, 0, 0, false, 0, NULL, NULL},
};

static void hex_to_bytes(const char *hex, uint8_t *out, size_t *n)
{
	*n = 0;
	for (size_t i = 0; hex[i] && hex[i + 1]; i += 2) {
		unsigned v;
		sscanf(hex + i, "%2x", &v);
		out[(*n)++] = (uint8_t)v;
	}
}

static void test_frame_table(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof frames / sizeof frames[0]; k++) {
		const struct frame_case *c = &frames[k];
		struct candump_frame f;
		int rc = candump_parse_frame(c->in, strlen(c->in), CANDUMP_COMPAT, &f);
		if (rc != c->rc_compat)
			print_error("compat '%s': rc %d, want %d\n", c->in, rc, c->rc_compat);
		assert_int_equal(rc, c->rc_compat);
		int rs = candump_parse_frame(c->in, strlen(c->in), CANDUMP_STRICT, &f);
		if (rs != c->rc_strict)
			print_error("strict '%s': rc %d, want %d\n", c->in, rs, c->rc_strict);
		assert_int_equal(rs, c->rc_strict);
		if (c->rc_compat != NBV_OK)
			continue;
		candump_parse_frame(c->in, strlen(c->in), CANDUMP_COMPAT, &f);
		if (f.can_id != c->can_id)
			print_error("'%s': id %08X want %08X\n", c->in, f.can_id, c->can_id);
		assert_int_equal(f.can_id, c->can_id);
		assert_int_equal(f.len, c->len);
		assert_int_equal(f.len8_dlc, c->len8_dlc);
		assert_int_equal(f.fd, c->fd);
		assert_int_equal(f.fd_flags, c->fd_flags);
		uint8_t want[64];
		size_t nw;
		hex_to_bytes(c->data, want, &nw);
		if (!(f.can_id & RTR)) {
			assert_int_equal(nw, f.len);
			assert_memory_equal(f.data, want, nw);
		}
		char buf[CANDUMP_FRAME_STR_MAX];
		int k2 = candump_format_frame(buf, sizeof buf, &f);
		assert_true(k2 > 0);
		const char *exp = c->printed ? c->printed : c->in;
		if (strcmp(buf, exp) != 0)
			print_error("'%s': printed '%s', want '%s'\n", c->in, buf, exp);
		assert_string_equal(buf, exp);
		/* What is printed parses back strictly to the same frame (for valid ids). */
		struct candump_frame g;
		if (candump_parse_frame(buf, strlen(buf), CANDUMP_STRICT, &g) == NBV_OK) {
			char buf2[CANDUMP_FRAME_STR_MAX];
			candump_format_frame(buf2, sizeof buf2, &g);
			assert_string_equal(buf, buf2);
		}
	}
}

static void test_frame_no_overread(void **state)
{
	(void)state;
	/* Lengths shorter than the string: the parser must not look past n. */
	const char *s = "123#1122";
	struct candump_frame f;
	assert_int_equal(candump_parse_frame(s, 6, CANDUMP_STRICT, &f), NBV_OK);
	assert_int_equal(f.len, 1);
	assert_int_equal(candump_parse_frame("12345678#", 8, CANDUMP_COMPAT, &f), NBV_EPARSE);
	/* An embedded NUL ends the string. */
	assert_int_equal(candump_parse_frame("123#11\0"
					     "22",
					     9, CANDUMP_STRICT, &f),
			 NBV_OK);
	assert_int_equal(f.len, 1);
	assert_int_equal(candump_parse_frame(NULL, 0, CANDUMP_STRICT, &f), NBV_EINVAL);
	char small[4];
	candump_parse_frame("123#DEADBEEF", 12, CANDUMP_STRICT, &f);
	assert_int_equal(candump_format_frame(small, sizeof small, &f), NBV_EFULL);
}

struct line_case {
	const char *in;
	int rc_compat; /* 1 frame, 0 ignored, < 0 error */
	int rc_strict;
	double t_s;
	const char *ifname;
	uint32_t can_id;
	char dir;
};

static const struct line_case lines[] = {
	{"(1700000000.123456) can0 123#DEADBEEF\n", 1, 1, 1700000000.123456, "can0", 0x123, 0},
	{"(1700000000.123456) can0 123#DEADBEEF\r\n", 1, 1, 1700000000.123456, "can0", 0x123, 0},
	{"(0000000001.000001) vcan0 00000123#R3", 1, 1, 1.000001, "vcan0", 0x123 | EFF | RTR, 0},
	{"(1.000000123) can0 123#", 1, 1, 1.000000123, "can0", 0x123, 0},
	{"(000.250000) can0 080#", 1, 1, 0.25, "can0", 0x080, 0},
	{"(1700000000.123456)   can0 123#11 R", 1, 1, 1700000000.123456, "can0", 0x123, 'R'},
	{"(1700000000.123456) can0 123#11 T\n", 1, 1, 1700000000.123456, "can0", 0x123, 'T'},
	{"(1700000000.123456) can1 123#11 X\n", 1, NBV_EPARSE, 1700000000.123456, "can1", 0x123, 0},
	{"(1700000000.123456) can0 123#11 trailing junk", 1, NBV_EPARSE, 1700000000.123456, "can0",
	 0x123, 0},
	{"(1700000000.123456)can0 123#11", 1, NBV_EPARSE, 1700000000.123456, "can0", 0x123, 0},
	{"( 5.000000) can0 123#11", 1, NBV_EPARSE, 5.0, "can0", 0x123, 0},
	{"(1700000000.123456) can0 123#R9", 1, NBV_EPARSE, 1700000000.123456, "can0", 0x123 | RTR,
	 0},
	{"(1700000000.123456) can0 20000040#0000000000000000", 1, 1, 1700000000.123456, "can0",
	 0x20000040, 0},
	{"(1700000000.123456) can0 123##0112233", 1, 1, 1700000000.123456, "can0", 0x123, 0},
	/* Ignored lines. */
	{"# a comment\n", 0, 0, 0, NULL, 0, 0},
	{"DROPCOUNT: dropped 3 CAN frames on 'can0' socket (total drops 3)\n", 0, 0, 0, NULL, 0, 0},
	{"\n", 0, 0, 0, NULL, 0, 0},
	{" (1.000000) can0 123#", 0, 0, 0, NULL, 0, 0},
	/* Malformed. */
	{"(1.00000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.0000000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.0000000000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(.000000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000 can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(-1.000000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) can0", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) ", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) averyveryverylongname 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) can0 123#123", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) can0 12#00", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
	{"(1.000000) can0 12345#80:00:11223344#11", NBV_EUNSUP, NBV_EUNSUP, 0, NULL, 0, 0},
	{"(99999999999999999999.000000) can0 123#", NBV_EPARSE, NBV_EPARSE, 0, NULL, 0, 0},
};

static void test_line_table(void **state)
{
	(void)state;
	for (size_t k = 0; k < sizeof lines / sizeof lines[0]; k++) {
		const struct line_case *c = &lines[k];
		for (int m = 0; m < 2; m++) {
			struct candump_line l;
			int want = m ? c->rc_strict : c->rc_compat;
			int rc = candump_parse_line(c->in, strlen(c->in),
						    m ? CANDUMP_STRICT : CANDUMP_COMPAT, &l);
			if (rc != want)
				print_error("%s line '%s': rc %d want %d\n",
					    m ? "strict" : "compat", c->in, rc, want);
			assert_int_equal(rc, want);
			if (rc != 1 || m == 1)
				continue;
			assert_true(l.t_s > c->t_s - 1e-6 && l.t_s < c->t_s + 1e-6);
			assert_string_equal(l.ifname, c->ifname);
			assert_int_equal(l.frame.can_id, c->can_id);
			assert_int_equal(l.dir, c->dir);
		}
	}
}

static void test_line_format_roundtrip(void **state)
{
	(void)state;
	const char *in[] = {
		"(1700000000.123456) can0 123#DEADBEEF\n",
		"(0000000001.000000123) vcan0 1F334455#1122334455667788_B R\n",
		"(0000000012.500000) can0 20000040#0000000000000000\n",
		"(0000000000.000001) can0 333#R8_E T\n",
	};
	for (size_t k = 0; k < sizeof in / sizeof in[0]; k++) {
		struct candump_line l;
		assert_int_equal(candump_parse_line(in[k], strlen(in[k]), CANDUMP_STRICT, &l), 1);
		char buf[CANDUMP_LINE_MAX];
		int n = candump_format_line(buf, sizeof buf, &l);
		assert_int_equal(n, (int)strlen(in[k]));
		assert_string_equal(buf, in[k]);
	}
	/* 10-digit zero padding, as candump writes. */
	struct candump_line l;
	memset(&l, 0, sizeof l);
	l.sec = 5;
	l.frac = 42;
	l.frac_digits = 6;
	strcpy(l.ifname, "can0");
	l.frame.can_id = 0x80;
	char buf[64];
	candump_format_line(buf, sizeof buf, &l);
	assert_string_equal(buf, "(0000000005.000042) can0 080#\n");
	assert_int_equal(candump_format_line(buf, 10, &l), NBV_EFULL);
}

static void test_reader_writer(void **state)
{
	(void)state;
	FILE *fp = tmpfile();
	assert_non_null(fp);
	struct candump_writer w;
	assert_int_equal(candump_writer_init_fp(&w, fp, "can0"), NBV_OK);
	uint8_t d[8] = {1, 2, 3, 4, 5, 6, 7, 8};
	struct canlink_frame f1 = canlink_frame_make(0x181, d, 6);
	struct canlink_frame f2 = canlink_frame_make(0x12345678, d, 8);
	struct canlink_frame f3 = canlink_frame_make(0x080, NULL, 0);
	f3.rtr = false;
	assert_int_equal(candump_writer_write(&w, 10.5, &f1, 0), NBV_OK);
	assert_int_equal(candump_writer_write(&w, 10.52, &f2, 'R'), NBV_OK);
	/* Comments and other interfaces' alignment are tolerated by the reader. */
	fputs("# comment\nDROPCOUNT: dropped 1 CAN frame on 'can0' socket (total drops 1)\n", fp);
	fputs("(0000000010.530000) can0 123##1112233\n", fp); /* FD: skipped, counted */
	assert_int_equal(candump_writer_write(&w, 10.54, &f3, 0), NBV_OK);
	fputs("(0000000009.000000)  can0 7FF#01\n", fp); /* backwards: re-sync */
	fputs("(0000000009.010000) can0 7FF#02\n", fp);
	assert_int_equal(candump_writer_write(&w, -1.0, &f3, 0), NBV_EINVAL);
	assert_int_equal(w.lines, 3);
	rewind(fp);

	struct candump_reader r;
	assert_int_equal(candump_reader_init_fp(&r, fp, CANDUMP_STRICT), NBV_OK);
	struct canlink l = candump_reader_link(&r);
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_true(canlink_frame_equal(&g, &f1));
	assert_true(candump_reader_clock(&r) == 0.0);
	assert_true(r.t0_s == 10.5);
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_true(canlink_frame_equal(&g, &f2));
	assert_int_equal(r.line.dir, 'R');
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_true(canlink_frame_equal(&g, &f3));
	double c = candump_reader_clock(&r);
	assert_true(c > 0.0399 && c < 0.0401);
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_int_equal(g.id, 0x7FF);
	assert_true(candump_reader_clock(&r) == c); /* backward jump adds nothing */
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_true(candump_reader_clock(&r) > c + 0.0099);
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_ECLOSED);
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_int_equal(st.rx_frames, 5);
	assert_int_equal(st.rx_dropped, 1);
	assert_int_equal(st.state, CANLINK_STATE_CLOSED);
	/* send() is accepted and discarded. */
	assert_int_equal(canlink_send(&l, &f1, 0), NBV_OK);
	canlink_close(&l);
	fclose(fp);
}

static void test_reader_malformed(void **state)
{
	(void)state;
	const char *text = "(1.000000) can0 123#11\n(1.000000) can0 123#R9\n(2.0) can0 1#\n";
	for (int m = 0; m < 2; m++) {
		FILE *fp = tmpfile();
		fputs(text, fp);
		rewind(fp);
		struct candump_reader r;
		candump_reader_init_fp(&r, fp, m ? CANDUMP_STRICT : CANDUMP_COMPAT);
		struct canlink l = candump_reader_link(&r);
		struct canlink_frame g;
		assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
		if (m == 0) {
			assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
			assert_true(g.rtr);
		}
		assert_int_equal(canlink_recv(&l, &g, 0), NBV_EPARSE);
		assert_non_null(strstr(canlink_last_error(&l), m ? "line 2" : "line 3"));
		fclose(fp);
	}
}

/* A frame hidden after 1 MiB of junk on one line is part of that line, not a line of
 * its own: strict refuses the line, compat skips all of it. */
static void test_reader_overlong_junk(void **state)
{
	(void)state;
	for (int m = 0; m < 2; m++) {
		FILE *fp = tmpfile();
		fputs("(1.000000) can0 123#11\n", fp);
		for (unsigned i = 0; i < (1u << 20) + 100u; i++)
			fputc('x', fp);
		fputs("(2.000000) can0 7FF#DEADBEEF\n(3.000000) can0 124#22\n", fp);
		rewind(fp);
		struct candump_reader r;
		candump_reader_init_fp(&r, fp, m ? CANDUMP_STRICT : CANDUMP_COMPAT);
		struct canlink l = candump_reader_link(&r);
		struct canlink_frame g;
		assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
		assert_int_equal(g.id, 0x123);
		int rc = canlink_recv(&l, &g, 0);
		if (m) {
			assert_int_equal(rc, NBV_EPARSE);
			assert_non_null(strstr(canlink_last_error(&l), "line 2 too long"));
		} else {
			assert_int_equal(rc, NBV_OK);
			assert_int_equal(g.id, 0x124); /* the hidden 7FF never came out */
		}
		fclose(fp);
	}
}

static void test_reader_iface_filter(void **state)
{
	(void)state;
	FILE *fp = tmpfile();
	/* candump -l any: names right-aligned to the longest one. */
	fputs("(1.000000)  can0 101#01\n(1.000100) vcan10 102#02\n(1.000200)  can0 103#03\n", fp);
	rewind(fp);
	struct candump_reader r;
	candump_reader_init_fp(&r, fp, CANDUMP_STRICT);
	assert_int_equal(candump_reader_only_iface(&r, "can0"), NBV_OK);
	struct canlink l = candump_reader_link(&r);
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_int_equal(g.id, 0x101);
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_OK);
	assert_int_equal(g.id, 0x103);
	assert_int_equal(canlink_recv(&l, &g, 0), NBV_ECLOSED);
	struct canlink_status st;
	canlink_status(&l, &st);
	assert_int_equal(st.rx_dropped, 1);
	assert_int_equal(candump_reader_only_iface(&r, "a-name-longer-than-15"), NBV_EINVAL);
	fclose(fp);
}

static void test_open_spec_errors(void **state)
{
	(void)state;
	struct canlink l;
	char why[200];
	assert_int_equal(canlink_open_spec(&l, "nonsense", why, sizeof why), NBV_EINVAL);
	assert_int_equal(canlink_open_spec(&l, "foo:bar", why, sizeof why), NBV_EINVAL);
	assert_non_null(strstr(why, "unknown"));
	assert_int_equal(canlink_open_spec(&l, "candump:/nonexistent/x.log", why, sizeof why),
			 NBV_ENOENT);
	assert_non_null(strstr(why, "/nonexistent/x.log"));
	canlink_free(&l);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_frame_table),
		cmocka_unit_test(test_frame_no_overread),
		cmocka_unit_test(test_line_table),
		cmocka_unit_test(test_line_format_roundtrip),
		cmocka_unit_test(test_reader_writer),
		cmocka_unit_test(test_reader_malformed),
		cmocka_unit_test(test_open_spec_errors),
		cmocka_unit_test(test_reader_iface_filter),
		cmocka_unit_test(test_reader_overlong_junk),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
