/*
 * libFuzzer target for the hex-dump reader and the capture decoder behind
 * `nbvmap lms decode`. The input is cut into lines; each line is parsed, and what parses
 * is re-printed as hex and must parse back to the same bytes; the bytes go through the
 * capture decoder, whose output lines must be bounded strings.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/lms_capture.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static struct lms_capture cap;

static void emit(void *ctx, const char *line)
{
	(void)ctx;
	if (strlen(line) >= LMS_CAPTURE_LINE)
		abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	static char line[1024], again[3 * 512 + 1];
	static uint8_t b[512], b2[512];
	lms_capture_init(&cap, 0, emit, NULL);
	size_t i = 0;
	while (i < size) {
		size_t n = 0;
		while (i < size && data[i] != '\n' && n < sizeof(line) - 1)
			line[n++] = (char)data[i++];
		i++;
		line[n] = 0;
		size_t col = 0;
		int k = lms_hex_parse_line(line, b, sizeof(b), &col);
		if (k == NBV_EPARSE && (col == 0 || col > n + 1))
			abort();
		if (k < 0)
			continue;
		size_t m = 0;
		again[0] = 0;
		for (int j = 0; j < k; j++)
			m += (size_t)snprintf(again + m, sizeof(again) - m, "%02x ", b[j]);
		if (lms_hex_parse_line(again, b2, sizeof(b2), &col) != k ||
		    memcmp(b, b2, (size_t)k))
			abort();
		lms_capture_bytes(&cap, b, (size_t)k);
	}
	lms_capture_finish(&cap);
	if (cap.stats.stray + cap.stats.acks + cap.stats.naks > cap.stats.bytes)
		abort();
	return 0;
}
