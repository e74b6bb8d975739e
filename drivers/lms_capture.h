/*
 * Decoding a captured LMS byte stream (SPEC 3.1: "a tool decodes a captured byte
 * stream (hex) into telegrams with their CRC verdicts"). The stream can mix both
 * directions (a tap on the line); the direction of each telegram comes from ADDR
 * bit 7.
 *
 * Hex dump grammar (one line at a time):
 *
 *   line    = { token | comment }
 *   token   = [ "0x" | "0X" ] hexdigit hexdigit { hexdigit hexdigit }   one or more bytes
 *   comment = "#" anything up to the end of the line
 *   tokens are separated by blanks (space, tab, CR) or commas
 *
 *   "02 80 03 00 A0 00 10 16 0A   # A0 OK"   -> 9 bytes
 *   "0x06 028003"                            -> 06 02 80 03
 *   "02 8"                                   -> error at column 4 (odd digit count)
 *
 * Output: one printable line per telegram (offset, direction, code, length, decoded
 * payload, CRC verdict), per lone ACK/NAK, and per run of stray bytes.
 */
#ifndef NBV_LMS_CAPTURE_H
#define NBV_LMS_CAPTURE_H

#include <stddef.h>
#include <stdint.h>

#include "drivers/lms_proto.h"

#define LMS_CAPTURE_STRAY_SHOW 16u  /* stray bytes shown per run (the rest are counted) */
#define LMS_CAPTURE_LINE       640u /* one output line: a frame summary and its offset */

/*
 * Parse one line of hex text into out (at most cap bytes). On success returns the
 * number of bytes; NBV_EPARSE with *err_col (1-based column) set for a bad token;
 * NBV_EFULL if the line holds more than cap bytes.
 */
int lms_hex_parse_line(const char *text, uint8_t *out, size_t cap, size_t *err_col);

struct lms_capture_stats {
	uint32_t frames;  /* good CRC */
	uint32_t bad_crc; /* complete candidates with a bad CRC */
	uint32_t acks, naks;
	uint32_t incomplete; /* frames cut (end of capture) */
	uint64_t stray;      /* bytes in no frame */
	uint64_t bytes;
};

/* Streaming decoder state (caller-placed). */
struct lms_capture {
	struct lms_parser parser;
	uint8_t meas_mode;                         /* for B0 value masks */
	void (*emit)(void *ctx, const char *line); /* receives each output line */
	void *ctx;
	uint8_t stray[LMS_CAPTURE_STRAY_SHOW];
	size_t n_stray;     /* run length */
	uint64_t stray_off; /* offset of the run's first byte */
	struct lms_capture_stats stats;
};

/* Reset c; emit is called for each output line (must not be NULL). */
void lms_capture_init(struct lms_capture *c, uint8_t meas_mode,
		      void (*emit)(void *ctx, const char *line), void *ctx);

/* Decode n more bytes of the capture. Returns NBV_OK (or NBV_EINVAL). */
int lms_capture_bytes(struct lms_capture *c, const uint8_t *b, size_t n);

/* End of capture: report a partial frame and remaining stray bytes. */
void lms_capture_finish(struct lms_capture *c);

#endif
