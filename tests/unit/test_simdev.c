#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "core/geom.h"
#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/base.h"
#include "drivers/scanner.h"
#include "sim/sim.h"
#include "sim/world.h"

static struct sim_world *office(void)
{
	struct sim_world *w;
	struct sim_diag d;
	assert_int_equal(sim_world_load("sim/worlds/office.world", &w, &d), NBV_OK);
	return w;
}

static void test_interfaces(void **state)
{
	(void)state;
	struct sim_world *w = office();
	struct sim_config c;
	sim_config_default(&c);
	struct sim *s;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	struct scanner sc = sim_scanner(s);
	struct base b = sim_base(s);
	struct scan scan;
	/* order of operations is enforced as on hardware */
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_ESTATE);
	assert_int_equal(base_set_velocity(&b, 0.1, 0.0), NBV_ESTATE);
	assert_int_equal(scanner_start(&sc), NBV_OK);
	assert_int_equal(base_enable(&b), NBV_OK);
	struct scanner_info info;
	assert_int_equal(scanner_info(&sc, &info), NBV_OK);
	assert_string_equal(info.model, "sim-lms");
	assert_int_equal(info.n_beams, 181);
	assert_true(info.unit_m == 0.001 && fabs(info.r_max_m - 8.183) < 1e-12);
	/* the start is the world's */
	struct pose2 t = sim_true_pose(s);
	assert_true(t.x == w->start.x && t.y == w->start.y);
	/* read_odom advances the virtual clock one cycle at a time */
	struct base_odom od;
	for (int k = 1; k <= 10; k++) {
		assert_int_equal(base_read_odom(&b, &od, 100), NBV_OK);
		assert_true(fabs(od.t_s - 0.02 * k) < 1e-12);
	}
	assert_int_equal(sim_steps(s), 10);
	/* scans carry the current virtual time and do not advance it */
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_OK);
	assert_true(fabs(scan.t_s - 0.2) < 1e-12);
	assert_true(fabs(sim_time_s(s) - 0.2) < 1e-12);
	assert_int_equal(scan.n_beams, 181);
	assert_true(scan_valid_count(&scan) > 100);
	assert_int_equal(sim_scans_taken(s), 1);
	/* drive along the corridor for 4 s */
	assert_int_equal(base_set_velocity(&b, 0.5, 0.0), NBV_OK);
	for (int k = 0; k < 200; k++)
		assert_int_equal(base_read_odom(&b, &od, 100), NBV_OK);
	t = sim_true_pose(s);
	assert_true(t.x - w->start.x > 1.5 && t.x - w->start.x < 2.0);
	/* odometry is close to but not exactly the truth (default odometry error) */
	double dx = od.pose.x - (t.x - w->start.x);
	assert_true(fabs(dx) < 0.1 && dx != 0.0);
	assert_true(od.v_mps > 0.4);
	/* quick stop: drives leave operation, speed decays fast */
	assert_int_equal(base_quick_stop(&b), NBV_OK);
	for (int k = 0; k < 20; k++)
		base_read_odom(&b, &od, 100);
	assert_true(sim_base_model(s)->v_mps == 0.0);
	struct base_status st;
	assert_int_equal(base_status(&b, &st), NBV_OK);
	assert_false(st.enabled);
	assert_true(st.quick_stopped);
	assert_int_equal(base_set_velocity(&b, 0.1, 0.0), NBV_ESTATE);
	assert_int_equal(base_enable(&b), NBV_OK);
	assert_int_equal(base_set_velocity(&b, 0.1, 0.0), NBV_OK);
	assert_int_equal(base_stop(&b), NBV_OK);
	assert_int_equal(scanner_stop(&sc), NBV_OK);
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_ESTATE);
	assert_non_null(strstr(scanner_last_error(&sc), "before start"));
	sim_destroy(s);
	sim_world_free(w);
}

/* The in-process scan is the LMS model at the true pose. */
static void test_scan_is_truth(void **state)
{
	(void)state;
	struct sim_world *w = office();
	struct sim_config c;
	sim_config_default(&c);
	c.lms.noise_free = true;
	c.lms.res_deg = 0.5;
	c.use_start = true;
	c.start = pose_make(10.0, 5.0, 1.0);
	struct sim *s;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	struct scanner sc = sim_scanner(s);
	scanner_start(&sc);
	struct scan a, b;
	assert_int_equal(scanner_read(&sc, &a, 100), NBV_OK);
	assert_int_equal(sim_lms_scan(w, c.start, &c.lms, NULL, 0.0, &b), NBV_OK);
	assert_int_equal(a.n_beams, 361);
	assert_memory_equal(a.range_m, b.range_m, sizeof(a.range_m));
	assert_memory_equal(a.status, b.status, sizeof(a.status));
	/* moving the truth changes what is seen */
	assert_int_equal(sim_set_true_pose(s, pose_make(3.0, 5.0, 0.0)), NBV_OK);
	assert_int_equal(sim_set_true_pose(s, pose_make(-3.0, 5.0, 0.0)), NBV_EINVAL);
	assert_int_equal(scanner_read(&sc, &b, 100), NBV_OK);
	assert_memory_not_equal(a.range_m, b.range_m, sizeof(a.range_m));
	/* bad starts */
	sim_destroy(s);
	c.start = pose_make(1.4, 0.5, 0.0); /* inside a desk */
	assert_int_equal(sim_create(w, &c, &s), NBV_EINVAL);
	sim_world_free(w);
}

struct trace {
	struct pose2 odom[50];
	double range[10][SCAN_MAX_BEAMS];
	double cov;
};

static void scripted(const struct sim_world *w, uint64_t seed, struct trace *tr)
{
	struct sim_config c;
	sim_config_default(&c);
	c.seed = seed;
	struct sim *s;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	struct scanner sc = sim_scanner(s);
	struct base b = sim_base(s);
	scanner_start(&sc);
	base_enable(&b);
	memset(tr, 0, sizeof(*tr));
	int ns = 0;
	for (int k = 0; k < 500; k++) {
		if (k % 100 == 0)
			base_set_velocity(&b, 0.4, k % 200 ? 0.3 : -0.2);
		struct base_odom od;
		assert_int_equal(base_read_odom(&b, &od, 20), NBV_OK);
		if (k % 10 == 0)
			tr->odom[k / 10] = od.pose;
		if (k % 50 == 0) {
			struct scan scan;
			assert_int_equal(scanner_read(&sc, &scan, 20), NBV_OK);
			memcpy(tr->range[ns++], scan.range_m, sizeof(scan.range_m));
		}
	}
	tr->cov = sim_coverage_fraction(s);
	sim_destroy(s);
}

/* Polls (timeout 0) get the scanner's stream: one scan per 75 Hz slot of the virtual
 * clock, not counted for coverage, without touching the noise of the scans at rest. */
static void test_streaming(void **state)
{
	(void)state;
	struct sim_world *w = office();
	struct sim_config c;
	sim_config_default(&c);
	struct sim *s, *s2;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	assert_int_equal(sim_create(w, &c, &s2), NBV_OK);
	struct scanner sc = sim_scanner(s), sc2 = sim_scanner(s2);
	struct base b = sim_base(s), b2 = sim_base(s2);
	assert_int_equal(scanner_start(&sc), NBV_OK);
	assert_int_equal(scanner_start(&sc2), NBV_OK);
	struct scan scan, scan2;
	struct base_odom od;
	/* 2 s of virtual time at 50 Hz control cycles: 150 slots of the 75 Hz rotation */
	unsigned got = 0;
	assert_int_equal(scanner_read(&sc, &scan, 0), NBV_OK);        /* slot 0 */
	assert_int_equal(scanner_read(&sc, &scan, 0), NBV_ETIMEDOUT); /* same slot: nothing new */
	for (int k = 0; k < 100; k++) {
		assert_int_equal(base_read_odom(&b, &od, 100), NBV_OK);
		assert_int_equal(base_read_odom(&b2, &od, 100), NBV_OK);
		got += scanner_read(&sc, &scan, 0) == NBV_OK;
	}
	assert_int_equal(got, 100); /* one per cycle: every cycle enters a new slot */
	assert_int_equal(sim_scans_streamed(s), 101);
	assert_int_equal(sim_scans_taken(s), 0); /* the stream is not coverage */
	assert_true(sim_coverage_fraction(s) == 0.0);
	/* a blocking read after streaming is the same scan as without streaming */
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_OK);
	assert_int_equal(scanner_read(&sc2, &scan2, 100), NBV_OK);
	assert_memory_equal(scan.range_m, scan2.range_m, sizeof scan.range_m);
	assert_true(sim_coverage_fraction(s) > 0.0);
	sim_destroy(s);
	sim_destroy(s2);
	sim_world_free(w);
}

static void test_determinism(void **state)
{
	(void)state;
	struct sim_world *w = office();
	static struct trace a, b, c;
	scripted(w, 5, &a);
	scripted(w, 5, &b);
	scripted(w, 6, &c);
	assert_memory_equal(&a, &b, sizeof(a));
	assert_memory_not_equal(a.odom, c.odom, sizeof(a.odom));
	assert_memory_not_equal(a.range, c.range, sizeof(a.range));
	assert_true(a.cov > 0.05 && a.cov < 1.0);
	sim_world_free(w);
}

static void test_coverage_and_faults(void **state)
{
	(void)state;
	struct sim_world *w = office();
	struct sim_config c;
	sim_config_default(&c);
	struct sim *s;
	assert_int_equal(sim_create(w, &c, &s), NBV_OK);
	struct scanner sc = sim_scanner(s);
	struct base b = sim_base(s);
	scanner_start(&sc);
	assert_true(sim_coverage_fraction(s) == 0.0);
	struct scan scan;
	scanner_read(&sc, &scan, 100);
	double c1 = sim_coverage_fraction(s);
	assert_true(c1 > 0.0);
	/* turning round and scanning again sees more */
	sim_set_true_pose(s, pose_make(w->start.x, w->start.y, GEOM_PI));
	scanner_read(&sc, &scan, 100);
	assert_true(sim_coverage_fraction(s) > c1);
	/* injected faults: exactly n failures, then normal */
	sim_fail_scanner(s, 2, NBV_ETIMEDOUT);
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_ETIMEDOUT);
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_ETIMEDOUT);
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_OK);
	struct base_odom od;
	sim_fail_odom(s, 3, NBV_ETIMEDOUT);
	double t0 = sim_time_s(s);
	for (int k = 0; k < 3; k++)
		assert_int_equal(base_read_odom(&b, &od, 0), NBV_ETIMEDOUT);
	struct base_status hb;
	base_status(&b, &hb);
	assert_int_equal(hb.heartbeat_age_ms, 60);
	assert_int_equal(base_read_odom(&b, &od, 0), NBV_OK);
	assert_true(fabs(od.t_s - (t0 + 0.08)) < 1e-9); /* time went on meanwhile */
	base_status(&b, &hb);
	assert_int_equal(hb.heartbeat_age_ms, 0);
	/* a drive fault refuses enable */
	base_enable(&b);
	sim_base_fault(s, 0x2310);
	struct base_status st;
	base_status(&b, &st);
	assert_true(st.fault && !st.enabled && st.fault_code == 0x2310);
	assert_int_equal(base_enable(&b), NBV_EFAULT);
	sim_base_fault(s, 0);
	assert_int_equal(base_enable(&b), NBV_OK);
	/* raw codes for the wire emulator, in the variant it configures */
	uint16_t codes[SCAN_MAX_BEAMS];
	assert_int_equal(sim_scan_codes(s, codes), 181);
	struct sim_lms_params lp = sim_config_of(s)->lms;
	lp.fov_deg = 100;
	lp.res_deg = 0.25;
	assert_int_equal(sim_set_lms_params(s, &lp), NBV_OK);
	assert_int_equal(sim_scan_codes(s, codes), 401);
	assert_int_equal(scanner_read(&sc, &scan, 100), NBV_OK);
	assert_int_equal(scan.n_beams, 401);
	lp.res_deg = 0.3;
	assert_int_equal(sim_set_lms_params(s, &lp), NBV_EINVAL);
	assert_int_equal(sim_scan_codes(s, codes), 401);
	sim_destroy(s);
	sim_world_free(w);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_interfaces),          cmocka_unit_test(test_scan_is_truth),
		cmocka_unit_test(test_streaming),           cmocka_unit_test(test_determinism),
		cmocka_unit_test(test_coverage_and_faults),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
