/* The in-process CAN bus: broadcast, queues, overflow, faults, idle hook, threads. */
#include <pthread.h>
#include <sched.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/canbus.h"

static void test_broadcast(void **state)
{
	(void)state;
	struct canbus b;
	assert_int_equal(canbus_init(&b), NBV_OK);
	struct canlink a, c, d;
	assert_int_equal(canbus_attach(&b, &a), 0);
	assert_int_equal(canbus_attach(&b, &c), 1);
	assert_int_equal(canbus_attach(&b, &d), 2);
	uint8_t x[3] = {1, 2, 3};
	struct canlink_frame f = canlink_frame_make(0x123, x, 3), g;
	assert_int_equal(canlink_send(&a, &f, 0), NBV_OK);
	assert_int_equal(canbus_pending(&b, 0), 0); /* no echo to the sender */
	assert_int_equal(canlink_recv(&c, &g, 0), NBV_OK);
	assert_true(canlink_frame_equal(&f, &g));
	assert_int_equal(canlink_recv(&d, &g, 0), NBV_OK);
	assert_true(canlink_frame_equal(&f, &g));
	assert_int_equal(canlink_recv(&d, &g, 0), NBV_ETIMEDOUT);
	/* Invalid frames are refused. */
	struct canlink_frame bad = f;
	bad.dlc = 9;
	assert_int_equal(canlink_send(&a, &bad, 0), NBV_EINVAL);
	bad = f;
	bad.id = 0x800;
	assert_int_equal(canlink_send(&a, &bad, 0), NBV_EINVAL);
	bad = f;
	bad.err = true;
	assert_int_equal(canlink_send(&a, &bad, 0), NBV_EINVAL);
	/* Order is kept. */
	for (uint8_t i = 0; i < 10; i++) {
		struct canlink_frame h = canlink_frame_make(0x200u + i, &i, 1);
		assert_int_equal(canlink_send(&a, &h, 0), NBV_OK);
	}
	for (uint8_t i = 0; i < 10; i++) {
		assert_int_equal(canlink_recv(&c, &g, 0), NBV_OK);
		assert_int_equal(g.id, 0x200u + i);
		assert_int_equal(g.data[0], i);
	}
	struct canlink_status st;
	canlink_status(&a, &st);
	assert_int_equal(st.tx_frames, 11);
	assert_int_equal(st.tx_errors, 3);
	canlink_close(&d);
	assert_int_equal(canlink_recv(&d, &g, 0), NBV_ECLOSED);
	canbus_destroy(&b);
}

static void test_overflow_reported(void **state)
{
	(void)state;
	struct canbus b;
	canbus_init(&b);
	struct canlink a, c;
	canbus_attach(&b, &a);
	canbus_attach(&b, &c);
	struct canlink_frame f = canlink_frame_make(0x100, NULL, 0), g;
	for (unsigned i = 0; i < CANBUS_QUEUE_LEN; i++)
		assert_int_equal(canlink_send(&a, &f, 0), NBV_OK);
	assert_int_equal(canlink_send(&a, &f, 0), NBV_EFULL);
	struct canlink_status st;
	canlink_status(&c, &st);
	assert_int_equal(st.rx_dropped, 1);
	/* The receiver learns about it: an RX-overflow error frame after the backlog. */
	unsigned n = 0, errs = 0;
	while (canlink_recv(&c, &g, 0) == NBV_OK && n < 2 * CANBUS_QUEUE_LEN) {
		n++;
		if (g.err) {
			errs++;
			assert_int_equal(g.id, CANLINK_ERR_CRTL);
			assert_int_equal(g.data[1], CANLINK_ERR_CRTL_RX_OVERFLOW);
		}
	}
	assert_int_equal(n, CANBUS_QUEUE_LEN + 1);
	assert_int_equal(errs, 1);
	/* Endpoints are limited. */
	struct canlink e;
	for (unsigned i = 2; i < CANBUS_MAX_ENDPOINTS; i++)
		assert_int_equal(canbus_attach(&b, &e), (int)i);
	assert_int_equal(canbus_attach(&b, &e), NBV_EFULL);
	canbus_destroy(&b);
}

static void test_faults(void **state)
{
	(void)state;
	struct canbus b;
	canbus_init(&b);
	struct canlink a, c;
	canbus_attach(&b, &a);
	canbus_attach(&b, &c);
	struct canlink_frame f = canlink_frame_make(0x181, NULL, 0), g;
	assert_int_equal(canbus_set_busoff(&b, 0, true), NBV_OK);
	assert_int_equal(canlink_send(&a, &f, 0), NBV_ESTATE);
	struct canlink_status st;
	canlink_status(&a, &st);
	assert_int_equal(st.state, CANLINK_STATE_BUSOFF);
	assert_int_equal(canlink_recv(&a, &g, 0), NBV_OK);
	assert_true(g.err);
	assert_int_equal(g.id, CANLINK_ERR_BUSOFF);
	canbus_set_busoff(&b, 0, false);
	assert_int_equal(canlink_recv(&a, &g, 0), NBV_OK);
	assert_int_equal(g.id, CANLINK_ERR_RESTARTED);
	assert_int_equal(canlink_send(&a, &f, 0), NBV_OK);
	assert_int_equal(canlink_recv(&c, &g, 0), NBV_OK);
	/* Lost frames: the sender sees success, nobody receives. */
	canbus_drop_tx(&b, 0, 2);
	for (int i = 0; i < 3; i++)
		assert_int_equal(canlink_send(&a, &f, 0), NBV_OK);
	assert_int_equal(canbus_pending(&b, 1), 1);
	assert_int_equal(canbus_set_busoff(&b, 7, true), NBV_EINVAL);
	canbus_destroy(&b);
}

/* An idle hook that sends one frame on the other endpoint after 30 virtual ms. */
struct sim {
	struct canlink peer;
	uint32_t now_ms;
	uint32_t fire_ms;
	unsigned calls;
};

static uint32_t idle(void *user, uint32_t max_ms)
{
	struct sim *s = user;
	s->calls++;
	struct canlink_frame tmp;
	/* A receive from inside the hook only looks (no re-entry). */
	assert_int_equal(canlink_recv(&s->peer, &tmp, 100), NBV_ETIMEDOUT);
	uint32_t step = max_ms < 5 ? max_ms : 5;
	s->now_ms += step;
	if (s->fire_ms && s->now_ms >= s->fire_ms) {
		struct canlink_frame f = canlink_frame_make(0x701, (const uint8_t *)"\x05", 1);
		canlink_send(&s->peer, &f, 0);
		s->fire_ms = 0;
	}
	return step;
}

static void test_idle_hook_virtual_time(void **state)
{
	(void)state;
	struct canbus b;
	canbus_init(&b);
	struct canlink a;
	struct sim s;
	memset(&s, 0, sizeof s);
	canbus_attach(&b, &a);
	canbus_attach(&b, &s.peer);
	canbus_set_idle(&b, idle, &s);
	struct canlink_frame g;
	s.fire_ms = 30;
	assert_int_equal(canlink_recv(&a, &g, 100), NBV_OK);
	assert_int_equal(g.id, 0x701);
	assert_int_equal(s.now_ms, 30);
	/* Nothing more: times out after exactly the budget of virtual time. */
	assert_int_equal(canlink_recv(&a, &g, 100), NBV_ETIMEDOUT);
	assert_int_equal(s.now_ms, 130);
	/* Zero timeout never calls the hook. */
	unsigned calls = s.calls;
	assert_int_equal(canlink_recv(&a, &g, 0), NBV_ETIMEDOUT);
	assert_int_equal(s.calls, calls);
	canbus_destroy(&b);
}

static unsigned end_fails;

static void *sender(void *arg)
{
	struct canlink *l = arg;
	struct canlink_frame f = canlink_frame_make(0x555, NULL, 0);
	for (int i = 0; i < 1000; i++)
		canlink_send(l, &f, 0);
	/* The end marker must arrive: retry while the receiver's queue is full. */
	struct canlink_frame end = canlink_frame_make(0x556, NULL, 0);
	for (int i = 0; i < 100000 && canlink_send(l, &end, 0) != NBV_OK; i++) {
		end_fails++;
		sched_yield();
	}
	return NULL;
}

static void test_threads(void **state)
{
	(void)state;
	struct canbus b;
	canbus_init(&b);
	struct canlink a, c;
	canbus_attach(&b, &a);
	canbus_attach(&b, &c);
	pthread_t th;
	pthread_create(&th, NULL, sender, &a);
	unsigned got = 0, dropped;
	struct canlink_frame g;
	/* Keep receiving until the sender is done and the queue is drained. */
	while (canlink_recv(&c, &g, 5000) == NBV_OK && got < 2000) {
		if (g.id == 0x556 && !g.err)
			break;
		got++;
	}
	pthread_join(th, NULL);
	struct canlink_status st;
	canlink_status(&c, &st);
	dropped = st.rx_dropped;
	/* Every frame was either delivered or counted as dropped (plus overflow notes). */
	assert_int_equal(got - st.err_frames, 1000u - (dropped - end_fails));
	canbus_destroy(&b);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_broadcast), cmocka_unit_test(test_overflow_reported),
		cmocka_unit_test(test_faults),    cmocka_unit_test(test_idle_hook_virtual_time),
		cmocka_unit_test(test_threads),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
