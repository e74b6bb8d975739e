/*
 * The CAN transport interface (SPEC 3, STYLE.md): a table of operations plus a context,
 * so that all CANopen logic sits above it and never sees the operating system. Backends:
 * SocketCAN raw (drivers/canlink_socketcan.h), slcan over a byte link (drivers/slcan.h),
 * candump log replay and recording (drivers/candump.h) and an in-process bus for tests
 * (drivers/canbus.h). Only drivers/canlink_socketcan.c includes <linux/can.h>; this
 * header has its own frame type so that the rest of the project builds without it.
 *
 * Frames are classic CAN (0..8 bytes). CAN FD and CAN XL frames found in a recorded log
 * are skipped and counted by the log backend (the drives speak classic CAN).
 *
 * Error frames: a backend that learns about bus errors (SocketCAN error frames, an slcan
 * adapter's status, an injected fault on the in-process bus) delivers them as frames with
 * err set and the SocketCAN error class in id (CANLINK_ERR_*), data as <linux/can/error.h>
 * documents, and updates the bus state that status() reports.
 */
#ifndef NBV_CANLINK_H
#define NBV_CANLINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define CANLINK_SFF_MASK 0x7FFu      /* 11-bit identifier */
#define CANLINK_EFF_MASK 0x1FFFFFFFu /* 29-bit identifier */
#define CANLINK_MAX_DLEN 8u          /* classic CAN payload */

/* Error classes (the values of <linux/can/error.h>, so that logs read the same). */
#define CANLINK_ERR_TX_TIMEOUT 0x001u
#define CANLINK_ERR_LOSTARB    0x002u
#define CANLINK_ERR_CRTL       0x004u /* data[1]: CANLINK_ERR_CRTL_* */
#define CANLINK_ERR_PROT       0x008u
#define CANLINK_ERR_TRX        0x010u
#define CANLINK_ERR_ACK        0x020u
#define CANLINK_ERR_BUSOFF     0x040u
#define CANLINK_ERR_BUSERROR   0x080u
#define CANLINK_ERR_RESTARTED  0x100u
#define CANLINK_ERR_CNT        0x200u /* data[6] TX, data[7] RX error counter */

#define CANLINK_ERR_CRTL_RX_OVERFLOW 0x01u
#define CANLINK_ERR_CRTL_TX_OVERFLOW 0x02u
#define CANLINK_ERR_CRTL_RX_WARNING  0x04u
#define CANLINK_ERR_CRTL_TX_WARNING  0x08u
#define CANLINK_ERR_CRTL_RX_PASSIVE  0x10u
#define CANLINK_ERR_CRTL_TX_PASSIVE  0x20u
#define CANLINK_ERR_CRTL_ACTIVE      0x40u

/* One classic CAN frame, independent of any OS header. */
struct canlink_frame {
	uint32_t id; /* 11-bit (ext false) or 29-bit (ext true) id; error class if err */
	bool ext;    /* 29-bit identifier */
	bool rtr;    /* remote transmission request (no data, dlc = requested length) */
	bool err;    /* error frame (never sent; delivered by receive) */
	uint8_t dlc; /* payload length 0..8 */
	uint8_t data[CANLINK_MAX_DLEN];
	/*
	 * Receive time, set by receive when the backend knows when the frame arrived (the
	 * kernel's SO_TIMESTAMP on SocketCAN, converted to CLOCK_MONOTONIC seconds; the send
	 * time on the clock of an in-process bus that has one); 0 = unknown (the caller's
	 * read time is the best it has). Ignored by send and by canlink_frame_equal.
	 */
	double t_s;
};

enum canlink_state {
	CANLINK_STATE_UNKNOWN = 0, /* backend cannot tell (log replay, some adapters) */
	CANLINK_STATE_ACTIVE,      /* error active: normal operation */
	CANLINK_STATE_WARNING,     /* an error counter passed 96 */
	CANLINK_STATE_PASSIVE,     /* an error counter passed 127 */
	CANLINK_STATE_BUSOFF,      /* the controller stopped transmitting */
	CANLINK_STATE_CLOSED,      /* link closed or end of a replayed log */
};

/* Counters and state of a link, for status displays and tests. */
struct canlink_status {
	enum canlink_state state;
	uint32_t rx_frames;  /* frames delivered by receive (error frames included) */
	uint32_t tx_frames;  /* frames accepted by send */
	uint32_t err_frames; /* error frames seen */
	uint32_t rx_dropped; /* frames lost: queue overflow, kernel drop count, skipped */
	uint32_t tx_errors;  /* sends that failed */
	int last_errno;      /* errno of the last OS failure, 0 if none */
};

/*
 * The operations. open() takes the backend-specific part of a transport spec (after the
 * "name:" prefix, see canlink_open_spec); the contexts are the backends' own structs.
 */
struct canlink_ops {
	const char *name; /* "socketcan", "slcan", "candump", "bus", ... */
	/* Open the transport. NBV_OK or a negative error (last_error() says why). */
	int (*open)(void *ctx, const char *arg);
	/*
	 * Queue one frame for transmission. NBV_OK, NBV_EINVAL (dlc > 8, err set, id out of
	 * range), NBV_ETIMEDOUT (TX queue stayed full), NBV_EFULL (a receiver queue of the
	 * in-process bus overflowed; other receivers got it), NBV_EIO, NBV_ESTATE (bus off).
	 */
	int (*send)(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms);
	/*
	 * Wait up to timeout_ms for one frame. NBV_OK, NBV_ETIMEDOUT, NBV_ECLOSED (end of a
	 * log, adapter gone), NBV_EIO or NBV_EPROTO (undecodable input).
	 */
	int (*recv)(void *ctx, struct canlink_frame *f, uint32_t timeout_ms);
	/* Fill *out. NBV_OK. */
	int (*status)(void *ctx, struct canlink_status *out);
	/* Close the transport (idempotent). NBV_OK or NBV_EIO. */
	int (*close)(void *ctx);
	/* Text of the last error with its detail (never NULL). */
	const char *(*last_error)(void *ctx);
};

struct canlink {
	const struct canlink_ops *ops;
	void *ctx;
	bool owned; /* ctx was allocated by canlink_open_spec and is freed by canlink_free */
};

/* Wrappers; NBV_EINVAL for a NULL link or missing operation. */
int canlink_send(const struct canlink *l, const struct canlink_frame *f, uint32_t timeout_ms);
int canlink_recv(const struct canlink *l, struct canlink_frame *f, uint32_t timeout_ms);
int canlink_status(const struct canlink *l, struct canlink_status *out);
int canlink_close(const struct canlink *l);
const char *canlink_last_error(const struct canlink *l);

/*
 * Open a transport from a spec string (the --can option):
 *   socketcan:IFACE            SocketCAN raw socket on IFACE (can0, vcan0)
 *   slcan:DEVICE[@BITRATE]     Lawicel adapter on a serial device, default 500000 bit/s
 *   candump:FILE               replay a candump log (canplayer-compatible parsing)
 *   candump-strict:FILE        replay a candump log, any malformed line is an error
 * The context is allocated here (start-up only) and freed by canlink_free(). NBV_OK,
 * NBV_EINVAL (unknown scheme, empty argument), or the backend's open() error; err_text
 * (may be NULL) receives the reason.
 */
int canlink_open_spec(struct canlink *out, const char *spec, char *err_text, size_t err_len);
/* Close and release a link opened by canlink_open_spec (safe on a zeroed struct). */
void canlink_free(struct canlink *l);

/* Helpers for frames. */
/* A data frame with id (11-bit if id <= 0x7FF and !ext) and len bytes of data. */
struct canlink_frame canlink_frame_make(uint32_t id, const uint8_t *data, uint8_t len);
/* true if both frames are equal in every meaningful field (data beyond dlc ignored). */
bool canlink_frame_equal(const struct canlink_frame *a, const struct canlink_frame *b);
/* NBV_OK if the frame can be sent (dlc <= 8, id in range, not an error frame). */
int canlink_frame_check(const struct canlink_frame *f);
/* Short name of a bus state ("active", "bus-off", ...). */
const char *canlink_state_name(enum canlink_state s);

#endif
