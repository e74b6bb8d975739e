/*
 * The simulated SICK LMS 2xx (SPEC 4): ray casting at the configured variant, Gaussian
 * range noise, mm or cm quantization, the device's maximum range and the LMS special
 * values. The model produces the raw LMS range codes (what a B0 telegram carries, in
 * the default measuring mode D = 00: 13 distance bits) and decodes them into a struct
 * scan exactly as a driver would, so the in-process scanner and the wire emulator
 * deliver the same thing.
 *
 * Codes (reference/lms2xx.md 3.5, 8/80 m mode): 0..0x1FF6 a distance in units
 * (1 mm or 1 cm), 0x1FF7 value > maximum (8.183 m / 81.83 m), 0x1FFA channel error,
 * 0x1FFB signal-to-noise too small, 0x1FFD operation overflow, 0x1FFE dazzling,
 * 0x1FFF no stop signal (no echo).
 *
 * The model: the true range r to the nearest obstacle along the beam (exact), plus
 * N(0, sigma^2) noise, rounded to the unit. A beam whose true range exceeds the device
 * maximum but hits something within echo_range_m reports 0x1FF7; a beam that hits
 * nothing within echo_range_m reports 0x1FFF. A fraction dropout_prob of beams report
 * 0x1FFB (weak return), randomly. The scan is taken instantaneously at one pose (the
 * real mirror sweeps in 13.3 ms; the mission scans standing still).
 */
#ifndef NBV_SIM_LMS_MODEL_H
#define NBV_SIM_LMS_MODEL_H

#include <stdbool.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/rng.h"
#include "core/scan.h"
#include "sim/world.h"

#define SIM_LMS_CODE_MAX_VALID 0x1FF6u /* largest distance code */
#define SIM_LMS_CODE_OVER_MAX  0x1FF7u /* value > maximum */
#define SIM_LMS_CODE_CH_ERROR  0x1FFAu /* error reading channel 1 */
#define SIM_LMS_CODE_WEAK      0x1FFBu /* signal-to-noise too small */
#define SIM_LMS_CODE_OVERFLOW  0x1FFDu /* operation overflow */
#define SIM_LMS_CODE_DAZZLE    0x1FFEu /* dazzling */
#define SIM_LMS_CODE_NO_ECHO   0x1FFFu /* no stop signal */

#define SIM_LMS_MAX_MM_M     8.183 /* 0x1FF7 mm: device maximum in mm mode */
#define SIM_LMS_MAX_CM_M     81.83 /* 0x1FF7 cm: device maximum in cm mode */
#define SIM_LMS_SIGMA_M      0.01  /* default range noise (SPEC 4) */
#define SIM_LMS_ECHO_RANGE_M 30.0  /* LMS 2xx sees ~30 m at 10 % reflectivity */

struct sim_lms_params {
	unsigned fov_deg;    /* 100 or 180 */
	double res_deg;      /* 1, 0.5 or 0.25 */
	bool unit_cm;        /* false: mm (8.183 m max), true: cm (81.83 m max) */
	double sigma_m;      /* Gaussian range noise, standard deviation */
	bool noise_free;     /* no noise at all (still quantized) */
	double r_max_m;      /* mission cap stored in the scan (<= device maximum) */
	double echo_range_m; /* beyond this nothing reflects: code NO_ECHO */
	double dropout_prob; /* probability of a weak-return code per beam */
};

/* Defaults: 180 deg, 1 deg, mm, sigma 0.01 m, r_max 8 m, echo 30 m, no dropouts. */
void sim_lms_params_default(struct sim_lms_params *p);

/* Beams of the variant (181, 361, 101, 201, 401); 0 for an invalid variant. */
unsigned sim_lms_beams(const struct sim_lms_params *p);

/* Device maximum range of the configured unit (8.183 m or 81.83 m). */
double sim_lms_device_max_m(const struct sim_lms_params *p);

/* Check a parameter set. NBV_OK or NBV_EINVAL. */
int sim_lms_params_check(const struct sim_lms_params *p);

/*
 * Simulate one scan from the sensor pose `pose` (world frame): writes sim_lms_beams(p)
 * codes into codes[] (right to left, as the LMS sends them) and, if true_m is not
 * NULL, the true range of each beam: exact up to the device maximum (plus a noise
 * margin); beyond it INFINITY when the beam is not followed further (the pose is in a
 * closed region that fits in the echo range, so the code is 0x1FF7 anyway) or when
 * nothing is hit within echo_range_m (code 0x1FFF). rng may be NULL only when
 * noise_free and dropout_prob == 0. Returns the number of beams or NBV_EINVAL.
 */
int sim_lms_codes(const struct sim_world *w, struct pose2 pose, const struct sim_lms_params *p,
		  struct rng *rng, uint16_t codes[SCAN_MAX_BEAMS], double true_m[SCAN_MAX_BEAMS]);

/* The scan status of an LMS code in 8/80 m mode (SCAN_BEAM_OK for distances). */
enum scan_beam_status sim_lms_code_status(uint16_t code);

/*
 * Decode n codes into a scan of the variant in p (ranges in metres, statuses as
 * sim_lms_code_status; valid distances beyond p->r_max_m become SCAN_BEAM_OUT_OF_RANGE,
 * a zero distance SCAN_BEAM_ERROR) with timestamp t_s. NBV_OK or NBV_EINVAL.
 */
int sim_lms_decode(const struct sim_lms_params *p, const uint16_t *codes, unsigned n, double t_s,
		   struct scan *out);

/* sim_lms_codes then sim_lms_decode. NBV_OK or NBV_EINVAL. */
int sim_lms_scan(const struct sim_world *w, struct pose2 pose, const struct sim_lms_params *p,
		 struct rng *rng, double t_s, struct scan *out);

#endif
