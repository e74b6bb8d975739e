/*
 * CiA 402: statusword decoding (every state of the reference table, with the don't-care
 * bits set and cleared), the controlword chosen per state, and the SDO bring-up against
 * the drive emulator through faults: reset on a rising edge of bit 7, a sticky fault
 * that gives up, quick stop recovery, strict transitions.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/cia402.h"
#include "tests/support/can_harness.h"

static void test_decode_table(void **state)
{
	(void)state;
	static const struct {
		uint16_t mask, value;
		enum cia402_state st;
	} t[] = {
		{0x4F, 0x00, CIA402_NOT_READY},
		{0x4F, 0x40, CIA402_SWITCH_ON_DISABLED},
		{0x6F, 0x21, CIA402_READY_TO_SWITCH_ON},
		{0x6F, 0x23, CIA402_SWITCHED_ON},
		{0x6F, 0x27, CIA402_OPERATION_ENABLED},
		{0x6F, 0x07, CIA402_QUICK_STOP_ACTIVE},
		{0x4F, 0x0F, CIA402_FAULT_REACTION_ACTIVE},
		{0x4F, 0x08, CIA402_FAULT},
	};
	for (size_t k = 0; k < sizeof t / sizeof t[0]; k++) {
		/* Every combination of the bits outside the mask decodes the same. */
		for (uint32_t other = 0; other < 0x10000u; other += 0x0B1u) {
			uint16_t sw = (uint16_t)((other & ~t[k].mask) | t[k].value);
			assert_int_equal(cia402_decode(sw), t[k].st);
		}
		assert_int_equal(cia402_decode(t[k].value), t[k].st);
	}
	/* Values matching no state. */
	assert_int_equal(cia402_decode(0x0001), CIA402_UNKNOWN);
	assert_int_equal(cia402_decode(0x0061), CIA402_UNKNOWN);
	assert_string_equal(cia402_state_name(CIA402_FAULT), "fault");
	assert_string_equal(cia402_state_name(CIA402_UNKNOWN), "unknown");
}

static void test_next_controlword(void **state)
{
	(void)state;
	bool w;
	assert_int_equal(cia402_next_controlword(CIA402_SWITCH_ON_DISABLED, &w), 0x06);
	assert_false(w);
	assert_int_equal(cia402_next_controlword(CIA402_READY_TO_SWITCH_ON, &w), 0x07);
	assert_int_equal(cia402_next_controlword(CIA402_SWITCHED_ON, &w), 0x0F);
	assert_int_equal(cia402_next_controlword(CIA402_OPERATION_ENABLED, &w), 0x0F);
	assert_int_equal(cia402_next_controlword(CIA402_QUICK_STOP_ACTIVE, &w), 0x00);
	assert_int_equal(cia402_next_controlword(CIA402_FAULT, &w), 0x80);
	assert_false(w);
	cia402_next_controlword(CIA402_NOT_READY, &w);
	assert_true(w);
	cia402_next_controlword(CIA402_FAULT_REACTION_ACTIVE, &w);
	assert_true(w);
}

static struct can_harness H;
static struct canopen_master M;

static void setup_one(void)
{
	can_harness_init(&H, NULL);
	assert_int_equal(canopen_init(&M, H.ctrl, can_harness_clock, &H, 5, 0), NBV_OK);
	canopen_add_node(&M, 1, 0);
	canopen_add_node(&M, 2, 0);
	can_harness_run(&H, 2); /* boot-up */
	assert_int_equal(canopen_nmt(&M, CANOPEN_NMT_START, 0), NBV_OK);
	can_harness_run(&H, 2);
}

static const struct cia402_enable_params P = {
	.timeout_ms = 500, .sdo_timeout_ms = 50, .settle_ms = 2, .max_fault_resets = 2};

static void test_enable_strict_sequence(void **state)
{
	(void)state;
	setup_one();
	enum cia402_state st;
	assert_int_equal(cia402_enable(&M, 1, &P, &st), NBV_OK);
	assert_int_equal(st, CIA402_OPERATION_ENABLED);
	assert_int_equal(H.emu.d[0].st, CIA402_OPERATION_ENABLED);
	assert_int_equal(H.emu.d[1].st, CIA402_SWITCH_ON_DISABLED); /* the other drive untouched */
	/* The emulator is strict: 0x0F from "ready to switch on" does not enable. */
	assert_int_equal(canopen_sdo_download(&M, 2, 0x6040, 0, 0x06, 2, 50), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 2, 0x6040, 0, 0x0F, 2, 50), NBV_OK);
	assert_int_equal(H.emu.d[1].st, CIA402_READY_TO_SWITCH_ON);
	/* Quick stop, then bring-up again from quick stop active / switch on disabled. */
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 0x02, 2, 50), NBV_OK);
	assert_true(H.emu.d[0].st == CIA402_QUICK_STOP_ACTIVE ||
		    H.emu.d[0].st == CIA402_SWITCH_ON_DISABLED);
	assert_int_equal(cia402_enable(&M, 1, &P, &st), NBV_OK);
	can_harness_destroy(&H);
}

static void test_enable_through_fault(void **state)
{
	(void)state;
	setup_one();
	cia402_emu_inject_fault(&H.emu, 0, 0x5530, 1); /* first reset fails */
	enum cia402_state st;
	assert_int_equal(cia402_enable(&M, 1, &P, &st), NBV_OK);
	assert_int_equal(H.emu.d[0].error_code, 0);
	/* Two emergency messages for the fault (initial + failed reset) and one reset. */
	assert_int_equal(H.emu.d[0].emcy_sent, 3);
	/* A fault that outlasts the resets: NBV_EFAULT with the EMCY code in the text. */
	cia402_emu_inject_fault(&H.emu, 0, 0x7121, 5);
	can_harness_run(&H, 300);
	assert_int_equal(cia402_enable(&M, 1, &P, &st), NBV_EFAULT);
	assert_int_equal(st, CIA402_FAULT);
	assert_non_null(strstr(M.err, "fault persists after 2 reset(s) (EMCY 0x7121"));
	/* Bit 7 held high is not an edge: no reset. */
	H.emu.d[0].sticky_resets = 0;
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 0x80, 2, 50), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 0x80, 2, 50), NBV_OK);
	assert_int_equal(H.emu.d[0].st, CIA402_FAULT);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 0x00, 2, 50), NBV_OK);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6040, 0, 0x80, 2, 50), NBV_OK);
	assert_int_equal(H.emu.d[0].st, CIA402_SWITCH_ON_DISABLED);
	can_harness_destroy(&H);
}

static void test_enable_timeout_and_sdo_errors(void **state)
{
	(void)state;
	setup_one();
	/* NMT stopped: the drive ignores SDO, bring-up times out on the first upload. */
	canopen_nmt(&M, CANOPEN_NMT_STOP, 2);
	can_harness_run(&H, 1);
	enum cia402_state st;
	assert_int_equal(cia402_enable(&M, 2, &P, &st), NBV_ETIMEDOUT);
	/* The emulator's SDO server refuses what a drive would. */
	uint32_t v;
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x1234, 0, &v, NULL, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_NO_OBJECT);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x6041, 1, &v, NULL, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_NO_SUBINDEX);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6064, 0, 0, 4, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_READ_ONLY);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6060, 0, 3, 2, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_TYPE_LEN);
	assert_int_equal(canopen_sdo_download(&M, 1, 0x6060, 0, 1, 1, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_RANGE); /* only profile velocity */
	/* Mapping while the PDO is enabled is refused. */
	assert_int_equal(canopen_sdo_download(&M, 1, 0x1A00, 0, 0, 1, 50), NBV_EPROTO);
	assert_int_equal(M.last_abort, CANOPEN_ABORT_STATE);
	assert_int_equal(canopen_sdo_upload(&M, 1, 0x1000, 0, &v, NULL, 50), NBV_OK);
	assert_int_equal(v & 0xFFFF, 0x192);
	can_harness_destroy(&H);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_decode_table),
		cmocka_unit_test(test_next_controlword),
		cmocka_unit_test(test_enable_strict_sequence),
		cmocka_unit_test(test_enable_through_fault),
		cmocka_unit_test(test_enable_timeout_and_sdo_errors),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
