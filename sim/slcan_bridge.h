/*
 * The device side of slcan: a fake Lawicel adapter on a pty master (or any byte stream
 * descriptor) bridged to a CAN transport, so the controller's slcan backend can drive
 * the CiA 402 emulator over a real tty path (`--can slcan:/dev/pts/N`), as a wire-level
 * simulator does. Speaks the subset the controller uses: C, O, L, Sn, V, N, F, Z (replies
 * CR; BEL for unknown commands and frames while closed), t/T/r/R (forwarded, answered
 * "z"/"Z" like an original Lawicel), and writes every frame received from the bus as
 * t/T/r/R lines while the channel is open. Its own bus state changes (an error frame on
 * its endpoint: bus-off, restarted) go to the host as state lines "sb" / "sa"; a frame
 * refused because the bus is off gets "sb" before its BEL.
 */
#ifndef NBV_SLCAN_BRIDGE_H
#define NBV_SLCAN_BRIDGE_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include "drivers/canlink.h"
#include "drivers/slcan.h"

struct slcan_bridge {
	int fd;             /* device side (pty master), non-blocking I/O done here */
	struct canlink bus; /* where frames go and come from */
	bool open;          /* channel opened by "O" */
	bool listen_only;
	int bitrate_code; /* last Sn, -1 if none */
	char line[SLCAN_MTU];
	size_t line_len;
	uint32_t frames_to_bus, frames_to_host, errors;
	pthread_t th;
	atomic_bool run;
	bool th_started;
};

/* Prepare a bridge on fd and bus. NBV_OK or NBV_EINVAL. */
int slcan_bridge_init(struct slcan_bridge *b, int fd, struct canlink bus);
/*
 * Handle what is waiting: host bytes (commands, frames) and bus frames (up to a bound
 * each call). Returns NBV_OK, or NBV_ECLOSED when the host side hung up.
 */
int slcan_bridge_poll(struct slcan_bridge *b, uint32_t timeout_ms);
/* A thread calling slcan_bridge_poll(1 ms) until stopped. NBV_OK or NBV_EIO. */
int slcan_bridge_start(struct slcan_bridge *b);
void slcan_bridge_stop(struct slcan_bridge *b);

#endif
