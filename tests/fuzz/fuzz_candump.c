/*
 * libFuzzer target for the can-utils frame-string and candump log-line parsers, both
 * modes. Checks: no crash or overread (ASan), what parses formats within its bounds, and
 * a strict parse re-printed parses strictly to the same text.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
	const char *s = (const char *)data;
	for (int m = 0; m < 2; m++) {
		enum candump_mode mode = m ? CANDUMP_STRICT : CANDUMP_COMPAT;
		struct candump_frame f;
		if (candump_parse_frame(s, size, mode, &f) == NBV_OK) {
			char buf[CANDUMP_FRAME_STR_MAX];
			int n = candump_format_frame(buf, sizeof buf, &f);
			if (n <= 0 || (size_t)n >= sizeof buf)
				abort();
			if (mode == CANDUMP_STRICT) {
				struct candump_frame g;
				if (candump_parse_frame(buf, (size_t)n, CANDUMP_STRICT, &g) !=
				    NBV_OK)
					abort();
				char buf2[CANDUMP_FRAME_STR_MAX];
				candump_format_frame(buf2, sizeof buf2, &g);
				if (strcmp(buf, buf2) != 0)
					abort();
			}
			struct canlink_frame c;
			(void)candump_to_canlink(&f, &c);
		}
		struct candump_line l;
		int rc = candump_parse_line(s, size, mode, &l);
		if (rc == 1) {
			char buf[CANDUMP_LINE_MAX];
			if (candump_format_line(buf, sizeof buf, &l) <= 0)
				abort();
		}
	}
	return 0;
}
