/* The Robuter base over CANopen (see drivers/robuter.h). */
#include "drivers/robuter.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/nbv_err.h"

#define TPDO_STATUS 0 /* TPDO1: statusword + position actual */
#define TPDO_VEL    1 /* TPDO2: velocity actual + error code */
/* Cycles a single read_odom may run before giving up (also bounded by timeout_ms). */
#define ROBUTER_MAX_CYCLES_PER_READ 1000u

void robuter_default_config(struct robuter_config *c)
{
	memset(c, 0, sizeof *c);
	c->node_left = 1;
	c->node_right = 2;
	c->controller_node = 5;
	c->wheel_radius_m = 0.12;
	c->track_m = 0.60;
	c->counts_per_rev = 8024;
	c->gear_ratio = 1;
	c->sign_left = 1;
	c->sign_right = -1;
	c->vel_unit_cps = 1;
	c->sync_hz = 50;
	c->controller_hb_ms = 100;
	c->drive_hb_ms = 100;
	c->drive_consumer_ms = 250;
	c->controller_consumer_ms = 300;
	c->stale_cycles = 5;
	c->sdo_timeout_ms = 100;
	c->enable_timeout_ms = 2000;
	c->max_fault_resets = 2;
	c->max_wheel_mps = 1.0;
	c->accel_mps2 = 1.0;
	c->decel_mps2 = 1.0;
	c->quick_stop_decel_mps2 = 3.0;
	c->stop_timeout_ms = 3000;
	c->configure_pdos = true;
	c->listen_only = false;
}

int robuter_check_config(const struct robuter_config *c, char *why, size_t why_len)
{
	const char *bad = NULL;
	if (c->node_left < 1 || c->node_left > 127)
		bad = "node_left must be 1..127";
	else if (c->node_right < 1 || c->node_right > 127 || c->node_right == c->node_left)
		bad = "node_right must be 1..127 and differ from node_left";
	else if (c->controller_node < 1 || c->controller_node > 127 ||
		 c->controller_node == c->node_left || c->controller_node == c->node_right)
		bad = "controller_node must be 1..127 and differ from the drives";
	else if (!(c->wheel_radius_m > 0 && c->wheel_radius_m < 10))
		bad = "wheel_radius_m must be in (0, 10)";
	else if (!(c->track_m > 0 && c->track_m < 20))
		bad = "track_m must be in (0, 20)";
	else if (!(c->counts_per_rev > 0) || !(c->gear_ratio > 0))
		bad = "counts_per_rev and gear_ratio must be > 0";
	else if ((c->sign_left != 1 && c->sign_left != -1) ||
		 (c->sign_right != 1 && c->sign_right != -1))
		bad = "wheel signs must be +1 or -1";
	else if (!(c->vel_unit_cps > 0))
		bad = "vel_unit_cps must be > 0";
	else if (!(c->sync_hz >= 1 && c->sync_hz <= 1000))
		bad = "sync_hz must be in [1, 1000]";
	else if (c->stale_cycles < 1 || c->stale_cycles > 1000)
		bad = "stale_cycles must be 1..1000";
	else if (!(c->max_wheel_mps > 0) || !(c->accel_mps2 > 0) || !(c->decel_mps2 > 0) ||
		 !(c->quick_stop_decel_mps2 > 0))
		bad = "speed and acceleration limits must be > 0";
	else if (c->sdo_timeout_ms == 0 || c->enable_timeout_ms == 0)
		bad = "timeouts must be > 0";
	else if (c->controller_hb_ms == 0 || c->drive_hb_ms == 0 || c->drive_hb_ms > 0xFFFFu)
		bad = "heartbeat producer times must be 1..65535 ms";
	else if ((c->drive_consumer_ms && c->controller_hb_ms >= c->drive_consumer_ms) ||
		 (c->controller_consumer_ms && c->drive_hb_ms >= c->controller_consumer_ms))
		bad = "a heartbeat producer time must be shorter than its consumer time";
	if (bad) {
		if (why && why_len)
			snprintf(why, why_len, "robuter: %s", bad);
		return NBV_EINVAL;
	}
	return NBV_OK;
}

/* Counts per metre of wheel travel (unsigned). */
static double counts_per_m(const struct robuter_config *c)
{
	return c->counts_per_rev * c->gear_ratio / (2.0 * GEOM_PI * c->wheel_radius_m);
}

void robuter_wheel_targets(const struct robuter_config *c, double v_mps, double omega_radps,
			   int32_t *left, int32_t *right)
{
	double vl = v_mps - omega_radps * c->track_m / 2.0;
	double vr = v_mps + omega_radps * c->track_m / 2.0;
	double m = fmax(fabs(vl), fabs(vr));
	if (!(m <= c->max_wheel_mps) && m > 0) { /* also catches NaN */
		double k = isfinite(m) ? c->max_wheel_mps / m : 0.0;
		vl *= k;
		vr *= k;
	}
	if (!isfinite(vl) || !isfinite(vr))
		vl = vr = 0;
	double s = counts_per_m(c) / c->vel_unit_cps;
	*left = (int32_t)lround(c->sign_left * vl * s);
	*right = (int32_t)lround(c->sign_right * vr * s);
}

double robuter_counts_to_m(const struct robuter_config *c, int side, int32_t d_counts)
{
	int sign = side == 0 ? c->sign_left : c->sign_right;
	return sign * (double)d_counts / counts_per_m(c);
}

void robuter_odom_step(const struct robuter_config *c, struct pose2 *pose, double d_left_m,
		       double d_right_m)
{
	double ds = 0.5 * (d_left_m + d_right_m);
	double dth = (d_right_m - d_left_m) / c->track_m;
	double mid = pose->theta + 0.5 * dth;
	pose->x += ds * cos(mid);
	pose->y += ds * sin(mid);
	pose->theta = geom_angle_norm(pose->theta + dth);
}

static uint32_t accel_units(const struct robuter *r, double mps2)
{
	double u = mps2 * counts_per_m(&r->cfg) / r->cfg.vel_unit_cps;
	return u < 1 ? 1u : u > 4e9 ? 4000000000u : (uint32_t)lround(u);
}

int robuter_init(struct robuter *r, struct canlink link, const struct robuter_config *cfg,
		 double (*clock)(void *user), void *clock_user)
{
	if (!r || !cfg)
		return NBV_EINVAL;
	memset(r, 0, sizeof *r);
	if (robuter_check_config(cfg, r->err, sizeof r->err))
		return NBV_EINVAL;
	r->cfg = *cfg;
	int rc = canopen_init(&r->co, link, clock, clock_user, cfg->controller_node,
			      cfg->listen_only ? 0 : cfg->controller_hb_ms);
	if (rc)
		return rc;
	r->co.listen_only = cfg->listen_only;
	r->co.sdo_tries = ROBUTER_SDO_TRIES;
	r->node[0] = cfg->node_left;
	r->node[1] = cfg->node_right;
	for (int i = 0; i < 2; i++) {
		rc = canopen_add_node(&r->co, r->node[i],
				      cfg->listen_only ? 0 : cfg->controller_consumer_ms);
		if (rc < 0)
			return rc;
	}
	r->pose = pose_identity();
	return NBV_OK;
}

static double now_s(struct robuter *r)
{
	return canopen_now(&r->co);
}

static int send_rpdo(struct robuter *r, int i)
{
	uint8_t b[6];
	uint16_t cw = r->cw[i];
	uint32_t t = (uint32_t)r->target[i];
	b[0] = (uint8_t)cw;
	b[1] = (uint8_t)(cw >> 8);
	for (int k = 0; k < 4; k++)
		b[2 + k] = (uint8_t)(t >> (8 * k));
	return canopen_send_rpdo(&r->co, 1, r->node[i], b, 6);
}

static int do_quick_stop(struct robuter *r, int only)
{
	int rc = NBV_OK;
	for (int i = 0; i < 2; i++) {
		if (only >= 0 && i != only)
			continue;
		r->cw[i] = CIA402_CW_QUICK_STOP;
		r->target[i] = 0;
		int e = send_rpdo(r, i);
		if (e && !rc)
			rc = e;
	}
	if (only < 0 || r->enabled)
		r->quick_stopped = true;
	r->enabled = false;
	return rc;
}

/* Quick-stop both drives and record why. */
static void safety_fail(struct robuter *r, const char *msg)
{
	int q = do_quick_stop(r, -1);
	snprintf(r->err, sizeof r->err, "%s; quick stop %s", msg,
		 q ? "could not be sent" : "sent to both drives");
}

/* ---- bring-up ------------------------------------------------------------------------- */

static int sdo_w(struct robuter *r, uint8_t node, uint16_t idx, uint8_t sub, uint32_t v,
		 unsigned size)
{
	int rc = canopen_sdo_download(&r->co, node, idx, sub, v, size, r->cfg.sdo_timeout_ms);
	if (rc)
		snprintf(r->err, sizeof r->err, "enable: %s", r->co.err);
	return rc;
}

static int configure_drive(struct robuter *r, int i)
{
	uint8_t n = r->node[i];
	const struct robuter_config *c = &r->cfg;
	int rc;
	rc = sdo_w(r, n, 0x1017, 0, c->drive_hb_ms, 2);
	if (rc)
		return rc;
	rc = sdo_w(r, n, 0x1016, 1,
		   (uint32_t)c->controller_node << 16 | (c->drive_consumer_ms & 0xFFFFu), 4);
	if (rc)
		return rc;
	if (c->configure_pdos) {
		static const uint32_t rpdo1[] = {0x60400010u, 0x60FF0020u};
		static const uint32_t tpdo1[] = {0x60410010u, 0x60640020u};
		static const uint32_t tpdo2[] = {0x606C0020u, 0x603F0010u};
		rc = canopen_config_pdo(&r->co, n, false, 1, CANOPEN_COB_RPDO(1, n), 255, rpdo1, 2,
					c->sdo_timeout_ms);
		if (!rc)
			rc = canopen_config_pdo(&r->co, n, true, 1, CANOPEN_COB_TPDO(1, n), 1,
						tpdo1, 2, c->sdo_timeout_ms);
		if (!rc)
			rc = canopen_config_pdo(&r->co, n, true, 2, CANOPEN_COB_TPDO(2, n), 1,
						tpdo2, 2, c->sdo_timeout_ms);
		if (rc) {
			snprintf(r->err, sizeof r->err, "enable: PDO mapping: %s", r->co.err);
			return rc;
		}
		/* Quiet the PDOs we do not use (best effort: a drive may lack them). */
		for (unsigned k = 3; k <= 4; k++)
			(void)canopen_sdo_download(&r->co, n, (uint16_t)(0x1800u + k - 1), 1,
						   CANOPEN_COB_TPDO(k, n) | CANOPEN_PDO_DISABLED, 4,
						   c->sdo_timeout_ms);
	}
	rc = sdo_w(r, n, CIA402_OBJ_MODE, 0, CIA402_MODE_PROFILE_VELOCITY, 1);
	if (rc)
		return rc;
	rc = sdo_w(r, n, CIA402_OBJ_TARGET_VELOCITY, 0, 0, 4);
	if (rc)
		return rc;
	rc = sdo_w(r, n, CIA402_OBJ_PROFILE_ACCEL, 0, accel_units(r, c->accel_mps2), 4);
	if (!rc)
		rc = sdo_w(r, n, CIA402_OBJ_PROFILE_DECEL, 0, accel_units(r, c->decel_mps2), 4);
	if (rc)
		return rc;
	/* 0x6085 is optional in some drives: keep their own value if it is missing. */
	(void)canopen_sdo_download(&r->co, n, CIA402_OBJ_QUICKSTOP_DECEL, 0,
				   accel_units(r, c->quick_stop_decel_mps2), 4, c->sdo_timeout_ms);
	return NBV_OK;
}

static int rb_enable(void *ctx)
{
	struct robuter *r = ctx;
	if (r->cfg.listen_only) {
		snprintf(r->err, sizeof r->err, "enable: listen-only (replay) mode sends nothing");
		return NBV_ESTATE;
	}
	int rc;
	for (int i = 0; i < 2; i++) {
		rc = canopen_nmt(&r->co, CANOPEN_NMT_PREOP, r->node[i]);
		if (rc) {
			snprintf(r->err, sizeof r->err, "enable: %s", r->co.err);
			return rc;
		}
	}
	(void)canopen_wait(&r->co, 10, NULL, NULL); /* let the nodes settle, collect EMCYs */
	for (int i = 0; i < 2; i++) {
		rc = configure_drive(r, i);
		if (rc)
			return rc;
	}
	for (int i = 0; i < 2; i++) {
		rc = canopen_nmt(&r->co, CANOPEN_NMT_START, r->node[i]);
		if (rc) {
			snprintf(r->err, sizeof r->err, "enable: %s", r->co.err);
			return rc;
		}
	}
	struct cia402_enable_params p = {
		.timeout_ms = r->cfg.enable_timeout_ms,
		.sdo_timeout_ms = r->cfg.sdo_timeout_ms,
		.settle_ms = 5,
		.max_fault_resets = r->cfg.max_fault_resets,
	};
	for (int i = 0; i < 2; i++) {
		enum cia402_state st;
		rc = cia402_enable(&r->co, r->node[i], &p, &st);
		if (rc) {
			snprintf(r->err, sizeof r->err, "enable: node %u: %s", r->node[i],
				 r->co.err);
			/* Do not leave one wheel powered alone. */
			if (i == 1)
				(void)do_quick_stop(r, 0);
			return rc;
		}
	}
	for (int i = 0; i < 2; i++) {
		r->cw[i] = CIA402_CW_ENABLE_OP;
		r->target[i] = 0;
		r->missed[i] = 0;
		/* The state cia402_enable() read (SDO): operation enabled. Until the first
		 * TPDO1 arrives, the checks of an incomplete cycle see this, not a zero. */
		r->statusword[i] = 0x0027u;
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		n->emcy_active = false;
		r->seq_ref[i][0] = n->tpdo[0].seq;
		r->seq_ref[i][1] = n->tpdo[1].seq;
	}
	canopen_arm_heartbeat(&r->co);
	r->co.busoff = false;
	r->started = true;
	r->enabled = true;
	r->quick_stopped = false;
	r->fault = false;
	r->fault_code = 0;
	r->next_sync_s = now_s(r);
	r->err[0] = '\0';
	return NBV_OK;
}

/* ---- cycle ------------------------------------------------------------------------------ */

struct fresh_ctx {
	struct robuter *r;
	bool need_vel;
};

static bool tpdos_fresh(void *user)
{
	struct fresh_ctx *f = user;
	struct robuter *r = f->r;
	for (int i = 0; i < 2; i++) {
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		if (n->tpdo[TPDO_STATUS].seq == r->seq_ref[i][TPDO_STATUS])
			return false;
		if (f->need_vel && n->tpdo[TPDO_VEL].seq == r->seq_ref[i][TPDO_VEL])
			return false;
	}
	return true;
}

static int32_t rd_i32(const uint8_t *p)
{
	return (int32_t)((uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
			 (uint32_t)p[3] << 24);
}

/* Take in fresh feedback and integrate odometry. */
static void absorb(struct robuter *r, double t_s)
{
	int32_t dpos[2] = {0, 0};
	for (int i = 0; i < 2; i++) {
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		if (n->tpdo[TPDO_STATUS].seq != r->seq_ref[i][TPDO_STATUS] &&
		    n->tpdo[TPDO_STATUS].dlc >= 6) {
			const uint8_t *d = n->tpdo[TPDO_STATUS].data;
			r->statusword[i] = (uint16_t)(d[0] | d[1] << 8);
			int32_t p = rd_i32(d + 2);
			/* Modular difference: a wrapping 32-bit counter is fine. */
			dpos[i] = (int32_t)((uint32_t)p - (uint32_t)r->pos[i]);
			r->pos[i] = p;
		}
		if (n->tpdo[TPDO_VEL].seq != r->seq_ref[i][TPDO_VEL] &&
		    n->tpdo[TPDO_VEL].dlc >= 4) {
			const uint8_t *d = n->tpdo[TPDO_VEL].data;
			r->vel[i] = rd_i32(d);
			if (n->tpdo[TPDO_VEL].dlc >= 6)
				r->err_code[i] = (uint16_t)(d[4] | d[5] << 8);
		}
		r->seq_ref[i][TPDO_STATUS] = n->tpdo[TPDO_STATUS].seq;
		r->seq_ref[i][TPDO_VEL] = n->tpdo[TPDO_VEL].seq;
		r->missed[i] = 0;
	}
	if (!r->have_ref) {
		r->have_ref = true; /* first sample: the reference, pose stays at the origin */
	} else {
		double dl = robuter_counts_to_m(&r->cfg, 0, dpos[0]);
		double dr = robuter_counts_to_m(&r->cfg, 1, dpos[1]);
		robuter_odom_step(&r->cfg, &r->pose, dl, dr);
	}
	double s = r->cfg.vel_unit_cps / counts_per_m(&r->cfg);
	double vl = r->cfg.sign_left * r->vel[0] * s;
	double vr = r->cfg.sign_right * r->vel[1] * s;
	r->v_mps = 0.5 * (vl + vr);
	r->omega_radps = (vr - vl) / r->cfg.track_m;
	r->t_s = t_s;
	r->cycles++;
}

static void fill_odom(const struct robuter *r, struct base_odom *out)
{
	out->pose = r->pose;
	out->t_s = r->t_s;
	out->v_mps = r->v_mps;
	out->omega_radps = r->omega_radps;
}

/* Faults and safety conditions after a cycle; NBV_OK if none. */
static int check_safety(struct robuter *r)
{
	if (r->co.busoff) {
		safety_fail(r, "CAN bus-off on the controller's interface");
		return NBV_ESAFETY;
	}
	for (int i = 0; i < 2; i++) {
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		enum cia402_state st = cia402_decode(r->statusword[i]);
		bool faulted = (r->statusword[i] & CIA402_SW_FAULT) || n->emcy_active;
		if (faulted && !r->fault) {
			r->fault = true;
			r->fault_code = n->emcy_active ? n->emcy.code : r->err_code[i];
			char detail[96];
			snprintf(detail, sizeof detail, "EMCY 0x%04X (%s), state '%s'",
				 r->fault_code, canopen_emcy_text(r->fault_code),
				 cia402_state_name(st));
			char msg[160];
			snprintf(msg, sizeof msg, "node %u fault: %s", r->node[i], detail);
			int q = do_quick_stop(r, 1 - i);
			r->enabled = false;
			snprintf(r->err, sizeof r->err, "%s; quick stop %s", msg,
				 q ? "could not be sent" : "sent to the other drive");
			return NBV_EFAULT;
		}
		if (n->hb_lost && r->enabled) {
			char m[96];
			snprintf(m, sizeof m, "node %u heartbeat lost (nothing for %u ms)",
				 r->node[i], r->cfg.controller_consumer_ms);
			safety_fail(r, m);
			return NBV_ESAFETY;
		}
		if (r->enabled && st != CIA402_OPERATION_ENABLED) {
			char m[96];
			snprintf(m, sizeof m, "node %u left operation enabled: now '%s'",
				 r->node[i], cia402_state_name(st));
			safety_fail(r, m);
			return NBV_ESAFETY;
		}
	}
	return NBV_OK;
}

static uint32_t ms_until(struct robuter *r, double t)
{
	double d = t - now_s(r);
	return d <= 0 ? 0u : (uint32_t)ceil(d * 1e3 - 1e-6);
}

static int read_listen(struct robuter *r, struct base_odom *out, uint32_t timeout_ms)
{
	struct fresh_ctx fc = {r, false};
	int rc = canopen_wait(&r->co, timeout_ms, tpdos_fresh, &fc);
	if (rc) {
		if (rc == NBV_ETIMEDOUT)
			snprintf(r->err, sizeof r->err, "no TPDO1 from both drives in %u ms",
				 timeout_ms);
		else
			snprintf(r->err, sizeof r->err, "%s", r->co.err);
		return rc;
	}
	double t = r->co.sync_seen != r->sync_seen_ref ? r->co.sync_seen_t_s : now_s(r);
	r->sync_seen_ref = r->co.sync_seen;
	absorb(r, t);
	for (int i = 0; i < 2; i++) {
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		if ((r->statusword[i] & CIA402_SW_FAULT) || n->emcy_active) {
			r->fault = true;
			r->fault_code = n->emcy_active ? n->emcy.code : r->err_code[i];
		}
	}
	r->enabled = cia402_decode(r->statusword[0]) == CIA402_OPERATION_ENABLED &&
		     cia402_decode(r->statusword[1]) == CIA402_OPERATION_ENABLED;
	fill_odom(r, out);
	return NBV_OK;
}

static int rb_read_odom(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	struct robuter *r = ctx;
	if (!out)
		return NBV_EINVAL;
	if (r->cfg.listen_only)
		return read_listen(r, out, timeout_ms);
	if (!r->started) {
		snprintf(r->err, sizeof r->err, "read_odom: base not enabled");
		return NBV_ESTATE;
	}
	double period = 1.0 / r->cfg.sync_hz;
	double deadline = now_s(r) + timeout_ms * 1e-3;
	for (unsigned cyc = 0; cyc < ROBUTER_MAX_CYCLES_PER_READ; cyc++) {
		/* Wait for the SYNC time, serving the bus meanwhile. */
		uint32_t w = ms_until(r, r->next_sync_s);
		if (w) {
			int rc = canopen_wait(&r->co, w, NULL, NULL);
			if (rc != NBV_ETIMEDOUT && rc != NBV_OK) {
				/* The link failed (interface down): stopped, as when a send fails,
				 * so motion needs a new enable once the bus is back. */
				snprintf(r->err, sizeof r->err, "%s", r->co.err);
				(void)do_quick_stop(r, -1);
				return rc;
			}
		}
		double t_sync = now_s(r);
		/* The first cycle always runs: a caller that comes late (not scheduled) is
		 * not a drive that failed to answer. */
		if (cyc > 0 && t_sync > deadline + 1e-9) {
			snprintf(r->err, sizeof r->err, "read_odom: no sample within %u ms",
				 timeout_ms);
			return NBV_ETIMEDOUT;
		}
		/* Bus-off seen while waiting: say so, rather than fail the sends below on
		 * an adapter that refuses them (slcan BEL). */
		if (r->co.busoff) {
			safety_fail(r, "CAN bus-off on the controller's interface");
			return NBV_ESAFETY;
		}
		int rc = NBV_OK;
		for (int i = 0; i < 2 && !rc; i++)
			rc = send_rpdo(r, i);
		if (!rc)
			rc = canopen_sync(&r->co);
		if (rc) {
			snprintf(r->err, sizeof r->err, "cycle: %s", r->co.err);
			(void)do_quick_stop(r, -1);
			return rc;
		}
		r->next_sync_s += period;
		if (r->next_sync_s < t_sync)
			r->next_sync_s = t_sync + period; /* fell behind: skip, do not burst */
		struct fresh_ctx fc = {r, true};
		rc = canopen_wait(&r->co, ms_until(r, r->next_sync_s), tpdos_fresh, &fc);
		if (rc != NBV_OK && rc != NBV_ETIMEDOUT) {
			snprintf(r->err, sizeof r->err, "%s", r->co.err);
			(void)do_quick_stop(r, -1);
			return rc;
		}
		if (rc == NBV_OK) {
			absorb(r, t_sync);
			int s = check_safety(r);
			fill_odom(r, out);
			return s;
		}
		/* Incomplete cycle: count it per drive that stayed silent. */
		for (int i = 0; i < 2; i++) {
			struct canopen_node *n = canopen_node(&r->co, r->node[i]);
			bool got = n->tpdo[0].seq != r->seq_ref[i][0] &&
				   n->tpdo[1].seq != r->seq_ref[i][1];
			if (!got)
				r->missed[i]++;
			if (r->missed[i] >= r->cfg.stale_cycles) {
				char m[96];
				snprintf(m, sizeof m,
					 "node %u: no TPDO for %u SYNC cycles (stale feedback)",
					 r->node[i], r->missed[i]);
				safety_fail(r, m);
				return NBV_ESAFETY;
			}
		}
		int s = check_safety(r); /* a heartbeat loss shows up here too */
		if (s)
			return s;
	}
	snprintf(r->err, sizeof r->err, "read_odom: no complete cycle");
	return NBV_ETIMEDOUT;
}

static int rb_set_velocity(void *ctx, double v_mps, double omega_radps)
{
	struct robuter *r = ctx;
	if (!r->enabled) {
		snprintf(r->err, sizeof r->err, "set_velocity: drives not enabled%s",
			 r->quick_stopped ? " (quick stop active: enable again)" : "");
		return NBV_ESTATE;
	}
	if (!isfinite(v_mps) || !isfinite(omega_radps))
		return NBV_EINVAL;
	robuter_wheel_targets(&r->cfg, v_mps, omega_radps, &r->target[0], &r->target[1]);
	return NBV_OK;
}

static int rb_stop(void *ctx)
{
	struct robuter *r = ctx;
	if (r->cfg.listen_only || !r->started)
		return NBV_ESTATE;
	r->target[0] = r->target[1] = 0;
	if (!r->enabled)
		return NBV_OK; /* already stopped (quick stop or fault) */
	/* Keep cycling until both wheels stand still (velocity actual ~0 for 2 cycles). */
	unsigned still = 0;
	double deadline = now_s(r) + r->cfg.stop_timeout_ms * 1e-3;
	uint32_t period_ms = (uint32_t)ceil(1000.0 / r->cfg.sync_hz);
	double eps_units = 0.002 * counts_per_m(&r->cfg) / r->cfg.vel_unit_cps; /* 2 mm/s */
	for (unsigned k = 0; k < ROBUTER_MAX_CYCLES_PER_READ && now_s(r) < deadline; k++) {
		struct base_odom o;
		int rc = rb_read_odom(r, &o, 10 * period_ms + 100);
		if (rc)
			return rc;
		if (fabs((double)r->vel[0]) <= eps_units && fabs((double)r->vel[1]) <= eps_units) {
			if (++still >= 2)
				return NBV_OK;
		} else {
			still = 0;
		}
	}
	snprintf(r->err, sizeof r->err, "stop: wheels still moving after %u ms",
		 r->cfg.stop_timeout_ms);
	return NBV_ETIMEDOUT;
}

static int rb_quick_stop(void *ctx)
{
	struct robuter *r = ctx;
	if (r->cfg.listen_only)
		return NBV_ESTATE;
	int rc = do_quick_stop(r, -1);
	if (rc)
		snprintf(r->err, sizeof r->err, "quick stop: %s", r->co.err);
	return rc;
}

static int rb_status(void *ctx, struct base_status *out)
{
	struct robuter *r = ctx;
	memset(out, 0, sizeof *out);
	out->enabled = r->enabled;
	out->fault = r->fault;
	out->quick_stopped = r->quick_stopped;
	out->fault_code = r->fault_code;
	double now = now_s(r);
	double age = 0;
	for (int i = 0; i < 2; i++) {
		struct canopen_node *n = canopen_node(&r->co, r->node[i]);
		double a = now - n->hb_t_s; /* since the last heartbeat, or since arming */
		if (n->tpdo[0].seq)
			a = fmin(a, now - n->tpdo[0].t_s);
		if (a > age)
			age = a;
	}
	out->heartbeat_age_ms = age < 0 ? 0u : age > 4e6 ? 4000000000u : (uint32_t)(age * 1e3);
	snprintf(out->text, sizeof out->text, "L:%s R:%s%s",
		 cia402_state_name(cia402_decode(r->statusword[0])),
		 cia402_state_name(cia402_decode(r->statusword[1])),
		 r->cfg.listen_only ? " (listen)" : "");
	return NBV_OK;
}

static const char *rb_last_error(void *ctx)
{
	struct robuter *r = ctx;
	return r->err;
}

static const struct base_ops robuter_ops = {
	.enable = rb_enable,
	.set_velocity = rb_set_velocity,
	.read_odom = rb_read_odom,
	.stop = rb_stop,
	.quick_stop = rb_quick_stop,
	.status = rb_status,
	.last_error = rb_last_error,
};

struct base robuter_base(struct robuter *r)
{
	return (struct base){.ops = &robuter_ops, .ctx = r};
}
