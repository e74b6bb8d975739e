/*
 * The scanner guard of the robot's base (firmware/hwdev.h) on a simulated clock: its
 * verdict is a pure function of the last scan's arrival, the reader thread's last
 * return from the driver and now, so a late reader and a silent scanner can be told
 * apart without threads or wall-clock time. Watch time 150 ms (HWDEV_SCAN_WATCH_MIN_MS).
 * And the cycle thread's retry pause after failed cycles (bus-off): bounded, no busy loop.
 * And the real-time request of a safety thread where the system refuses it: one clear
 * line on stderr, the thread goes on at normal priority (a child without the right).
 */
#include <pthread.h>
#include <sched.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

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

/*
 * Eyes-open driving: the mission polls the scanner with a zero timeout at its 50 Hz
 * cycle while the reader thread delivers at 75 Hz (simulated clock). Every poll that
 * follows a new scan gets the latest one, none twice; a poll with nothing new gets
 * nothing (NBV_ETIMEDOUT). Before, a zero-timeout read wanted a scan completed after
 * the call, which a poll never sees: the move watch drove without a single scan.
 */
static void test_poll_takes_latest_scan(void **state)
{
	(void)state;
	/* the reader has delivered 3 scans, none read: a poll takes the latest (3) */
	assert_int_equal(hwdev_scan_want(3, 0, 0), 3);
	/* all handed out: nothing for a poll (want > seq), a waiting read wants scan 4 */
	assert_true(hwdev_scan_want(3, 3, 0) > 3);
	assert_int_equal(hwdev_scan_want(3, 3, 200), 4);
	/* a waiting read never takes an old scan, handed out or not */
	assert_int_equal(hwdev_scan_want(3, 0, 200), 4);
	/* nothing delivered yet */
	assert_true(hwdev_scan_want(0, 0, 0) > 0);

	uint64_t seq = 0, handed = 0;
	unsigned got = 0, polls = 0;
	const double scan_dt = 1.0 / 75.0, poll_dt = 1.0 / 50.0;
	double next_scan = scan_dt;
	for (double t = poll_dt; t < 2.0; t += poll_dt, polls++) {
		while (next_scan <= t) {
			seq++;
			next_scan += scan_dt;
		}
		uint64_t want = hwdev_scan_want(seq, handed, 0);
		if (seq >= want) {
			assert_true(seq > handed); /* never the same scan twice */
			handed = seq;
			got++;
		}
	}
	/* 75 Hz scans, 50 Hz polls: a new scan before every poll */
	assert_int_equal(got, polls);
	/* polls faster than scans (a 200 Hz cycle): one scan per scan period, no repeats */
	seq = handed = 0;
	got = 0;
	for (unsigned k = 1; k <= 400; k++) {
		if (k % 3 == 0)
			seq++; /* a scan every 3rd poll */
		if (seq >= hwdev_scan_want(seq, handed, 0)) {
			handed = seq;
			got++;
		}
	}
	assert_int_equal(got, 133);
}

/*
 * A waiting read past its deadline (2 s at 10.0 s): the reader came back after the
 * deadline with nothing -> it fails; the reader is still inside the driver (a bring-up
 * after a reset since 9.4 s) -> it waits, but not beyond the deadline + the timeout.
 */
static void test_read_waits_for_reader_in_bringup(void **state)
{
	(void)state;
	assert_true(hwdev_read_expired(10.0, 10.03, 10.03, 2000));  /* came back empty */
	assert_false(hwdev_read_expired(10.0, 9.4, 10.5, 2000));    /* inside a bring-up */
	assert_false(hwdev_read_expired(10.0, 9.4, 11.999, 2000));  /* ... still */
	assert_true(hwdev_read_expired(10.0, 9.4, 12.0, 2000));     /* bounded */
	assert_false(hwdev_read_expired(10.0, 9.99, 10.001, 2000)); /* its next return is due */
}

/*
 * SCHED_FIFO not permitted: a child process without the right (RLIMIT_RTPRIO 0 and, when
 * the test runs as root, an unprivileged uid, which drops CAP_SYS_NICE; RLIMIT_MEMLOCK 0
 * so its mlockall fails fast instead of locking the test's memory) asks for priority 10.
 * Asserted: the one line naming the thread, the priority and the unit's setting, and the
 * thread still runs, at normal priority. Deterministic: no timing involved.
 */
static void test_rt_not_permitted(void **state)
{
	(void)state;
	int fd[2];
	assert_int_equal(pipe(fd), 0);
	pid_t pid = fork();
	assert_true(pid >= 0);
	if (pid == 0) {
		struct rlimit zero = {0, 0};
		(void)setrlimit(RLIMIT_RTPRIO, &zero);
		(void)setrlimit(RLIMIT_MEMLOCK, &zero);
		if (geteuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0))
			_exit(10);
		if (dup2(fd[1], 2) < 0)
			_exit(11);
		close(fd[0]);
		hwdev_rt_thread("test", 10);
		int policy = -1;
		struct sched_param sp;
		if (pthread_getschedparam(pthread_self(), &policy, &sp) != 0)
			_exit(12);
		_exit(policy == SCHED_OTHER ? 0 : 13);
	}
	close(fd[1]);
	char out[1024];
	size_t n = 0;
	for (int i = 0; i < 64 && n + 1 < sizeof out; i++) {
		ssize_t k = read(fd[0], out + n, sizeof out - 1 - n);
		if (k <= 0)
			break;
		n += (size_t)k;
	}
	out[n] = '\0';
	close(fd[0]);
	int st = 0;
	assert_int_equal(waitpid(pid, &st, 0), pid);
	print_message("child said: %s", out);
	assert_true(WIFEXITED(st));
	assert_int_equal(WEXITSTATUS(st), 0); /* it went on, at SCHED_OTHER */
	assert_non_null(strstr(out, "nbvmap: test thread: SCHED_FIFO priority 10 not permitted"));
	assert_non_null(strstr(out, "normal priority (LimitRTPRIO in nbvmap.service)"));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_fresh_scans),
		cmocka_unit_test(test_late_reader_not_a_silent_scanner),
		cmocka_unit_test(test_silent_scanner),
		cmocka_unit_test(test_failure_backoff),
		cmocka_unit_test(test_poll_takes_latest_scan),
		cmocka_unit_test(test_rt_not_permitted),
		cmocka_unit_test(test_read_waits_for_reader_in_bringup),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
