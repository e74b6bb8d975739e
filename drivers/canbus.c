/* The in-process CAN bus (see drivers/canbus.h). */
#include "drivers/canbus.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "drivers/rt_mutex.h"

int canbus_init(struct canbus *b)
{
	if (!b)
		return NBV_EINVAL;
	memset(b, 0, sizeof *b);
	pthread_condattr_t ca;
	if (pthread_condattr_init(&ca))
		return NBV_EIO;
	/* Timed waits on the monotonic clock: immune to wall-clock steps. */
	pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
	int rc = pthread_cond_init(&b->cv, &ca);
	pthread_condattr_destroy(&ca);
	if (rc)
		return NBV_EIO;
	if (rt_mutex_init(&b->mu)) {
		pthread_cond_destroy(&b->cv);
		return NBV_EIO;
	}
	return NBV_OK;
}

void canbus_destroy(struct canbus *b)
{
	if (!b)
		return;
	for (unsigned i = 0; i < b->n_ep; i++) {
		struct canbus_endpoint *e = &b->ep[i];
		for (int k = 0; k < 2; k++) {
			if (e->wake[k] >= 0)
				close(e->wake[k]);
			e->wake[k] = -1;
		}
	}
	pthread_mutex_destroy(&b->mu);
	pthread_cond_destroy(&b->cv);
}

int canbus_attach(struct canbus *b, struct canlink *out)
{
	if (!b || !out)
		return NBV_EINVAL;
	pthread_mutex_lock(&b->mu);
	if (b->n_ep >= CANBUS_MAX_ENDPOINTS) {
		pthread_mutex_unlock(&b->mu);
		return NBV_EFULL;
	}
	unsigned i = b->n_ep++;
	struct canbus_endpoint *e = &b->ep[i];
	memset(e, 0, sizeof *e);
	e->bus = b;
	e->index = i;
	e->wake[0] = e->wake[1] = -1;
	e->open = true;
	e->st.state = CANLINK_STATE_ACTIVE;
	pthread_mutex_unlock(&b->mu);
	*out = (struct canlink){.ops = &canbus_ops, .ctx = e, .owned = false};
	return (int)i;
}

void canbus_set_idle(struct canbus *b, uint32_t (*idle)(void *user, uint32_t max_ms), void *user)
{
	pthread_mutex_lock(&b->mu);
	b->idle = idle;
	b->idle_user = user;
	pthread_mutex_unlock(&b->mu);
}

void canbus_set_clock(struct canbus *b, double (*clock)(void *user), void *user)
{
	pthread_mutex_lock(&b->mu);
	b->clock = clock;
	b->clock_user = user;
	pthread_mutex_unlock(&b->mu);
}

void canbus_set_tap(struct canbus *b,
		    void (*tap)(void *user, unsigned from_ep, const struct canlink_frame *f),
		    void *user)
{
	pthread_mutex_lock(&b->mu);
	b->tap = tap;
	b->tap_user = user;
	pthread_mutex_unlock(&b->mu);
}

/* Queue f at e; caller holds the lock. false if the queue is full. */
static bool enqueue(struct canbus_endpoint *e, const struct canlink_frame *f)
{
	if (e->count >= CANBUS_QUEUE_LEN)
		return false;
	e->q[(e->head + e->count) % CANBUS_QUEUE_LEN] = *f;
	e->count++;
	if (e->count == 1 && e->wake[1] >= 0) {
		static const char one = 1;
		(void)!write(e->wake[1], &one, 1); /* full pipe: it is readable anyway */
	}
	return true;
}

/* The queue ran empty: the wake fd stops being readable (caller holds the lock). */
static void wake_clear(struct canbus_endpoint *e)
{
	if (e->wake[0] < 0)
		return;
	char buf[64];
	for (int i = 0; i < 16 && read(e->wake[0], buf, sizeof buf) > 0; i++) {
	}
}

int canbus_wake_fd(const struct canlink *l)
{
	if (!l || l->ops != &canbus_ops || !l->ctx)
		return NBV_EINVAL;
	struct canbus_endpoint *e = l->ctx;
	int rc;
	pthread_mutex_lock(&e->bus->mu);
	if (e->wake[0] < 0) {
		int p[2];
		if (pipe(p) != 0) {
			pthread_mutex_unlock(&e->bus->mu);
			return NBV_EIO;
		}
		for (int k = 0; k < 2; k++) {
			int fl = fcntl(p[k], F_GETFL);
			(void)fcntl(p[k], F_SETFL, fl | O_NONBLOCK);
			(void)fcntl(p[k], F_SETFD, FD_CLOEXEC);
		}
		e->wake[0] = p[0];
		e->wake[1] = p[1];
		if (e->count) {
			static const char one = 1;
			(void)!write(e->wake[1], &one, 1);
		}
	}
	rc = e->wake[0];
	pthread_mutex_unlock(&e->bus->mu);
	return rc;
}

static struct canlink_frame err_frame(uint32_t cls, uint8_t crtl)
{
	struct canlink_frame f;
	memset(&f, 0, sizeof f);
	f.err = true;
	f.id = cls;
	f.dlc = 8;
	f.data[1] = crtl;
	return f;
}

int canbus_set_busoff(struct canbus *b, unsigned ep, bool busoff)
{
	if (!b || ep >= b->n_ep)
		return NBV_EINVAL;
	pthread_mutex_lock(&b->mu);
	struct canbus_endpoint *e = &b->ep[ep];
	if (busoff != e->busoff) {
		e->busoff = busoff;
		e->st.state = busoff ? CANLINK_STATE_BUSOFF : CANLINK_STATE_ACTIVE;
		struct canlink_frame f = busoff ? err_frame(CANLINK_ERR_BUSOFF, 0)
						: err_frame(CANLINK_ERR_RESTARTED, 0);
		if (!enqueue(e, &f))
			e->st.rx_dropped++;
	}
	pthread_cond_broadcast(&b->cv);
	pthread_mutex_unlock(&b->mu);
	return NBV_OK;
}

int canbus_drop_tx(struct canbus *b, unsigned ep, uint32_t n_frames)
{
	if (!b || ep >= b->n_ep)
		return NBV_EINVAL;
	pthread_mutex_lock(&b->mu);
	b->ep[ep].drop_tx = n_frames;
	pthread_mutex_unlock(&b->mu);
	return NBV_OK;
}

unsigned canbus_pending(struct canbus *b, unsigned ep)
{
	if (!b || ep >= b->n_ep)
		return 0;
	pthread_mutex_lock(&b->mu);
	unsigned n = b->ep[ep].count;
	pthread_mutex_unlock(&b->mu);
	return n;
}

static int bus_open(void *ctx, const char *arg)
{
	(void)arg;
	struct canbus_endpoint *e = ctx;
	pthread_mutex_lock(&e->bus->mu);
	e->open = true;
	e->st.state = e->busoff ? CANLINK_STATE_BUSOFF : CANLINK_STATE_ACTIVE;
	pthread_mutex_unlock(&e->bus->mu);
	return NBV_OK;
}

static int bus_send(void *ctx, const struct canlink_frame *f, uint32_t timeout_ms)
{
	(void)timeout_ms; /* delivery is immediate */
	struct canbus_endpoint *e = ctx;
	struct canbus *b = e->bus;
	int rc = canlink_frame_check(f);
	pthread_mutex_lock(&b->mu);
	if (rc) {
		e->st.tx_errors++;
		snprintf(e->err, sizeof e->err, "bus: invalid frame");
		goto out;
	}
	if (!e->open) {
		rc = NBV_ECLOSED;
		goto out;
	}
	if (e->busoff) {
		e->st.tx_errors++;
		snprintf(e->err, sizeof e->err, "bus: endpoint %u is bus-off", e->index);
		rc = NBV_ESTATE;
		goto out;
	}
	e->st.tx_frames++;
	if (e->drop_tx) {
		e->drop_tx--; /* lost on the wire: the sender cannot know */
		goto out;
	}
	if (b->tap)
		b->tap(b->tap_user, e->index, f);
	struct canlink_frame g = *f;
	g.t_s = b->clock ? b->clock(b->clock_user) : 0.0;
	for (unsigned i = 0; i < b->n_ep; i++) {
		struct canbus_endpoint *r = &b->ep[i];
		if (!r->open || (r == e && !r->loopback))
			continue;
		if (!enqueue(r, &g)) {
			r->st.rx_dropped++;
			r->overflow_note = true;
			snprintf(e->err, sizeof e->err, "bus: receive queue of endpoint %u full",
				 r->index);
			rc = NBV_EFULL;
		}
	}
	pthread_cond_broadcast(&b->cv);
out:
	pthread_mutex_unlock(&b->mu);
	return rc;
}

static void deadline_after(struct timespec *ts, uint32_t ms)
{
	clock_gettime(CLOCK_MONOTONIC, ts);
	ts->tv_sec += (time_t)(ms / 1000u);
	ts->tv_nsec += (long)(ms % 1000u) * 1000000L;
	if (ts->tv_nsec >= 1000000000L) {
		ts->tv_sec++;
		ts->tv_nsec -= 1000000000L;
	}
}

static int bus_recv(void *ctx, struct canlink_frame *f, uint32_t timeout_ms)
{
	struct canbus_endpoint *e = ctx;
	struct canbus *b = e->bus;
	uint32_t waited_ms = 0;
	bool have_deadline = false;
	struct timespec dl;
	pthread_mutex_lock(&b->mu);
	/* Bounded: each pass either returns, or the hook advanced >= 1 ms of the budget, or a
	 * timed wait ran down the real-time deadline. */
	for (;;) {
		if (!e->open) {
			pthread_mutex_unlock(&b->mu);
			return NBV_ECLOSED;
		}
		if (e->count) {
			*f = e->q[e->head];
			e->head = (e->head + 1) % CANBUS_QUEUE_LEN;
			e->count--;
			if (e->overflow_note && e->count < CANBUS_QUEUE_LEN) {
				struct canlink_frame o =
					err_frame(CANLINK_ERR_CRTL, CANLINK_ERR_CRTL_RX_OVERFLOW);
				enqueue(e, &o);
				e->overflow_note = false;
			}
			if (!e->count)
				wake_clear(e);
			e->st.rx_frames++;
			if (f->err)
				e->st.err_frames++;
			pthread_mutex_unlock(&b->mu);
			return NBV_OK;
		}
		if (waited_ms >= timeout_ms)
			break;
		if (b->idle) {
			if (b->in_idle)
				break; /* called from inside the hook: only look */
			b->in_idle = true;
			uint32_t (*idle)(void *, uint32_t) = b->idle;
			void *user = b->idle_user;
			pthread_mutex_unlock(&b->mu);
			uint32_t adv = idle(user, timeout_ms - waited_ms);
			pthread_mutex_lock(&b->mu);
			b->in_idle = false;
			if (adv == 0)
				break;
			waited_ms += adv;
			continue;
		}
		if (!have_deadline) {
			deadline_after(&dl, timeout_ms);
			have_deadline = true;
		}
		if (pthread_cond_timedwait(&b->cv, &b->mu, &dl) == ETIMEDOUT) {
			if (!e->count)
				break;
		}
	}
	/* One last look: the hook's final step may have queued a frame. */
	if (e->count) {
		pthread_mutex_unlock(&b->mu);
		return bus_recv(ctx, f, 0);
	}
	pthread_mutex_unlock(&b->mu);
	return NBV_ETIMEDOUT;
}

static int bus_status(void *ctx, struct canlink_status *out)
{
	struct canbus_endpoint *e = ctx;
	pthread_mutex_lock(&e->bus->mu);
	*out = e->st;
	pthread_mutex_unlock(&e->bus->mu);
	return NBV_OK;
}

static int bus_close(void *ctx)
{
	struct canbus_endpoint *e = ctx;
	pthread_mutex_lock(&e->bus->mu);
	e->open = false;
	e->count = 0;
	e->st.state = CANLINK_STATE_CLOSED;
	pthread_cond_broadcast(&e->bus->cv);
	pthread_mutex_unlock(&e->bus->mu);
	return NBV_OK;
}

static const char *bus_last_error(void *ctx)
{
	struct canbus_endpoint *e = ctx;
	return e->err;
}

const struct canlink_ops canbus_ops = {
	.name = "bus",
	.open = bus_open,
	.send = bus_send,
	.recv = bus_recv,
	.status = bus_status,
	.close = bus_close,
	.last_error = bus_last_error,
};
