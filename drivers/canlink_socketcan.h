/*
 * SocketCAN raw backend of the CAN transport (reference/can.md section 7). The only file
 * of the project that includes <linux/can.h> is its .c file.
 *
 * open("can0") creates a CAN_RAW socket, binds it to the interface, enables the error
 * frames the controller cares about (CAN_ERR_TX_TIMEOUT | CRTL | ACK | BUSOFF | BUSERROR
 * | RESTARTED, as CANopenLinux does) and SO_RXQ_OVFL (kernel drop counter). Filters can be
 * set before traffic with canlink_socketcan_set_filters(). Error frames are delivered by
 * recv() with err set and update the bus state (bus-off, passive, warning, restarted).
 *
 * On a kernel without CAN, socket(PF_CAN) fails with EAFNOSUPPORT (errno 97) and open()
 * returns NBV_EUNSUP with the message "socketcan: socket(PF_CAN): Address family not
 * supported by protocol (EAFNOSUPPORT: this kernel has no CAN support; use slcan or
 * candump)"; a missing interface gives NBV_ENOENT naming ENODEV.
 */
#ifndef NBV_CANLINK_SOCKETCAN_H
#define NBV_CANLINK_SOCKETCAN_H

#include <stdbool.h>
#include <stdint.h>

#include "drivers/canlink.h"

#define CANLINK_SOCKETCAN_MAX_FILTERS 16u

/* An acceptance filter: a frame passes if (frame id & mask) == (id & mask). */
struct canlink_socketcan_filter {
	uint32_t id;   /* identifier bits */
	uint32_t mask; /* identifier bits that must match */
	bool ext;      /* match 29-bit frames (false: 11-bit only) */
};

struct canlink_socketcan {
	int fd;
	char ifname[16];
	struct canlink_status st;
	uint32_t kernel_drops; /* last SO_RXQ_OVFL value */
	char err[200];
};

extern const struct canlink_ops canlink_socketcan_ops;

/* Prepare an unopened context. */
void canlink_socketcan_init(struct canlink_socketcan *s);
struct canlink canlink_socketcan_link(struct canlink_socketcan *s);
/*
 * Use an already open descriptor that carries struct can_frame records (16 bytes each):
 * a CAN_RAW socket set up elsewhere, or, in tests, one end of an AF_UNIX SOCK_SEQPACKET
 * pair, so the frame conversion, error frames, bus state and timeouts run without kernel
 * CAN. The descriptor is closed by close(). NBV_OK or NBV_EINVAL.
 */
int canlink_socketcan_attach_fd(struct canlink_socketcan *s, int fd, const char *ifname);
/*
 * Replace the receive filters (n = 0: receive nothing but error frames). NBV_OK, NBV_EINVAL
 * (n too large), NBV_ESTATE (not open), NBV_EIO.
 */
int canlink_socketcan_set_filters(struct canlink_socketcan *s,
				  const struct canlink_socketcan_filter *f, unsigned n);
/*
 * Probe whether interface ifname can be opened: NBV_OK, NBV_EUNSUP (no CAN in the kernel:
 * EAFNOSUPPORT/EPROTONOSUPPORT), NBV_ENOENT (no such interface: ENODEV). why receives the
 * reason (may be NULL). Used by tests to skip on machines without vcan.
 */
int canlink_socketcan_probe(const char *ifname, char *why, size_t why_len);

#endif
