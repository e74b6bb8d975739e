/*
 * The scanner interface (STYLE.md, Zephyr-style): a table of operations plus a context.
 * The LMS 2xx driver, the in-process simulator and anything else that yields scans fill
 * the same table; the mission code sees only this.
 */
#ifndef NBV_SCANNER_H
#define NBV_SCANNER_H

#include <stdint.h>

#include "core/scan.h"

struct scanner_info {
	char model[40];      /* e.g. "LMS200;301063;V02.10" or "sim-lms" */
	unsigned fov_deg;    /* 100 or 180 */
	double res_deg;      /* 1, 0.5 or 0.25 */
	unsigned n_beams;    /* beams per scan */
	double unit_m;       /* range unit: 0.001 (mm) or 0.01 (cm) */
	double r_max_m;      /* the device's measuring range in this mode */
	unsigned baud;       /* line speed, 0 for the in-process simulator */
	double scan_rate_hz; /* scans per second delivered when streaming */
};

struct scanner_ops {
	/* Bring the device up and start delivering scans. NBV_OK or a negative error. */
	int (*start)(void *ctx);
	/*
	 * Wait for the next complete scan and store it in *out. NBV_OK, NBV_ETIMEDOUT,
	 * NBV_ECLOSED (device gone) or another negative error. A scan that failed its
	 * integrity checks is never delivered.
	 */
	int (*read)(void *ctx, struct scan *out, uint32_t timeout_ms);
	/* Stop delivering scans (optional: may be NULL). */
	int (*stop)(void *ctx);
	/* Describe the device as configured. NBV_OK or a negative error. */
	int (*info)(void *ctx, struct scanner_info *out);
	/* Text of the last error with its detail (optional: may be NULL). */
	const char *(*last_error)(void *ctx);
};

struct scanner {
	const struct scanner_ops *ops;
	void *ctx;
};

/* Convenience wrappers; they return NBV_EUNSUP for a missing optional operation. */
int scanner_start(const struct scanner *s);
int scanner_read(const struct scanner *s, struct scan *out, uint32_t timeout_ms);
int scanner_stop(const struct scanner *s);
int scanner_info(const struct scanner *s, struct scanner_info *out);
const char *scanner_last_error(const struct scanner *s);

#endif
