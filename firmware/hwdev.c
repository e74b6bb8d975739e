/* The mission's real devices: LMS reader thread, Robuter cycle thread, guards (hwdev.h). */
#include "firmware/hwdev.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "core/nbv_err.h"
#include "drivers/canlink.h"
#include "drivers/lms.h"
#include "drivers/robuter.h"
#include "drivers/rt_mutex.h"
#include "drivers/serlink.h"
#include "firmware/motion.h"

#define HWDEV_READ_SLICE_MS 100u /* reader thread: one driver read (a stop is seen this fast) */
#define HWDEV_ERR_LEN       (SERLINK_NOTE_LEN + 80u)

static void errf(char *err, size_t len, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void errf(char *err, size_t len, const char *fmt, ...)
{
	if (!err || !len)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err, len, fmt, ap);
	va_end(ap);
}

static double mono_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static struct timespec abs_time(double t_s)
{
	struct timespec ts;
	ts.tv_sec = (time_t)floor(t_s);
	ts.tv_nsec = (long)((t_s - floor(t_s)) * 1e9);
	if (ts.tv_nsec >= 1000000000L) {
		ts.tv_sec++;
		ts.tv_nsec -= 1000000000L;
	}
	return ts;
}

/* A condition variable on CLOCK_MONOTONIC (wall-clock steps must not stretch waits). */
static int cond_init(pthread_cond_t *cv)
{
	pthread_condattr_t a;
	if (pthread_condattr_init(&a))
		return NBV_EIO;
	int rc = pthread_condattr_setclock(&a, CLOCK_MONOTONIC) || pthread_cond_init(cv, &a);
	pthread_condattr_destroy(&a);
	return rc ? NBV_EIO : NBV_OK;
}

/* Helper threads leave SIGINT/SIGTERM to the main thread (the mission polls its flag). */
static int spawn(pthread_t *th, void *(*fn)(void *), void *arg)
{
	sigset_t all, old;
	sigemptyset(&all);
	sigaddset(&all, SIGINT);
	sigaddset(&all, SIGTERM);
	pthread_sigmask(SIG_BLOCK, &all, &old);
	int rc = pthread_create(th, NULL, fn, arg);
	pthread_sigmask(SIG_SETMASK, &old, NULL);
	return rc ? NBV_EIO : NBV_OK;
}

/*
 * A sanitizer build reserves terabytes of shadow address space: mlockall(MCL_CURRENT)
 * there would try to fault it all in (fails or takes minutes, and eats the machine's
 * memory). Sanitizer builds are test builds, not deployments: they skip the lock.
 */
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define HWDEV_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer)
#define HWDEV_SANITIZED 1
#elif __has_feature(thread_sanitizer)
#define HWDEV_SANITIZED 1
#endif
#endif
#ifndef HWDEV_SANITIZED
#define HWDEV_SANITIZED 0
#endif

void hwdev_rt_thread(const char *name, int prio)
{
	if (prio <= 0)
		return;
	static atomic_bool locked;
	if (!atomic_exchange(&locked, true) && !HWDEV_SANITIZED &&
	    mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
		fprintf(stderr,
			"nbvmap: mlockall failed (%s): memory stays pageable (LimitMEMLOCK in "
			"nbvmap.service)\n",
			strerror(errno));
	struct sched_param sp;
	memset(&sp, 0, sizeof sp);
	sp.sched_priority = prio;
	int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
	if (e != 0)
		fprintf(stderr,
			"nbvmap: %s thread: SCHED_FIFO priority %d not permitted (%s); it runs "
			"at normal priority (LimitRTPRIO in nbvmap.service)\n",
			name, prio, strerror(e));
}

static void sleep_until(double t_s);

/* ==== scanner ========================================================================== */

struct hwdev_lms {
	struct serlink_port port;
	bool port_open;
	struct lms_dev dev;
	struct lms_params prm;
	struct scanner_info info; /* as configured at start */
	pthread_t th;
	atomic_bool th_started; /* read by the base's guard */
	atomic_bool run;
	struct scan tmp;    /* the reader thread's workspace */
	pthread_mutex_t mu; /* guards everything below */
	pthread_cond_t cv;
	struct scan latest;
	uint64_t seq;    /* scans delivered by the driver */
	uint64_t handed; /* the number of the last scan read() handed out */
	double latest_s; /* when the last one arrived (monotonic: its read time) */
	double polled_s; /* when the reader last came back from the driver (any result) */
	int fatal;       /* the error that ended the reader, 0 while it runs */
	bool up_done;    /* the reader's bring-up has ended (up_rc: its result) */
	int up_rc;
	uint32_t watch_ms;
	uint32_t slice_ms; /* one driver read of the reader thread */
	int rt_prio;       /* SCHED_FIFO priority of the reader thread, 0 = normal */
	char err[HWDEV_ERR_LEN];
	char text[HWDEV_ERR_LEN]; /* last_error() copy for the mission thread */
};

static void lms_log(void *ctx, const char *line)
{
	(void)ctx;
	fprintf(stderr, "nbvmap: %s\n", line);
}

static void *lms_reader(void *arg)
{
	struct hwdev_lms *l = arg;
	hwdev_rt_thread("scanner reader", l->rt_prio);
	/* The bring-up runs here, at the reader's priority, not on the mission thread: at
	 * 500 kBd the driver paces its request bytes 60 us apart and the device cuts a
	 * request at a silence of LMS_INTERBYTE_MS, so a thread preempted mid-request by
	 * other work loses it (measured: bring-ups failing on a loaded machine). */
	int up = lms_bringup(&l->dev);
	if (up == NBV_OK)
		(void)lms_info(&l->dev, &l->info);
	pthread_mutex_lock(&l->mu);
	l->up_rc = up;
	l->up_done = true;
	if (up != NBV_OK)
		snprintf(l->err, sizeof l->err, "%s", lms_last_error(&l->dev));
	else
		l->latest_s = l->polled_s = mono_s();
	pthread_cond_broadcast(&l->cv);
	pthread_mutex_unlock(&l->mu);
	if (up != NBV_OK)
		return NULL;
	unsigned restarts = 0;            /* failed bring-ups in a row */
	char why[HWDEV_ERR_LEN / 2] = ""; /* the last failed read's or bring-up's reason */
	while (l->run) {
		int rc = lms_read_scan(&l->dev, &l->tmp, l->slice_ms);
		if (rc == NBV_ESTATE && restarts < HWDEV_LMS_RESTARTS) {
			/* The driver's bring-up after a reset failed (the device was still
			 * booting, a garbled reply): try again, a bounded number of times. */
			restarts++;
			fprintf(stderr,
				"nbvmap: lms: bring-up after a reset failed (%s); retry %u of %u\n",
				why[0] ? why : lms_last_error(&l->dev), restarts,
				HWDEV_LMS_RESTARTS);
			if (lms_bringup(&l->dev) == NBV_OK) {
				restarts = 0;
				why[0] = '\0';
			} else {
				snprintf(why, sizeof why, "%s", lms_last_error(&l->dev));
				sleep_until(mono_s() + HWDEV_LMS_RESTART_PAUSE_MS * 1e-3);
			}
			pthread_mutex_lock(&l->mu);
			l->polled_s = mono_s();
			pthread_cond_broadcast(&l->cv);
			pthread_mutex_unlock(&l->mu);
			continue;
		}
		if (rc == NBV_OK)
			restarts = 0;
		double t = mono_s();
		pthread_mutex_lock(&l->mu);
		l->polled_s = t;
		pthread_cond_broadcast(&l->cv); /* a read past its deadline waits for this */
		if (rc == NBV_OK) {
			l->latest = l->tmp;
			l->seq++;
			l->latest_s = t;
		} else if (rc == NBV_ETIMEDOUT || rc == NBV_EPROTO || rc == NBV_EFAULT ||
			   rc == NBV_EUNSUP) {
			/* Silence, a refused or garbled bring-up: the driver tries again on the
			 * next read (stall recovery); the guard sees the scans' age meanwhile. */
			snprintf(l->err, sizeof l->err, "%s", lms_last_error(&l->dev));
			snprintf(why, sizeof why, "%s", lms_last_error(&l->dev));
		} else if (rc == NBV_ESTATE) {
			/* The last retry failed too: the scanner is lost, and why. */
			l->fatal = NBV_EIO;
			snprintf(
				l->err, sizeof l->err,
				"scanner lost: its bring-up after a reset failed %u times in a row "
				"(%u retries, %u ms apart): %.400s",
				HWDEV_LMS_RESTARTS + 1u, HWDEV_LMS_RESTARTS,
				HWDEV_LMS_RESTART_PAUSE_MS, why[0] ? why : lms_last_error(&l->dev));
			pthread_cond_broadcast(&l->cv);
			pthread_mutex_unlock(&l->mu);
			break;
		} else {
			l->fatal = rc;
			snprintf(l->err, sizeof l->err, "scanner lost: %s (%.560s)",
				 nbv_strerror(rc), lms_last_error(&l->dev));
			pthread_cond_broadcast(&l->cv);
			pthread_mutex_unlock(&l->mu);
			break;
		}
		pthread_mutex_unlock(&l->mu);
	}
	return NULL;
}

static void lms_stop_reader(struct hwdev_lms *l)
{
	if (!l->th_started)
		return;
	l->run = false;
	pthread_join(l->th, NULL);
	l->th_started = false;
}

static int lsc_start(void *ctx)
{
	struct hwdev_lms *l = ctx;
	lms_stop_reader(l);
	pthread_mutex_lock(&l->mu);
	l->fatal = 0;
	l->up_done = false;
	l->err[0] = '\0';
	pthread_mutex_unlock(&l->mu);
	l->run = true;
	int rc = spawn(&l->th, lms_reader, l);
	if (rc != NBV_OK) {
		l->run = false;
		snprintf(l->err, sizeof l->err, "lms: cannot start the reader thread");
		return rc;
	}
	/* The reader brings the device up first (bounded by the driver's timeouts). */
	pthread_mutex_lock(&l->mu);
	while (!l->up_done)
		pthread_cond_wait(&l->cv, &l->mu);
	rc = l->up_rc;
	pthread_mutex_unlock(&l->mu);
	if (rc != NBV_OK) {
		l->run = false;
		pthread_join(l->th, NULL);
		return rc;
	}
	l->th_started = true;
	return NBV_OK;
}

bool hwdev_read_expired(double deadline_s, double polled_s, double now_s, uint32_t timeout_ms)
{
	return polled_s >= deadline_s || now_s >= deadline_s + timeout_ms * 1e-3;
}

uint64_t hwdev_scan_want(uint64_t seq, uint64_t handed, uint32_t timeout_ms)
{
	if (timeout_ms == 0)
		return handed < seq ? seq : seq + 1; /* the latest one, if not handed out yet */
	return seq + 1;
}

static int lsc_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	struct hwdev_lms *l = ctx;
	if (!out)
		return NBV_EINVAL;
	if (!l->th_started) {
		snprintf(l->text, sizeof l->text, "lms: not started");
		return NBV_ESTATE;
	}
	double deadline = mono_s() + timeout_ms * 1e-3;
	struct timespec dl = abs_time(deadline);
	pthread_mutex_lock(&l->mu);
	uint64_t want = hwdev_scan_want(l->seq, l->handed, timeout_ms);
	int rc = NBV_OK;
	while (timeout_ms > 0 && l->seq < want && !l->fatal) {
		(void)pthread_cond_timedwait(&l->cv, &l->mu, &dl);
		double now = mono_s();
		if (l->seq >= want || l->fatal || now < deadline)
			continue;
		/* Judged on evidence, as the guard (hwdev_scan_stale): no scan by the deadline
		 * counts once the reader has come back from the driver after it with none. A
		 * reader still inside the driver (a bring-up after a reset, bounded by the
		 * driver's timeouts) is waited for, up to timeout_ms more (it signals every
		 * return); the base's guard does not wait meanwhile. */
		if (hwdev_read_expired(deadline, l->polled_s, now, timeout_ms))
			break;
		dl = abs_time(deadline + timeout_ms * 1e-3);
	}
	if (l->seq >= want) {
		*out = l->latest;
		l->handed = l->seq;
	} else if (l->fatal) {
		rc = l->fatal;
		snprintf(l->text, sizeof l->text, "%s", l->err);
	} else if (timeout_ms == 0) {
		rc = NBV_ETIMEDOUT;
		snprintf(l->text, sizeof l->text, "lms: no new scan yet");
	} else {
		rc = NBV_ETIMEDOUT;
		snprintf(l->text, sizeof l->text, "lms: no scan within %u ms%s%.500s", timeout_ms,
			 l->err[0] ? ": " : "", l->err);
	}
	pthread_mutex_unlock(&l->mu);
	return rc;
}

static int lsc_stop(void *ctx)
{
	struct hwdev_lms *l = ctx;
	bool was = l->th_started;
	lms_stop_reader(l);
	if (!was || l->fatal)
		return NBV_OK; /* nothing to tell a device that is gone */
	return lms_shutdown(&l->dev);
}

static int lsc_info(void *ctx, struct scanner_info *out)
{
	struct hwdev_lms *l = ctx;
	if (!out)
		return NBV_EINVAL;
	if (!l->info.n_beams)
		return NBV_ESTATE;
	*out = l->info;
	return NBV_OK;
}

static const char *lsc_last_error(void *ctx)
{
	struct hwdev_lms *l = ctx;
	if (!l->text[0]) {
		pthread_mutex_lock(&l->mu);
		snprintf(l->text, sizeof l->text, "%s", l->err);
		pthread_mutex_unlock(&l->mu);
	}
	return l->text;
}

static const struct scanner_ops lms_ops = {
	.start = lsc_start,
	.read = lsc_read,
	.stop = lsc_stop,
	.info = lsc_info,
	.last_error = lsc_last_error,
};

bool hwdev_scan_stale(double latest_s, double polled_s, double now_s, uint32_t watch_ms)
{
	double watch = watch_ms * 1e-3;
	/* Evidence from a running reader: it came back from the driver with nothing for
	 * longer than the watch time. */
	if (polled_s - latest_s > watch)
		return true;
	/* No evidence because the reader itself has not come back: a late thread is not a
	 * silent scanner, but only for HWDEV_READER_LATE_MS beyond the watch time. */
	return now_s - latest_s > watch && now_s - polled_s > watch + HWDEV_READER_LATE_MS * 1e-3;
}

/* Scanner health for the guard: NBV_OK, or the failure with its reason in why. */
static int lms_health(struct hwdev_lms *l, char *why, size_t why_len)
{
	int rc = NBV_OK;
	pthread_mutex_lock(&l->mu);
	double now = mono_s();
	double age_ms = 1e3 * (now - l->latest_s);
	if (!l->th_started) {
		rc = NBV_ESTATE;
		errf(why, why_len, "scanner not started");
	} else if (l->fatal) {
		rc = l->fatal;
		errf(why, why_len, "%s", l->err);
	} else if (hwdev_scan_stale(l->latest_s, l->polled_s, now, l->watch_ms)) {
		rc = NBV_ETIMEDOUT;
		errf(why, why_len, "no scan for %.0f ms (limit %u ms)%s%.400s", age_ms, l->watch_ms,
		     l->err[0] ? ": " : "", l->err);
	}
	pthread_mutex_unlock(&l->mu);
	return rc;
}

/* Scan period (ms) at the line rate and variant: the device's rotation or the line. */
static double scan_period_ms(unsigned baud, unsigned fov_deg, double res_deg)
{
	double beams = fov_deg / res_deg + 1.0;
	double frame_bytes = 2.0 * beams + 10.0;
	double line_ms = frame_bytes * 10.0 * 1e3 / (double)baud;
	double rot_ms = 13.32 * (res_deg == 1.0 ? 1.0 : res_deg == 0.5 ? 2.0 : 4.0);
	return line_ms > rot_ms ? line_ms : rot_ms;
}

int hwdev_lms_open(const struct nbv_config *c, struct hwdev_lms **out, struct scanner *sc,
		   char *err, size_t err_len)
{
	*out = NULL;
	struct hwdev_lms *l = calloc(1, sizeof *l);
	if (!l) {
		errf(err, err_len, "lms: out of memory");
		return NBV_EIO;
	}
	if (rt_mutex_init(&l->mu) || cond_init(&l->cv)) {
		free(l);
		errf(err, err_len, "lms: pthread");
		return NBV_EIO;
	}
	l->rt_prio = (int)c->rt_reader_prio;
	lms_params_default(&l->prm);
	l->prm.interbyte_ms = (uint32_t)c->lms_interbyte_ms;
	/* lms_baud 0: keep whatever rate the device is found at (detected first). */
	l->prm.baud = c->lms_baud ? (unsigned)c->lms_baud : 9600u;
	l->prm.fov_deg = (unsigned)c->lms_fov_deg;
	l->prm.res_deg = c->lms_res_deg;
	l->prm.unit = c->lms_unit == NBV_UNIT_CM ? LMS_UNIT_CM : LMS_UNIT_MM;
	l->prm.streaming = 1;
	/* A stream silent for 4 scan periods (or 150 ms) means trouble; the driver's own
	 * stall recovery gets twice that (its default 2 s suits 9600 Bd, 0.25 deg). */
	double per = scan_period_ms(c->lms_baud ? (unsigned)c->lms_baud : 9600u,
				    (unsigned)c->lms_fov_deg, c->lms_res_deg);
	double watch = fmax((double)HWDEV_SCAN_WATCH_MIN_MS, 4.0 * per);
	l->watch_ms = (uint32_t)ceil(watch);
	/* The reader reports back 4 times per watch time, so that a silence is proven
	 * (hwdev_scan_stale) within a quarter of the watch time after it is due. */
	l->slice_ms = (uint32_t)fmin((double)HWDEV_READ_SLICE_MS, fmax(10.0, watch / 4.0));
	l->prm.stall_ms = (uint32_t)ceil(fmax(2.0 * watch, 500.0));
	int rc = serlink_open(&l->port, c->lms, 9600, lms_log, NULL);
	if (rc != NBV_OK) {
		errf(err, err_len, "lms = %s: %s", c->lms, l->port.err);
		hwdev_lms_close(l);
		return rc;
	}
	l->port_open = true;
	if (!c->lms_baud) {
		struct lms_dev probe;
		rc = lms_init(&probe, l->port.link, &l->prm, lms_log, NULL);
		int rate = rc == NBV_OK ? lms_detect_baud(&probe) : rc;
		if (rate <= 0) {
			errf(err, err_len, "lms = %s: no answer at any rate: %s", c->lms,
			     lms_last_error(&probe));
			hwdev_lms_close(l);
			return rate < 0 ? rate : NBV_ETIMEDOUT;
		}
		l->prm.baud = (unsigned)rate;
	}
	rc = lms_init(&l->dev, l->port.link, &l->prm, lms_log, NULL);
	if (rc != NBV_OK) {
		errf(err, err_len, "lms = %s: bad [lms] settings (baud %u, fov %u, res %g)", c->lms,
		     l->prm.baud, l->prm.fov_deg, l->prm.res_deg);
		hwdev_lms_close(l);
		return rc;
	}
	*out = l;
	*sc = (struct scanner){&lms_ops, l};
	return NBV_OK;
}

void hwdev_lms_close(struct hwdev_lms *l)
{
	if (!l)
		return;
	lms_stop_reader(l);
	if (l->port_open)
		serlink_close(&l->port.link);
	pthread_cond_destroy(&l->cv);
	pthread_mutex_destroy(&l->mu);
	free(l);
}

/* ==== base ============================================================================= */

struct hwdev_base {
	struct canlink link;
	bool link_open;
	struct robuter r;
	struct hwdev_lms *guard;
	double sync_period_s;
	pthread_t th;
	bool th_started;
	atomic_bool run;
	pthread_mutex_t rmu; /* serialises every call into the driver */
	pthread_mutex_t mu;  /* guards the fields below */
	pthread_cond_t cv;
	struct base_odom od; /* last sample */
	uint64_t seq;        /* samples published */
	int pending;         /* first failure since the mission last read, 0 if none */
	char pending_err[HWDEV_ERR_LEN];
	struct base_status st; /* the driver's status after the last cycle (cycle thread) */
	int st_rc;
	int rt_prio;         /* SCHED_FIFO priority of the cycle thread, 0 = normal */
	double v_cmd, w_cmd; /* the mission's command */
	double t_alive_s;    /* the mission's last read_odom / set_velocity (monotonic) */
	unsigned waiting;    /* mission threads inside read_odom (alive, waiting for us) */
	bool enabled;        /* drives in operation as of the last cycle */
	bool en_done;        /* the cycle thread's first enable has ended (en_rc: result) */
	int en_rc;
	bool text_failure; /* text holds a failure handed to the mission (mission thread) */
	char text[HWDEV_ERR_LEN];
};

/* Keep the first failure for the mission's next read (mu held). */
static void note_failure(struct hwdev_base *hb, int rc, const char *msg)
{
	if (hb->pending)
		return;
	hb->pending = rc;
	snprintf(hb->pending_err, sizeof hb->pending_err, "%s", msg);
}

static void sleep_until(double t_s)
{
	struct timespec ts = abs_time(t_s);
	while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
	}
}

double hwdev_fail_backoff_s(double period_s, unsigned streak)
{
	double b = period_s;
	for (unsigned i = 1; i < streak && b < HWDEV_FAIL_BACKOFF_MAX_MS * 1e-3; i++)
		b *= 2.0;
	return fmin(b, HWDEV_FAIL_BACKOFF_MAX_MS * 1e-3);
}

/*
 * Keep the bus served for d_s without cycling (no SYNC, no RPDO): the controller's
 * heartbeat goes on, so the drives' consumer does not time out while we back off, and
 * their frames are taken in. One SYNC period per driver call (the lock is not held
 * longer); a dead link is not retried faster than that.
 */
static void serve_bus(struct hwdev_base *hb, double d_s)
{
	double end = mono_s() + d_s;
	for (unsigned k = 0; k < 100000u && hb->run; k++) {
		double left = end - mono_s();
		if (left <= 0)
			break;
		double slice = fmin(left, hb->sync_period_s);
		pthread_mutex_lock(&hb->rmu);
		int rc = canopen_wait(&hb->r.co, (uint32_t)ceil(slice * 1e3), NULL, NULL);
		pthread_mutex_unlock(&hb->rmu);
		if (rc != NBV_OK && rc != NBV_ETIMEDOUT)
			sleep_until(mono_s() + slice);
	}
}

static int enable_drives(struct hwdev_base *hb);

static void *base_cycler(void *arg)
{
	struct hwdev_base *hb = arg;
	struct base b = robuter_base(&hb->r);
	hwdev_rt_thread("base cycle", hb->rt_prio);
	/* The first enable runs here, at the cycle's priority: from the moment the drives'
	 * heartbeat consumer is configured the controller's heartbeat must not lapse for
	 * their consumer time (250 ms), which a mission thread preempted by other work
	 * mid-enable did not guarantee (measured: EMCY 0x8130 on a loaded machine). Later
	 * enables from the mission hold the driver lock, which this thread then waits
	 * for: priority inheritance (drivers/rt_mutex.h) lifts the mission meanwhile. */
	int first = enable_drives(hb);
	pthread_mutex_lock(&hb->mu);
	hb->en_rc = first;
	hb->en_done = true;
	pthread_cond_broadcast(&hb->cv);
	pthread_mutex_unlock(&hb->mu);
	if (first != NBV_OK)
		return NULL;
	/* One SYNC cycle per driver call: the driver lock is never held longer than one
	 * period, the guards below run every cycle even while feedback is missing, and the
	 * driver's own verdict on missing feedback (stale cycles, kept across calls) still
	 * comes. A cycle without a complete sample returns NBV_ETIMEDOUT and publishes
	 * nothing. */
	uint32_t cycle_ms = (uint32_t)ceil(1e3 * hb->sync_period_s);
	unsigned streak = 0; /* consecutive failed cycles */
	while (hb->run) {
		/* Wake just before the SYNC time: the command set meanwhile goes out with it.
		 * (enable and stop, in the mission's thread, move the SYNC time too.) */
		pthread_mutex_lock(&hb->rmu);
		double wake = hb->r.next_sync_s - HWDEV_SYNC_LEAD_MS * 1e-3;
		pthread_mutex_unlock(&hb->rmu);
		if (wake > mono_s())
			sleep_until(wake);
		pthread_mutex_lock(&hb->mu);
		/* The driver does not fill the sample on every failure: keep the last one. */
		struct base_odom od = hb->od;
		double v = hb->v_cmd, w = hb->w_cmd;
		bool commanded = v != 0.0 || w != 0.0;
		bool moving = fabs(hb->od.v_mps) >= MOTION_REST_MPS ||
			      fabs(hb->od.omega_radps) >= MOTION_REST_RADPS;
		/* A mission waiting in read_odom for this thread's sample is alive. */
		double silent_ms = hb->waiting ? 0.0 : 1e3 * (mono_s() - hb->t_alive_s);
		bool enabled = hb->enabled;
		pthread_mutex_unlock(&hb->mu);
		char why[HWDEV_ERR_LEN] = "";
		int safety = NBV_OK;
		if (commanded && silent_ms > HWDEV_CMD_TIMEOUT_MS) {
			safety = NBV_ESAFETY;
			snprintf(why, sizeof why,
				 "no command from the mission for %.0f ms while moving: quick stop",
				 silent_ms);
		} else if (hb->guard && enabled && (commanded || moving)) {
			/* Only while the drives are in operation: once quick-stopped the base
			 * is safe, and a mission waiting for standstill must get its samples. */
			char s[HWDEV_ERR_LEN - 80];
			if (lms_health(hb->guard, s, sizeof s) != NBV_OK) {
				safety = NBV_ESAFETY;
				snprintf(why, sizeof why,
					 "scanner failed while the base moves: %.500s; quick stop",
					 s);
			}
		}
		pthread_mutex_lock(&hb->rmu);
		if (safety != NBV_OK) {
			(void)base_quick_stop(&b);
			v = w = 0.0;
		}
		if (enabled)
			(void)base_set_velocity(&b, v, w);
		int rc = base_read_odom(&b, &od, cycle_ms);
		bool en = hb->r.enabled;
		char drv_err[sizeof hb->r.err];
		snprintf(drv_err, sizeof drv_err, "%s", hb->r.err);
		struct base_status bs;
		int st_rc = base_status(&b, &bs);
		pthread_mutex_unlock(&hb->rmu);

		bool incomplete = rc == NBV_ETIMEDOUT; /* no sample this cycle, no verdict */
		pthread_mutex_lock(&hb->mu);
		if (safety != NBV_OK) {
			hb->v_cmd = hb->w_cmd = 0.0;
			note_failure(hb, safety, why);
		}
		hb->st = bs;
		hb->st_rc = st_rc;
		hb->enabled = en;
		if (!incomplete) {
			hb->od = od;
			if (rc != NBV_OK)
				note_failure(hb, rc, drv_err);
			hb->seq++;
		}
		pthread_cond_broadcast(&hb->cv);
		pthread_mutex_unlock(&hb->mu);
		if (rc == NBV_OK || incomplete) {
			streak = 0;
			continue;
		}
		/* A failed cycle (bus-off, a dead link, a fault): report it once, keep the
		 * robot stopped, retry at a bounded, decreasing rate instead of spinning. */
		if (streak++ == 0)
			fprintf(stderr, "nbvmap: base: %s (retrying at most every %u ms)\n",
				drv_err, HWDEV_FAIL_BACKOFF_MAX_MS);
		serve_bus(hb, hwdev_fail_backoff_s(hb->sync_period_s, streak));
	}
	return NULL;
}

static void base_stop_cycler(struct hwdev_base *hb)
{
	if (!hb->th_started)
		return;
	hb->run = false;
	pthread_join(hb->th, NULL);
	hb->th_started = false;
}

/* base_enable under the driver lock; publishes the drives' state. */
static int enable_drives(struct hwdev_base *hb)
{
	struct base b = robuter_base(&hb->r);
	pthread_mutex_lock(&hb->rmu);
	int rc = base_enable(&b);
	bool en = hb->r.enabled;
	if (rc != NBV_OK)
		snprintf(hb->text, sizeof hb->text, "%s", hb->r.err);
	struct base_status bs;
	int st_rc = base_status(&b, &bs);
	pthread_mutex_unlock(&hb->rmu);
	pthread_mutex_lock(&hb->mu);
	hb->st = bs;
	hb->st_rc = st_rc;
	hb->enabled = en;
	hb->v_cmd = hb->w_cmd = 0.0;
	hb->pending = 0;
	hb->t_alive_s = mono_s();
	pthread_mutex_unlock(&hb->mu);
	return rc;
}

static int hb_enable(void *ctx)
{
	struct hwdev_base *hb = ctx;
	if (hb->th_started)
		return enable_drives(hb);
	pthread_mutex_lock(&hb->mu);
	hb->en_done = false;
	pthread_mutex_unlock(&hb->mu);
	hb->run = true;
	if (spawn(&hb->th, base_cycler, hb) != NBV_OK) {
		hb->run = false;
		snprintf(hb->text, sizeof hb->text, "base: cannot start the cycle thread");
		return NBV_EIO;
	}
	/* The cycle thread enables the drives first (bounded by the SDO timeouts). */
	pthread_mutex_lock(&hb->mu);
	while (!hb->en_done)
		pthread_cond_wait(&hb->cv, &hb->mu);
	int rc = hb->en_rc;
	pthread_mutex_unlock(&hb->mu);
	if (rc != NBV_OK) {
		hb->run = false;
		pthread_join(hb->th, NULL);
		return rc;
	}
	hb->th_started = true;
	return NBV_OK;
}

static int hb_set_velocity(void *ctx, double v_mps, double omega_radps)
{
	struct hwdev_base *hb = ctx;
	if (!isfinite(v_mps) || !isfinite(omega_radps))
		return NBV_EINVAL;
	int rc = NBV_OK;
	pthread_mutex_lock(&hb->mu);
	hb->t_alive_s = mono_s();
	hb->text_failure = false;
	if (hb->pending && (v_mps != 0.0 || omega_radps != 0.0)) {
		/* A failure the mission has not read yet: no new motion before it has. */
		rc = hb->pending;
		snprintf(hb->text, sizeof hb->text, "%s", hb->pending_err);
		hb->text_failure = true;
		hb->pending = 0;
	} else if (!hb->enabled && (v_mps != 0.0 || omega_radps != 0.0)) {
		rc = NBV_ESTATE;
		snprintf(hb->text, sizeof hb->text, "set_velocity: drives not enabled");
	} else {
		hb->v_cmd = v_mps;
		hb->w_cmd = omega_radps;
	}
	pthread_mutex_unlock(&hb->mu);
	return rc;
}

static int hb_read_odom(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	struct hwdev_base *hb = ctx;
	if (!out)
		return NBV_EINVAL;
	if (!hb->th_started) {
		snprintf(hb->text, sizeof hb->text, "read_odom: base not enabled");
		return NBV_ESTATE;
	}
	struct timespec dl = abs_time(mono_s() + timeout_ms * 1e-3);
	pthread_mutex_lock(&hb->mu);
	hb->t_alive_s = mono_s();
	hb->text_failure = false;
	uint64_t want = hb->seq + 1;
	int rc = NBV_OK;
	hb->waiting++;
	while (hb->seq < want && !hb->pending) {
		if (pthread_cond_timedwait(&hb->cv, &hb->mu, &dl) == ETIMEDOUT && hb->seq < want &&
		    !hb->pending) {
			rc = NBV_ETIMEDOUT;
			break;
		}
	}
	hb->waiting--;
	*out = hb->od;
	if (hb->pending) {
		rc = hb->pending;
		snprintf(hb->text, sizeof hb->text, "%s", hb->pending_err);
		hb->text_failure = true;
		hb->pending = 0;
	} else if (rc == NBV_ETIMEDOUT) {
		snprintf(hb->text, sizeof hb->text, "read_odom: no sample within %u ms",
			 timeout_ms);
	}
	hb->t_alive_s = mono_s();
	pthread_mutex_unlock(&hb->mu);
	return rc;
}

/*
 * Zero the commanded speed, then run a stop operation of the driver under its lock.
 * A quick stop takes the drives out of operation, so it also refreshes `enabled`.
 */
static int hb_halt(struct hwdev_base *hb, int (*op)(const struct base *), bool refresh_enabled)
{
	struct base b = robuter_base(&hb->r);
	pthread_mutex_lock(&hb->mu);
	hb->v_cmd = hb->w_cmd = 0.0;
	pthread_mutex_unlock(&hb->mu);
	pthread_mutex_lock(&hb->rmu);
	int rc = op(&b);
	if (rc != NBV_OK && hb->text_failure) {
		/* The stop that follows a failure just handed out (the mission stops the
		 * base after every failed read) fails for the same cause (a bus-off link
		 * refuses it): the cause stays first in the text the mission reports. */
		size_t k = strlen(hb->text);
		snprintf(hb->text + k, sizeof hb->text - k, "; then %s", hb->r.err);
		hb->text_failure = false;
	} else if (rc != NBV_OK) {
		snprintf(hb->text, sizeof hb->text, "%s", hb->r.err);
	}
	struct base_status bs;
	int st_rc = base_status(&b, &bs);
	pthread_mutex_lock(&hb->mu);
	hb->st = bs;
	hb->st_rc = st_rc;
	if (refresh_enabled)
		hb->enabled = hb->r.enabled;
	pthread_mutex_unlock(&hb->mu);
	pthread_mutex_unlock(&hb->rmu);
	return rc;
}

static int hb_stop(void *ctx)
{
	return hb_halt(ctx, base_stop, false);
}

static int hb_quick_stop(void *ctx)
{
	return hb_halt(ctx, base_quick_stop, true);
}

static int hb_status(void *ctx, struct base_status *out)
{
	struct hwdev_base *hb = ctx;
	if (hb->th_started) {
		/* The cycle thread's copy: no wait for the driver lock. */
		pthread_mutex_lock(&hb->mu);
		*out = hb->st;
		int rc = hb->st_rc;
		pthread_mutex_unlock(&hb->mu);
		return rc;
	}
	struct base b = robuter_base(&hb->r);
	pthread_mutex_lock(&hb->rmu);
	int rc = base_status(&b, out);
	pthread_mutex_unlock(&hb->rmu);
	return rc;
}

static const char *hb_last_error(void *ctx)
{
	struct hwdev_base *hb = ctx;
	return hb->text;
}

static const struct base_ops base_ops = {
	.enable = hb_enable,
	.set_velocity = hb_set_velocity,
	.read_odom = hb_read_odom,
	.stop = hb_stop,
	.quick_stop = hb_quick_stop,
	.status = hb_status,
	.last_error = hb_last_error,
};

int hwdev_base_open(const struct nbv_config *c, struct hwdev_lms *guard, struct hwdev_base **out,
		    struct base *b, char *err, size_t err_len)
{
	*out = NULL;
	struct robuter_config rc;
	robuter_default_config(&rc);
	rc.node_left = (uint8_t)c->can_left_node;
	rc.node_right = (uint8_t)c->can_right_node;
	rc.wheel_radius_m = c->wheel_radius_m;
	rc.track_m = c->track_m;
	rc.sync_hz = (double)c->sync_hz;
	rc.controller_node = (uint8_t)c->can_controller_node;
	rc.counts_per_rev = c->can_counts_per_rev;
	rc.gear_ratio = c->can_gear_ratio;
	rc.sign_left = (int)c->can_sign_left;
	rc.sign_right = (int)c->can_sign_right;
	rc.stale_cycles = (unsigned)c->can_stale_cycles;
	rc.sdo_timeout_ms = (uint32_t)c->can_sdo_timeout_ms;
	rc.controller_consumer_ms = (uint32_t)c->can_hb_timeout_ms;
	rc.drive_consumer_ms = (uint32_t)c->can_drive_hb_timeout_ms;
	rc.controller_hb_ms = (uint32_t)c->can_hb_period_ms;
	rc.drive_hb_ms = (uint32_t)c->can_drive_hb_period_ms;
	/* The drives' ramps and wheel speed limit must not be tighter than the controller's
	 * own (motion limits): the closed loop assumes the base follows its commands. */
	double half = c->track_m / 2.0;
	double wheel_acc = c->acc_max_mps2 + c->alpha_max_radps2 * half;
	double wheel_v = c->v_max_mps + c->omega_max_radps * half;
	rc.accel_mps2 = fmax(rc.accel_mps2, wheel_acc);
	rc.decel_mps2 = fmax(rc.decel_mps2, wheel_acc);
	rc.quick_stop_decel_mps2 = fmax(rc.quick_stop_decel_mps2, 2.0 * wheel_acc);
	rc.max_wheel_mps = fmax(rc.max_wheel_mps, wheel_v);
	char why[160];
	if (robuter_check_config(&rc, why, sizeof why) != NBV_OK) {
		errf(err, err_len, "can: bad [can] settings: %s", why);
		return NBV_EINVAL;
	}
	struct hwdev_base *hb = calloc(1, sizeof *hb);
	if (!hb) {
		errf(err, err_len, "can: out of memory");
		return NBV_EIO;
	}
	if (rt_mutex_init(&hb->rmu) || rt_mutex_init(&hb->mu) || cond_init(&hb->cv)) {
		free(hb);
		errf(err, err_len, "can: pthread");
		return NBV_EIO;
	}
	hb->guard = guard;
	hb->rt_prio = (int)c->rt_cycle_prio;
	hb->sync_period_s = 1.0 / rc.sync_hz;
	/* A bare interface name means SocketCAN (as `nbvmap base --config`). */
	char spec[CFG_STR_MAX + 16];
	if (strchr(c->can, ':'))
		snprintf(spec, sizeof spec, "%s", c->can);
	else
		snprintf(spec, sizeof spec, "socketcan:%s", c->can);
	char lerr[HWDEV_ERR_LEN];
	int r = canlink_open_spec(&hb->link, spec, lerr, sizeof lerr);
	if (r != NBV_OK) {
		errf(err, err_len, "can = %s: %s", spec, lerr);
		hwdev_base_close(hb);
		return r;
	}
	hb->link_open = true;
	r = robuter_init(&hb->r, hb->link, &rc, NULL, NULL);
	if (r != NBV_OK) {
		errf(err, err_len, "can = %s: %s", spec, hb->r.err);
		hwdev_base_close(hb);
		return r;
	}
	*out = hb;
	*b = (struct base){&base_ops, hb};
	return NBV_OK;
}

void hwdev_base_close(struct hwdev_base *hb)
{
	if (!hb)
		return;
	bool cycled = hb->th_started;
	base_stop_cycler(hb);
	if (cycled) {
		/* Leave the drives disabled rather than let their heartbeat consumer time out. */
		struct base b = robuter_base(&hb->r);
		(void)base_quick_stop(&b);
	}
	if (hb->link_open)
		canlink_free(&hb->link);
	pthread_cond_destroy(&hb->cv);
	pthread_mutex_destroy(&hb->mu);
	pthread_mutex_destroy(&hb->rmu);
	free(hb);
}
