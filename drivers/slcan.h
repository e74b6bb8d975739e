/*
 * slcan (Lawicel ASCII) CAN transport over a byte link (reference/can.md section 6),
 * spoken from user space: needs no kernel CAN, works with CANable/USBtin-class adapters
 * on a serial device and with a fake adapter on a pty in tests.
 *
 * Frames (every message ends with CR 0x0D):
 *   tIIILDD..      standard data      e.g. "t1232AABB"  = 0x123, 2 bytes AA BB
 *   TIIIIIIIILDD.. extended data      e.g. "T1234567810A" = 0x12345678, 1 byte 0A
 *   rIIIL          standard remote    e.g. "r1230"
 *   RIIIIIIIIL     extended remote
 * L is a digit 0-8; RTR frames carry no data. With Z1 the adapter appends a 4-hex-digit
 * millisecond timestamp (0000-EA5F) before the CR: accepted and ignored. Longest line:
 * SLCAN_MTU ("T1111222281122334455667788EA5F\r" + 1).
 * Commands: "C" close, "Sn" bitrate (S0 10k, S1 20k, S2 50k, S3 100k, S4 125k, S5 250k,
 * S6 500k, S7 800k (750k on CANable: both rates map to S7), S8 1M; 83300 -> S9 as
 * python-can), "O" open, "L" listen-only open, "F" status flags.
 * Replies: CR = OK, BEL 0x07 = error. Original Lawicel devices answer t/r with "z\r" and
 * T/R with "Z\r"; CANable answers everything with a bare CR or BEL, some firmware sends
 * nothing: all are accepted. Replies and received frames interleave on the line, so
 * replies are consumed by the receive path; a BEL after a send makes the next send
 * return NBV_EPROTO (the adapter refused a frame: TX buffer full or channel closed).
 * Status lines "Fxx" (bit 2 error warning, 5 error passive, 7 bus error) and newer-kernel
 * style state lines "sX..." (X = a/w/p/b) and error lines "e..." become error frames and
 * update the bus state. Anything else is counted in rx_dropped and skipped. Frames that
 * arrive while open() waits for a command's reply are discarded (the channel is not open
 * to the caller yet).
 */
#ifndef NBV_SLCAN_H
#define NBV_SLCAN_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "drivers/canlink.h"
#include "drivers/serlink.h"

/* sizeof("T1111222281122334455667788EA5F\r") + 1, as the kernel and can-utils. */
#define SLCAN_MTU             33u
#define SLCAN_DEFAULT_BITRATE 500000u
/* Bytes taken from the link per read: ~10 frames. */
#define SLCAN_RXBUF 256u
/* Serial line rate for the adapter: USB CDC adapters ignore it; UART ones need it. */
#define SLCAN_DEFAULT_BAUD 115200u
/* How long open() waits for each command's reply (CANable-style firmware may not send). */
#define SLCAN_CMD_TIMEOUT_MS 1000u

/* What one received line is. */
enum slcan_line {
	SLCAN_LINE_FRAME = 1,  /* a CAN frame (t/T/r/R) */
	SLCAN_LINE_ACK = 2,    /* CR alone, "z" or "Z": OK */
	SLCAN_LINE_NACK = 3,   /* BEL: error */
	SLCAN_LINE_STATUS = 4, /* F/s/e: *out is an error frame */
	SLCAN_LINE_OTHER = 5,  /* version, serial number, ... (ignored) */
};

/*
 * Decode one line s[0..n) without its terminator (term is the terminator seen: '\r' or
 * '\a'). Returns an enum slcan_line (> 0) or NBV_EPARSE. *out is set for FRAME/STATUS.
 */
int slcan_parse_line(const char *s, size_t n, char term, struct canlink_frame *out);
/* Encode f as "t..\r" etc. Returns the length or NBV_EINVAL (err/dlc/id) / NBV_EFULL. */
int slcan_format_frame(const struct canlink_frame *f, char *buf, size_t size);
/* The S command digit for a bitrate, or -1 if there is none. */
int slcan_bitrate_code(unsigned bitrate);

struct slcan {
	struct serlink link;      /* the byte link in use */
	struct serlink_port port; /* used when opened by path (slcan:DEV) */
	bool own_port;
	bool is_open; /* the CAN channel is open ("O" sent) */
	bool listen_only;
	unsigned bitrate;
	char line[SLCAN_MTU]; /* partial line being received */
	size_t line_len;
	bool line_overflow;         /* discarding an overlong line */
	uint8_t rxbuf[SLCAN_RXBUF]; /* bytes read but not yet assembled */
	size_t rx_off, rx_len;
	bool nack_pending; /* a BEL arrived since the last send */
	uint32_t acks;     /* replies received (CR, z, Z) */
	uint32_t nacks;    /* BEL received */
	uint32_t sends;
	enum canlink_state state;
	struct canlink_status st;
	char err[SERLINK_NOTE_LEN + 160];
};

extern const struct canlink_ops slcan_ops;

/* Prepare an unopened context. */
void slcan_init(struct slcan *s);
/*
 * Open over an existing byte link (not closed by close()): "C", "Sn", "O" (or "L"), each
 * waiting up to SLCAN_CMD_TIMEOUT_MS for CR (BEL = refused -> NBV_EPROTO, silence is
 * tolerated). NBV_OK, NBV_EINVAL (no S code for bitrate), NBV_EPROTO, NBV_EIO.
 */
int slcan_open_link(struct slcan *s, struct serlink link, unsigned bitrate, bool listen_only);
/* The transport bound to s. */
struct canlink slcan_link(struct slcan *s);

#endif
