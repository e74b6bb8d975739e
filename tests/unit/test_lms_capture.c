/* Hex-dump reader and capture decoder (drivers/lms_capture.h), and `nbvmap lms decode`. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/lms_capture.h"
#include "firmware/cmd_lms.h"

static void test_hex_examples(void **state)
{
	(void)state;
	uint8_t b[32];
	size_t col = 99;
	/* the worked examples of the header */
	assert_int_equal(
		lms_hex_parse_line("02 80 03 00 A0 00 10 16 0A   # A0 OK", b, sizeof(b), &col), 9);
	assert_int_equal(b[0], 0x02);
	assert_int_equal(b[8], 0x0A);
	assert_int_equal(lms_hex_parse_line("0x06 028003", b, sizeof(b), &col), 4);
	assert_memory_equal(b, "\x06\x02\x80\x03", 4);
	assert_int_equal(lms_hex_parse_line("02 8", b, sizeof(b), &col), NBV_EPARSE);
	assert_int_equal(col, 4);
	/* more edge cases */
	assert_int_equal(lms_hex_parse_line("", b, sizeof(b), &col), 0);
	assert_int_equal(lms_hex_parse_line("   # only a comment 02", b, sizeof(b), &col), 0);
	assert_int_equal(lms_hex_parse_line("ff,FE\t0d\r\n", b, sizeof(b), &col), 3);
	assert_memory_equal(b, "\xff\xfe\x0d", 3);
	assert_int_equal(lms_hex_parse_line("02#x", b, sizeof(b), &col), 1);
	assert_int_equal(lms_hex_parse_line("02 zz", b, sizeof(b), &col), NBV_EPARSE);
	assert_int_equal(col, 4);
	assert_int_equal(lms_hex_parse_line("0x", b, sizeof(b), &col), NBV_EPARSE);
	assert_int_equal(col, 1);
	assert_int_equal(lms_hex_parse_line("02 03g", b, sizeof(b), &col), NBV_EPARSE);
	assert_int_equal(col, 6);
	assert_int_equal(lms_hex_parse_line("01 02 03", b, 2, &col), NBV_EFULL);
}

struct out {
	int n;
	char lines[64][LMS_CAPTURE_LINE];
};

static void collect(void *ctx, const char *line)
{
	struct out *o = ctx;
	if (o->n < 64)
		strcpy(o->lines[o->n++], line);
}

static void test_capture_decode(void **state)
{
	(void)state;
	static struct lms_capture c;
	static struct out o;
	memset(&o, 0, sizeof(o));
	lms_capture_init(&c, 0, collect, &o);
	static const char *const text[] = {
		"02 00 01 00 31 15 12",                                  /* host: status */
		"06 02 80 03 00 A0 00 10 16 0A",                         /* ACK + A0 */
		"ff ee 02 80 0A 00 B0 03 40 E8 03 D0 07 FF 1F 10 16 B1", /* stray + B0 */
		"02 80 02 00 92 10 7F 34",                               /* bad CRC */
		"15 02 80 03",                                           /* NAK, cut frame */
	};
	uint8_t b[64];
	for (size_t i = 0; i < sizeof(text) / sizeof(text[0]); i++) {
		int n = lms_hex_parse_line(text[i], b, sizeof(b), NULL);
		assert_true(n > 0);
		assert_int_equal(lms_capture_bytes(&c, b, (size_t)n), NBV_OK);
	}
	lms_capture_finish(&c);
	assert_int_equal(c.stats.frames, 3);
	assert_int_equal(c.stats.bad_crc, 1);
	assert_int_equal(c.stats.acks, 1);
	assert_int_equal(c.stats.naks, 1);
	assert_int_equal(c.stats.incomplete, 1);
	assert_int_equal(c.stats.bytes, 47);
	assert_true(o.n >= 9);
	assert_non_null(strstr(o.lines[0], "@0"));
	assert_non_null(strstr(o.lines[0], "host->LMS"));
	assert_non_null(strstr(o.lines[0], "31 status"));
	assert_non_null(strstr(o.lines[0], "CRC ok"));
	assert_non_null(strstr(o.lines[1], "06 ACK"));
	assert_non_null(strstr(o.lines[2], "A0 mode reply"));
	assert_non_null(strstr(o.lines[3], "stray 2 bytes: FF EE"));
	assert_non_null(strstr(o.lines[4], "3 values mm"));
	assert_non_null(strstr(o.lines[5], "CRC BAD (got 347F want 337F)"));
	int incomplete = 0;
	for (int i = 0; i < o.n; i++)
		incomplete += strstr(o.lines[i], "incomplete frame") != NULL;
	assert_int_equal(incomplete, 1);
}

static void test_decode_command(void **state)
{
	(void)state;
	char in_text[] = "# capture\n02 80 03 00 A0 00 10 16 0A\n\n02 00 01 00 3A 1E 12\n";
	FILE *in = fmemopen(in_text, strlen(in_text), "r");
	char *obuf = NULL, *ebuf = NULL;
	size_t olen = 0, elen = 0;
	FILE *out = open_memstream(&obuf, &olen);
	FILE *err = open_memstream(&ebuf, &elen);
	assert_non_null(in);
	assert_int_equal(cmd_lms_decode_stream(in, out, err, 0), NBV_OK);
	fclose(in);
	fclose(out);
	assert_non_null(strstr(obuf, "A0 mode reply"));
	assert_non_null(strstr(obuf, "3A type"));
	assert_non_null(strstr(obuf, "2 telegrams with good CRC, 0 bad CRC"));
	free(obuf);
	/* a bad token: line and column reported, parse error */
	char bad[] = "02 80\n02 8x\n";
	in = fmemopen(bad, strlen(bad), "r");
	out = open_memstream(&obuf, &olen);
	assert_int_equal(cmd_lms_decode_stream(in, out, err, 0), NBV_EPARSE);
	fclose(in);
	fclose(out);
	fclose(err);
	assert_non_null(strstr(ebuf, "line 2, column 5"));
	free(obuf);
	free(ebuf);
	/* binary input is not an empty hex dump: all NULs, random bytes */
	for (int kind = 0; kind < 2; kind++) {
		FILE *bin = tmpfile();
		unsigned x = 12345;
		for (int i = 0; i < 4096; i++) {
			x = x * 1103515245u + 12345u;
			fputc(kind ? (int)(x >> 24) : 0, bin);
		}
		rewind(bin);
		out = open_memstream(&obuf, &olen);
		err = open_memstream(&ebuf, &elen);
		assert_int_equal(cmd_lms_decode_stream(bin, out, err, 0), NBV_EPARSE);
		fclose(bin);
		fclose(out);
		fclose(err);
		assert_true(strstr(ebuf, "NUL byte") || strstr(ebuf, "not a hex byte"));
		free(obuf);
		free(ebuf);
	}
	/* the subcommand's usage errors */
	char *argv1[] = {(char *)"lms", (char *)"decode", (char *)"--mode", (char *)"0D", NULL};
	assert_int_equal(cmd_lms(4, argv1), 2);
	char *argv2[] = {(char *)"lms", (char *)"nope", NULL};
	assert_int_equal(cmd_lms(2, argv2), 2);
	char *argv3[] = {(char *)"lms", (char *)"stream", (char *)"--baud", (char *)"115200", NULL};
	assert_int_equal(cmd_lms(4, argv3), 2);
	char *argv4[] = {(char *)"lms", (char *)"decode", (char *)"/nonexistent/capture", NULL};
	assert_int_equal(cmd_lms(3, argv4), 2);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_hex_examples),
		cmocka_unit_test(test_capture_decode),
		cmocka_unit_test(test_decode_command),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
