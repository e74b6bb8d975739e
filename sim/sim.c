#include "sim/sim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "core/rng.h"

/* Stream offsets: the scanner and the base draw from independent generators. */
#define SEED_SCAN   0x5ca9ull
#define SEED_BASE   0xba5eull
#define SEED_STREAM 0x57eaull /* streamed scans: one generator per 75 Hz slot */

struct sim {
	const struct sim_world *w;
	struct sim_config cfg;
	struct sim_base_model base;
	struct rng scan_rng;
	struct sim_coverage cov;
	bool have_cov;
	/* scanner state */
	bool scan_started;
	unsigned scans;
	int64_t stream_slot; /* 75 Hz slot of the last streamed scan, -1: none */
	unsigned streamed;   /* streamed scans delivered */
	unsigned scan_fail_n;
	int scan_fail_err;
	/* base state */
	bool enabled, quick_stopped;
	uint16_t fault_code;
	unsigned odom_fail_n;
	int odom_fail_err;
	uint32_t odom_missed; /* consecutive failed odometry reads (heartbeat age) */
	char scan_err[96], base_err[96];
};

void sim_config_default(struct sim_config *c)
{
	memset(c, 0, sizeof(*c));
	sim_lms_params_default(&c->lms);
	sim_base_params_default(&c->base);
	c->seed = 1;
	c->coverage = true;
}

int sim_create(const struct sim_world *w, const struct sim_config *c, struct sim **out)
{
	if (out)
		*out = NULL;
	if (!w || !c || !out || sim_lms_params_check(&c->lms) != NBV_OK ||
	    sim_base_params_check(&c->base) != NBV_OK)
		return NBV_EINVAL;
	struct pose2 start = c->use_start ? c->start : w->start;
	struct vec2 sp = {start.x, start.y};
	if (sim_world_cell_at(w, sp) == SIM_CELL_SOLID)
		return NBV_EINVAL;
	struct sim *s = calloc(1, sizeof(*s));
	if (!s)
		return NBV_EIO;
	s->w = w;
	s->cfg = *c;
	s->stream_slot = -1;
	rng_seed(&s->scan_rng, c->seed ^ (SEED_SCAN << 48));
	int rc = sim_base_model_init(&s->base, &c->base, c->seed ^ (SEED_BASE << 48), start);
	if (!rc && c->coverage) {
		rc = sim_cov_init(&s->cov, w, start);
		if (rc == NBV_EDEGEN)
			rc = NBV_OK; /* start cell checked above; cannot happen, keep going */
		s->have_cov = rc == NBV_OK;
	}
	if (rc) {
		sim_destroy(s);
		return rc;
	}
	*out = s;
	return NBV_OK;
}

void sim_destroy(struct sim *s)
{
	if (!s)
		return;
	sim_cov_free(&s->cov);
	free(s);
}

/* ---- checkpoint support ------------------------------------------------------------- */

void sim_get_scan_state(const struct sim *s, struct sim_scan_state *out)
{
	out->rng = s->scan_rng;
	out->scans = s->scans;
}

void sim_set_scan_state(struct sim *s, const struct sim_scan_state *st)
{
	s->scan_rng = st->rng;
	s->scans = st->scans;
}

size_t sim_coverage_cells(const struct sim *s)
{
	if (!s->have_cov)
		return 0;
	return (size_t)s->w->grid.w * (size_t)s->w->grid.h;
}

int sim_set_coverage_seen(struct sim *s, const uint8_t *seen, size_t n)
{
	if (!s->have_cov || !seen || n != sim_coverage_cells(s))
		return NBV_EINVAL;
	size_t n_seen = 0;
	for (size_t i = 0; i < n; i++) {
		s->cov.seen[i] = seen[i] ? 1u : 0u;
		if (s->cov.seen[i] && s->cov.reach[i])
			n_seen++;
	}
	s->cov.n_seen = n_seen;
	return NBV_OK;
}

/* ---- accessors ----------------------------------------------------------------------- */

const struct sim_world *sim_world_of(const struct sim *s)
{
	return s->w;
}
struct pose2 sim_true_pose(const struct sim *s)
{
	return s->base.truth;
}
struct pose2 sim_odom_pose(const struct sim *s)
{
	return s->base.odom;
}
double sim_time_s(const struct sim *s)
{
	return s->base.t_s;
}
uint64_t sim_steps(const struct sim *s)
{
	return s->base.steps;
}
uint32_t sim_collisions(const struct sim *s)
{
	return s->base.collisions;
}
unsigned sim_scans_taken(const struct sim *s)
{
	return s->scans;
}
const struct sim_config *sim_config_of(const struct sim *s)
{
	return &s->cfg;
}
const struct sim_coverage *sim_coverage(const struct sim *s)
{
	return s->have_cov ? &s->cov : NULL;
}
double sim_coverage_fraction(const struct sim *s)
{
	return s->have_cov ? sim_cov_fraction(&s->cov) : 0.0;
}
struct sim_base_model *sim_base_model(struct sim *s)
{
	return &s->base;
}

void sim_step(struct sim *s)
{
	double decel = s->quick_stopped ? s->cfg.base.quick_stop_mps2 : 0.0;
	if (!s->enabled || s->fault_code)
		sim_base_model_command(&s->base, 0.0, 0.0);
	sim_base_model_step(&s->base, s->w, decel);
}

int sim_set_world(struct sim *s, const struct sim_world *w)
{
	if (!s || !w || w->grid.w != s->w->grid.w || w->grid.h != s->w->grid.h ||
	    w->grid.res_m != s->w->grid.res_m || w->grid.ox_m != s->w->grid.ox_m ||
	    w->grid.oy_m != s->w->grid.oy_m)
		return NBV_EINVAL;
	s->w = w;
	return NBV_OK;
}

unsigned sim_scans_streamed(const struct sim *s)
{
	return s->streamed;
}

int sim_set_true_pose(struct sim *s, struct pose2 p)
{
	struct vec2 v = {p.x, p.y};
	if (!s || sim_world_cell_at(s->w, v) == SIM_CELL_SOLID)
		return NBV_EINVAL;
	sim_base_model_teleport(&s->base, p);
	return NBV_OK;
}

void sim_scan_account(struct sim *s, struct pose2 p, const struct sim_lms_params *lp,
		      const double *true_m, unsigned n)
{
	s->scans++;
	if (s->have_cov)
		sim_cov_add_rays(&s->cov, p, -geom_deg2rad((double)lp->fov_deg / 2.0),
				 geom_deg2rad(lp->res_deg), true_m, n, lp->r_max_m);
}

int sim_scan_codes(struct sim *s, uint16_t codes[SCAN_MAX_BEAMS])
{
	double true_m[SCAN_MAX_BEAMS];
	struct pose2 p = s->base.truth;
	int n = sim_lms_codes(s->w, p, &s->cfg.lms, &s->scan_rng, codes, true_m);
	if (n < 0)
		return n;
	sim_scan_account(s, p, &s->cfg.lms, true_m, (unsigned)n);
	return n;
}

int sim_set_lms_params(struct sim *s, const struct sim_lms_params *p)
{
	if (!s || sim_lms_params_check(p) != NBV_OK)
		return NBV_EINVAL;
	s->cfg.lms = *p;
	return NBV_OK;
}

void sim_fail_scanner(struct sim *s, unsigned n, int err)
{
	s->scan_fail_n = n;
	s->scan_fail_err = err < 0 ? err : NBV_EIO;
}

void sim_fail_odom(struct sim *s, unsigned n, int err)
{
	s->odom_fail_n = n;
	s->odom_fail_err = err < 0 ? err : NBV_ETIMEDOUT;
}

void sim_base_fault(struct sim *s, uint16_t code)
{
	s->fault_code = code;
	if (code) {
		s->enabled = false;
		s->quick_stopped = true;
	}
}

/* ---- scanner ops --------------------------------------------------------------------- */

static int sc_start(void *ctx)
{
	struct sim *s = ctx;
	s->scan_started = true;
	return NBV_OK;
}

static int sc_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	struct sim *s = ctx;
	(void)timeout_ms;
	if (!out)
		return NBV_EINVAL;
	if (!s->scan_started) {
		snprintf(s->scan_err, sizeof(s->scan_err), "sim-lms: read before start");
		return NBV_ESTATE;
	}
	if (s->scan_fail_n) {
		s->scan_fail_n--;
		snprintf(s->scan_err, sizeof(s->scan_err), "sim-lms: injected fault (%s)",
			 nbv_strerror(s->scan_fail_err));
		return s->scan_fail_err;
	}
	uint16_t codes[SCAN_MAX_BEAMS];
	int n;
	if (timeout_ms == 0) {
		/* streaming: the scan of the current 75 Hz slot of the virtual clock, once */
		int64_t slot = (int64_t)floor(s->base.t_s * SIM_SCAN_RATE_HZ);
		if (slot == s->stream_slot) {
			snprintf(s->scan_err, sizeof(s->scan_err), "sim-lms: no new scan yet");
			return NBV_ETIMEDOUT;
		}
		s->stream_slot = slot;
		struct rng r;
		rng_seed(&r, s->cfg.seed ^ (SEED_STREAM << 48) ^ (uint64_t)slot);
		double true_m[SCAN_MAX_BEAMS];
		n = sim_lms_codes(s->w, s->base.truth, &s->cfg.lms, &r, codes, true_m);
		if (n >= 0)
			s->streamed++;
	} else {
		n = sim_scan_codes(s, codes);
	}
	if (n < 0)
		return n;
	return sim_lms_decode(&s->cfg.lms, codes, (unsigned)n, s->base.t_s, out);
}

static int sc_stop(void *ctx)
{
	struct sim *s = ctx;
	s->scan_started = false;
	return NBV_OK;
}

static int sc_info(void *ctx, struct scanner_info *out)
{
	struct sim *s = ctx;
	if (!out)
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	snprintf(out->model, sizeof(out->model), "sim-lms");
	out->fov_deg = s->cfg.lms.fov_deg;
	out->res_deg = s->cfg.lms.res_deg;
	out->n_beams = sim_lms_beams(&s->cfg.lms);
	out->unit_m = s->cfg.lms.unit_cm ? 0.01 : 0.001;
	out->r_max_m = sim_lms_device_max_m(&s->cfg.lms);
	out->baud = 0;
	out->scan_rate_hz = SIM_SCAN_RATE_HZ;
	return NBV_OK;
}

static const char *sc_last_error(void *ctx)
{
	struct sim *s = ctx;
	return s->scan_err;
}

static const struct scanner_ops sim_scanner_ops = {
	.start = sc_start,
	.read = sc_read,
	.stop = sc_stop,
	.info = sc_info,
	.last_error = sc_last_error,
};

struct scanner sim_scanner(struct sim *s)
{
	struct scanner sc = {&sim_scanner_ops, s};
	return sc;
}

/* ---- base ops ------------------------------------------------------------------------ */

static int b_enable(void *ctx)
{
	struct sim *s = ctx;
	if (s->fault_code) {
		snprintf(s->base_err, sizeof(s->base_err), "sim-base: drive fault 0x%04x",
			 s->fault_code);
		return NBV_EFAULT;
	}
	s->enabled = true;
	s->quick_stopped = false;
	return NBV_OK;
}

static int b_set_velocity(void *ctx, double v_mps, double omega_radps)
{
	struct sim *s = ctx;
	if (!s->enabled) {
		snprintf(s->base_err, sizeof(s->base_err), "sim-base: not enabled");
		return NBV_ESTATE;
	}
	int rc = sim_base_model_command(&s->base, v_mps, omega_radps);
	if (rc)
		snprintf(s->base_err, sizeof(s->base_err), "sim-base: bad velocity");
	return rc;
}

static int b_read_odom(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	struct sim *s = ctx;
	(void)timeout_ms;
	if (!out)
		return NBV_EINVAL;
	sim_step(s);
	if (s->odom_fail_n) {
		s->odom_fail_n--;
		s->odom_missed++;
		snprintf(s->base_err, sizeof(s->base_err), "sim-base: injected fault (%s)",
			 nbv_strerror(s->odom_fail_err));
		return s->odom_fail_err;
	}
	s->odom_missed = 0;
	out->pose = s->base.odom;
	out->t_s = s->base.t_s;
	out->v_mps = s->base.odom_v_mps;
	out->omega_radps = s->base.odom_omega_radps;
	return NBV_OK;
}

static int b_stop(void *ctx)
{
	struct sim *s = ctx;
	return sim_base_model_command(&s->base, 0.0, 0.0);
}

static int b_quick_stop(void *ctx)
{
	struct sim *s = ctx;
	s->enabled = false;
	s->quick_stopped = true;
	return sim_base_model_command(&s->base, 0.0, 0.0);
}

static int b_status(void *ctx, struct base_status *out)
{
	struct sim *s = ctx;
	if (!out)
		return NBV_EINVAL;
	memset(out, 0, sizeof(*out));
	out->enabled = s->enabled;
	out->fault = s->fault_code != 0;
	out->quick_stopped = s->quick_stopped;
	/* the drives' feedback is as old as the cycles whose odometry was lost */
	out->heartbeat_age_ms = (uint32_t)(s->odom_missed * s->cfg.base.dt_s * 1000.0 + 0.5);
	out->fault_code = s->fault_code;
	snprintf(out->text, sizeof(out->text), "%s%s%s",
		 s->fault_code      ? "fault"
		 : s->enabled       ? "operation enabled"
		 : s->quick_stopped ? "quick stop"
				    : "disabled",
		 s->base.blocked ? ", blocked" : "", s->base.collisions ? ", collided" : "");
	return NBV_OK;
}

static const char *b_last_error(void *ctx)
{
	struct sim *s = ctx;
	return s->base_err;
}

static const struct base_ops sim_base_ops = {
	.enable = b_enable,
	.set_velocity = b_set_velocity,
	.read_odom = b_read_odom,
	.stop = b_stop,
	.quick_stop = b_quick_stop,
	.status = b_status,
	.last_error = b_last_error,
};

struct base sim_base(struct sim *s)
{
	struct base b = {&sim_base_ops, s};
	return b;
}
