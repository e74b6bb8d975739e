/*
 * CANopen master against scripted frames (the python-canopen test pattern): exact SDO
 * request bytes, responses with short DLCs, aborts, timeouts (and the abort the client
 * sends then), segmented refusal, PDO configuration order, NMT, heartbeat producer and
 * consumer, EMCY decoding. Virtual time: the bus's idle hook plays the script.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/canbus.h"
#include "drivers/canopen.h"

struct step {
	char dir; /* 'T' controller sends (expected), 'R' peer answers */
	uint32_t id;
	uint8_t dlc;
	uint8_t d[8];
};

struct script {
	struct canbus bus;
	struct canlink ctrl, peer;
	const struct step *steps;
	unsigned n, pos;
	double t_s;
	bool record;
	struct canlink_frame rec[64];
	double rec_t[64];
	unsigned n_rec;
	unsigned mismatches;
};

static struct script S;

static void play_replies(struct script *s)
{
	while (s->pos < s->n && s->steps[s->pos].dir == 'R') {
		const struct step *st = &s->steps[s->pos++];
		struct canlink_frame f = canlink_frame_make(st->id, st->d, st->dlc);
		canlink_send(&s->peer, &f, 0);
	}
}

static uint32_t hook(void *user, uint32_t max_ms)
{
	(void)max_ms;
	struct script *s = user;
	struct canlink_frame f;
	while (canlink_recv(&s->peer, &f, 0) == NBV_OK) {
		if (s->record) {
			if (s->n_rec < 64) {
				s->rec_t[s->n_rec] = s->t_s;
				s->rec[s->n_rec++] = f;
			}
			continue;
		}
		if (s->pos >= s->n || s->steps[s->pos].dir != 'T') {
			s->mismatches++;
			print_error("unexpected frame 0x%03X\n", f.id);
			continue;
		}
		const struct step *st = &s->steps[s->pos++];
		struct canlink_frame want = canlink_frame_make(st->id, st->d, st->dlc);
		if (!canlink_frame_equal(&f, &want)) {
			s->mismatches++;
			print_error("step %u: got 0x%03X [%u] %02X %02X %02X %02X %02X %02X %02X "
				    "%02X\n",
				    s->pos - 1, f.id, f.dlc, f.data[0], f.data[1], f.data[2],
				    f.data[3], f.data[4], f.data[5], f.data[6], f.data[7]);
		}
		play_replies(s);
	}
	s->t_s += 0.001;
	return 1;
}

static double clk(void *user)
{
	return ((struct script *)user)->t_s;
}

static struct canopen_master M;

static void start(const struct step *steps, unsigned n)
{
	memset(&S, 0, sizeof S);
	canbus_init(&S.bus);
	canbus_attach(&S.bus, &S.ctrl);
	canbus_attach(&S.bus, &S.peer);
	canbus_set_idle(&S.bus, hook, &S);
	S.steps = steps;
	S.n = n;
	assert_int_equal(canopen_init(&M, S.ctrl, clk, &S, 5, 0), NBV_OK);
	assert_int_equal(canopen_add_node(&M, 1, 0), 0);
	play_replies(&S);
}

static void finish(void)
{
	assert_int_equal(S.mismatches, 0);
	assert_int_equal(S.pos, S.n); /* the whole script was played */
	canbus_destroy(&S.bus);
}

#define N(a) (sizeof(a) / sizeof((a)[0]))

static void test_sdo_download(void **state)
{
	(void)state;
	static const struct step sc[] = {
		{'T', 0x601, 8, {0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0}},
		{'R', 0x581, 8, {0x60, 0x60, 0x60, 0x00, 0, 0, 0, 0}},
		{'T', 0x601, 8, {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}},
		{'R', 0x581, 4, {0x60, 0x17, 0x10, 0x00}}, /* short response */
		{'T', 0x601, 8, {0x23, 0x16, 0x10, 0x01, 0xFA, 0x00, 0x05, 0x00}},
		{'R', 0x581, 8, {0x60, 0x16, 0x10, 0x01, 0, 0, 0, 0}},
		{'T', 0x601, 8, {0x27, 0x00, 0x20, 0x00, 0x01, 0x02, 0x03, 0x00}},
		{'R', 0x581, 8, {0x60, 0x00, 0x20, 0x00, 0, 0, 0, 0}},
	};
	start(sc, N(sc));
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6060, 0, 3, 1, 100), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x1017, 0, 100, 2, 100), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x1016, 1, 0x000500FA, 4, 100), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x2000, 0, 0x030201, 3, 100), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x2000, 0, 0, 5, 100), NBV_EINVAL);
	finish();
}

static void test_sdo_upload_variants(void **state)
{
	(void)state;
	static const struct step sc[] = {
		{'T', 0x601, 8, {0x40, 0x41, 0x60, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 6, {0x4B, 0x41, 0x60, 0x00, 0x37, 0x02}},
		{'T', 0x601, 8, {0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 5, {0x4F, 0x00, 0x10, 0x00, 0x05}}, /* UNSIGNED8, no padding */
		{'T', 0x601, 8, {0x40, 0x64, 0x60, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 8, {0x42, 0x64, 0x60, 0x00, 0x78, 0x56, 0x34, 0x12}}, /* size n/i */
		{'T', 0x601, 8, {0x40, 0x6C, 0x60, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 8, {0x43, 0x41, 0x60, 0x00, 0x11, 0, 0, 0}}, /* another object */
		{'R', 0x581, 8, {0x43, 0x6C, 0x60, 0x00, 0xFF, 0xFF, 0xFF, 0xFF}},
	};
	start(sc, N(sc));
	uint32_t v;
	unsigned sz;
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x6041, 0, &v, &sz, 100), NBV_OK);
	assert_int_equal(v, 0x0237);
	assert_int_equal(sz, 2);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x1000, 0, &v, &sz, 100), NBV_OK);
	assert_int_equal(v, 5);
	assert_int_equal(sz, 1);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x6064, 0, &v, &sz, 100), NBV_OK);
	assert_int_equal(v, 0x12345678);
	assert_int_equal(sz, 4);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x606C, 0, &v, &sz, 100), NBV_OK);
	assert_int_equal(v, 0xFFFFFFFFu);
	finish();
}

static void test_sdo_errors(void **state)
{
	(void)state;
	static const struct step sc[] = {
		/* abort: no such object */
		{'T', 0x601, 8, {0x40, 0x41, 0x61, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 8, {0x80, 0x41, 0x61, 0x00, 0x00, 0x00, 0x02, 0x06}},
		/* short response missing its announced bytes */
		{'T', 0x601, 8, {0x40, 0x64, 0x60, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 6, {0x43, 0x64, 0x60, 0x00, 0x01, 0x02}},
		/* timeout: the client aborts with 0x05040000 */
		{'T', 0x601, 8, {0x2B, 0x40, 0x60, 0x00, 0x06, 0x00, 0, 0}},
		{'T', 0x601, 8, {0x80, 0x40, 0x60, 0x00, 0x00, 0x00, 0x04, 0x05}},
		/* segmented upload: refused with 0x05040001 */
		{'T', 0x601, 8, {0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0}},
		{'R', 0x581, 8, {0x41, 0x08, 0x10, 0x00, 0x20, 0, 0, 0}},
		{'T', 0x601, 8, {0x80, 0x08, 0x10, 0x00, 0x01, 0x00, 0x04, 0x05}},
		/* download answered with an upload response: protocol error */
		{'T', 0x601, 8, {0x2F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0}},
		{'R', 0x581, 8, {0x4F, 0x60, 0x60, 0x00, 0x03, 0, 0, 0}},
		/* write to a read-only object */
		{'T', 0x601, 8, {0x2B, 0x41, 0x60, 0x00, 0x00, 0x00, 0, 0}},
		{'R', 0x581, 8, {0x80, 0x41, 0x60, 0x00, 0x02, 0x00, 0x01, 0x06}},
	};
	start(sc, N(sc));
	uint32_t v = 77;
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x6141, 0, &v, NULL, 100), NBV_EPROTO);
	assert_int_equal(M.last_abort, 0x06020000u);
	assert_non_null(strstr(M.err, "object does not exist"));
	assert_int_equal(v, 77); /* untouched on error */
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x6064, 0, &v, NULL, 100), NBV_EPROTO);
	assert_int_equal(M.last_abort, 0);
	assert_non_null(strstr(M.err, "malformed"));
	double t0 = S.t_s;
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 6, 2, 50), NBV_ETIMEDOUT);
	assert_true(S.t_s - t0 >= 0.049 && S.t_s - t0 < 0.06);
	assert_non_null(strstr(M.err, "no response in 50 ms"));
	/* Let the hook see the abort frame. */
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x1008, 0, &v, NULL, 100), NBV_EUNSUP);
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6060, 0, 3, 1, 100), NBV_EPROTO);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6041, 0, 0, 2, 100), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_READ_ONLY);
	finish();
}

/*
 * A timed-out SDO is sent again when the master allows it (robuter: ROBUTER_SDO_TRIES):
 * the first send gets no answer within 50 ms (simulated clock), the client aborts it and
 * sends it again, the second is answered. With one try it fails as before.
 */
static void test_sdo_retry_after_timeout(void **state)
{
	(void)state;
	static const struct step sc[] = {
		{'T', 0x601, 8, {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}},
		{'T', 0x601, 8, {0x80, 0x17, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05}},
		{'T', 0x601, 8, {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}},
		{'R', 0x581, 8, {0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0}},
	};
	start(sc, N(sc));
	M.sdo_tries = 2;
	double t0 = S.t_s;
	assert_int_equal(canopen_sdo_download(&M, 1, 0x1017, 0, 100, 2, 50), NBV_OK);
	assert_true(S.t_s - t0 >= 0.049 && S.t_s - t0 < 0.11);
	finish();
	/* all sends time out: the error says how often it was sent */
	static const struct step none[] = {
		{'T', 0x601, 8, {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}},
		{'T', 0x601, 8, {0x80, 0x17, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05}},
		{'T', 0x601, 8, {0x2B, 0x17, 0x10, 0x00, 0x64, 0x00, 0, 0}},
		{'T', 0x601, 8, {0x80, 0x17, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05}},
	};
	start(none, N(none));
	M.sdo_tries = 2;
	assert_int_equal(canopen_sdo_download(&M, 1, 0x1017, 0, 100, 2, 50), NBV_ETIMEDOUT);
	assert_non_null(strstr(M.err, "no response in 50 ms (2 tries)"));
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT); /* the last abort */
	finish();
}

static void test_pdo_config_order(void **state)
{
	(void)state;
#define OK581(i, s)                                                                                \
	{                                                                                          \
		'R', 0x581, 8,                                                                     \
		{                                                                                  \
			0x60, (uint8_t)(i), (uint8_t)((i) >> 8), s, 0, 0, 0, 0                     \
		}                                                                                  \
	}
	static const struct step sc[] = {
		{'T', 0x601, 8, {0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0x80}},
		OK581(0x1800, 1),
		{'T', 0x601, 8, {0x2F, 0x00, 0x1A, 0x00, 0x00, 0, 0, 0}},
		OK581(0x1A00, 0),
		{'T', 0x601, 8, {0x23, 0x00, 0x1A, 0x01, 0x10, 0x00, 0x41, 0x60}},
		OK581(0x1A00, 1),
		{'T', 0x601, 8, {0x23, 0x00, 0x1A, 0x02, 0x20, 0x00, 0x64, 0x60}},
		OK581(0x1A00, 2),
		{'T', 0x601, 8, {0x2F, 0x00, 0x1A, 0x00, 0x02, 0, 0, 0}},
		OK581(0x1A00, 0),
		{'T', 0x601, 8, {0x2F, 0x00, 0x18, 0x02, 0x01, 0, 0, 0}},
		OK581(0x1800, 2),
		{'T', 0x601, 8, {0x23, 0x00, 0x18, 0x01, 0x81, 0x01, 0x00, 0x00}},
		OK581(0x1800, 1),
		/* an RPDO whose mapping is refused stops the sequence */
		{'T', 0x601, 8, {0x23, 0x01, 0x14, 0x01, 0x01, 0x03, 0x00, 0x80}},
		OK581(0x1401, 1),
		{'T', 0x601, 8, {0x2F, 0x01, 0x16, 0x00, 0x00, 0, 0, 0}},
		OK581(0x1601, 0),
		{'T', 0x601, 8, {0x23, 0x01, 0x16, 0x01, 0x20, 0x00, 0x64, 0x60}},
		{'R', 0x581, 8, {0x80, 0x01, 0x16, 0x01, 0x41, 0x00, 0x04, 0x06}},
	};
#undef OK581
	start(sc, N(sc));
	const uint32_t map[] = {0x60410010u, 0x60640020u};
	assert_int_equal(canopen_config_pdo(&M, 1, true, 1, 0x181, 1, map, 2, 100), NBV_OK);
	const uint32_t bad[] = {0x60640020u};
	assert_int_equal(canopen_config_pdo(&M, 1, false, 2, 0x301, 255, bad, 1, 100), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_NOT_MAPPABLE);
	const uint32_t big[] = {0x60640020u, 0x60640020u, 0x60640020u};
	assert_int_equal(canopen_config_pdo(&M, 1, true, 1, 0x181, 1, big, 3, 100), NBV_EINVAL);
	finish();
}

static void test_nmt_sync_rpdo(void **state)
{
	(void)state;
	static const struct step sc[] = {
		{'T', 0x000, 2, {0x01, 0x01}},
		{'T', 0x000, 2, {0x80, 0x00}},
		{'T', 0x000, 2, {0x81, 0x02}},
		{'T', 0x080, 0, {0}},
		{'T', 0x201, 6, {0x0F, 0x00, 0x10, 0x27, 0x00, 0x00}},
	};
	start(sc, N(sc));
	assert_int_equal(canopen_nmt(&M, CANOPEN_NMT_START, 1), NBV_OK);
	assert_int_equal(canopen_nmt(&M, CANOPEN_NMT_PREOP, 0), NBV_OK);
	assert_int_equal(canopen_nmt(&M, CANOPEN_NMT_RESET_NODE, 2), NBV_OK);
	assert_int_equal(canopen_sync(&M), NBV_OK);
	const uint8_t d[6] = {0x0F, 0x00, 0x10, 0x27, 0x00, 0x00};
	assert_int_equal(canopen_send_rpdo(&M, 1, 1, d, 6), NBV_OK);
	assert_int_equal(canopen_send_rpdo(&M, 5, 1, d, 6), NBV_EINVAL);
	assert_int_equal(canopen_wait(&M, 3, NULL, NULL), NBV_ETIMEDOUT);
	assert_int_equal(M.sync_count, 1);
	/* listen-only never transmits */
	M.listen_only = true;
	assert_int_equal(canopen_sync(&M), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6060, 0, 3, 1, 10), NBV_ESTATE);
	finish();
}

static void test_heartbeat_producer_consumer(void **state)
{
	(void)state;
	start(NULL, 0);
	S.record = true;
	M.hb_period_ms = 100;
	M.next_hb_s = S.t_s;
	M.nodes[0].hb_timeout_ms = 150;
	canopen_arm_heartbeat(&M);
	/* The drive boots, then sends one heartbeat and goes quiet. */
	struct canlink_frame b = canlink_frame_make(0x701, (const uint8_t *)"\x00", 1);
	canlink_send(&S.peer, &b, 0);
	struct canlink_frame h = canlink_frame_make(0x701, (const uint8_t *)"\x05", 1);
	canlink_send(&S.peer, &h, 0);
	assert_int_equal(canopen_wait(&M, 100, NULL, NULL), NBV_ETIMEDOUT);
	assert_true(M.nodes[0].bootup_seen);
	assert_int_equal(M.nodes[0].nmt_state, CANOPEN_STATE_OPERATIONAL);
	assert_false(M.nodes[0].hb_lost);
	assert_int_equal(canopen_wait(&M, 151, NULL, NULL), NBV_ETIMEDOUT);
	assert_true(M.nodes[0].hb_lost);
	/* Controller heartbeats at t = 0, 0.1, 0.2 (+- 1 ms of hook granularity). */
	unsigned n = 0;
	for (unsigned i = 0; i < S.n_rec; i++) {
		if (S.rec[i].id != 0x705)
			continue;
		assert_int_equal(S.rec[i].dlc, 1);
		assert_int_equal(S.rec[i].data[0], 0x05);
		double t = S.rec_t[i];
		assert_true(t > n * 0.1 - 0.0005 && t < n * 0.1 + 0.0025);
		n++;
	}
	assert_int_equal(n, 3);
	canbus_destroy(&S.bus);
}

/*
 * Timeouts are judged on arrival times (canopen.h). The consumer time is the drives'
 * 250 ms (robuter.h); the controller is paused for 280 ms, longer than that, while the
 * drive's heartbeats (every 100 ms) wait in its queue.
 */
static void hb_send_at(double t, uint8_t state)
{
	S.t_s = t;
	struct canlink_frame h = canlink_frame_make(0x701, &state, 1);
	canlink_send(&S.peer, &h, 0);
}

static void late_start(bool stamps)
{
	start(NULL, 0);
	S.record = true;
	if (stamps)
		canbus_set_clock(&S.bus, clk, &S);
	M.rx_stamps = stamps;
	M.nodes[0].hb_timeout_ms = 250;
	canopen_arm_heartbeat(&M); /* at t = 0 */
}

static void test_heartbeat_late_controller_not_lost(void **state)
{
	(void)state;
	for (int stamps = 0; stamps < 2; stamps++) {
		late_start(stamps);
		hb_send_at(0.100, CANOPEN_STATE_OPERATIONAL);
		hb_send_at(0.200, CANOPEN_STATE_OPERATIONAL);
		S.t_s = 0.280; /* the controller comes back after 280 ms */
		canopen_wait(&M, 5, NULL, NULL);
		assert_false(M.nodes[0].hb_lost);
		assert_true(M.nodes[0].hb_seen);
		if (stamps) /* the arrival, not the time it was read */
			assert_true(M.nodes[0].hb_t_s > 0.1995 && M.nodes[0].hb_t_s < 0.2005);
		/* A wait with no time left still takes what is queued. */
		hb_send_at(0.300, CANOPEN_STATE_OPERATIONAL);
		S.t_s = 0.540;
		assert_int_equal(canopen_wait(&M, 0, NULL, NULL), NBV_ETIMEDOUT);
		assert_false(M.nodes[0].hb_lost);
		canbus_destroy(&S.bus);
	}
}

static void test_heartbeat_real_silence_lost(void **state)
{
	(void)state;
	/* Nothing at all for 280 ms: lost, stamps or not. */
	for (int stamps = 0; stamps < 2; stamps++) {
		late_start(stamps);
		S.t_s = 0.280;
		canopen_wait(&M, 5, NULL, NULL);
		assert_true(M.nodes[0].hb_lost);
		canbus_destroy(&S.bus);
	}
	/* A silence of 270 ms between two stamped heartbeats, both read late together: the
	 * stamps prove the gap (without stamps the read time cannot tell, see above). */
	late_start(true);
	hb_send_at(0.010, CANOPEN_STATE_OPERATIONAL);
	hb_send_at(0.280, CANOPEN_STATE_OPERATIONAL);
	S.t_s = 0.285;
	canopen_wait(&M, 5, NULL, NULL);
	assert_true(M.nodes[0].hb_lost);
	canbus_destroy(&S.bus);
}

static bool tpdo1_fresh(void *user)
{
	return M.nodes[0].tpdo[0].seq != *(uint32_t *)user;
}

static void test_tpdo_freshness_late_controller(void **state)
{
	(void)state;
	late_start(true);
	uint32_t seq0 = M.nodes[0].tpdo[0].seq;
	/* SYNC at t = 0, the drive answers at 2 ms, the controller is back at 30 ms, past
	 * the next SYNC time (20 ms): the TPDO in its queue answers that cycle. */
	S.t_s = 0.002;
	uint8_t d[6] = {0x37, 0x06, 1, 2, 3, 4};
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_TPDO(1, 1), d, 6);
	canlink_send(&S.peer, &f, 0);
	S.t_s = 0.030;
	assert_int_equal(canopen_wait(&M, 0, tpdo1_fresh, &seq0), NBV_OK);
	assert_true(M.nodes[0].tpdo[0].t_s > 0.0015 && M.nodes[0].tpdo[0].t_s < 0.0025);
	/* No TPDO at all: the wait times out (the cycle counts as missed). */
	seq0 = M.nodes[0].tpdo[0].seq;
	S.t_s = 0.060;
	assert_int_equal(canopen_wait(&M, 0, tpdo1_fresh, &seq0), NBV_ETIMEDOUT);
	canbus_destroy(&S.bus);
}

static void test_emcy(void **state)
{
	(void)state;
	start(NULL, 0);
	S.record = true;
	const uint8_t e1[8] = {0x10, 0x23, 0x01, 0xAA, 0, 0, 0, 0x55};
	struct canlink_frame f = canlink_frame_make(0x081, e1, 8);
	canlink_send(&S.peer, &f, 0);
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT);
	assert_int_equal(M.nodes[0].emcy.code, 0x2310);
	assert_int_equal(M.nodes[0].emcy.reg, 0x01);
	assert_int_equal(M.nodes[0].emcy.msef[0], 0xAA);
	assert_int_equal(M.nodes[0].emcy.msef[4], 0x55);
	assert_true(M.nodes[0].emcy_active);
	assert_string_equal(canopen_emcy_text(0x2310), "current");
	f = canlink_frame_make(0x081, (const uint8_t *)"\x00\x00\x00", 3); /* reset, short */
	canlink_send(&S.peer, &f, 0);
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT);
	assert_false(M.nodes[0].emcy_active);
	assert_int_equal(M.nodes[0].emcy_count, 2);
	struct canopen_emcy e;
	uint8_t node;
	f = canlink_frame_make(0x0FF, e1, 2);
	assert_int_equal(canopen_emcy_decode(&f, &node, &e), NBV_EPROTO);
	f = canlink_frame_make(0x080, e1, 8);
	assert_int_equal(canopen_emcy_decode(&f, &node, &e), NBV_EINVAL);
	f = canlink_frame_make(0x0FF, e1, 8);
	assert_int_equal(canopen_emcy_decode(&f, &node, &e), NBV_OK);
	assert_int_equal(node, 127);
	assert_string_equal(canopen_emcy_text(0x8130), "life guard or heartbeat error");
	assert_string_equal(canopen_emcy_text(0x0000), "error reset or no error");
	assert_string_equal(canopen_emcy_text(0x3210), "voltage");
	/* TPDO cache and error frames */
	f = canlink_frame_make(0x281, e1, 6);
	canlink_send(&S.peer, &f, 0);
	canbus_set_busoff(&S.bus, 0, true);
	assert_int_equal(canopen_wait(&M, 2, NULL, NULL), NBV_ETIMEDOUT);
	assert_int_equal(M.nodes[0].tpdo[1].seq, 1);
	assert_int_equal(M.nodes[0].tpdo[1].dlc, 6);
	assert_true(M.busoff);
	assert_int_equal(canopen_sync(&M), NBV_ESTATE);
	canbus_destroy(&S.bus);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_sdo_download),
		cmocka_unit_test(test_sdo_upload_variants),
		cmocka_unit_test(test_sdo_errors),
		cmocka_unit_test(test_sdo_retry_after_timeout),
		cmocka_unit_test(test_pdo_config_order),
		cmocka_unit_test(test_nmt_sync_rpdo),
		cmocka_unit_test(test_heartbeat_producer_consumer),
		cmocka_unit_test(test_emcy),
		cmocka_unit_test(test_heartbeat_late_controller_not_lost),
		cmocka_unit_test(test_heartbeat_real_silence_lost),
		cmocka_unit_test(test_tpdo_freshness_late_controller),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
