/*
 * The mission's real devices (SPEC 3, 3.3): the LMS 2xx driver over a serial line and
 * the Robuter base over CAN, each behind the device interface the mission uses, each
 * with a thread of its own, and a guard that couples them.
 *
 * Scanner (hwdev_lms): the driver (drivers/lms.h) streams; a reader thread takes every
 * scan off the line as it comes, so the line never backs up while the mission drives
 * (a stream left unread would hand the mission a scan taken seconds earlier, and the
 * driver would take the silence for a stall). read() with a timeout returns the first
 * scan completed after the call, i.e. taken where the robot stands now; read() with a
 * zero timeout (the mission's poll while driving) returns at once the latest scan not
 * yet handed out, or NBV_ETIMEDOUT when there is none (hwdev_scan_want). The driver's own recovery
 * (CRC resync after garbage, a new bring-up after a reset or a stall) runs in that
 * thread, and a bring-up that fails is retried (HWDEV_LMS_RESTARTS); a hang-up, an I/O
 * error or the last failed retry ends it, and read() then fails with that error.
 *
 * Base (hwdev_base): the Robuter driver (drivers/robuter.h) cycles in a thread at the
 * SYNC rate (SYNC, RPDOs with the latest command, TPDOs, heartbeat), so the drives'
 * heartbeat consumer never times out while the mission computes or waits for a scan.
 * read_odom() waits for the next cycle's sample; set_velocity() stores the command the
 * next cycle sends. A failure in a cycle the mission did not wait for is kept and
 * returned by the next read_odom(): nothing fails silently.
 *
 * Safety (SPEC 3.3), checked by the cycle thread before every cycle:
 *   - command watchdog: a non-zero command that the mission has not renewed (by
 *     read_odom or set_velocity) for HWDEV_CMD_TIMEOUT_MS -> quick stop, NBV_ESAFETY;
 *     so a hung mission cannot keep the robot moving because the thread keeps cycling;
 *   - scanner guard: while the base moves or is commanded to, a scanner that failed
 *     (reader thread ended) or delivered nothing for the watch time (max(150 ms, 4 scan
 *     periods at the configured rate)) -> quick stop, NBV_ESAFETY: never drive blind.
 *     The silence is judged on arrival times (hwdev_scan_stale): the reader thread
 *     must have come back from the driver empty-handed for the watch time; a reader
 *     that was not scheduled is given HWDEV_READER_LATE_MS more before it counts as a
 *     failed scanner (so a loaded machine does not stop the robot, a hung reader does);
 *   - the driver's own checks (stale TPDOs, heartbeat loss, drive fault, bus-off) quick
 *     stop inside the cycle (robuter.h) and their error is returned as above.
 * Closing the base quick-stops the drives (they are left disabled, not timing out).
 *
 * Memory: everything is allocated by the open functions (start-up); nothing afterwards.
 */
#ifndef NBV_HWDEV_H
#define NBV_HWDEV_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "drivers/base.h"
#include "drivers/scanner.h"
#include "firmware/config.h"

#define HWDEV_CMD_TIMEOUT_MS    250u /* = the drives' heartbeat consumer time (robuter.h) */
#define HWDEV_SCAN_WATCH_MIN_MS 150u /* scanner guard: at least this (> 10 scans at 75 Hz) */
#define HWDEV_SYNC_LEAD_MS      2u   /* the cycle thread wakes this long before SYNC */
/* A scanner reader thread late by more than this beyond the watch time counts as a
 * failed scanner (the command watchdog's bound: what a hung mission may have). */
#define HWDEV_READER_LATE_MS HWDEV_CMD_TIMEOUT_MS
/* A failing base cycle (bus-off, dead link) is retried after one period, doubling while
 * it keeps failing, up to this: a bounded retry rate, not a busy loop. */
#define HWDEV_FAIL_BACKOFF_MAX_MS 1000u
/* A failed scanner bring-up after a reset is retried this often, this far apart, before
 * the scanner counts as lost (the reader thread ends, read() fails). */
#define HWDEV_LMS_RESTARTS         5u
#define HWDEV_LMS_RESTART_PAUSE_MS 200u

struct hwdev_lms;
struct hwdev_base;

/*
 * Open the LMS on c->lms with the [lms] settings (baud, fov, res, unit): the byte link
 * (libserialport, termios fallback with a note on stderr) and the driver; the device is
 * brought up by the scanner's start(). Returns NBV_OK with *out and the interface in
 * *sc, or the link's error with the reason in err.
 */
int hwdev_lms_open(const struct nbv_config *c, struct hwdev_lms **out, struct scanner *sc,
		   char *err, size_t err_len);
void hwdev_lms_close(struct hwdev_lms *l);

/*
 * Open the base on c->can (socketcan:IF | slcan:DEV[@bitrate] | candump:FILE; a bare
 * name is SocketCAN) with the [can] settings (node ids, wheel radius, track, SYNC rate)
 * and drive ramps that never limit the [motion] limits. guard (may be NULL) is the
 * scanner the base must not move without. Returns NBV_OK with *out and *b, or the
 * error with the reason in err.
 */
int hwdev_base_open(const struct nbv_config *c, struct hwdev_lms *guard, struct hwdev_base **out,
		    struct base *b, char *err, size_t err_len);
void hwdev_base_close(struct hwdev_base *hb);

/*
 * Real-time scheduling for the calling safety thread: SCHED_FIFO at prio (1..99; 0 =
 * leave it alone) and, once per process, mlockall. What the system does not permit
 * (no CAP_SYS_NICE / RLIMIT_RTPRIO, RLIMIT_MEMLOCK) is said in one line on stderr; the
 * thread then runs at normal priority.
 */
void hwdev_rt_thread(const char *name, int prio);

/*
 * The pause of the base's cycle thread after its streak-th failed cycle in a row (bus-off,
 * a dead link, a fault): one SYNC period, doubling, at most HWDEV_FAIL_BACKOFF_MAX_MS.
 * The robot stays stopped meanwhile (the drives were quick-stopped by the failure); the
 * bus is still served (the controller's heartbeat goes on, the drives' frames come in),
 * only the cycles (SYNC, RPDOs) pause.
 */
double hwdev_fail_backoff_s(double period_s, unsigned streak);

/*
 * The scanner guard's verdict, on explicit times (monotonic seconds; pure, for tests on
 * a simulated clock): latest_s = arrival of the last scan, polled_s = the reader's last
 * return from the driver. True (stale) when the reader came back with no scan for more
 * than watch_ms, or has not come back for watch_ms + HWDEV_READER_LATE_MS while the last
 * scan is older than watch_ms.
 */
bool hwdev_scan_stale(double latest_s, double polled_s, double now_s, uint32_t watch_ms);

/*
 * The scanner read()'s timeout (pure, for tests on a simulated clock): a waiting read
 * that has no scan at its deadline_s fails once the reader thread has come back from
 * the driver at or after the deadline (polled_s) with none, or at the latest timeout_ms
 * after the deadline (a reader still inside a bring-up after a reset is waited for that
 * long). True: the read fails now.
 */
bool hwdev_read_expired(double deadline_s, double polled_s, double now_s, uint32_t timeout_ms);

/*
 * The scanner read()'s rule (pure, for tests): the lowest scan number a read may hand
 * out, from seq = scans delivered by the driver so far (numbered 1..seq) and handed =
 * the number of the last one handed out. A zero-timeout read takes the latest scan not
 * yet handed out (handed + 1 .. seq; none when handed == seq); a waiting read takes the
 * first scan completed after the call (seq + 1).
 */
uint64_t hwdev_scan_want(uint64_t seq, uint64_t handed, uint32_t timeout_ms);

#endif
