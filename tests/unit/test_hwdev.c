/*
 * The scanner guard of the robot's base (firmware/hwdev.h) on a simulated clock: its
 * verdict is a pure function of the last scan's arrival, the reader thread's last
 * return from the driver and now, so a late reader and a silent scanner can be told
 * apart without threads or wall-clock time. Watch time 150 ms (HWDEV_SCAN_WATCH_MIN_MS).
 * And the cycle thread's retry pause after failed cycles (bus-off): bounded, no busy loop.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "firmware/hwdev.h"

#define W HWDEV_SCAN_WATCH_MIN_MS

static void test_fresh_scans(void **state)
{
	(void)state;
	/* Scans every 13 ms, the reader keeps coming back: never stale. */
	for (double t = 0.0; t < 2.0; t += 0.013)
		assert_false(hwdev_scan_stale(t, t, t + 0.012, W));
}

static void test_late_reader_not_a_silent_scanner(void **state)
{
	(void)state;
	/* The reader was not scheduled for 280 ms (the machine is loaded): the last scan
	 * is 280 ms old, but nobody has looked since; no verdict yet. */
	assert_false(hwdev_scan_stale(1.000, 1.000, 1.280, W));
	/* It wakes, finds the scans that came meanwhile: fresh again. */
	assert_false(hwdev_scan_stale(1.281, 1.281, 1.282, W));
	/* ... but a reader gone for longer than watch + HWDEV_READER_LATE_MS is a failed
	 * scanner: the guard never drives blind for long. */
	double late = (W + HWDEV_READER_LATE_MS) * 1e-3;
	assert_false(hwdev_scan_stale(1.000, 1.000, 1.000 + late - 0.001, W));
	assert_true(hwdev_scan_stale(1.000, 1.000, 1.000 + late + 0.001, W));
}

static void test_silent_scanner(void **state)
{
	(void)state;
	/* The reader came back empty-handed 151 ms after the last scan: stale, whenever the
	 * guard looks, late or not. */
	assert_true(hwdev_scan_stale(1.000, 1.151, 1.152, W));
	assert_true(hwdev_scan_stale(1.000, 1.151, 1.500, W));
	/* 149 ms: not yet. */
	assert_false(hwdev_scan_stale(1.000, 1.149, 1.150, W));
}

/* Bus-off for good: the cycle thread retries at a bounded, falling rate (issue: 35 000
 * refused frames in 1.4 s before), never spinning; 50 Hz cycle. */
static void test_failure_backoff(void **state)
{
	(void)state;
	double period = 0.020;
	assert_true(hwdev_fail_backoff_s(period, 1) == period);
	assert_true(hwdev_fail_backoff_s(period, 2) == 2 * period);
	assert_true(hwdev_fail_backoff_s(period, 1000) == HWDEV_FAIL_BACKOFF_MAX_MS * 1e-3);
	unsigned retries = 0;
	double t = 0.0;
	for (unsigned streak = 1; t < 1.4; streak++, retries++)
		t += hwdev_fail_backoff_s(period, streak);
	assert_true(retries <= 8);
	/* and over a minute, about one a second */
	for (unsigned streak = retries + 1; t < 61.4; streak++, retries++)
		t += hwdev_fail_backoff_s(period, streak);
	assert_true(retries <= 8 + 61);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_fresh_scans),
		cmocka_unit_test(test_late_reader_not_a_silent_scanner),
		cmocka_unit_test(test_silent_scanner),
		cmocka_unit_test(test_failure_backoff),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
