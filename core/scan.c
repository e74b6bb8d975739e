#include "core/scan.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

int scan_init_lms(struct scan *s, unsigned fov_deg, double res_deg, double r_max_m)
{
	if (!s || (fov_deg != 100 && fov_deg != 180) || !(r_max_m > 0.0))
		return NBV_EINVAL;
	if (res_deg != 1.0 && res_deg != 0.5 && res_deg != 0.25)
		return NBV_EINVAL;
	double n = (double)fov_deg / res_deg + 1.0;
	if (n > (double)SCAN_MAX_BEAMS)
		return NBV_EINVAL;
	memset(s, 0, sizeof(*s));
	s->n_beams = (uint16_t)n;
	s->step_rad = geom_deg2rad(res_deg);
	s->start_rad = -geom_deg2rad((double)fov_deg / 2.0);
	s->r_max_m = r_max_m;
	memset(s->status, SCAN_BEAM_NO_ECHO, sizeof(s->status));
	return NBV_OK;
}

double scan_beam_angle(const struct scan *s, unsigned i)
{
	return s->start_rad + (double)i * s->step_rad;
}

int scan_beam_valid(const struct scan *s, unsigned i)
{
	if (i >= s->n_beams || s->status[i] != SCAN_BEAM_OK)
		return 0;
	double r = s->range_m[i];
	return r > 0.0 && r <= s->r_max_m;
}

unsigned scan_valid_count(const struct scan *s)
{
	unsigned n = 0;
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS; i++)
		n += scan_beam_valid(s, i) ? 1u : 0u;
	return n;
}

size_t scan_to_points(const struct scan *s, const struct pose2 *frame, struct vec2 *out, size_t cap,
		      uint16_t *beam_index)
{
	size_t k = 0;
	for (unsigned i = 0; i < s->n_beams && i < SCAN_MAX_BEAMS && k < cap; i++) {
		if (!scan_beam_valid(s, i))
			continue;
		double a = scan_beam_angle(s, i), r = s->range_m[i];
		struct vec2 p = {r * cos(a), r * sin(a)};
		out[k] = frame ? pose_apply(*frame, p) : p;
		if (beam_index)
			beam_index[k] = (uint16_t)i;
		k++;
	}
	return k;
}
