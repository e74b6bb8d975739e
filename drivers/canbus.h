/*
 * An in-process CAN bus for tests and simulation (the model is lely-core's user-space
 * virtual CAN channel, reference/can.md 8.2): several endpoints, each a struct canlink,
 * with fixed-size receive queues. A frame sent on one endpoint is queued at every other
 * open endpoint (CAN is a broadcast medium; a sender does not hear itself unless
 * loopback is set, as SocketCAN's default CAN_RAW_RECV_OWN_MSGS = 0).
 *
 * Time: when a receive finds its queue empty it calls the bus's idle hook, which lets a
 * single-threaded test step the other side (the drive emulator) on virtual time and
 * returns how many virtual milliseconds passed; the receive times out once the hook has
 * advanced timeout_ms or reports that nothing can happen (returns 0). Without a hook the
 * bus is thread-safe: a receive waits on a condition variable in real time while another
 * thread sends. The hook is never re-entered (a receive issued from inside the hook only
 * looks at its queue).
 *
 * Receive stamps: with a clock set (canbus_set_clock), every frame carries its send time
 * (= its arrival: delivery is immediate) in t_s, as SocketCAN's SO_TIMESTAMP would.
 *
 * Faults: an endpoint can be put bus-off (its sends fail with NBV_ESTATE, it receives a
 * bus-off error frame), can lose the next N frames it sends (the sender sees success),
 * and overflowing a receiver's queue is reported to the sender as NBV_EFULL and counted
 * in that receiver's rx_dropped; the receiver also gets an RX-overflow error frame.
 */
#ifndef NBV_CANBUS_H
#define NBV_CANBUS_H

#include <pthread.h>
#include <stdbool.h>
#include <stdint.h>

#include "drivers/canlink.h"

/* Controller, two drives, a recorder, a tap and spares. */
#define CANBUS_MAX_ENDPOINTS 8u
/* One 50 Hz cycle of a 2-drive base is ~12 frames (SYNC, 2 RPDO, 4 TPDO, heartbeats,
 * one SDO pair); 256 holds 20 cycles for a receiver that lags behind. */
#define CANBUS_QUEUE_LEN 256u

struct canbus;

struct canbus_endpoint {
	struct canbus *bus;
	unsigned index;
	bool open;
	bool loopback;      /* also receive own frames */
	bool busoff;        /* injected bus-off: sends fail */
	uint32_t drop_tx;   /* lose this many of the next frames sent (fault injection) */
	bool overflow_note; /* queue an RX-overflow error frame when room is back */
	struct canlink_frame q[CANBUS_QUEUE_LEN];
	unsigned head, count;
	struct canlink_status st;
	int wake[2]; /* optional pipe: readable while frames wait (canbus_wake_fd), else -1 */
	char err[96];
};

struct canbus {
	struct canbus_endpoint ep[CANBUS_MAX_ENDPOINTS];
	unsigned n_ep;
	/* Idle hook: advance the world by at most max_ms; return ms advanced (0 = stuck). */
	uint32_t (*idle)(void *user, uint32_t max_ms);
	void *idle_user;
	bool in_idle;
	/* Optional tap: sees every frame put on the bus (tracing, recording). */
	void (*tap)(void *user, unsigned from_ep, const struct canlink_frame *f);
	void *tap_user;
	/* Optional clock: stamps every frame sent with its arrival time (canlink_frame.t_s). */
	double (*clock)(void *user);
	void *clock_user;
	pthread_mutex_t mu;
	pthread_cond_t cv;
};

extern const struct canlink_ops canbus_ops;

/* Initialise an empty bus. NBV_OK or NBV_EIO (pthread failure). */
int canbus_init(struct canbus *b);
void canbus_destroy(struct canbus *b);
/* Attach a new endpoint and fill *out. Endpoint index (>= 0) or NBV_EFULL. */
int canbus_attach(struct canbus *b, struct canlink *out);
void canbus_set_idle(struct canbus *b, uint32_t (*idle)(void *user, uint32_t max_ms), void *user);
void canbus_set_tap(struct canbus *b,
		    void (*tap)(void *user, unsigned from_ep, const struct canlink_frame *f),
		    void *user);
/* Stamp the frames sent from now on with clock(user) (NULL: no stamps, t_s = 0). The
 * clock is called with the bus lock held; it must not use the bus. */
void canbus_set_clock(struct canbus *b, double (*clock)(void *user), void *user);
/*
 * A file descriptor that is readable while frames wait at the endpoint of link l, for a
 * thread that also waits on other fds (poll). Created on the first call (a pipe, closed
 * by canbus_destroy). The fd or NBV_EINVAL (not a bus link), NBV_EIO (pipe failed).
 */
int canbus_wake_fd(const struct canlink *l);
/* Fault injection. NBV_OK or NBV_EINVAL (bad endpoint). */
int canbus_set_busoff(struct canbus *b, unsigned ep, bool busoff);
int canbus_drop_tx(struct canbus *b, unsigned ep, uint32_t n_frames);
/* Frames waiting at endpoint ep (for tests). */
unsigned canbus_pending(struct canbus *b, unsigned ep);

#endif
