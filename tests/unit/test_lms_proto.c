/*
 * LMS telegram codec: CRC and framing against the reference's test vectors
 * (reference/lms2xx.md 4; not the telegrams it marks as typo'd or byte-count only),
 * the reply decoders, and the streaming parser's resynchronisation.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "drivers/lms_proto.h"

static size_t hex(const char *s, uint8_t *out, size_t cap)
{
	size_t n = 0;
	unsigned v;
	int k;
	while (n < cap && sscanf(s, " %2x%n", &v, &k) == 1) {
		out[n++] = (uint8_t)v;
		s += k;
	}
	return n;
}

/* TL p.102 T7-123: write config, mode 00, unit 01 */
static const char vec_config_write[] =
	"02 00 23 00 77 00 00 46 00 00 00 01 00 00 02 02 02 00 00 0A 0A 50 64 00 0A 0A 50 80 00 0A "
	"0A 50 64 00 00 00 00 02 00 7B 4B";

/* Host -> LMS test vectors (reference 4, first table). */
static const char *const host_vectors[] = {
	"02 00 02 00 30 01 31 18",
	"02 00 01 00 31 15 12",
	"02 00 01 00 3A 1E 12",
	"02 00 01 00 74 50 12",
	"02 00 01 00 10 34 12",
	"02 00 01 00 32 16 12",
	"02 00 0A 00 20 00 53 49 43 4B 5F 4C 4D 53 BE C5",
	"02 00 0A 00 20 30 53 49 43 4B 5F 4C 4D 53 EE F5",
	"02 00 02 00 20 48 58 08",
	"02 00 02 00 20 40 50 08",
	"02 00 02 00 20 41 51 08",
	"02 00 02 00 20 42 52 08",
	"02 00 02 00 20 24 34 08",
	"02 00 02 00 20 25 35 08",
	"02 00 05 00 3B B4 00 32 00 3B 1F",
	"02 00 05 00 3B B4 00 64 00 97 49",
	"02 00 05 00 3B 64 00 19 00 E7 72",
	"02 00 05 00 3B 64 00 64 00 1D 0F",
	"02 00 06 00 20 27 1B 00 2B 01 FF FE",
	"02 00 02 00 66 00 9C 4E",
	vec_config_write,
};

/* LMS -> host test vectors (reference 4, second table). */
static const char *const lms_vectors[] = {
	"02 80 03 00 A0 00 10 16 0A",
	"02 81 03 00 A0 00 10 36 1A",
	"02 80 02 00 91 10 79 30",
	"02 80 02 00 92 10 7F 33",
	"02 80 17 00 BA 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 20 10 22 61",
	"02 80 07 00 BB 01 B4 00 32 00 10 03 9D",
	"02 80 0A 00 B0 03 40 E8 03 D0 07 FF 1F 10 16 B1",
};

#define N_HOST (sizeof(host_vectors) / sizeof(host_vectors[0]))
#define N_LMS  (sizeof(lms_vectors) / sizeof(lms_vectors[0]))

static void test_crc_vectors(void **state)
{
	(void)state;
	uint8_t b[64];
	for (size_t i = 0; i < N_HOST + N_LMS; i++) {
		const char *v = i < N_HOST ? host_vectors[i] : lms_vectors[i - N_HOST];
		size_t n = hex(v, b, sizeof(b));
		assert_true(n >= 7);
		uint16_t want = (uint16_t)(b[n - 2] | (b[n - 1] << 8));
		assert_int_equal(lms_crc16(b, n - 2), want);
		/* LEN counts CMD .. STATUS */
		assert_int_equal((size_t)(b[2] | (b[3] << 8)) + 6, n);
	}
	/* Not a table CRC: CRC-16/ARC of "123456789" is BB3D, this one differs. */
	assert_int_not_equal(lms_crc16((const uint8_t *)"123456789", 9), 0xBB3D);
	assert_int_equal(lms_crc16(NULL, 0), 0);
}

static void test_build_vectors(void **state)
{
	(void)state;
	uint8_t want[64], got[64];
	for (size_t i = 0; i < N_HOST; i++) {
		size_t n = hex(host_vectors[i], want, sizeof(want));
		int r = lms_build_request(got, sizeof(got), want[1], want[4], want + 5, n - 7);
		assert_int_equal(r, (int)n);
		assert_memory_equal(got, want, n);
	}
	for (size_t i = 0; i < N_LMS; i++) {
		size_t n = hex(lms_vectors[i], want, sizeof(want));
		int r = lms_build_response(got, sizeof(got), want[1] & 0x7F, want[4], want + 5,
					   n - 8, want[n - 3]);
		assert_int_equal(r, (int)n);
		assert_memory_equal(got, want, n);
	}
	/* Too small a buffer: nothing written past it. */
	memset(got, 0xAA, sizeof(got));
	assert_int_equal(lms_build_request(got, 6, 0, 0x31, NULL, 0), NBV_EFULL);
	assert_int_equal(got[6], 0xAA);
	assert_int_equal(lms_build_request(got, sizeof(got), 0x80, 0x31, NULL, 0), NBV_EINVAL);
	static uint8_t big[LMS_LEN_MAX + 16];
	assert_int_equal(lms_build_request(big, sizeof(big), 0, 0x77, big, LMS_LEN_MAX),
			 NBV_EINVAL);
}

/* Feed everything (byte at a time or at once), collect events. */
struct evlog {
	int n;
	enum lms_event_kind kind[256];
	uint8_t cmd[256];
	uint16_t len[256];
	uint8_t data0[256];
	uint64_t off[256];
};

static void collect(struct lms_parser *p, struct evlog *log)
{
	struct lms_event ev;
	for (int g = 0; g < 5000 && lms_parser_next(p, &ev) != LMS_EV_NONE; g++) {
		if (ev.kind == LMS_EV_STRAY)
			continue;
		assert_true(log->n < 256);
		log->kind[log->n] = ev.kind;
		log->cmd[log->n] = ev.frame.cmd;
		log->len[log->n] = ev.frame.len;
		log->data0[log->n] = ev.frame.data_len ? ev.frame.data[0] : 0;
		log->off[log->n] = ev.offset;
		log->n++;
	}
}

static void feed_all(struct lms_parser *p, const uint8_t *b, size_t n, int bytewise,
		     struct evlog *log, uint64_t t_ms)
{
	size_t i = 0;
	for (int g = 0; i < n && g < 100000; g++) {
		size_t k = lms_parser_feed(p, b + i, bytewise ? 1 : n - i, t_ms);
		i += k;
		collect(p, log);
	}
	assert_int_equal(i, n);
}

static void test_parser_on_vectors(void **state)
{
	(void)state;
	static uint8_t stream[2048];
	for (int bytewise = 0; bytewise < 2; bytewise++) {
		/* LMS side: ACK before each response, then a NAK */
		size_t n = 0;
		for (size_t i = 0; i < N_LMS; i++) {
			if (i == 1)
				continue; /* address 1: the host parser for address 0 ignores it */
			stream[n++] = LMS_ACK;
			n += hex(lms_vectors[i], stream + n, sizeof(stream) - n);
		}
		stream[n++] = LMS_NAK;
		struct lms_parser p;
		lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
		struct evlog log = {0};
		feed_all(&p, stream, n, bytewise, &log, 0);
		assert_int_equal(log.n, 2 * (int)(N_LMS - 1) + 1);
		static const uint8_t codes[] = {0xA0, 0x91, 0x92, 0xBA, 0xBB, 0xB0};
		for (size_t i = 0; i < N_LMS - 1; i++) {
			assert_int_equal(log.kind[2 * i], LMS_EV_ACK);
			assert_int_equal(log.kind[2 * i + 1], LMS_EV_FRAME);
			assert_int_equal(log.cmd[2 * i + 1], codes[i]);
		}
		assert_int_equal(log.kind[log.n - 1], LMS_EV_NAK);
		assert_int_equal(p.stats.frames, N_LMS - 1);
		assert_int_equal(p.stats.crc_errors, 0);
		assert_int_equal(p.stats.stray, 0);

		/* Address 1 from a unit configured as 1. */
		lms_parser_init(&p, LMS_PARSE_RESPONSES, 1);
		memset(&log, 0, sizeof(log));
		n = hex(lms_vectors[1], stream, sizeof(stream));
		feed_all(&p, stream, n, bytewise, &log, 0);
		assert_int_equal(log.n, 1);
		assert_int_equal(log.kind[0], LMS_EV_FRAME);

		/* Device side: every request vector, offsets reported exactly */
		n = 0;
		size_t starts[N_HOST];
		for (size_t i = 0; i < N_HOST; i++) {
			starts[i] = n;
			n += hex(host_vectors[i], stream + n, sizeof(stream) - n);
		}
		lms_parser_init(&p, LMS_PARSE_REQUESTS, 0);
		memset(&log, 0, sizeof(log));
		feed_all(&p, stream, n, bytewise, &log, 0);
		assert_int_equal(log.n, (int)N_HOST);
		for (size_t i = 0; i < N_HOST; i++) {
			assert_int_equal(log.kind[i], LMS_EV_FRAME);
			assert_int_equal(log.off[i], starts[i]);
		}
	}
}

static void test_typo_vectors_rejected(void **state)
{
	(void)state;
	/* The TL's printed 90h (CRC 63 56) is a typo (reference 2.7): reported as bad CRC. */
	uint8_t b[64];
	size_t n = hex("02 80 17 00 90 4C 4D 53 32 30 30 3B 33 30 31 30 36 33 3B 56 30 32 2E 31 30 "
		       "20 10 63 56",
		       b, sizeof(b));
	struct lms_parser p;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	assert_int_equal(lms_parser_feed(&p, b, n, 0), n);
	struct lms_event ev;
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_BAD_CRC);
	assert_int_not_equal(ev.frame.crc_rx, ev.frame.crc_calc);
	/* and the rest of the bytes are stray, no frame is invented */
	int frames = 0;
	for (int g = 0; g < 100; g++) {
		enum lms_event_kind k = lms_parser_next(&p, &ev);
		if (k == LMS_EV_NONE)
			break;
		frames += k == LMS_EV_FRAME;
	}
	assert_int_equal(frames, 0);
}

/* A frame built from payload, appended to buf. */
static size_t put_response(uint8_t *buf, uint8_t code, const uint8_t *d, size_t n)
{
	int r = lms_build_response(buf, LMS_FRAME_MAX, 0, code, d, n, 0x10);
	assert_true(r > 0);
	return (size_t)r;
}

/* A 181-value mm B0 payload with value i = base + i, or a chosen word. */
static size_t b0_payload(uint8_t *d, unsigned count, unsigned unit, uint16_t base)
{
	uint16_t cw = (uint16_t)(count | (unit << 14));
	d[0] = (uint8_t)cw;
	d[1] = (uint8_t)(cw >> 8);
	for (unsigned i = 0; i < count; i++) {
		uint16_t v = (uint16_t)(base + i);
		d[2 + 2 * i] = (uint8_t)v;
		d[3 + 2 * i] = (uint8_t)(v >> 8);
	}
	return 2 + 2 * (size_t)count;
}

static void test_resync_after_garbage(void **state)
{
	(void)state;
	struct rng r;
	rng_seed(&r, 42);
	static uint8_t stream[4096], d[900];
	size_t dn = b0_payload(d, 181, 1, 1000);
	for (int round = 0; round < 300; round++) {
		size_t n = 0, glen = rng_below(&r, 1200);
		for (size_t i = 0; i < glen; i++) {
			/* biased garbage: many STX and 80 so false headers are common */
			uint32_t c = rng_below(&r, 8);
			stream[n++] = c == 0   ? LMS_STX
				      : c == 1 ? 0x80
					       : (uint8_t)rng_below(&r, 256);
		}
		size_t f0 = n;
		n += put_response(stream + n, 0xB0, d, dn);
		struct lms_parser p;
		lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
		struct evlog log = {0};
		feed_all(&p, stream, n, round & 1, &log, 0);
		/* A false header with a long LEN may still hold the frame: silence drops it. */
		lms_parser_tick(&p, 100);
		collect(&p, &log);
		int found = 0;
		for (int i = 0; i < log.n; i++) {
			if (log.kind[i] == LMS_EV_FRAME) {
				assert_int_equal(log.cmd[i], 0xB0);
				assert_int_equal(log.off[i], f0);
				found++;
			}
		}
		assert_int_equal(found, 1);
	}
}

static void test_false_stx_inside_data(void **state)
{
	(void)state;
	static uint8_t stream[4096], d[900];
	/* value words 0x8002 -> bytes 02 80 inside the data, twice */
	size_t dn = b0_payload(d, 181, 1, 500);
	d[2 + 2 * 10] = 0x02, d[3 + 2 * 10] = 0x80;
	d[2 + 2 * 11] = 0x05, d[3 + 2 * 11] = 0x00;
	d[2 + 2 * 50] = 0x02, d[3 + 2 * 50] = 0x80;
	size_t n = put_response(stream, 0xB0, d, dn);
	size_t one = n;
	n += put_response(stream + n, 0xB0, d, dn);
	struct lms_parser p;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	struct evlog log = {0};
	feed_all(&p, stream, n, 0, &log, 0);
	assert_int_equal(log.n, 2);
	assert_int_equal(p.stats.stray, 0);
	/* Corrupt the first frame: the inner 02 80 05 00 is a false candidate, the second
	 * frame must still be found intact. */
	stream[100] ^= 0x40;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	memset(&log, 0, sizeof(log));
	feed_all(&p, stream, n, 1, &log, 0);
	int frames = 0;
	for (int i = 0; i < log.n; i++) {
		if (log.kind[i] == LMS_EV_FRAME) {
			frames++;
			assert_int_equal(log.off[i], one);
		}
	}
	assert_int_equal(frames, 1);
	assert_true(p.stats.crc_errors >= 1);
}

static void test_truncated_then_good(void **state)
{
	(void)state;
	static uint8_t stream[4096], d[900], a0 = 0;
	size_t dn = b0_payload(d, 181, 1, 0x1000); /* bytes xx 10: no false 02 80 inside */
	size_t n = put_response(stream, 0xB0, d, dn);
	n = 200; /* cut the B0 (a host request interrupts the LMS, reference 2.6) */
	stream[n++] = LMS_ACK;
	size_t a0_off = n;
	n += put_response(stream + n, 0xA0, &a0, 1);
	size_t b0_off = n;
	n += put_response(stream + n, 0xB0, d, dn);
	/* (a) no silence: the cut B0's length swallows the others until its CRC fails */
	struct lms_parser p;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	struct evlog log = {0};
	feed_all(&p, stream, n, 0, &log, 0);
	int seen_ack = 0, seen_a0 = 0, seen_b0 = 0;
	for (int i = 0; i < log.n; i++) {
		seen_ack += log.kind[i] == LMS_EV_ACK && log.off[i] == a0_off - 1;
		seen_a0 +=
			log.kind[i] == LMS_EV_FRAME && log.cmd[i] == 0xA0 && log.off[i] == a0_off;
		seen_b0 +=
			log.kind[i] == LMS_EV_FRAME && log.cmd[i] == 0xB0 && log.off[i] == b0_off;
	}
	assert_int_equal(seen_ack, 1);
	assert_int_equal(seen_a0, 1);
	assert_int_equal(seen_b0, 1);
	assert_int_equal(p.stats.crc_errors, 1);
	/* (b) with the silence rule: the partial is dropped when the next bytes come late */
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	memset(&log, 0, sizeof(log));
	feed_all(&p, stream, 200, 0, &log, 1000);
	assert_int_equal(log.n, 0);
	feed_all(&p, stream + 200, n - 200, 0, &log, 1000 + LMS_INTERBYTE_MS);
	/* the cut B0's data bytes are re-scanned as noise (its 06 bytes read as ACKs) */
	int frames = 0;
	for (int i = 0; i < log.n; i++) {
		if (log.kind[i] != LMS_EV_FRAME)
			continue;
		assert_int_equal(log.off[i], frames == 0 ? a0_off : b0_off);
		frames++;
	}
	assert_int_equal(frames, 2);
	assert_int_equal(log.kind[log.n - 3], LMS_EV_ACK);
	assert_int_equal(p.stats.crc_errors, 0);
	assert_int_equal(p.stats.timeouts, 1);
	/* 13 ms is not silence: the partial is kept (and then fails its CRC) */
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	feed_all(&p, stream, 200, 0, &log, 1000);
	lms_parser_tick(&p, 1000 + LMS_INTERBYTE_MS - 1);
	assert_int_equal(p.stats.timeouts, 0);
	assert_int_equal(p.n, 200);
}

static void test_len_out_of_range(void **state)
{
	(void)state;
	uint8_t stream[64], a0 = 0;
	size_t n = 0;
	/* LEN 813 (> 812), LEN 0, LEN 1 (a response needs code + status), then good */
	const char *bad = "02 80 2D 03 B0 02 80 00 00 02 80 01 00 A0";
	n = hex(bad, stream, sizeof(stream));
	size_t good = n;
	n += put_response(stream + n, 0xA0, &a0, 1);
	struct lms_parser p;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	struct evlog log = {0};
	feed_all(&p, stream, n, 1, &log, 0);
	assert_int_equal(log.n, 1);
	assert_int_equal(log.off[0], good);
	assert_int_equal(p.stats.len_errors, 3);
	/* a tighter bound set by the caller also applies */
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	p.len_max = 2;
	memset(&log, 0, sizeof(log));
	feed_all(&p, stream + good, n - good, 0, &log, 0);
	assert_int_equal(log.n, 0);
	assert_int_equal(p.stats.len_errors, 1);
	/* wrong direction: a request code in a response frame, a wrong address */
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	memset(&log, 0, sizeof(log));
	n = hex("02 80 02 00 31 10 00 00 02 00 01 00 31 15 12", stream, sizeof(stream));
	feed_all(&p, stream, n, 0, &log, 0);
	for (int i = 0; i < log.n; i++)
		assert_int_not_equal(log.kind[i], LMS_EV_FRAME); /* the 15 in the CRC is a NAK */
	assert_int_equal(p.stats.frames, 0);
	assert_int_equal(p.stats.addr_errors, 2); /* 02 00 twice */
}

static void test_full_buffer_feed(void **state)
{
	(void)state;
	/* 5000 bytes of noise fed at once: feed takes what fits, next drains it */
	static uint8_t noise[5000];
	memset(noise, 0x55, sizeof(noise));
	struct lms_parser p;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	size_t k = lms_parser_feed(&p, noise, sizeof(noise), 0);
	assert_int_equal(k, LMS_PARSER_BUF);
	struct evlog log = {0};
	feed_all(&p, noise + k, sizeof(noise) - k, 0, &log, 0);
	assert_int_equal(p.stats.stray, sizeof(noise));
}

static void test_decode_replies(void **state)
{
	(void)state;
	uint8_t b[64];
	struct lms_parser p;
	struct lms_event ev;
	char s[512];

	/* synthetic B0 vector: mm, 1000, 2000, 0x1FFF */
	size_t n = hex(lms_vectors[6], b, sizeof(b));
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	lms_parser_feed(&p, b, n, 0);
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_FRAME);
	assert_int_equal(ev.frame.status, 0x10);
	struct lms_b0 b0;
	assert_int_equal(lms_b0_decode(ev.frame.data, ev.frame.data_len, 0, &b0), NBV_OK);
	assert_int_equal(b0.count, 3);
	assert_int_equal(b0.unit, 1);
	assert_int_equal(b0.value[0], 1000);
	assert_int_equal(b0.value[1], 2000);
	assert_int_equal(b0.beam[0], SCAN_BEAM_OK);
	assert_int_equal(b0.beam[2], SCAN_BEAM_OVERFLOW);
	assert_false(b0.has_indices);
	lms_frame_summary(&ev.frame, 0, s, sizeof(s));
	assert_non_null(strstr(s, "3 values mm"));
	assert_non_null(strstr(s, "CRC ok"));

	/* BA type string */
	n = hex(lms_vectors[4], b, sizeof(b));
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	lms_parser_feed(&p, b, n, 0);
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_FRAME);
	assert_int_equal(ev.frame.data_len, 21);
	assert_memory_equal(ev.frame.data, "LMS200;301063;V02.10 ", 21);
	lms_frame_summary(&ev.frame, 0, s, sizeof(s));
	assert_non_null(strstr(s, "LMS200;301063;V02.10"));

	/* BB accepted 180 / 0.5 */
	n = hex(lms_vectors[5], b, sizeof(b));
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	lms_parser_feed(&p, b, n, 0);
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_FRAME);
	lms_frame_summary(&ev.frame, 0, s, sizeof(s));
	assert_non_null(strstr(s, "accepted 180 deg 0.50 deg"));

	/* 92 logical NAK, A0, with summaries; a corrupted one says CRC BAD */
	n = hex(lms_vectors[3], b, sizeof(b));
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	lms_parser_feed(&p, b, n, 0);
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_FRAME);
	assert_int_equal(ev.frame.cmd, LMS_RSP_NAK);
	assert_int_equal(ev.frame.data_len, 0);
	b[5] ^= 1;
	lms_parser_init(&p, LMS_PARSE_RESPONSES, 0);
	lms_parser_feed(&p, b, n, 0);
	assert_int_equal(lms_parser_next(&p, &ev), LMS_EV_BAD_CRC);
	lms_frame_summary(&ev.frame, 0, s, sizeof(s));
	assert_non_null(strstr(s, "CRC BAD"));

	/* B1 status: the fields at their offsets */
	uint8_t st[LMS_STATUS_LEN] = {0};
	memcpy(st, "V02.10 ", 7);
	st[7] = 0x25;
	st[101] = 0x06;
	st[106] = 100, st[108] = 25;
	st[115] = 0x19, st[116] = 0x80;
	st[121] = 1;
	struct lms_status_info si;
	assert_int_equal(lms_status_decode(st, sizeof(st), &si), NBV_OK);
	assert_string_equal(si.version, "V02.10 ");
	assert_int_equal(si.op_mode, 0x25);
	assert_int_equal(si.meas_mode, 6);
	assert_int_equal(si.angle_deg, 100);
	assert_int_equal(si.res_cdeg, 25);
	assert_int_equal(si.baud, 38400);
	assert_int_equal(si.unit, 1);
	assert_int_equal(lms_status_decode(st, 100, &si), NBV_EPROTO);
	static const unsigned rates[] = {9600, 19200, 38400, 500000};
	for (int i = 0; i < 4; i++) {
		assert_int_equal(lms_baud_from_word(lms_baud_word(rates[i])), rates[i]);
		assert_true(lms_baud_mode(rates[i]) >= 0x40);
	}
	assert_int_equal(lms_baud_word(9600), 0x8067);
	assert_int_equal(lms_baud_word(500000), 0x8001);
	assert_int_equal(lms_baud_mode(115200), NBV_EUNSUP);
}

static void test_b0_errors_and_indices(void **state)
{
	(void)state;
	static uint8_t d[1000];
	struct lms_b0 b;
	size_t n = b0_payload(d, 181, 1, 100);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_int_equal(lms_b0_decode(d, n - 1, 0, &b), NBV_EPROTO);
	assert_int_equal(lms_b0_decode(d, n + 1, 0, &b), NBV_EPROTO);
	/* real-time indices */
	d[n] = 7, d[n + 1] = 9;
	assert_int_equal(lms_b0_decode(d, n + 2, 0, &b), NBV_OK);
	assert_true(b.has_indices);
	assert_int_equal(b.scan_index, 7);
	assert_int_equal(b.telegram_index, 9);
	/* reserved unit, too many values, unknown mode */
	d[1] = (uint8_t)(d[1] | 0x80);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_EPROTO);
	n = b0_payload(d, 402, 1, 0);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_EPROTO);
	n = b0_payload(d, 181, 0, 0);
	assert_int_equal(lms_b0_decode(d, n, 0x0D, &b), NBV_EUNSUP);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_int_equal(b.unit, 0);
	/* partial-scan flags: raster x.50 */
	uint16_t cw = (uint16_t)(180 | (1u << 13) | (2u << 11) | (1u << 14));
	n = b0_payload(d, 180, 1, 0);
	d[0] = (uint8_t)cw, d[1] = (uint8_t)(cw >> 8);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_true(b.partial);
	assert_int_equal(b.raster, 2);
	assert_int_equal(b.count, 180);
}

static void test_special_values_every_mode(void **state)
{
	(void)state;
	static const uint8_t modes[] = {0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F};
	static const struct {
		uint16_t off; /* below the mask */
		uint8_t status;
	} specials[] = {
		{0, SCAN_BEAM_OVERFLOW},   /* 1FFF not valid */
		{1, SCAN_BEAM_DAZZLE},     /* 1FFE */
		{2, SCAN_BEAM_OVERFLOW},   /* 1FFD */
		{4, SCAN_BEAM_SIGNAL_LOW}, /* 1FFB */
		{5, SCAN_BEAM_ERROR},      /* 1FFA */
		{8, SCAN_BEAM_NO_ECHO},    /* 1FF7 value > maximum */
		{3, SCAN_BEAM_ERROR},      /* reserved codes */
		{6, SCAN_BEAM_ERROR},      {7, SCAN_BEAM_ERROR},
		{9, SCAN_BEAM_OK}, /* mask - 9 is the largest real distance */
	};
	static uint8_t d[1000];
	for (size_t m = 0; m < sizeof(modes); m++) {
		struct lms_mode_info mi;
		assert_int_equal(lms_mode_info(modes[m], &mi), NBV_OK);
		/* 181 values: the specials, then a real distance with every flag bit set */
		size_t n = b0_payload(d, 181, 1, 1234);
		size_t ns = sizeof(specials) / sizeof(specials[0]);
		for (size_t i = 0; i < ns; i++) {
			uint16_t w = (uint16_t)(mi.mask - specials[i].off);
			d[2 + 2 * i] = (uint8_t)w, d[3 + 2 * i] = (uint8_t)(w >> 8);
		}
		uint16_t flagged = (uint16_t)(1234u | (mi.shift < 16 ? (0xFFFFu << mi.shift) : 0u));
		d[2 + 2 * ns] = (uint8_t)flagged, d[3 + 2 * ns] = (uint8_t)(flagged >> 8);
		struct lms_b0 b;
		assert_int_equal(lms_b0_decode(d, n, modes[m], &b), NBV_OK);
		for (size_t i = 0; i < ns; i++)
			assert_int_equal(b.beam[i], specials[i].status);
		assert_int_equal(b.beam[ns], SCAN_BEAM_OK);
		assert_int_equal(b.value[ns], 1234); /* flags masked off */
		if (mi.shift < 16)
			assert_int_equal(b.flags[ns], (uint8_t)(0xFFFFu >> mi.shift));
		/* in a scan they are invalid beams, never ranges */
		struct scan sc;
		assert_int_equal(lms_b0_to_scan(&b, 180, 1.0, 0.0, 1.5, &sc), NBV_OK);
		for (size_t i = 0; i + 1 < ns; i++) {
			assert_int_equal(sc.status[i], specials[i].status);
			assert_false(scan_beam_valid(&sc, (unsigned)i));
		}
		assert_true(scan_beam_valid(&sc, (unsigned)(ns - 1)));
		assert_true(fabs(sc.r_max_m - mi.max_mm * 0.001) < 1e-9);
	}
	/* 3F: reflectivity, not ranges: decodes but gives no scan */
	size_t n = b0_payload(d, 181, 1, 5);
	struct lms_b0 b;
	assert_int_equal(lms_b0_decode(d, n, 0x3F, &b), NBV_OK);
	struct scan sc;
	assert_int_equal(lms_b0_to_scan(&b, 180, 1.0, 0.0, 0.0, &sc), NBV_EPROTO);
}

static void test_b0_to_scan_geometry(void **state)
{
	(void)state;
	static uint8_t d[1000];
	struct lms_b0 b;
	struct scan sc;
	/* 180 deg / 1 deg, cm: beam 0 is LMS 0 deg = right = -pi/2 */
	size_t n = b0_payload(d, 181, 0, 100);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_int_equal(lms_b0_to_scan(&b, 180, 1.0, 50.0, 2.0, &sc), NBV_OK);
	assert_int_equal(sc.n_beams, 181);
	assert_true(fabs(sc.start_rad + M_PI / 2) < 1e-12);
	assert_true(fabs(sc.range_m[0] - 1.00) < 1e-12);
	assert_true(fabs(sc.range_m[180] - 2.80) < 1e-12);
	assert_true(fabs(sc.t_s - 2.0) < 1e-12);
	assert_true(fabs(sc.r_max_m - 50.0) < 1e-12); /* cap below the 81.83 m of cm */
	/* the cap turns long ranges into OUT_OF_RANGE */
	assert_int_equal(lms_b0_to_scan(&b, 180, 1.0, 2.0, 0.0, &sc), NBV_OK);
	assert_int_equal(sc.status[100], SCAN_BEAM_OK);
	assert_int_equal(sc.status[101], SCAN_BEAM_OUT_OF_RANGE);
	/* count must match the variant */
	assert_int_equal(lms_b0_to_scan(&b, 180, 0.5, 0.0, 0.0, &sc), NBV_EPROTO);
	assert_int_equal(lms_b0_to_scan(&b, 90, 1.0, 0.0, 0.0, &sc), NBV_EINVAL);
	/* 100 deg / 0.25 deg partial raster x.75: beams 3, 7, ... the rest missing */
	uint16_t cw = (uint16_t)(100 | (1u << 13) | (3u << 11) | (1u << 14));
	n = b0_payload(d, 100, 1, 2000);
	d[0] = (uint8_t)cw, d[1] = (uint8_t)(cw >> 8);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_int_equal(lms_b0_to_scan(&b, 100, 0.25, 0.0, 0.0, &sc), NBV_OK);
	assert_int_equal(sc.n_beams, 401);
	assert_int_equal(sc.status[0], SCAN_BEAM_MISSING);
	assert_int_equal(sc.status[3], SCAN_BEAM_OK);
	assert_true(fabs(sc.range_m[7] - 2.001) < 1e-12);
	assert_int_equal(scan_valid_count(&sc), 100);
	/* x.25 raster does not exist at 0.5 deg */
	cw = (uint16_t)(180 | (1u << 13) | (1u << 11) | (1u << 14));
	n = b0_payload(d, 180, 1, 2000);
	d[0] = (uint8_t)cw, d[1] = (uint8_t)(cw >> 8);
	assert_int_equal(lms_b0_decode(d, n, 0, &b), NBV_OK);
	assert_int_equal(lms_b0_to_scan(&b, 180, 0.5, 0.0, 0.0, &sc), NBV_EPROTO);
}

/*
 * What the TL p.107 checksum guarantees on a B0 of 372 bytes (180 deg / 1 deg): every
 * single-bit error changes it; two-bit errors do not always (it shifts once per byte and
 * mixes the previous byte, so many error positions share a syndrome). The checksum is
 * linear with a zero start, so an error's effect is lms_crc16(error pattern) alone.
 * Counted over all pairs: 10304 of the 4426800 two-bit errors go undetected (0.23 %),
 * which is why test_lms_pty's corruption test flips one bit per telegram.
 */
static void test_crc_error_detection(void **state)
{
	(void)state;
	enum { N = 372, BITS = N * 8 };
	static uint8_t e[N];
	static uint16_t syn[BITS];
	for (unsigned b = 0; b < BITS; b++) {
		memset(e, 0, sizeof e);
		e[b / 8] = (uint8_t)(1u << (b % 8));
		syn[b] = lms_crc16(e, N);
		assert_int_not_equal(syn[b], 0); /* every single-bit error is detected */
	}
	/* two-bit errors: undetected when both bits have the same syndrome */
	static uint32_t count[65536];
	memset(count, 0, sizeof count);
	for (unsigned b = 0; b < BITS; b++)
		count[syn[b]]++;
	uint64_t undetected = 0;
	for (unsigned v = 0; v < 65536u; v++)
		undetected += (uint64_t)count[v] * (count[v] > 0 ? count[v] - 1 : 0) / 2;
	print_message("LMS checksum, 372-byte frame: 0 of %u one-bit and %llu of %u two-bit "
		      "errors undetected\n",
		      (unsigned)BITS, (unsigned long long)undetected,
		      (unsigned)(BITS * (BITS - 1) / 2));
	assert_int_equal(undetected, 10304);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_crc_vectors),
		cmocka_unit_test(test_crc_error_detection),
		cmocka_unit_test(test_build_vectors),
		cmocka_unit_test(test_parser_on_vectors),
		cmocka_unit_test(test_typo_vectors_rejected),
		cmocka_unit_test(test_resync_after_garbage),
		cmocka_unit_test(test_false_stx_inside_data),
		cmocka_unit_test(test_truncated_then_good),
		cmocka_unit_test(test_len_out_of_range),
		cmocka_unit_test(test_full_buffer_feed),
		cmocka_unit_test(test_decode_replies),
		cmocka_unit_test(test_b0_errors_and_indices),
		cmocka_unit_test(test_special_values_every_mode),
		cmocka_unit_test(test_b0_to_scan_geometry),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
