/*
 * The LMS-shaped polar scan (SPEC 2.1). One range per beam over 100 or 180 degrees at
 * 1, 0.5 or 0.25 degree steps (at most 401 beams), with a per-beam status so that the
 * LMS special codes (no echo, dazzle, ...) travel as invalid beams and never as ranges.
 *
 * Angles are in the sensor frame: x straight ahead, y to the left, counter-clockwise
 * positive. The LMS numbers its beams from the right, so an LMS 180-degree scan has
 * start_rad = -pi/2 (LMS 0 deg, right) and beam (n-1)/2 points straight ahead
 * (LMS 90 deg). The sensor frame is the robot frame (the scanner sits on the robot's
 * rotation axis, looking forward).
 */
#ifndef NBV_SCAN_H
#define NBV_SCAN_H

#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"

#define SCAN_MAX_BEAMS 401u /* 100 deg at 0.25 deg, +1 */

/* Why a beam carries no range. Values are stable: they appear in logs. */
enum scan_beam_status {
	SCAN_BEAM_OK = 0,
	SCAN_BEAM_NO_ECHO = 1,      /* nothing within range (LMS max code, or > r_max) */
	SCAN_BEAM_DAZZLE = 2,       /* dazzling */
	SCAN_BEAM_OVERFLOW = 3,     /* operating overflow / measured value invalid */
	SCAN_BEAM_SIGNAL_LOW = 4,   /* signal-to-noise too small */
	SCAN_BEAM_ERROR = 5,        /* reflector / measurement error codes */
	SCAN_BEAM_OUT_OF_RANGE = 6, /* range beyond the mission's r_max cap */
	SCAN_BEAM_MISSING = 7,      /* not delivered (partial scan) */
};

struct scan {
	uint16_t n_beams;               /* number of beams used, <= SCAN_MAX_BEAMS */
	double start_rad;               /* sensor-frame angle of beam 0 */
	double step_rad;                /* angle increment between beams (> 0, CCW) */
	double r_max_m;                 /* range cap used by the mission; beyond is invalid */
	double t_s;                     /* timestamp of the scan (s, driver's clock) */
	double range_m[SCAN_MAX_BEAMS]; /* measured range where status is SCAN_BEAM_OK */
	uint8_t status[SCAN_MAX_BEAMS]; /* enum scan_beam_status */
};

/*
 * Set up an empty scan (all beams SCAN_BEAM_NO_ECHO) for an LMS variant.
 * fov_deg is 100 or 180; res_deg 1, 0.5 or 0.25. Returns NBV_OK or NBV_EINVAL for
 * other values (401 beams of 0.25 deg only fit 100 degrees).
 */
int scan_init_lms(struct scan *s, unsigned fov_deg, double res_deg, double r_max_m);

/* Sensor-frame angle of beam i. */
double scan_beam_angle(const struct scan *s, unsigned i);

/* True when beam i is usable: status OK and 0 < range <= r_max. */
int scan_beam_valid(const struct scan *s, unsigned i);

/* Number of usable beams. */
unsigned scan_valid_count(const struct scan *s);

/*
 * Cartesian end points of the valid beams, in the sensor frame (frame == NULL) or in
 * the frame given by the sensor pose `frame`. Writes at most cap points; returns the
 * number written. If beam_index is not NULL, beam_index[k] is the beam of point k.
 */
size_t scan_to_points(const struct scan *s, const struct pose2 *frame, struct vec2 *out, size_t cap,
		      uint16_t *beam_index);

#endif
