/*
 * can-utils text formats (reference/can.md section 5): the frame string of cansend and
 * candump (parse_canframe / snprintf_canframe in can-utils lib.c) and the candump log
 * line read by canplayer; a CAN transport that replays a log and a writer that records
 * one.
 *
 * Frame string grammar (can-utils @ 95aae6b):
 *   <id>#{data}            classic data frame; <id> is 3 hex digits (SFF) or 8 (EFF)
 *   <id>#R{len}{_dlc}      remote frame, optional length digit 0-8, raw DLC 9-F if 8
 *   <id>#{8 bytes}_{dlc}   classic frame with raw DLC 9-F
 *   <id>##<flags>{data}    CAN FD, one hex flags nibble (BRS 1, ESI 2, FDF 4)
 *   data = hex byte pairs, one optional '.' before any byte
 * 8 id digits get CAN_EFF_FLAG unless CAN_ERR_FLAG (0x20000000) is among them.
 *
 * Two modes:
 *   CANDUMP_COMPAT  accepts exactly what can-utils accepts (canplayer-compatible):
 *     "123#R9" -> RTR len 0 (digit ignored), "123#R8x" -> len 8, "123#112233445566778899"
 *     -> 8 bytes (extra ignored), "123#1122334455667788_7" -> len8_dlc 0, "fff#00" ->
 *     id 0xFFF (no range check), "40000123#" -> RTR from the id digits, "20000040#R" ->
 *     error and RTR, "123##0112233" -> FD flags 0x04 len 3, "123##0"+9 bytes -> len 9,
 *     "123#11." -> len 1.
 *   CANDUMP_STRICT  reports as NBV_EPARSE everything the compat mode forgives: trailing
 *     text, SFF ids above 0x7FF, flag bits in the 8 id digits other than the error flag,
 *     an error frame with RTR, an invalid RTR length digit or raw DLC, more than 8 (64)
 *     bytes, a dangling '.', FD flag bit 0x08, FD lengths that are not valid FD lengths.
 * Both modes reject: fewer than 4 characters, '#' not at position 3, 5 or 8, non-hex
 * digits, odd nibbles, "..", spaces and newlines inside the frame, "123##R".
 * CAN XL ("#" at position 5) is recognised and reported as NBV_EUNSUP.
 *
 * Log line grammar: "(<sec>.<frac>) <ifname> <frame>[ <dir>]", frac exactly 6 (us) or 9
 * (ns) digits, ifname 1-15 characters possibly preceded by spaces (candump aligns names
 * right), dir 'R' or 'T' (candump -x). Lines not starting with '(' are ignored (comments,
 * candump's "DROPCOUNT" lines). Compat mode mirrors canplayer's sscanf("(%llu.%llu) %21s
 * %6299s"): no space is needed after ')', anything after the frame is ignored, a trailing
 * CR is harmless. Strict mode wants at least one space between fields and nothing after
 * the optional direction but a CR. Deviation from sscanf kept in both modes: the digits of
 * seconds and fraction must be plain digits (sscanf would take a sign or spaces).
 */
#ifndef NBV_CANDUMP_H
#define NBV_CANDUMP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "drivers/canlink.h"

#define CANDUMP_EFF_FLAG    0x80000000u /* SocketCAN CAN_EFF_FLAG */
#define CANDUMP_RTR_FLAG    0x40000000u /* SocketCAN CAN_RTR_FLAG */
#define CANDUMP_ERR_FLAG    0x20000000u /* SocketCAN CAN_ERR_FLAG (lib.h says 0x2000000: typo) */
#define CANDUMP_FD_MAX_DLEN 64u
#define CANDUMP_FD_BRS      0x01u
#define CANDUMP_FD_ESI      0x02u
#define CANDUMP_FD_FDF      0x04u
#define CANDUMP_IFNAMSIZ    16u /* Linux IFNAMSIZ: names up to 15 characters */
/* Longest log line read: "(" + 20 digits + "." + 9 + ") " + 15 + " " + an FD frame of
 * 8 + 2 + 1 + 128 hex + 64 dots + " T" is 253; 512 leaves room for CRLF and alignment. */
#define CANDUMP_LINE_MAX 512u
/* Longest frame string written: FD, 8 + "##" + 1 + 128 hex + NUL = 140. */
#define CANDUMP_FRAME_STR_MAX 144u

enum candump_mode {
	CANDUMP_COMPAT = 0, /* what can-utils / canplayer accept */
	CANDUMP_STRICT = 1, /* malformed or ambiguous input is an error */
};

/* A frame as can-utils sees it (classic or FD), with SocketCAN flag bits in can_id. */
struct candump_frame {
	uint32_t can_id;  /* identifier | CANDUMP_EFF/RTR/ERR_FLAG */
	uint8_t len;      /* payload length (RTR: requested length) */
	uint8_t len8_dlc; /* raw DLC 9..15 of a classic 8-byte frame, else 0 */
	bool fd;          /* CAN FD frame ("##") */
	uint8_t fd_flags; /* FD flags (FDF always set for FD, as can-utils does) */
	uint8_t data[CANDUMP_FD_MAX_DLEN];
};

/* One parsed log line. */
struct candump_line {
	uint64_t sec;        /* timestamp, whole seconds */
	uint32_t frac;       /* fraction in units of 10^-frac_digits s */
	uint8_t frac_digits; /* 6 or 9 */
	double t_s;          /* sec + frac as seconds (double: us resolution to ~2^33 s) */
	char ifname[CANDUMP_IFNAMSIZ];
	struct candump_frame frame;
	char dir; /* 'R', 'T' or 0 if absent */
};

/*
 * Parse the frame string s[0..n) (not necessarily NUL-terminated; a NUL ends it).
 * NBV_OK, NBV_EPARSE (malformed for this mode), NBV_EUNSUP (CAN XL), NBV_EINVAL (NULL).
 * *out is zeroed first.
 */
int candump_parse_frame(const char *s, size_t n, enum candump_mode mode, struct candump_frame *out);
/*
 * Format f like snprintf_canframe(sep = 0): uppercase hex, SFF id masked to 0x7FF, EFF
 * to 0x1FFFFFFF, error frames as 8 digits of id & 0x3FFFFFFF. Returns the length written
 * (excluding NUL) or NBV_EFULL if buf is too small (CANDUMP_FRAME_STR_MAX always fits).
 */
int candump_format_frame(char *buf, size_t size, const struct candump_frame *f);

/*
 * Parse one log line (a trailing "\n" or "\r\n" is allowed). Returns 1 for a frame line,
 * 0 for a line that canplayer ignores (not starting with '('), NBV_EPARSE for a
 * malformed line, NBV_EUNSUP for a CAN XL frame, NBV_EINVAL for NULL arguments.
 */
int candump_parse_line(const char *s, size_t n, enum candump_mode mode, struct candump_line *out);
/*
 * Format one log line "(%010llu.%06u) ifname frame\n" (or 9 digits if frac_digits is 9,
 * " R"/" T" before the newline if dir is set). Returns the length or NBV_EFULL/EINVAL.
 */
int candump_format_line(char *buf, size_t size, const struct candump_line *l);

/* Conversions between the can-utils view and the transport's classic frame. */
/* NBV_OK, or NBV_EUNSUP for an FD frame or a classic frame that is not representable. */
int candump_to_canlink(const struct candump_frame *in, struct canlink_frame *out);
void candump_from_canlink(const struct canlink_frame *in, struct candump_frame *out);

/*
 * The log replay transport. recv() returns the next classic frame of the log as fast as
 * asked (no pacing); its time is the log's. FD frames are skipped and counted in
 * rx_dropped; lines canplayer ignores are ignored. A malformed line ends the replay with
 * NBV_EPARSE (canplayer exits there too), naming the line number in last_error(). At
 * the end of the file recv() returns NBV_ECLOSED. send() accepts and discards frames
 * (counted in tx_frames): the controller talks to a recording.
 */
struct candump_reader {
	FILE *fp;
	enum candump_mode mode;
	bool own_fp;
	uint32_t line_no;
	double t0_s;      /* log time of the first frame */
	double last_ts_s; /* log time of the last frame read */
	double clock_s;   /* replay clock: log time since the first frame, monotonic */
	bool have_t;
	char only_if[CANDUMP_IFNAMSIZ]; /* replay only this interface ("" = all) */
	struct candump_line line;       /* the last frame line read */
	struct canlink_status st;
	char err[160];
};

extern const struct canlink_ops candump_reader_ops;
/* Bind a reader to an open stream (not closed by close()). NBV_OK or NBV_EINVAL. */
int candump_reader_init_fp(struct candump_reader *r, FILE *fp, enum candump_mode mode);
/* Open a reader on a file. NBV_OK, NBV_ENOENT, NBV_EIO. */
int candump_reader_open(struct candump_reader *r, const char *path, enum candump_mode mode);
struct canlink candump_reader_link(struct candump_reader *r);
/*
 * Replay only the frames logged on interface ifname (candump -l any records several;
 * NULL or "" = all). Frames of other interfaces are skipped and counted in rx_dropped.
 * NBV_OK or NBV_EINVAL (name too long).
 */
int candump_reader_only_iface(struct candump_reader *r, const char *ifname);
/*
 * The replay clock: seconds of log time since the log's first frame (0 before it), made
 * monotonic (a backward jump adds nothing, as canplayer re-syncs). A driver clock.
 */
double candump_reader_clock(void *reader);

/*
 * The log writer (candump -l format, 6-digit fraction). The writer does not own a clock:
 * the caller passes the time of each frame.
 */
struct candump_writer {
	FILE *fp;
	bool own_fp;
	char ifname[CANDUMP_IFNAMSIZ];
	uint32_t lines;
	int last_errno;
};
/* NBV_OK, NBV_EIO (errno kept), NBV_EINVAL (ifname empty or too long). */
int candump_writer_open(struct candump_writer *w, const char *path, const char *ifname);
int candump_writer_init_fp(struct candump_writer *w, FILE *fp, const char *ifname);
/* Append one frame at time t_s (>= 0). NBV_OK, NBV_EIO, NBV_EINVAL. */
int candump_writer_write(struct candump_writer *w, double t_s, const struct canlink_frame *f,
			 char dir);
/* Flush and close (if owned). NBV_OK or NBV_EIO. */
int candump_writer_close(struct candump_writer *w);

/*
 * A recording tee: a transport that forwards to an inner one and writes every frame sent
 * (dir 'T') and received (dir 'R') to a writer, with times from clock(clock_user). The
 * recorded log replays with candump:FILE (the reader ignores the direction).
 */
struct candump_tee {
	struct canlink inner;
	struct candump_writer *w;
	double (*clock)(void *user);
	void *clock_user;
	int write_err; /* first writer error, reported by status as tx_errors */
};
extern const struct canlink_ops candump_tee_ops;
struct canlink candump_tee_link(struct candump_tee *t, struct canlink inner,
				struct candump_writer *w, double (*clock)(void *user),
				void *clock_user);

#endif
