/*
 * The SocketCAN backend through its descriptor seam: one end of an AF_UNIX
 * SOCK_SEQPACKET pair stands in for a CAN_RAW socket (same 16-byte records, written here
 * byte by byte in the layout of struct can_frame), so frame conversion, flags, error
 * frames and bus state, short records and timeouts are tested on a kernel without CAN.
 * Opening a real interface here must fail with a message naming the errno.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/canlink_socketcan.h"

/* struct can_frame: u32 can_id (host order), u8 len, u8 pad, u8 res0, u8 len8_dlc, data[8]. */
static void put_frame(int fd, uint32_t can_id, uint8_t len, const uint8_t *data)
{
	uint8_t b[16] = {0};
	memcpy(b, &can_id, 4);
	b[4] = len;
	if (data)
		memcpy(b + 8, data, len > 8 ? 8 : len);
	assert_int_equal(write(fd, b, sizeof b), 16);
}

static void get_frame(int fd, uint32_t *can_id, uint8_t *len, uint8_t *data)
{
	uint8_t b[32];
	assert_int_equal(read(fd, b, sizeof b), 16);
	memcpy(can_id, b, 4);
	*len = b[4];
	memcpy(data, b + 8, 8);
}

static int sv[2];
static struct canlink_socketcan S;
static struct canlink L;

static int setup(void **state)
{
	(void)state;
	if (socketpair(AF_UNIX, SOCK_SEQPACKET, 0, sv) != 0)
		return -1;
	if (canlink_socketcan_attach_fd(&S, sv[0], "can0") != NBV_OK)
		return -1;
	L = canlink_socketcan_link(&S);
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	canlink_close(&L);
	close(sv[1]);
	return 0;
}

static void test_send_layout(void **state)
{
	(void)state;
	uint8_t d[8] = {0xDE, 0xAD, 0xBE, 0xEF, 5, 6, 7, 8};
	struct canlink_frame f = canlink_frame_make(0x601, d, 8);
	assert_int_equal(canlink_send(&L, &f, 10), NBV_OK);
	uint32_t id;
	uint8_t len, data[8];
	get_frame(sv[1], &id, &len, data);
	assert_int_equal(id, 0x601);
	assert_int_equal(len, 8);
	assert_memory_equal(data, d, 8);
	f = canlink_frame_make(0x12345678, d, 2);
	f.rtr = true;
	assert_int_equal(canlink_send(&L, &f, 10), NBV_OK);
	get_frame(sv[1], &id, &len, data);
	assert_int_equal(id, 0x12345678u | 0x80000000u | 0x40000000u); /* EFF | RTR */
	assert_int_equal(len, 2);
	f.err = true;
	assert_int_equal(canlink_send(&L, &f, 10), NBV_EINVAL);
	struct canlink_status st;
	canlink_status(&L, &st);
	assert_int_equal(st.tx_frames, 2);
}

static void test_recv_frames_and_errors(void **state)
{
	(void)state;
	const uint8_t d[8] = {1, 2, 3, 4, 5, 6, 7, 8};
	put_frame(sv[1], 0x181, 6, d);
	put_frame(sv[1], 0x80000000u | 0x1ABCDEF0u, 3, d);
	put_frame(sv[1], 0x40000000u | 0x701, 1, NULL);
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	assert_true(g.id == 0x181 && !g.ext && !g.rtr && !g.err && g.dlc == 6);
	assert_memory_equal(g.data, d, 6);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	assert_true(g.id == 0x1ABCDEF0 && g.ext && g.dlc == 3);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	assert_true(g.rtr && g.id == 0x701);
	/* Error frames: passive, then bus-off (sends refused), then restarted. */
	uint8_t e[8] = {0, 0x10, 0, 0, 0, 0, 0, 0};
	put_frame(sv[1], 0x20000000u | 0x004, 8, e);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	assert_true(g.err && g.id == CANLINK_ERR_CRTL && g.data[1] == 0x10);
	struct canlink_status st;
	canlink_status(&L, &st);
	assert_int_equal(st.state, CANLINK_STATE_PASSIVE);
	put_frame(sv[1], 0x20000000u | 0x040, 8, NULL);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	canlink_status(&L, &st);
	assert_int_equal(st.state, CANLINK_STATE_BUSOFF);
	struct canlink_frame f = canlink_frame_make(0x080, NULL, 0);
	assert_int_equal(canlink_send(&L, &f, 10), NBV_ESTATE);
	assert_non_null(strstr(canlink_last_error(&L), "bus-off"));
	put_frame(sv[1], 0x20000000u | 0x100, 8, NULL);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	canlink_status(&L, &st);
	assert_int_equal(st.state, CANLINK_STATE_ACTIVE);
	assert_int_equal(st.err_frames, 3);
	assert_int_equal(canlink_send(&L, &f, 10), NBV_OK);
	/* Timeout, then a record that is not 16 bytes. */
	assert_int_equal(canlink_recv(&L, &g, 20), NBV_ETIMEDOUT);
	uint8_t shortrec[8] = {0};
	assert_int_equal(write(sv[1], shortrec, sizeof shortrec), 8);
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_EPROTO);
	assert_non_null(strstr(canlink_last_error(&L), "CAN_MTU"));
	/* The peer going away is an error, not a timeout or a frame. */
	close(sv[1]);
	sv[1] = -1;
	int rc = canlink_recv(&L, &g, 100);
	if (rc != NBV_ECLOSED)
		print_error("%d %s\n", rc, canlink_last_error(&L));
	assert_int_equal(rc, NBV_ECLOSED);
	sv[1] = socket(AF_UNIX, SOCK_SEQPACKET, 0); /* for teardown */
}

static double mono(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* SO_TIMESTAMP through the socketpair seam: a frame read 100 ms after it arrived carries
 * its arrival (on CLOCK_MONOTONIC), not the read time. The bounds only use times taken
 * before the write and at the read, so scheduling delays cannot make it fail; the 50 ms
 * margin covers a preemption between the two clock reads of the conversion. */
static void test_receive_stamps(void **state)
{
	(void)state;
	const uint8_t d[1] = {5};
	double t0 = mono();
	put_frame(sv[1], 0x701, 1, d);
	struct timespec nap = {0, 100000000L};
	nanosleep(&nap, NULL);
	double t_read = mono();
	struct canlink_frame g;
	assert_int_equal(canlink_recv(&L, &g, 100), NBV_OK);
	assert_int_equal(g.id, 0x701);
	assert_true(g.t_s > 0.0);
	assert_true(g.t_s >= t0 - 0.001);
	assert_true(g.t_s < t_read - 0.05);
}

static void test_open_without_kernel_can(void **state)
{
	(void)state;
	struct canlink_socketcan s;
	canlink_socketcan_init(&s);
	int rc = canlink_socketcan_ops.open(&s, "can0");
	if (rc == NBV_OK) {
		print_message("this kernel has CAN and can0: nothing to check here\n");
		canlink_socketcan_ops.close(&s);
		return;
	}
	/* Whatever the reason, the message names the call and the errno symbol. */
	assert_non_null(strstr(s.err, "socketcan: "));
	assert_true(strstr(s.err, "EAFNOSUPPORT") || strstr(s.err, "ENODEV") ||
		    strstr(s.err, "EPROTONOSUPPORT") || strstr(s.err, "EPERM"));
	if (rc == NBV_EUNSUP)
		assert_true(s.st.last_errno == 97 || s.st.last_errno == 93);
	assert_int_equal(canlink_socketcan_ops.open(&s, ""), NBV_EINVAL);
	assert_int_equal(canlink_socketcan_set_filters(&s, NULL, 0), NBV_ESTATE);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test_setup_teardown(test_send_layout, setup, teardown),
		cmocka_unit_test_setup_teardown(test_recv_frames_and_errors, setup, teardown),
		cmocka_unit_test_setup_teardown(test_receive_stamps, setup, teardown),
		cmocka_unit_test(test_open_without_kernel_can),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
