/*
 * libFuzzer target for the slcan line decoder: split the input at CR/BEL like the
 * receive path, decode each line; a decoded frame must re-encode and decode to itself.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/slcan.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	const char *s = (const char *)data;
	size_t start = 0;
	for (size_t i = 0; i <= size; i++) {
		char term = i < size ? s[i] : '\r';
		if (i < size && term != '\r' && term != '\a')
			continue;
		size_t n = i - start;
		if (n < SLCAN_MTU) {
			struct canlink_frame f;
			int k = slcan_parse_line(s + start, n, term, &f);
			if (k == SLCAN_LINE_FRAME) {
				if (f.dlc > 8 || f.err)
					abort();
				char buf[SLCAN_MTU];
				int m = slcan_format_frame(&f, buf, sizeof buf);
				if (m <= 0)
					abort();
				struct canlink_frame g;
				if (slcan_parse_line(buf, (size_t)m - 1, '\r', &g) !=
					    SLCAN_LINE_FRAME ||
				    !canlink_frame_equal(&f, &g))
					abort();
			} else if (k == SLCAN_LINE_STATUS && !f.err) {
				abort();
			}
		}
		start = i + 1;
	}
	return 0;
}
