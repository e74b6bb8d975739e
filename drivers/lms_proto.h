/*
 * SICK LMS 2xx telegram codec (reference/lms2xx.md 2-4): frames, the LMS CRC-16, a
 * streaming parser with resynchronisation, and decoders for the replies the driver
 * uses (A0, B0, B1, BA, BB, F4, F7, 90/91/92). Pure byte work: no I/O, no clock (the
 * caller passes the time), no allocation; the emulator in sim/ uses the same code.
 *
 * Frame grammar (both directions; only responses carry STATUS):
 *
 *   frame  = STX ADDR LEN_LO LEN_HI CMD DATA* [STATUS] CRC_LO CRC_HI
 *   STX    = 02
 *   ADDR   = 00 (broadcast) or 01..7F host -> LMS;  80 | address  LMS -> host
 *   LEN    = u16 LE, bytes CMD .. STATUS:  1 + n (request), 1 + n + 1 (response)
 *   CMD    = 00..7F request;  request + 80 response (92 = logical NAK, 90 power-on)
 *   CRC    = lms_crc16(STX .. STATUS), u16 LE
 *
 * Lone bytes between frames: 06 ACK, 15 NAK (the LMS's answer to a request before
 * the reply). Worked examples (from the reference's test-vector table, all in
 * tests/unit/test_lms_proto.c):
 *
 *   02 00 01 00 31 15 12             request 31 (status), CRC 0x1215
 *   02 00 02 00 30 01 31 18          request 30 01 (poll one scan)
 *   02 80 03 00 A0 00 10 16 0A       response A0, data 00, status 10
 *   02 80 02 00 92 10 7F 33          logical NAK (no data)
 *
 * B0 measured values: count word (bits 0-9 count, 11-12 raster, 13 partial, 14-15
 * unit 00 cm / 01 mm), count value words (ascending angle, LMS 0 deg = right), then
 * scan index and telegram index bytes when real-time indices are on (config C bit 1).
 * Value words by measuring mode (config D): distance mask 0x1FFF (modes 00-02, flags
 * in bits 13-15), 0x3FFF (03-04, flags 14-15), 0x7FFF (05-06, flag 15), 16 bits (0F).
 * The codes mask-8 .. mask are special values (no stop signal, dazzle, overflow,
 * signal-to-noise, channel error, value > maximum); they become invalid beams.
 *
 *   02 80 0A 00 B0 03 40 E8 03 D0 07 FF 1F 10 16 B1
 *   = 3 values in mm: 1000, 2000, 0x1FFF (not valid), status 10
 */
#ifndef NBV_LMS_PROTO_H
#define NBV_LMS_PROTO_H

#include <stddef.h>
#include <stdint.h>

#include "core/scan.h"

#define LMS_STX 0x02u
#define LMS_ACK 0x06u
#define LMS_NAK 0x15u

/* LEN is CMD .. STATUS. Largest B0: 1 + 2 + 2 * 401 + 2 (indices) + 1 = 808; the
 * reference's parser bound is 812 (largest standard response). */
#define LMS_LEN_MAX      812u
#define LMS_FRAME_OVH    6u                            /* STX ADDR LEN(2) CRC(2) */
#define LMS_FRAME_MAX    (LMS_LEN_MAX + LMS_FRAME_OVH) /* 818 bytes */
#define LMS_PARSER_BUF   1024u                         /* >= LMS_FRAME_MAX, per reference 2.2 */
#define LMS_INTERBYTE_MS 14u                           /* max silence inside an LMS telegram */
/*
 * The silence after which the host drops a partial telegram. The device keeps its bytes
 * within 14 ms, but a USB-serial adapter delivers them in bursts: FTDI's default latency
 * timer is 16 ms (and sicktoolbox waits 35 ms per byte), so the host must wait longer
 * than one latency period plus scheduling jitter. Configurable: lms_interbyte_ms.
 */
#define LMS_INTERBYTE_HOST_MS 40u
#define LMS_INTERBYTE_MAX_MS  1000u /* upper bound of lms_interbyte_ms */
#define LMS_CONFIG_LEN        34u   /* 74/F4, 77 block, 2006 firmware */
#define LMS_CONFIG_LEN_OLD    32u   /* older firmware/docs */
#define LMS_STATUS_LEN        152u  /* B1 payload (LEN 0x9A) */
#define LMS_TYPE_MAX          40u   /* BA / 90 device string */

/* Request codes (reference 3.1). */
enum lms_cmd {
	LMS_CMD_RESET = 0x10,
	LMS_CMD_MODE = 0x20, /* + mode byte (and arguments) */
	LMS_CMD_SCAN = 0x30, /* + 01: one scan */
	LMS_CMD_STATUS = 0x31,
	LMS_CMD_ERRORS = 0x32,
	LMS_CMD_TYPE = 0x3A,
	LMS_CMD_VARIANT = 0x3B,
	LMS_CMD_PERM_BAUD = 0x66,
	LMS_CMD_CONFIG_READ = 0x74,
	LMS_CMD_CONFIG_WRITE = 0x77,
};

/* Responses that are not request + 80h. */
#define LMS_RSP_POWER_ON 0x90u
#define LMS_RSP_RESET    0x91u
#define LMS_RSP_NAK      0x92u /* logical NAK: request understood but not allowed */

/* Operating modes (20h sub-commands). */
enum lms_mode {
	LMS_MODE_INSTALL = 0x00,
	LMS_MODE_DIAG = 0x10,
	LMS_MODE_STREAM = 0x24,
	LMS_MODE_ON_REQUEST = 0x25,
	LMS_MODE_38400 = 0x40,
	LMS_MODE_19200 = 0x41,
	LMS_MODE_9600 = 0x42,
	LMS_MODE_500000 = 0x48,
};

/* Status byte (reference 2.3). */
#define LMS_STATUS_SEVERITY(s) ((unsigned)(s)&0x07u)
#define LMS_STATUS_IMPLAUSIBLE 0x40u
#define LMS_STATUS_POLLUTION   0x80u
#define LMS_SEVERITY_WARNING   2u
#define LMS_SEVERITY_ERROR     3u

/* LMS CRC-16 (poly 0x8005, init 0, one shift per byte, XOR (prev << 8) | byte). */
uint16_t lms_crc16(const uint8_t *buf, size_t n);

/*
 * Build a frame from addr and payload (CMD .. STATUS, plen >= 1) into out. Returns the
 * frame length (plen + 6), NBV_EINVAL (bad argument, plen > LMS_LEN_MAX) or NBV_EFULL
 * (cap too small; nothing written past cap).
 */
int lms_frame_build(uint8_t *out, size_t cap, uint8_t addr, const uint8_t *payload, size_t plen);

/* A request: addr (0..7F), cmd and n data bytes. Returns as lms_frame_build(). */
int lms_build_request(uint8_t *out, size_t cap, uint8_t addr, uint8_t cmd, const uint8_t *data,
		      size_t n);

/* A response from device address addr: code, n data bytes, status. As above. */
int lms_build_response(uint8_t *out, size_t cap, uint8_t addr, uint8_t code, const uint8_t *data,
		       size_t n, uint8_t status);

/* ---- streaming parser --------------------------------------------------------------- */

/* Which frames the parser accepts. */
enum lms_parse_dir {
	LMS_PARSE_RESPONSES = 0, /* host side: ADDR == 80 | address, CMD >= 80 */
	LMS_PARSE_REQUESTS = 1,  /* device side: ADDR 00 or address, CMD < 80 */
	LMS_PARSE_ANY = 2,       /* capture decoding: both directions, any address */
};

/* One telegram found in the stream; pointers are into the parser (valid until next). */
struct lms_frame {
	uint8_t addr;
	uint8_t cmd;         /* CMD / response code */
	uint16_t len;        /* LEN field */
	const uint8_t *data; /* bytes after CMD, before STATUS (responses) or CRC */
	uint16_t data_len;   /* their count */
	int has_status;      /* response (ADDR bit 7): the byte before the CRC is STATUS */
	uint8_t status;      /* STATUS when has_status */
	uint16_t crc_rx;     /* CRC as received */
	uint16_t crc_calc;   /* CRC computed */
	const uint8_t *raw;  /* whole frame, STX .. CRC_HI */
	uint16_t raw_len;
};

enum lms_event_kind {
	LMS_EV_NONE = 0,    /* need more bytes */
	LMS_EV_FRAME = 1,   /* a frame with a good CRC */
	LMS_EV_ACK = 2,     /* a lone 06 */
	LMS_EV_NAK = 3,     /* a lone 15 */
	LMS_EV_STRAY = 4,   /* one byte that starts no frame (see reason) */
	LMS_EV_BAD_CRC = 5, /* a complete candidate frame failed its CRC; resumed at STX+1 */
};

/* Why a byte was stray. */
enum lms_stray_reason {
	LMS_STRAY_NOISE = 0,   /* not STX, ACK or NAK outside a frame */
	LMS_STRAY_ADDR = 1,    /* STX followed by an address not accepted */
	LMS_STRAY_LEN = 2,     /* STX with LEN out of range */
	LMS_STRAY_CMD = 3,     /* STX with a code of the wrong direction */
	LMS_STRAY_TIMEOUT = 4, /* STX of a partial frame cut by >= 14 ms silence */
};

struct lms_event {
	enum lms_event_kind kind;
	uint8_t byte;                 /* ACK, NAK, STRAY: the byte */
	enum lms_stray_reason reason; /* STRAY */
	uint64_t offset;              /* stream position of the byte / frame start */
	struct lms_frame frame;       /* FRAME, BAD_CRC */
};

struct lms_parser_stats {
	uint32_t frames, acks, naks, stray, crc_errors, len_errors, addr_errors, timeouts;
};

/*
 * Parser state. bytes [head, head + n) of buf are unconsumed; buf[head] is the
 * candidate STX when it is one. Fixed size, caller-placed.
 */
struct lms_parser {
	uint8_t buf[LMS_PARSER_BUF];
	uint16_t head, n;
	uint16_t stale;   /* leading bytes that arrived before a >= 14 ms silence */
	uint16_t pending; /* bytes of the last reported frame, consumed at next call */
	enum lms_parse_dir dir;
	uint8_t address;  /* device address (0 = broadcast) */
	uint16_t len_max; /* LEN bound (<= LMS_LEN_MAX) */
	int have_time;
	uint64_t last_ms; /* time of the last byte fed */
	uint64_t pos;     /* stream offset of buf[head] */
	uint32_t gap_ms;  /* silence that cuts a partial frame (LMS_INTERBYTE_MS at init) */
	struct lms_parser_stats stats;
};

/* Reset p for direction dir and device address (0..7F). */
void lms_parser_init(struct lms_parser *p, enum lms_parse_dir dir, uint8_t address);

/*
 * Set the silence that cuts a partial frame (ms, 1..LMS_INTERBYTE_MAX_MS; other values
 * are clamped). The parser starts at LMS_INTERBYTE_MS, the device's own bound.
 */
void lms_parser_set_gap(struct lms_parser *p, uint32_t gap_ms);

/* Drop all buffered bytes (not the statistics), e.g. after a flush of the port. */
void lms_parser_reset(struct lms_parser *p);

/*
 * Append up to n received bytes, received at now_ms (any monotonic ms clock). If at
 * least the gap (lms_parser_set_gap) passed since the previous byte, a partial frame before them is
 * dropped. Returns the number of bytes taken (less than n when the buffer is full:
 * take events with lms_parser_next() and feed the rest).
 */
size_t lms_parser_feed(struct lms_parser *p, const uint8_t *in, size_t n, uint64_t now_ms);

/* Tell the parser the time when no byte came (read timeout): applies the silence rule. */
void lms_parser_tick(struct lms_parser *p, uint64_t now_ms);

/*
 * Take the next event from the buffered bytes into *ev. Returns ev->kind (LMS_EV_NONE
 * when more bytes are needed). A FRAME's pointers stay valid until the next call.
 */
enum lms_event_kind lms_parser_next(struct lms_parser *p, struct lms_event *ev);

/* ---- reply decoding ----------------------------------------------------------------- */

/* Range mask and special-code block of a measuring mode (config D). */
struct lms_mode_info {
	uint16_t mask; /* distance bits */
	uint8_t shift; /* first flag bit */
	int ranges;    /* 0 for 3F (reflectivity instead of distance) */
	double max_mm; /* largest distance code (mask - 8) in mm units, for r_max */
};

/* Describe mode D. Returns NBV_OK or NBV_EUNSUP (reserved or unknown mode). */
int lms_mode_info(uint8_t meas_mode, struct lms_mode_info *out);

/* One B0 scan decoded (values in the device's unit). */
struct lms_b0 {
	uint16_t count;      /* values */
	uint8_t unit;        /* 0 cm, 1 mm */
	uint8_t partial;     /* interlaced partial scan */
	uint8_t raster;      /* partial: 0 .. 3 = x.00, x.25, x.50, x.75 deg */
	uint8_t has_indices; /* real-time indices present */
	uint8_t scan_index, telegram_index;
	uint8_t meas_mode;              /* the mode used to decode */
	uint16_t raw[SCAN_MAX_BEAMS];   /* value words as sent */
	uint16_t value[SCAN_MAX_BEAMS]; /* distance in units (masked) */
	uint8_t flags[SCAN_MAX_BEAMS];  /* the flag bits of the mode, shifted down */
	uint8_t beam[SCAN_MAX_BEAMS];   /* enum scan_beam_status */
};

/*
 * Decode a B0 payload (data after the B0 code, before STATUS) for measuring mode D.
 * Indices are detected from the length. Returns NBV_OK, NBV_EPROTO (length does not
 * match the count, count > 401, reserved unit) or NBV_EUNSUP (unknown mode).
 */
int lms_b0_decode(const uint8_t *data, size_t n, uint8_t meas_mode, struct lms_b0 *out);

/* enum scan_beam_status of one masked value in mode mask (special codes, else OK). */
uint8_t lms_value_status(uint16_t value, uint16_t mask);

/*
 * Fill a core scan from a decoded B0 for the configured variant (fov 100/180, res
 * 1/0.5/0.25). A full scan must have the variant's beam count; a partial scan fills
 * its raster's beams and marks the others SCAN_BEAM_MISSING. Ranges beyond
 * min(device maximum, r_cap_m) are SCAN_BEAM_OUT_OF_RANGE. Returns NBV_OK, NBV_EINVAL
 * (bad variant) or NBV_EPROTO (count/raster does not fit the variant).
 */
int lms_b0_to_scan(const struct lms_b0 *b, unsigned fov_deg, double res_deg, double r_cap_m,
		   double t_s, struct scan *out);

/* B1 fields the driver uses (reference 3.3, offsets with B1 at 0). */
struct lms_status_info {
	char version[8];    /* firmware version, ASCII */
	uint8_t op_mode;    /* 00 install, 10 diag, 20..2E monitoring, 25 on request */
	uint8_t dev_status; /* != 0: defective */
	uint8_t meas_mode;  /* config D */
	uint16_t angle_deg; /* scan angle */
	uint16_t res_cdeg;  /* resolution, 1/100 deg */
	uint16_t baud_word; /* 8067 9600 ... 8001 500000 */
	unsigned baud;      /* decoded from baud_word, 0 if unknown */
	uint8_t unit;       /* 0 cm, 1 mm */
	uint8_t address;
};

/* Decode a B1 payload (>= 124 bytes used). NBV_OK or NBV_EPROTO (too short). */
int lms_status_decode(const uint8_t *data, size_t n, struct lms_status_info *out);

/* B1 baud word for a rate, and back (0 if unknown). */
uint16_t lms_baud_word(unsigned baud);
unsigned lms_baud_from_word(uint16_t word);

/* 20h sub-command for a rate; NBV_EUNSUP for a rate the LMS does not have. */
int lms_baud_mode(unsigned baud);

/* Printable name of a request or response code (never NULL). */
const char *lms_cmd_name(uint8_t cmd);

/*
 * One-line summary of a frame for logs and the capture decoder: direction, code,
 * length, decoded payload, CRC verdict. B0 values are decoded for meas_mode.
 * Returns the length written (truncated to cap - 1), like snprintf.
 */
int lms_frame_summary(const struct lms_frame *f, uint8_t meas_mode, char *out, size_t cap);

#endif
