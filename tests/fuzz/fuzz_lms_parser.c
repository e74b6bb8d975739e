/*
 * libFuzzer target for the LMS telegram parser and reply decoders. The input is split
 * at an arbitrary point into chunks fed with arbitrary time gaps, in all three
 * directions. Checks: no crash or overread (ASan); every FRAME has a matching CRC and a
 * length within bounds; byte accounting (every input byte ends up in exactly one
 * event); the B0 / B1 decoders and summaries accept whatever a good frame holds.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/lms_proto.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static struct lms_parser p;
static struct lms_b0 b0;
static struct scan sc;

static void check_frame(const struct lms_frame *f, uint8_t mode)
{
	if (f->crc_rx != f->crc_calc || f->len > LMS_LEN_MAX || f->raw_len != f->len + 6u)
		abort();
	if (lms_crc16(f->raw, (size_t)f->len + 4) != f->crc_rx)
		abort();
	char s[512];
	int n = lms_frame_summary(f, mode, s, sizeof(s));
	if (n < 0 || strlen(s) >= sizeof(s))
		abort();
	if (f->cmd == 0xB0 && lms_b0_decode(f->data, f->data_len, mode, &b0) == NBV_OK) {
		if (b0.count > SCAN_MAX_BEAMS)
			abort();
		static const struct {
			unsigned fov;
			double res;
		} v[] = {{180, 1.0}, {180, 0.5}, {100, 1.0}, {100, 0.5}, {100, 0.25}};
		for (size_t i = 0; i < sizeof(v) / sizeof(v[0]); i++)
			if (lms_b0_to_scan(&b0, v[i].fov, v[i].res, 0.0, 0.0, &sc) == NBV_OK)
				for (unsigned b = 0; b < sc.n_beams; b++)
					if (sc.status[b] == SCAN_BEAM_OK &&
					    !(sc.range_m[b] <= sc.r_max_m))
						abort();
	}
	struct lms_status_info si;
	if (f->cmd == 0xB1)
		(void)lms_status_decode(f->data, f->data_len, &si);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	if (size < 2)
		return 0;
	uint8_t mode = data[0] % 8u; /* modes 00..06 and 07 (unsupported) */
	if (mode == 7)
		mode = 0x0F;
	size_t split = data[1];
	data += 2;
	size -= 2;
	for (int dir = 0; dir < 3; dir++) {
		lms_parser_init(&p, (enum lms_parse_dir)dir, (uint8_t)(split & 1u));
		uint64_t t = 0, consumed = 0;
		size_t off = 0;
		struct lms_event ev;
		for (size_t g = 0; off < size && g < 4 * size + 8; g++) {
			size_t chunk = split ? split : 1;
			if (chunk > size - off)
				chunk = size - off;
			off += lms_parser_feed(&p, data + off, chunk, t);
			t += (data[off - 1] & 0x10u) ? LMS_INTERBYTE_MS : 1u;
			for (;;) {
				enum lms_event_kind k = lms_parser_next(&p, &ev);
				if (k == LMS_EV_NONE)
					break;
				if (ev.offset != consumed)
					abort(); /* events come in stream order, nothing skipped */
				if (k == LMS_EV_FRAME) {
					check_frame(&ev.frame, mode);
					consumed += ev.frame.raw_len;
				} else {
					consumed += 1; /* a bad CRC resumes at STX + 1 */
				}
			}
		}
		lms_parser_tick(&p, t + LMS_INTERBYTE_MS);
		while (lms_parser_next(&p, &ev) != LMS_EV_NONE)
			consumed += ev.kind == LMS_EV_FRAME ? ev.frame.raw_len : 1u;
		if (consumed != size)
			abort();
	}
	return 0;
}
