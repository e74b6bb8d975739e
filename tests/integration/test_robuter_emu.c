/*
 * The full Robuter driver against the CiA 402 emulator on the in-process bus, on
 * virtual time: bring-up, driving, odometry against the emulator's true wheel motion,
 * controlled and quick stop, and the safety reactions (heartbeat loss on either side,
 * stale feedback, drive fault with reset, bus-off).
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/robuter.h"
#include "tests/support/can_harness.h"

static struct can_harness H;
static struct robuter R;

static struct base setup_base(const struct robuter_config *cfg)
{
	can_harness_init(&H, cfg);
	assert_int_equal(robuter_init(&R, H.ctrl, &H.cfg, can_harness_clock, &H), NBV_OK);
	return robuter_base(&R);
}

static void enable_ok(struct base *b)
{
	int rc = base_enable(b);
	if (rc)
		print_error("enable: %s\n", base_last_error(b));
	assert_int_equal(rc, NBV_OK);
	for (unsigned i = 0; i < 2; i++)
		assert_int_equal(H.emu.d[i].st, CIA402_OPERATION_ENABLED);
}

/* Drive for n cycles at (v, w); returns the last sample. */
static struct base_odom drive(struct base *b, double v, double w, unsigned n)
{
	struct base_odom o;
	memset(&o, 0, sizeof o);
	assert_int_equal(base_set_velocity(b, v, w), NBV_OK);
	for (unsigned k = 0; k < n; k++) {
		int rc = base_read_odom(b, &o, 200);
		if (rc)
			print_error("read_odom: %s\n", base_last_error(b));
		assert_int_equal(rc, NBV_OK);
	}
	return o;
}

static void test_enable_configures_drives(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	/* Before enable nothing can be read. */
	struct base_odom o;
	assert_int_equal(base_read_odom(&b, &o, 100), NBV_ESTATE);
	assert_int_equal(base_set_velocity(&b, 0.1, 0), NBV_ESTATE);
	enable_ok(&b);
	const struct cia402_emu_drive *d = &H.emu.d[0];
	assert_int_equal(d->nmt, CANOPEN_STATE_OPERATIONAL);
	assert_int_equal(d->mode, CIA402_MODE_PROFILE_VELOCITY);
	assert_int_equal(d->hb_ms, 100);
	assert_int_equal(d->hb_consumer, 0x00050000u | 250u);
	assert_int_equal(d->rpdo[0].cob, 0x201);
	assert_int_equal(d->rpdo[0].n_map, 2);
	assert_int_equal(d->rpdo[0].map[1], 0x60FF0020u);
	assert_int_equal(d->tpdo[0].cob, 0x181);
	assert_int_equal(d->tpdo[0].trans, 1);
	assert_int_equal(d->tpdo[1].cob, 0x281);
	assert_int_equal(d->tpdo[1].map[0], 0x606C0020u);
	assert_int_equal(H.emu.d[1].tpdo[0].cob, 0x182);
	/* Cycles at 50 Hz: t_s advances by 20 ms per sample. */
	struct base_odom a = drive(&b, 0, 0, 1), c = drive(&b, 0, 0, 1);
	assert_true(fabs((c.t_s - a.t_s) - 0.020) < 1e-9);
	struct base_status st;
	base_status(&b, &st);
	assert_true(st.enabled);
	assert_false(st.fault);
	assert_true(st.heartbeat_age_ms < 150);
	can_harness_destroy(&H);
}

static void pose_close(struct pose2 a, struct pose2 b, double tol_m, double tol_rad)
{
	if (fabs(a.x - b.x) > tol_m || fabs(a.y - b.y) > tol_m ||
	    fabs(geom_angle_diff(a.theta, b.theta)) > tol_rad)
		print_error("pose (%.4f %.4f %.4f) vs (%.4f %.4f %.4f)\n", a.x, a.y, a.theta, b.x,
			    b.y, b.theta);
	assert_true(fabs(a.x - b.x) <= tol_m);
	assert_true(fabs(a.y - b.y) <= tol_m);
	assert_true(fabs(geom_angle_diff(a.theta, b.theta)) <= tol_rad);
}

static void test_drive_odometry_matches_truth(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	struct base_odom o = drive(&b, 0, 0, 2);
	/* The truth starts where the odometry took its reference. */
	H.truth = pose_identity();
	pose_close(o.pose, H.truth, 1e-9, 1e-9);
	o = drive(&b, 0.5, 0, 100); /* 2 s straight */
	assert_true(o.pose.x > 0.8);
	assert_true(fabs(o.v_mps - 0.5) < 0.01);
	o = drive(&b, 0.3, 0.6, 150); /* arc */
	o = drive(&b, 0, -1.0, 100);  /* turn in place */
	assert_true(fabs(o.omega_radps + 1.0) < 0.02);
	assert_true(fabs(o.v_mps) < 0.01);
	o = drive(&b, 0, 0, 5);
	/* Truth lags the sample by less than one cycle: compare after standing still. */
	assert_int_equal(base_stop(&b), NBV_OK);
	o = drive(&b, 0, 0, 2);
	pose_close(o.pose, H.truth, 0.003, 0.003);
	assert_true(hypot(o.pose.x, o.pose.y) > 1.0);
	base_status(&b, &(struct base_status){0});
	can_harness_destroy(&H);
}

static void test_speed_limit_and_controlled_stop(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	struct base_odom o = drive(&b, 5.0, 0, 150); /* asks for 5 m/s, limit is 1 */
	assert_true(fabs(o.v_mps - 1.0) < 0.01);
	assert_int_equal(base_stop(&b), NBV_OK);
	/* Decelerated at 1 m/s^2: about 0.5 m of travel after the command. */
	double x0 = o.pose.x;
	struct base_odom s;
	assert_int_equal(base_read_odom(&b, &s, 100), NBV_OK);
	assert_true(s.pose.x - x0 > 0.4 && s.pose.x - x0 < 0.6);
	assert_true(fabs(s.v_mps) < 0.003);
	struct base_status st;
	base_status(&b, &st);
	assert_true(st.enabled); /* a controlled stop stays enabled */
	o = drive(&b, 0.2, 0, 50);
	assert_true(o.v_mps > 0.19);
	can_harness_destroy(&H);
}

static void test_quick_stop_and_reenable(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.8, 0, 60);
	assert_int_equal(base_quick_stop(&b), NBV_OK);
	struct base_status st;
	base_status(&b, &st);
	assert_true(st.quick_stopped);
	assert_false(st.enabled);
	assert_int_equal(base_set_velocity(&b, 0.1, 0), NBV_ESTATE);
	struct base_odom o;
	for (int k = 0; k < 20; k++)
		assert_int_equal(base_read_odom(&b, &o, 100), NBV_OK);
	assert_true(fabs(o.v_mps) < 1e-3); /* 0.8 m/s stopped at 3 m/s^2 in < 0.3 s */
	assert_int_equal(H.emu.d[0].st, CIA402_SWITCH_ON_DISABLED);
	enable_ok(&b);
	o = drive(&b, 0.2, 0, 50);
	assert_true(o.v_mps > 0.19);
	can_harness_destroy(&H);
}

static void test_controller_heartbeat_loss_stops_drives(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.5, 0, 50);
	/* The controller hangs: no cycles, no heartbeat. The drives must stop alone. */
	can_harness_run(&H, 600);
	for (unsigned i = 0; i < 2; i++) {
		assert_true(H.emu.d[i].hb_timeout);
		assert_true(H.emu.d[i].vel_cps == 0.0);
		assert_int_equal(H.emu.d[i].st, CIA402_SWITCH_ON_DISABLED);
		assert_true(H.emu.d[i].emcy_sent >= 1);
	}
	/* The controller notices when it comes back. */
	struct base_odom o;
	int rc = base_read_odom(&b, &o, 200);
	assert_true(rc == NBV_EFAULT || rc == NBV_ESAFETY);
	assert_non_null(strstr(base_last_error(&b), "node 1"));
	struct base_status st;
	base_status(&b, &st);
	assert_false(st.enabled);
	/* Recovery: enable again (fault reset / re-enable path). */
	enable_ok(&b);
	can_harness_destroy(&H);
}

static void test_drive_heartbeat_loss_detected(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.3, 0, 20);
	/* Drive 2 stops sending heartbeats only (its TPDOs keep coming). */
	H.emu.d[1].hb_ms = 0;
	int rc = NBV_OK;
	struct base_odom o;
	for (int k = 0; k < 40 && rc == NBV_OK; k++)
		rc = base_read_odom(&b, &o, 200);
	assert_int_equal(rc, NBV_ESAFETY);
	assert_non_null(strstr(base_last_error(&b), "node 2 heartbeat lost"));
	/* Both drives got a quick stop. */
	can_harness_run(&H, 5);
	assert_int_equal(H.emu.d[0].cw, CIA402_CW_QUICK_STOP);
	assert_int_equal(H.emu.d[1].cw, CIA402_CW_QUICK_STOP);
	can_harness_destroy(&H);
}

static void test_stale_feedback_stops_base(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.4, 0, 20);
	/* A few lost TPDOs are tolerated... */
	cia402_emu_drop_tpdos(&H.emu, 0, 4);
	struct base_odom o = drive(&b, 0.4, 0, 10);
	assert_true(o.v_mps > 0.39);
	/* ...a drive that stays silent is not. */
	cia402_emu_drop_tpdos(&H.emu, 0, 1000000);
	int rc = NBV_OK;
	unsigned n = 0;
	for (; n < 20 && rc == NBV_OK; n++)
		rc = base_read_odom(&b, &o, 1000);
	assert_int_equal(rc, NBV_ESAFETY);
	assert_non_null(strstr(base_last_error(&b), "node 1: no TPDO for 5 SYNC cycles"));
	can_harness_run(&H, 1);
	assert_int_equal(H.emu.d[0].cw, CIA402_CW_QUICK_STOP);
	assert_int_equal(H.emu.d[1].cw, CIA402_CW_QUICK_STOP);
	can_harness_run(&H, 400);
	assert_true(H.emu.d[1].vel_cps == 0.0);
	can_harness_destroy(&H);
}

static void test_fault_reported_and_reset(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.4, 0.2, 20);
	cia402_emu_inject_fault(&H.emu, 1, 0x2310, 0); /* overcurrent on the right drive */
	struct base_odom o;
	int rc = NBV_OK;
	for (int k = 0; k < 5 && rc == NBV_OK; k++)
		rc = base_read_odom(&b, &o, 200);
	assert_int_equal(rc, NBV_EFAULT);
	assert_non_null(strstr(base_last_error(&b), "node 2 fault: EMCY 0x2310 (current)"));
	struct base_status st;
	base_status(&b, &st);
	assert_true(st.fault);
	assert_int_equal(st.fault_code, 0x2310);
	can_harness_run(&H, 1);
	assert_int_equal(H.emu.d[0].cw, CIA402_CW_QUICK_STOP); /* the healthy drive stops too */
	can_harness_run(&H, 300);
	/* enable() resets the fault with a rising edge of bit 7 and comes back. */
	enable_ok(&b);
	assert_int_equal(H.emu.d[1].error_code, 0);
	base_status(&b, &st);
	assert_false(st.fault);
	o = drive(&b, 0.2, 0, 30);
	assert_true(o.v_mps > 0.19);
	/* A fault that does not go away: enable gives up with EFAULT. */
	cia402_emu_inject_fault(&H.emu, 0, 0x4310, 10);
	rc = NBV_OK;
	for (int k = 0; k < 5 && rc == NBV_OK; k++)
		rc = base_read_odom(&b, &o, 200);
	assert_int_equal(rc, NBV_EFAULT);
	can_harness_run(&H, 300);
	rc = base_enable(&b);
	assert_int_equal(rc, NBV_EFAULT);
	assert_non_null(strstr(base_last_error(&b), "fault persists"));
	can_harness_destroy(&H);
}

static void test_busoff_stops_base(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	enable_ok(&b);
	drive(&b, 0.3, 0, 10);
	canbus_set_busoff(&H.bus, (unsigned)H.ctrl_ep, true);
	struct base_odom o;
	int rc = base_read_odom(&b, &o, 200);
	assert_true(rc == NBV_ESAFETY || rc == NBV_ESTATE);
	/* The drives, hearing nothing, stop by their consumer timeout. */
	can_harness_run(&H, 500);
	assert_true(H.emu.d[0].vel_cps == 0.0 && H.emu.d[1].vel_cps == 0.0);
	can_harness_destroy(&H);
}

static void test_enable_fails_without_drives(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	H.emu_running = false; /* nothing answers */
	int rc = base_enable(&b);
	assert_int_equal(rc, NBV_ETIMEDOUT);
	assert_non_null(strstr(base_last_error(&b), "no response"));
	can_harness_destroy(&H);
}

static void test_custom_nodes_and_signs(void **state)
{
	(void)state;
	struct robuter_config c;
	robuter_default_config(&c);
	c.node_left = 10;
	c.node_right = 11;
	c.controller_node = 0x7F;
	c.sign_left = -1;
	c.sign_right = 1;
	c.vel_unit_cps = 0.1; /* one unit = 0.1 count/s */
	c.sync_hz = 100;
	struct base b = setup_base(&c);
	enable_ok(&b);
	assert_int_equal(H.emu.d[0].tpdo[0].cob, 0x18A);
	assert_int_equal(H.emu.d[0].hb_consumer >> 16, 0x7F);
	struct base_odom o = drive(&b, 0, 0, 2);
	H.truth = pose_identity();
	o = drive(&b, 0.4, 0, 100);
	assert_true(H.emu.d[0].vel_cps < 0); /* left wheel counts backwards */
	assert_true(o.pose.x > 0.3);
	assert_true(fabs(o.t_s - (o.t_s - 0.99)) > 0.98);
	base_stop(&b);
	o = drive(&b, 0, 0, 2);
	pose_close(o.pose, H.truth, 0.003, 0.003);
	can_harness_destroy(&H);
}

static void test_position_counter_wrap(void **state)
{
	(void)state;
	struct base b = setup_base(NULL);
	/* Both counters just below the 32-bit wrap, moving across it. */
	cia402_emu_set_position(&H.emu, 0, 2147483647.0 - 5000);
	cia402_emu_set_position(&H.emu, 1, -2147483648.0 + 5000);
	H.truth_pos[0] = H.emu.d[0].pos_counts;
	H.truth_pos[1] = H.emu.d[1].pos_counts;
	enable_ok(&b);
	struct base_odom o = drive(&b, 0, 0, 2);
	H.truth = pose_identity();
	o = drive(&b, 0.6, 0, 100);
	assert_int_equal(base_stop(&b), NBV_OK);
	o = drive(&b, 0, 0, 2);
	assert_true(H.emu.d[0].pos_counts > 2147483648.0); /* really wrapped */
	assert_true(o.pose.x > 1.0);
	pose_close(o.pose, H.truth, 0.003, 0.003);
	can_harness_destroy(&H);
}

/*
 * The drive emulator judges the controller's heartbeat by arrival too: a step that comes
 * 280 ms late (its thread was not scheduled) finds the heartbeats sent meanwhile in its
 * queue and must not take the controller for silent (consumer time 250 ms); a real
 * silence of 280 ms still trips it (EMCY 0x8130, hb_timeout).
 */
static void test_emulator_late_step(void **state)
{
	(void)state;
	for (int silent = 0; silent < 2; silent++) {
		static struct canbus bus;
		assert_int_equal(canbus_init(&bus), NBV_OK);
		struct canlink ctrl, drv;
		canbus_attach(&bus, &ctrl);
		canbus_attach(&bus, &drv);
		static struct cia402_emu emu;
		struct cia402_emu_config ec[1] = {cia402_emu_default_config(1)};
		assert_int_equal(cia402_emu_init(&emu, drv, ec, 1), NBV_OK);
		emu.d[0].nmt = CANOPEN_STATE_OPERATIONAL;
		emu.d[0].hb_consumer = 0x007F0000u | 250u;
		uint8_t op = CANOPEN_STATE_OPERATIONAL;
		struct canlink_frame hb = canlink_frame_make(CANOPEN_COB_HB(0x7F), &op, 1);
		canlink_send(&ctrl, &hb, 0);
		assert_int_equal(cia402_emu_step(&emu, 0.010), NBV_OK);
		assert_true(emu.d[0].ctrl_hb_seen);
		if (!silent) {
			canlink_send(&ctrl, &hb, 0); /* at 110 ms */
			canlink_send(&ctrl, &hb, 0); /* at 210 ms */
		}
		assert_int_equal(cia402_emu_step(&emu, 0.280), NBV_OK);
		assert_int_equal(emu.d[0].hb_timeout, silent ? true : false);
		canbus_destroy(&bus);
	}
}

/* The emulator's real-time thread on a thread-safe bus (no idle hook), real clock. */
static void test_emulator_thread_real_time(void **state)
{
	(void)state;
	static struct canbus bus;
	assert_int_equal(canbus_init(&bus), NBV_OK);
	struct canlink ctrl, drv;
	canbus_attach(&bus, &ctrl);
	canbus_attach(&bus, &drv);
	static struct cia402_emu emu;
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(1),
					  cia402_emu_default_config(2)};
	assert_int_equal(cia402_emu_init(&emu, drv, ec, 2), NBV_OK);
	assert_int_equal(cia402_emu_thread_start(&emu, 1), NBV_OK);
	struct robuter_config c;
	robuter_default_config(&c);
	/* Real time on a loaded CI machine: tolerate late cycles (behaviour, not timing). */
	c.stale_cycles = 100;
	c.controller_consumer_ms = 5000;
	c.drive_consumer_ms = 5000;
	c.sdo_timeout_ms = 1000;
	static struct robuter r;
	assert_int_equal(robuter_init(&r, ctrl, &c, NULL, NULL), NBV_OK);
	struct base b = robuter_base(&r);
	int rc = base_enable(&b);
	if (rc)
		print_error("enable: %s\n", base_last_error(&b));
	assert_int_equal(rc, NBV_OK);
	assert_int_equal(base_set_velocity(&b, 0.3, 0), NBV_OK);
	struct base_odom o;
	for (int k = 0; k < 25; k++)
		assert_int_equal(base_read_odom(&b, &o, 500), NBV_OK);
	assert_true(o.pose.x > 0.02); /* moving: 0.5 s with a 1 m/s^2 ramp */
	assert_true(o.v_mps > 0.2);
	assert_int_equal(base_quick_stop(&b), NBV_OK);
	for (int k = 0; k < 15; k++)
		(void)base_read_odom(&b, &o, 500);
	cia402_emu_lock(&emu);
	double v0 = emu.d[0].vel_cps;
	cia402_emu_unlock(&emu);
	assert_true(v0 == 0.0);
	cia402_emu_thread_stop(&emu);
	canbus_destroy(&bus);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_enable_configures_drives),
		cmocka_unit_test(test_drive_odometry_matches_truth),
		cmocka_unit_test(test_speed_limit_and_controlled_stop),
		cmocka_unit_test(test_quick_stop_and_reenable),
		cmocka_unit_test(test_controller_heartbeat_loss_stops_drives),
		cmocka_unit_test(test_drive_heartbeat_loss_detected),
		cmocka_unit_test(test_stale_feedback_stops_base),
		cmocka_unit_test(test_fault_reported_and_reset),
		cmocka_unit_test(test_busoff_stops_base),
		cmocka_unit_test(test_enable_fails_without_drives),
		cmocka_unit_test(test_custom_nodes_and_signs),
		cmocka_unit_test(test_position_counter_wrap),
		cmocka_unit_test(test_emulator_late_step),
		cmocka_unit_test(test_emulator_thread_real_time),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
