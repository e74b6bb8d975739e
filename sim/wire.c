/* The wire-level simulator: the simulator behind the LMS and CiA 402 emulators (wire.h). */
#include "sim/wire.h"

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "core/rng.h"
#include "drivers/rt_mutex.h"
#include "drivers/serlink.h"
#include "sim/lms_model.h"
#include "sim/slcan_bridge.h"

#define SEED_MOVING 0x3017ull /* PRNG stream of the scans taken while moving */

struct sim_wire {
	const struct sim_world *world;
	struct sim_wire_params prm;
	struct sim *sim;
	pthread_mutex_t mu; /* guards sim and the fields below it */
	bool mu_ok;
	double cpm[2];       /* encoder counts per metre of wheel travel, with sign */
	double acc_dt_s;     /* emulator time not yet integrated by the model */
	struct rng move_rng; /* noise of the scans ray-cast while moving */
	unsigned scans_at_rest, scans_moving;
	double max_step_s;    /* longest drive emulator step seen (a starved thread) */
	double max_step_at_s; /* drive emulator time at its end */
	/* drive emulator side (under the emulator's mutex) */
	bool standstill;
	double standstill_since_s;
	/* the parts */
	struct serlink_pty lms_pty, can_pty;
	bool lms_pty_open, can_pty_open;
	struct lms_emu lms;
	bool lms_running;
	struct canbus bus;
	bool bus_ok;
	int ep_bridge, ep_emu;
	struct cia402_emu emu;
	bool emu_ok, emu_running;
	struct slcan_bridge br;
	bool br_running;
	struct canlink ext; /* the drives' own transport (can_spec), else unused */
	char lms_path[SIM_WIRE_PATH_LEN], can_path[SIM_WIRE_PATH_LEN];
};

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

void sim_wire_params_default(struct sim_wire_params *p)
{
	memset(p, 0, sizeof *p);
	sim_config_default(&p->sim);
	p->lms_initial_baud = 9600;
	p->lms_power_on = 1;
	p->lms_speedup = 1.0;
	p->node_left = 1;
	p->node_right = 2;
	p->wheel_radius_m = 0.12;
	p->track_m = 0.60;
	p->counts_per_rev = 8024.0;
	p->gear_ratio = 1.0;
	p->sign_left = 1;
	p->sign_right = -1;
	p->vel_unit_cps = 1.0;
	p->can_period_ms = 5;
}

static bool params_ok(const struct sim_wire_params *p)
{
	return p && p->lms_speedup >= 1.0 && isfinite(p->lms_speedup) && p->node_left >= 1 &&
	       p->node_left <= 127 && p->node_right >= 1 && p->node_right <= 127 &&
	       p->node_left != p->node_right && p->wheel_radius_m > 0 && p->track_m > 0 &&
	       p->counts_per_rev > 0 && p->gear_ratio > 0 && p->vel_unit_cps > 0 &&
	       (p->sign_left == 1 || p->sign_left == -1) &&
	       (p->sign_right == 1 || p->sign_right == -1) && p->can_period_ms >= 1 &&
	       p->can_period_ms <= 20;
}

/* ---- drives -> base model (drive emulator thread, its mutex held) ---------------------- */

static void on_drive_step(void *user, const struct cia402_emu *e_const, double dt_s)
{
	struct sim_wire *sw = user;
	/* The callback gets a const view; the encoders are ours to set (wire.h: the model
	 * turns the wheels). e_const is &sw->emu. */
	struct cia402_emu *e = &sw->emu;
	(void)e_const;
	double vl = e->d[0].vel_cps / sw->cpm[0], vr = e->d[1].vel_cps / sw->cpm[1];
	pthread_mutex_lock(&sw->mu);
	struct sim_base_model *m = sim_base_model(sw->sim);
	if (dt_s > sw->max_step_s) {
		sw->max_step_s = dt_s;
		sw->max_step_at_s = e->t_s;
	}
	sw->acc_dt_s += dt_s;
	unsigned k = 0;
	while (sw->acc_dt_s >= SIM_WIRE_MODEL_DT_S && k < SIM_WIRE_MAX_CATCHUP) {
		(void)sim_base_model_command_wheels(m, vl, vr);
		sim_step(sw->sim);
		sw->acc_dt_s -= SIM_WIRE_MODEL_DT_S;
		k++;
	}
	if (k == SIM_WIRE_MAX_CATCHUP)
		sw->acc_dt_s = 0.0; /* the thread was starved: drop the backlog, do not burst */
	double wl = m->wheel_left_m, wr = m->wheel_right_m;
	pthread_mutex_unlock(&sw->mu);
	e->d[0].pos_counts = wl * sw->cpm[0];
	e->d[1].pos_counts = wr * sw->cpm[1];
	bool still = e->d[0].vel_cps == 0.0 && e->d[1].vel_cps == 0.0;
	if (still && !sw->standstill)
		sw->standstill_since_s = e->t_s;
	sw->standstill = still;
}

/* ---- simulator -> LMS emulator (LMS emulator thread) ------------------------------------ */

static int src_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	struct sim_wire *sw = ctx;
	(void)timeout_ms;
	/* The device's current variant and unit: the emulator's own state, and this runs on
	 * its thread (lms_emu.h: "emulator thread only"). */
	unsigned fov = sw->lms.fov_deg;
	double res = (double)sw->lms.res_cdeg / 100.0;
	bool cm = sw->lms.config[6] == 0;
	uint16_t codes[SCAN_MAX_BEAMS];
	pthread_mutex_lock(&sw->mu);
	struct sim_lms_params lp = sim_config_of(sw->sim)->lms;
	if (lp.fov_deg != fov || lp.res_deg != res || lp.unit_cm != cm) {
		struct sim_lms_params np = lp;
		np.fov_deg = fov;
		np.res_deg = res;
		np.unit_cm = cm;
		double dev_max = sim_lms_device_max_m(&np);
		if (np.r_max_m > dev_max)
			np.r_max_m = dev_max;
		if (sim_set_lms_params(sw->sim, &np) == NBV_OK)
			lp = np;
	}
	const struct sim_base_model *m = sim_base_model(sw->sim);
	bool rest =
		fabs(m->v_mps) < SIM_WIRE_REST_MPS && fabs(m->omega_radps) < SIM_WIRE_REST_RADPS;
	double t = sim_time_s(sw->sim);
	struct pose2 truth = m->truth;
	const struct sim_world *w = sim_world_of(sw->sim);
	/* At rest the scan is the simulator's own (its noise stream, counted for coverage);
	 * this thread is the only one that takes scans from the simulator of a wire run. */
	struct sim_scan_state st;
	sim_get_scan_state(sw->sim, &st);
	pthread_mutex_unlock(&sw->mu);
	/* Ray-cast from a copy of the pose without the lock the drive step needs (the
	 * world is read-only; move_rng and the copy of the scan stream are this thread's). */
	double true_m[SCAN_MAX_BEAMS];
	int n = rest ? sim_lms_codes(w, truth, &lp, &st.rng, codes, true_m)
		     : sim_lms_codes(w, truth, &lp, &sw->move_rng, codes, NULL);
	/* Back under the lock only to count the scan (coverage: a walk of n rays, no cast). */
	pthread_mutex_lock(&sw->mu);
	if (rest && n >= 0) {
		struct sim_scan_state now;
		sim_get_scan_state(sw->sim, &now);
		now.rng = st.rng;
		sim_set_scan_state(sw->sim, &now);
		sim_scan_account(sw->sim, truth, &lp, true_m, (unsigned)n);
		sw->scans_at_rest++;
	} else if (!rest) {
		sw->scans_moving++;
	}
	pthread_mutex_unlock(&sw->mu);
	if (n < 0)
		return n;
	/* Decode at the device's range: the wire carries what the LMS measures; the
	 * controller applies its own range cap. */
	lp.r_max_m = sim_lms_device_max_m(&lp);
	return sim_lms_decode(&lp, codes, (unsigned)n, t, out);
}

static const struct scanner_ops src_ops = {.read = src_read};

/*
 * The drives directly on the transport p->can_spec (a kernel CAN interface, no adapter):
 * the emulator on its own link, its thread running. NBV_OK or the error (why in err).
 */
static int start_ext_drives(struct sim_wire *sw, const struct sim_wire_params *p, char *err,
			    size_t err_len)
{
	char why[200];
	int rc = canlink_open_spec(&sw->ext, p->can_spec, why, sizeof why);
	if (rc != NBV_OK) {
		errf(err, err_len, "sim_wire: drives on %s: %s", p->can_spec, why);
		return rc;
	}
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(p->node_left),
					  cia402_emu_default_config(p->node_right)};
	ec[0].vel_unit_cps = ec[1].vel_unit_cps = p->vel_unit_cps;
	if (cia402_emu_init(&sw->emu, sw->ext, ec, 2)) {
		errf(err, err_len, "sim_wire: drive emulator");
		return NBV_EIO;
	}
	sw->emu_ok = true;
	sw->emu.on_step = on_drive_step;
	sw->emu.on_step_user = sw;
	if (cia402_emu_thread_start(&sw->emu, p->can_period_ms) != NBV_OK) {
		errf(err, err_len, "sim_wire: drive emulator thread");
		return NBV_EIO;
	}
	sw->emu_running = true;
	return NBV_OK;
}

/* ---- life cycle ------------------------------------------------------------------------- */

static void bridge_pump(void *user)
{
	(void)slcan_bridge_poll(user, 0);
}

int sim_wire_start(const struct sim_world *w, const struct sim_wire_params *p,
		   struct sim_wire **out, char *err, size_t err_len)
{
	if (out)
		*out = NULL;
	if (!w || !out || !params_ok(p)) {
		errf(err, err_len, "sim_wire: bad parameters");
		return NBV_EINVAL;
	}
	struct sim_wire *sw = calloc(1, sizeof *sw);
	if (!sw) {
		errf(err, err_len, "sim_wire: out of memory");
		return NBV_EIO;
	}
	sw->world = w;
	sw->prm = *p;
	sw->lms_pty.master_fd = sw->lms_pty.slave_fd = -1;
	sw->can_pty.master_fd = sw->can_pty.slave_fd = -1;
	double cpm = p->counts_per_rev * p->gear_ratio / (2.0 * M_PI * p->wheel_radius_m);
	sw->cpm[0] = p->sign_left * cpm;
	sw->cpm[1] = p->sign_right * cpm;
	rng_seed(&sw->move_rng, p->sim.seed ^ (SEED_MOVING << 48));
	sw->standstill = true;
	int rc = NBV_EIO;

	/* The simulator: the drives move it (their ramps govern), at the emulator's step. */
	struct sim_config sc = p->sim;
	sc.base.dt_s = SIM_WIRE_MODEL_DT_S;
	sc.base.v_max_mps = 20.0;
	sc.base.omega_max_radps = 50.0;
	sc.base.a_max_mps2 = 1000.0;
	sc.base.alpha_max_radps2 = 5000.0;
	sc.base.wheel_radius_m = p->wheel_radius_m;
	sc.base.track_m = p->track_m;
	if (rt_mutex_init(&sw->mu) != 0)
		goto fail;
	sw->mu_ok = true;
	rc = sim_create(w, &sc, &sw->sim);
	if (rc != NBV_OK) {
		errf(err, err_len, "sim_wire: simulator: %s%s", nbv_strerror(rc),
		     rc == NBV_EINVAL ? " (start pose in a wall, or bad parameters?)" : "");
		goto fail;
	}
	/* Power on: the drives, not the in-process base operations, decide the motion. */
	struct base sb = sim_base(sw->sim);
	(void)base_enable(&sb);
	struct scanner ss = sim_scanner(sw->sim);
	(void)scanner_start(&ss);

	/* The base on a kernel CAN interface (can_spec): the drives alone, on it. */
	if (p->can_spec) {
		rc = start_ext_drives(sw, p, err, err_len);
		if (rc != NBV_OK)
			goto fail;
		rc = NBV_EIO;
		goto scanner;
	}
	/* The base: bus, drives, adapter on a pty. */
	rc = NBV_EIO;
	if (canbus_init(&sw->bus) != NBV_OK) {
		errf(err, err_len, "sim_wire: CAN bus");
		goto fail;
	}
	sw->bus_ok = true;
	struct canlink ep_br, ep_emu;
	sw->ep_bridge = canbus_attach(&sw->bus, &ep_br);
	sw->ep_emu = canbus_attach(&sw->bus, &ep_emu);
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(p->node_left),
					  cia402_emu_default_config(p->node_right)};
	ec[0].vel_unit_cps = ec[1].vel_unit_cps = p->vel_unit_cps;
	if (sw->ep_bridge < 0 || sw->ep_emu < 0 || cia402_emu_init(&sw->emu, ep_emu, ec, 2)) {
		errf(err, err_len, "sim_wire: drive emulator");
		goto fail;
	}
	sw->emu_ok = true;
	sw->emu.on_step = on_drive_step;
	sw->emu.on_step_user = sw;
	if (serlink_pty_open(&sw->can_pty) != NBV_OK) {
		errf(err, err_len, "sim_wire: cannot create the CAN adapter's pty");
		goto fail;
	}
	sw->can_pty_open = true;
	if (slcan_bridge_init(&sw->br, sw->can_pty.master_fd, ep_br) != NBV_OK) {
		errf(err, err_len, "sim_wire: slcan bridge");
		goto fail;
	}
	/* The adapter runs on the drives' thread: what the controller wrote is on the bus
	 * before the drives judge its heartbeat (cia402_emu_set_pump). */
	cia402_emu_set_pump(&sw->emu, bridge_pump, sw->can_pty.master_fd, &sw->br);
	if (cia402_emu_thread_start(&sw->emu, p->can_period_ms) != NBV_OK) {
		errf(err, err_len, "sim_wire: drive emulator thread");
		goto fail;
	}
	sw->emu_running = true;

scanner:
	/* The scanner. */
	if (serlink_pty_open(&sw->lms_pty) != NBV_OK) {
		errf(err, err_len, "sim_wire: cannot create the LMS pty");
		goto fail;
	}
	sw->lms_pty_open = true;
	struct lms_emu_params ep;
	lms_emu_params_default(&ep);
	ep.initial_baud = p->lms_initial_baud;
	ep.send_power_on = p->lms_power_on;
	ep.speedup = p->lms_speedup;
	ep.seed = p->sim.seed;
	ep.source.ops = &src_ops;
	ep.source.ctx = sw;
	rc = lms_emu_start(&sw->lms, sw->lms_pty.master_fd, &ep);
	if (rc != NBV_OK) {
		errf(err, err_len, "sim_wire: LMS emulator: %s", nbv_strerror(rc));
		goto fail;
	}
	sw->lms_running = true;
	snprintf(sw->lms_path, sizeof sw->lms_path, "%s", sw->lms_pty.path);
	snprintf(sw->can_path, sizeof sw->can_path, "%s", sw->can_pty.path);
	*out = sw;
	return NBV_OK;
fail:
	sim_wire_stop(sw);
	return rc == NBV_OK ? NBV_EIO : rc;
}

void sim_wire_unplug_lms(struct sim_wire *sw)
{
	if (!sw)
		return;
	if (sw->lms_running) {
		lms_emu_stop(&sw->lms);
		sw->lms_running = false;
	}
	if (sw->lms_pty_open) {
		serlink_pty_close(&sw->lms_pty);
		sw->lms_pty_open = false;
	}
}

void sim_wire_stop(struct sim_wire *sw)
{
	if (!sw)
		return;
	sim_wire_unplug_lms(sw);
	if (sw->br_running)
		slcan_bridge_stop(&sw->br);
	if (sw->emu_running)
		cia402_emu_thread_stop(&sw->emu);
	if (sw->can_pty_open)
		serlink_pty_close(&sw->can_pty);
	if (sw->emu_ok)
		pthread_mutex_destroy(&sw->emu.mu);
	if (sw->bus_ok)
		canbus_destroy(&sw->bus);
	canlink_free(&sw->ext);
	if (sw->sim)
		sim_destroy(sw->sim);
	if (sw->mu_ok)
		pthread_mutex_destroy(&sw->mu);
	free(sw);
}

/* ---- accessors -------------------------------------------------------------------------- */

const char *sim_wire_lms_path(const struct sim_wire *sw)
{
	return sw ? sw->lms_path : "";
}

const char *sim_wire_can_path(const struct sim_wire *sw)
{
	return sw ? sw->can_path : "";
}

void sim_wire_truth(struct sim_wire *sw, struct sim_wire_truth *out)
{
	memset(out, 0, sizeof *out);
	pthread_mutex_lock(&sw->mu);
	const struct sim_base_model *m = sim_base_model(sw->sim);
	out->pose = m->truth;
	out->v_mps = m->v_mps;
	out->omega_radps = m->omega_radps;
	out->t_s = m->t_s;
	out->coverage = sim_coverage_fraction(sw->sim);
	out->scans_at_rest = sw->scans_at_rest;
	out->scans_moving = sw->scans_moving;
	out->collisions = m->collisions;
	pthread_mutex_unlock(&sw->mu);
}

void sim_wire_drives(struct sim_wire *sw, struct sim_wire_drives *out)
{
	memset(out, 0, sizeof *out);
	cia402_emu_lock(&sw->emu);
	out->t_s = sw->emu.t_s;
	for (unsigned i = 0; i < 2; i++) {
		const struct cia402_emu_drive *d = &sw->emu.d[i];
		out->vel_cps[i] = d->vel_cps;
		out->st[i] = d->st;
		out->hb_timeout[i] = d->hb_timeout;
		out->emcy_sent[i] = d->emcy_sent;
		out->syncs[i] = d->sync_seen;
	}
	out->standstill = sw->standstill;
	out->standstill_since_s = sw->standstill_since_s;
	cia402_emu_unlock(&sw->emu);
}

struct sim *sim_wire_sim(struct sim_wire *sw)
{
	return sw->sim;
}

struct cia402_emu *sim_wire_drive_emu(struct sim_wire *sw)
{
	return &sw->emu;
}

struct lms_emu *sim_wire_lms_emu(struct sim_wire *sw)
{
	return &sw->lms;
}

void sim_wire_lock(struct sim_wire *sw)
{
	pthread_mutex_lock(&sw->mu);
}

void sim_wire_unlock(struct sim_wire *sw)
{
	pthread_mutex_unlock(&sw->mu);
}

int sim_wire_adapter_busoff(struct sim_wire *sw, bool busoff)
{
	if (!sw || !sw->bus_ok || sw->ep_bridge < 0)
		return NBV_EINVAL;
	return canbus_set_busoff(&sw->bus, (unsigned)sw->ep_bridge, busoff);
}

const char *sim_wire_stats_text(struct sim_wire *sw, char *buf, size_t len)
{
	struct lms_emu_stats ls;
	lms_emu_get_stats(&sw->lms, &ls);
	struct canlink_status bs, es;
	memset(&bs, 0, sizeof bs);
	memset(&es, 0, sizeof es);
	cia402_emu_lock(&sw->emu);
	const struct cia402_emu_drive *a = &sw->emu.d[0], *b = &sw->emu.d[1];
	(void)canlink_status(&sw->emu.link, &es);
	snprintf(buf, len,
		 "drives: t %.3f s, frames in %u out %u tx_err %u, emu rx_dropped %u; "
		 "L sync %u tpdo %u rpdo %u emcy %u; R sync %u tpdo %u rpdo %u emcy %u; "
		 "adapter: to bus %u to host %u errors %u; "
		 "lms: scans %u skipped %u resets %u naks %u; longest drive step %.1f ms at %.3f s",
		 sw->emu.t_s, sw->emu.frames_in, sw->emu.frames_out, sw->emu.tx_errors,
		 es.rx_dropped, a->sync_seen, a->tpdo_sent, a->rpdo_seen, a->emcy_sent,
		 b->sync_seen, b->tpdo_sent, b->rpdo_seen, b->emcy_sent, sw->br.frames_to_bus,
		 sw->br.frames_to_host, sw->br.errors, ls.scans_sent, ls.scans_skipped, ls.resets,
		 ls.naks_sent, 1e3 * sw->max_step_s, sw->max_step_at_s);
	cia402_emu_unlock(&sw->emu);
	(void)bs;
	return buf;
}
