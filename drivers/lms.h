/*
 * SICK LMS 2xx driver over a byte link (SPEC 3.1, reference/lms2xx.md 2.5-3.5).
 *
 * Command transactions: flush, send (paced per byte at 500 kBd), wait for ACK (06) or
 * NAK (15, then >= 30 ms and resend), up to LMS_TRIES tries; then wait for the response
 * code (request + 80h) or a logical NAK (92h) within the command's timeout (mode switch
 * 3 s, configuration write 15 s, others 1 s); a status byte of severity "error" or
 * worse fails the command.
 *
 * Bring-up (lms_bringup): optional power-on wait for the 90h telegram; baud detection
 * (20 25 probe at 9600, 38400, 19200, 500000); switch to the requested rate (A0 comes at
 * the old rate, then the host switches and confirms with 31); 3A type; 31 status;
 * 74 configuration; 3B variant if it differs; installation mode and 77 only when the
 * measuring mode, units or real-time-index flag must change (each 77 wears the
 * EPROM); then streaming (20 24) or polled (30 01) scans.
 *
 * The driver never prints: notes go to an optional log callback; the last error is
 * kept with its detail (lms_last_error). All state is in struct lms_dev (no allocation).
 */
#ifndef NBV_LMS_H
#define NBV_LMS_H

#include <stddef.h>
#include <stdint.h>

#include "core/scan.h"
#include "drivers/lms_proto.h"
#include "drivers/scanner.h"
#include "drivers/serlink.h"

#define LMS_TRIES           3u     /* sends per request (TL p.24: the LMS can miss one) */
#define LMS_ACK_TIMEOUT_MS  100u   /* TL: ACK within 60 ms; + margin for host scheduling */
#define LMS_NAK_WAIT_MS     30u    /* TL: wait >= 30 ms after a NAK */
#define LMS_REPLY_MS        1000u  /* default reply deadline (STB's 1 s) */
#define LMS_MODE_MS         3000u  /* 20h mode switch: up to 3 s (TL p.25) */
#define LMS_CONFIG_WRITE_MS 15000u /* 77h: up to 15 s (STB) */
#define LMS_SCAN_POLL_MS    500u   /* 30 01: <= 60 ms (0.25 deg) + margin, + line time */
#define LMS_BYTE_GAP_US     60u    /* pacing at 500 kBd: >= 55 us between bytes */
#define LMS_LATE_RESENDS    8u     /* 500 kBd: restarts of a request a late host may have cut */
#define LMS_N_RATES         4u

enum lms_unit { LMS_UNIT_CM = 0, LMS_UNIT_MM = 1 };

/* What the caller wants; lms_params_default() gives the values noted. */
struct lms_params {
	unsigned baud;               /* session rate: 9600, 19200, 38400, 500000 (38400) */
	unsigned fov_deg;            /* 100 or 180 (180) */
	double res_deg;              /* 1, 0.5, 0.25 (1) */
	uint8_t unit;                /* enum lms_unit (mm) */
	uint8_t meas_mode;           /* config D (0: 8 m / 80 m, 3 flag bits) */
	uint8_t indices;             /* real-time indices in B0 (config C bit 1) (0) */
	uint8_t streaming;           /* 1: 20 24 stream, 0: 30 01 per scan (1) */
	uint8_t address;             /* device address, 0 = broadcast (0) */
	uint32_t power_on_wait_ms;   /* listen this long for 90h first (0: do not wait) */
	uint32_t baud_settle_ms;     /* pause after a rate switch (250, STB's "Sick likes") */
	double r_cap_m;              /* cap on delivered ranges, 0 = device maximum (0) */
	uint32_t interbyte_ms;       /* silence that cuts a partial telegram (40: USB-serial
				      * adapters deliver in 16 ms bursts; lms_proto.h) */
	uint32_t stall_ms;           /* streaming: no scan this long = device lost, bring up again
				      * (2000: a 0.25 deg scan at 9600 Bd takes 850 ms) */
	uint8_t fresh;               /* streaming: after a pause in reading (> 2 scan periods)
				      * drop buffered bytes, so the scan is new, not a backlog
				      * (STB keeps only the newest frame) (1) */
	char password[9];            /* installation mode ("SICK_LMS") */
	unsigned rates[LMS_N_RATES]; /* detection order (9600, 38400, 19200, 500000) */
};

/* Counters for diagnostics and the benchmarks. */
struct lms_stats {
	uint32_t scans;           /* delivered */
	uint32_t bad_scans;       /* B0 that failed decoding or did not fit the variant */
	uint32_t retries;         /* request resends */
	uint32_t naks;            /* 15 received */
	uint32_t logical_naks;    /* 92 received */
	uint32_t ack_timeouts;    /* no ACK within LMS_ACK_TIMEOUT_MS */
	uint32_t late_resends;    /* 500 kBd requests restarted after a late byte (send_frame) */
	uint32_t resets;          /* unsolicited 90h seen, or stalls recovered */
	uint32_t config_writes;   /* 77 sent */
	uint32_t status_warnings; /* replies with severity info/warning */
	uint64_t bytes_rx;
};

/* Driver state; place statically or on the heap at start-up. */
struct lms_dev {
	struct serlink link;
	struct lms_params prm;
	struct lms_parser parser;
	unsigned baud; /* host's current rate */
	int started;   /* bring-up done */
	int streaming; /* 20 24 active */
	uint8_t config[LMS_CONFIG_LEN];
	uint16_t config_len;
	char type[LMS_TYPE_MAX + 1]; /* from 3A (or 90h) */
	struct lms_status_info status;
	uint8_t reply[LMS_FRAME_MAX]; /* last matched response frame */
	struct lms_frame rsp;         /* points into reply */
	uint8_t tx[LMS_FRAME_MAX];
	struct lms_b0 b0;      /* decode workspace */
	uint64_t line_ms;      /* silence clock for the parser (see lms.c) */
	int saw_power_on;      /* 90h seen since the last bring-up */
	uint64_t last_read_ms; /* when the last streaming read returned (0: none yet) */
	uint64_t stall_acc_ms; /* time spent reading the stream since the last good frame:
				* only time inside lms_read_scan counts, so a caller that reads
				* seldom (the mission, between rotations) is no stall */
	struct lms_stats stats;
	void (*log)(void *log_ctx, const char *line);
	void *log_ctx;
	char err[SERLINK_NOTE_LEN];
};

/* Defaults as documented in struct lms_params. */
void lms_params_default(struct lms_params *p);

/*
 * Set up d on an open link (not yet talking to the device). log may be NULL.
 * Returns NBV_OK or NBV_EINVAL (bad parameters: variant, unit, baud, mode).
 */
int lms_init(struct lms_dev *d, struct serlink link, const struct lms_params *p,
	     void (*log)(void *log_ctx, const char *line), void *log_ctx);

/*
 * Find the device's rate among prm.rates (a 20 25 probe at each, twice round). On
 * success the host is at that rate and the device answers on request. Returns the rate
 * (> 0) or NBV_ETIMEDOUT (no answer at any rate) or a link error.
 */
int lms_detect_baud(struct lms_dev *d);

/*
 * Full bring-up as in the header comment, ending in the requested mode (streaming or
 * on request). Returns NBV_OK, NBV_ETIMEDOUT (device silent), NBV_EPROTO (refused or
 * bad replies), NBV_EFAULT (device status error), NBV_EUNSUP (variant refused), or a
 * link error; the detail is in lms_last_error().
 */
int lms_bringup(struct lms_dev *d);

/*
 * One transaction: send CMD + data, wait for ACK and the reply with code expect
 * (usually cmd + 80h) within reply_ms. On NBV_OK d->rsp holds the reply. Returns
 * NBV_OK, NBV_ETIMEDOUT, NBV_EPROTO (logical NAK, NAKs on every try), NBV_EFAULT
 * (status severity error/fatal), or a link error.
 */
int lms_command(struct lms_dev *d, uint8_t cmd, const uint8_t *data, size_t n, uint8_t expect,
		uint32_t reply_ms);

/* Switch the device and then the host to baud (20 4x, then 31 to confirm). */
int lms_set_baud(struct lms_dev *d, unsigned baud);

/* Start (20 24) or stop (20 25) streaming. NBV_OK or as lms_command(). */
int lms_stream(struct lms_dev *d, int on);

/*
 * Next scan: in streaming mode the next good B0; in polled mode send 30 01 and wait.
 * A B0 that fails its CRC or decoding is never delivered. An unsolicited 90h (device
 * reset), or prm.stall_ms spent in reads without a good frame while streaming (a reset
 * at another rate than the host's: its 90h arrives garbled), triggers one bring-up. Returns NBV_OK,
 * NBV_ETIMEDOUT, NBV_ECLOSED, or as lms_command().
 */
int lms_read_scan(struct lms_dev *d, struct scan *out, uint32_t timeout_ms);

/* Stop streaming and put the device (and host) back to 9600 Bd. */
int lms_shutdown(struct lms_dev *d);

/* The device as configured (after bring-up). NBV_OK or NBV_ESTATE. */
int lms_info(const struct lms_dev *d, struct scanner_info *out);

/* Last error text with detail ("" if none). */
const char *lms_last_error(const struct lms_dev *d);

/*
 * The scanner interface on d: start = bring-up, read = lms_read_scan, stop =
 * lms_shutdown, info, last_error.
 */
struct scanner lms_scanner(struct lms_dev *d);

#endif
