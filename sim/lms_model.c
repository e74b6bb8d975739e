#include "sim/lms_model.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

void sim_lms_params_default(struct sim_lms_params *p)
{
	memset(p, 0, sizeof(*p));
	p->fov_deg = 180;
	p->res_deg = 1.0;
	p->unit_cm = false;
	p->sigma_m = SIM_LMS_SIGMA_M;
	p->noise_free = false;
	p->r_max_m = 8.0;
	p->echo_range_m = SIM_LMS_ECHO_RANGE_M;
	p->dropout_prob = 0.0;
}

unsigned sim_lms_beams(const struct sim_lms_params *p)
{
	if (!p || (p->fov_deg != 100 && p->fov_deg != 180))
		return 0;
	if (p->res_deg != 1.0 && p->res_deg != 0.5 && p->res_deg != 0.25)
		return 0;
	unsigned n = (unsigned)((double)p->fov_deg / p->res_deg + 0.5) + 1u;
	return n <= SCAN_MAX_BEAMS ? n : 0;
}

double sim_lms_device_max_m(const struct sim_lms_params *p)
{
	return p && p->unit_cm ? SIM_LMS_MAX_CM_M : SIM_LMS_MAX_MM_M;
}

int sim_lms_params_check(const struct sim_lms_params *p)
{
	if (!p || sim_lms_beams(p) == 0)
		return NBV_EINVAL;
	if (!(p->sigma_m >= 0.0) || p->sigma_m > 1.0)
		return NBV_EINVAL;
	if (!(p->r_max_m > 0.0) || p->r_max_m > sim_lms_device_max_m(p))
		return NBV_EINVAL;
	if (!(p->echo_range_m > 0.0) || !(p->dropout_prob >= 0.0) || p->dropout_prob > 1.0)
		return NBV_EINVAL;
	return NBV_OK;
}

int sim_lms_codes(const struct sim_world *w, struct pose2 pose, const struct sim_lms_params *p,
		  struct rng *rng, uint16_t codes[SCAN_MAX_BEAMS], double true_m[SCAN_MAX_BEAMS])
{
	if (!w || !codes || sim_lms_params_check(p) != NBV_OK)
		return NBV_EINVAL;
	bool noisy = !p->noise_free && p->sigma_m > 0.0;
	if (!rng && (noisy || p->dropout_prob > 0.0))
		return NBV_EINVAL;
	unsigned n = sim_lms_beams(p);
	double unit = p->unit_cm ? 0.01 : 0.001;
	double dev_max = sim_lms_device_max_m(p);
	double start = -geom_deg2rad((double)p->fov_deg / 2.0), step = geom_deg2rad(p->res_deg);
	double echo = fmax(p->echo_range_m, dev_max);
	struct vec2 o = {pose.x, pose.y};
	/*
	 * Inside a closed region whose bounding box fits in the echo range, every beam hits
	 * something within the echo range, so a beam that finds nothing up to just past the
	 * device maximum (a margin for the noise) is "value > maximum" without walking on.
	 */
	double cast = echo;
	bool enclosed = sim_world_cell_at(w, o) == SIM_CELL_FREE &&
			hypot(w->hi.x - w->lo.x, w->hi.y - w->lo.y) <= echo;
	if (enclosed)
		cast = fmin(echo, dev_max + (noisy ? 6.0 * p->sigma_m : 0.0) + unit);
	/* beam directions by rotation, re-anchored with cos/sin every 16 beams */
	double cs = cos(step), sn = sin(step);
	struct vec2 d = {1.0, 0.0};
	for (unsigned i = 0; i < n; i++) {
		if (i % 16u == 0) {
			double a = pose.theta + start + (double)i * step;
			d.x = cos(a);
			d.y = sin(a);
		} else {
			struct vec2 e = {d.x * cs - d.y * sn, d.x * sn + d.y * cs};
			d = e;
		}
		double r = sim_world_raycast_dir(w, o, d, cast);
		if (true_m)
			true_m[i] = r;
		uint16_t c;
		if (!isfinite(r)) {
			/*
			 * A beam cut short in a closed region stands for one that hits beyond
			 * the device maximum: it draws its noise as that beam would, so the
			 * shortcut leaves the random sequence (and every later scan) unchanged.
			 */
			if (enclosed && noisy)
				(void)rng_gauss(rng);
			c = enclosed ? SIM_LMS_CODE_OVER_MAX : SIM_LMS_CODE_NO_ECHO;
		} else {
			double m = noisy ? r + p->sigma_m * rng_gauss(rng) : r;
			double q = floor(m / unit + 0.5);
			if (q < 0.0)
				q = 0.0;
			c = q > (double)SIM_LMS_CODE_MAX_VALID ? (uint16_t)SIM_LMS_CODE_OVER_MAX
							       : (uint16_t)q;
		}
		/* the draw happens for every beam so the noise sequence does not depend on it */
		if (p->dropout_prob > 0.0 && rng_uniform(rng) < p->dropout_prob)
			c = SIM_LMS_CODE_WEAK;
		codes[i] = c;
	}
	return (int)n;
}

enum scan_beam_status sim_lms_code_status(uint16_t code)
{
	switch (code & 0x1FFFu) {
	case SIM_LMS_CODE_OVER_MAX: return SCAN_BEAM_NO_ECHO;
	case SIM_LMS_CODE_NO_ECHO: return SCAN_BEAM_NO_ECHO;
	case SIM_LMS_CODE_DAZZLE: return SCAN_BEAM_DAZZLE;
	case SIM_LMS_CODE_OVERFLOW: return SCAN_BEAM_OVERFLOW;
	case SIM_LMS_CODE_WEAK: return SCAN_BEAM_SIGNAL_LOW;
	case SIM_LMS_CODE_CH_ERROR: return SCAN_BEAM_ERROR;
	default:
		/* the remaining codes above 0x1FF7 are reserved: treat as errors */
		return (code & 0x1FFFu) > SIM_LMS_CODE_MAX_VALID ? SCAN_BEAM_ERROR : SCAN_BEAM_OK;
	}
}

int sim_lms_decode(const struct sim_lms_params *p, const uint16_t *codes, unsigned n, double t_s,
		   struct scan *out)
{
	if (!p || !codes || !out || n != sim_lms_beams(p))
		return NBV_EINVAL;
	if (scan_init_lms(out, p->fov_deg, p->res_deg, p->r_max_m) != NBV_OK)
		return NBV_EINVAL;
	double unit = p->unit_cm ? 0.01 : 0.001;
	out->t_s = t_s;
	for (unsigned i = 0; i < n; i++) {
		enum scan_beam_status st = sim_lms_code_status(codes[i]);
		double r = (double)(codes[i] & 0x1FFFu) * unit;
		if (st == SCAN_BEAM_OK && r <= 0.0)
			st = SCAN_BEAM_ERROR;
		else if (st == SCAN_BEAM_OK && r > p->r_max_m)
			st = SCAN_BEAM_OUT_OF_RANGE;
		out->status[i] = (uint8_t)st;
		out->range_m[i] = st == SCAN_BEAM_OK || st == SCAN_BEAM_OUT_OF_RANGE ? r : 0.0;
	}
	return NBV_OK;
}

int sim_lms_scan(const struct sim_world *w, struct pose2 pose, const struct sim_lms_params *p,
		 struct rng *rng, double t_s, struct scan *out)
{
	uint16_t codes[SCAN_MAX_BEAMS];
	int n = sim_lms_codes(w, pose, p, rng, codes, NULL);
	if (n < 0)
		return n;
	return sim_lms_decode(p, codes, (unsigned)n, t_s, out);
}
