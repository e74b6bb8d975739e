/* CiA 402 wheel-drive emulator (see sim/cia402_emu.h). */
#include "sim/cia402_emu.h"

#include <math.h>
#include <poll.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "drivers/canbus.h"
#include "drivers/canopen.h"
#include "drivers/rt_mutex.h"
#include "sim/emu_thread.h"

/* Frames handled per step at most: a full in-process bus queue. */
#define EMU_RX_PER_STEP 512u

struct cia402_emu_config cia402_emu_default_config(uint8_t node_id)
{
	struct cia402_emu_config c = {
		.node_id = node_id,
		.vel_unit_cps = 1.0,
		.accel = 50000,
		.decel = 50000,
		.qs_decel = 200000,
	};
	return c;
}

static void default_pdos(struct cia402_emu_drive *d)
{
	memset(d->rpdo, 0, sizeof d->rpdo);
	memset(d->tpdo, 0, sizeof d->tpdo);
	for (unsigned k = 0; k < 4; k++) {
		d->rpdo[k].cob = (CANOPEN_COB_RPDO(k + 1, d->node)) | CANOPEN_PDO_DISABLED;
		d->rpdo[k].trans = 255;
		d->tpdo[k].cob = (CANOPEN_COB_TPDO(k + 1, d->node)) | CANOPEN_PDO_DISABLED;
		d->tpdo[k].trans = 255;
	}
	/* CiA 402 style defaults: RPDO1 = controlword, TPDO1 = statusword. */
	d->rpdo[0].cob &= ~CANOPEN_PDO_DISABLED;
	d->rpdo[0].n_map = 1;
	d->rpdo[0].map[0] = 0x60400010u;
	d->tpdo[0].cob &= ~CANOPEN_PDO_DISABLED;
	d->tpdo[0].trans = 1;
	d->tpdo[0].n_map = 1;
	d->tpdo[0].map[0] = 0x60410010u;
}

static void reset_app(struct cia402_emu *e, unsigned i)
{
	struct cia402_emu_drive *d = &e->d[i];
	const struct cia402_emu_config *c = &e->cfg[i];
	double pos = d->pos_counts; /* the wheel does not jump on a reset */
	struct cia402_emu_drive keep = *d;
	memset(d, 0, sizeof *d);
	d->node = c->node_id;
	d->pos_counts = pos;
	d->accel = c->accel;
	d->decel = c->decel;
	d->qs_decel = c->qs_decel;
	d->st = CIA402_NOT_READY;
	d->nmt = CANOPEN_STATE_BOOTUP;
	d->boot_pending = true;
	/* Fault injection and counters survive a reset (they belong to the test). */
	d->drop_tpdos = keep.drop_tpdos;
	d->silent = keep.silent;
	d->sticky_resets = keep.sticky_resets;
	d->sdo_requests = keep.sdo_requests;
	d->sdo_aborts = keep.sdo_aborts;
	d->emcy_sent = keep.emcy_sent;
	d->tpdo_sent = keep.tpdo_sent;
	d->rpdo_seen = keep.rpdo_seen;
	d->sync_seen = keep.sync_seen;
	default_pdos(d);
}

int cia402_emu_init(struct cia402_emu *e, struct canlink link, const struct cia402_emu_config *cfg,
		    unsigned n)
{
	if (!e || !cfg || n == 0 || n > CIA402_EMU_MAX_DRIVES)
		return NBV_EINVAL;
	memset(e, 0, sizeof *e);
	e->link = link;
	e->n = n;
	for (unsigned i = 0; i < n; i++) {
		if (cfg[i].node_id < 1 || cfg[i].node_id > 127 || !(cfg[i].vel_unit_cps > 0))
			return NBV_EINVAL;
		e->cfg[i] = cfg[i];
		reset_app(e, i);
		e->d[i].pos_counts = 0;
	}
	if (rt_mutex_init(&e->mu))
		return NBV_EIO;
	return NBV_OK;
}

int cia402_emu_index(const struct cia402_emu *e, uint8_t node_id)
{
	for (unsigned i = 0; i < e->n; i++)
		if (e->d[i].node == node_id)
			return (int)i;
	return -1;
}

static void send(struct cia402_emu *e, struct cia402_emu_drive *d, uint32_t id, const uint8_t *data,
		 uint8_t len)
{
	if (d->silent)
		return;
	struct canlink_frame f = canlink_frame_make(id, data, len);
	int rc = canlink_send(&e->link, &f, 0);
	if (rc && rc != NBV_EFULL)
		e->tx_errors++;
	else
		e->frames_out++;
}

static void emcy(struct cia402_emu *e, struct cia402_emu_drive *d, uint16_t code)
{
	uint8_t b[8] = {(uint8_t)code, (uint8_t)(code >> 8), d->error_reg, 0, 0, 0, 0, 0};
	send(e, d, CANOPEN_COB_EMCY(d->node), b, 8);
	d->emcy_sent++;
}

/* ---- object dictionary ------------------------------------------------------------- */

static uint16_t statusword(const struct cia402_emu_drive *d)
{
	uint16_t sw;
	switch (d->st) {
	case CIA402_NOT_READY: sw = 0x0000; break;
	case CIA402_SWITCH_ON_DISABLED: sw = 0x0040; break;
	case CIA402_READY_TO_SWITCH_ON: sw = 0x0031; break;
	case CIA402_SWITCHED_ON: sw = 0x0033; break;
	case CIA402_OPERATION_ENABLED: sw = 0x0037; break;
	case CIA402_QUICK_STOP_ACTIVE: sw = 0x0017; break;
	case CIA402_FAULT_REACTION_ACTIVE: sw = 0x001F; break;
	case CIA402_FAULT: sw = 0x0008; break;
	case CIA402_UNKNOWN:
	default: sw = 0x0000; break;
	}
	sw |= CIA402_SW_REMOTE;
	if (d->st == CIA402_OPERATION_ENABLED && fabs(d->vel_cps - (double)d->target_vel) < 1.0)
		sw |= CIA402_SW_TARGET_REACHED;
	return sw;
}

/* Object size in bytes, 0 if it does not exist; *ro set for read-only objects. */
static unsigned obj_info(const struct cia402_emu_drive *d, uint16_t idx, uint8_t sub, bool *ro,
			 bool *is_index)
{
	*ro = false;
	*is_index = true;
	if (idx >= 0x1400 && idx <= 0x1403)
		return sub == 0 ? (*ro = true, 1u) : sub == 1 ? 4u : sub == 2 ? 1u : 0u;
	if (idx >= 0x1800 && idx <= 0x1803)
		return sub == 0 ? (*ro = true, 1u) : sub == 1 ? 4u : sub == 2 ? 1u : 0u;
	if ((idx >= 0x1600 && idx <= 0x1603) || (idx >= 0x1A00 && idx <= 0x1A03))
		return sub == 0 ? 1u : sub <= CIA402_EMU_MAX_MAP ? 4u : 0u;
	(void)d;
	unsigned size = 0;
	bool single = true;
	switch (idx) {
	case 0x1000: size = 4, *ro = true; break;
	case 0x1001: size = 1, *ro = true; break;
	case 0x1017: size = 2; break;
	case 0x1016:
		single = false;
		size = sub == 0 ? (*ro = true, 1u) : sub == 1 ? 4u : 0u;
		break;
	case 0x1018:
		single = false;
		size = sub == 0 ? (*ro = true, 1u) : sub == 1 ? (*ro = true, 4u) : 0u;
		break;
	case 0x603F: size = 2, *ro = true; break;
	case 0x6040: size = 2; break;
	case 0x6041: size = 2, *ro = true; break;
	case 0x6060: size = 1; break;
	case 0x6061: size = 1, *ro = true; break;
	case 0x6064: size = 4, *ro = true; break;
	case 0x606C: size = 4, *ro = true; break;
	case 0x60FF: size = 4; break;
	case 0x6083:
	case 0x6084:
	case 0x6085: size = 4; break;
	case 0x6502: size = 4, *ro = true; break;
	default: *is_index = false; return 0;
	}
	if (single && sub != 0)
		return 0;
	return size;
}

static int32_t pos_i32(const struct cia402_emu_drive *d)
{
	/* Wraps like a 32-bit position counter. */
	int64_t p = (int64_t)llround(fmod(d->pos_counts, 4294967296.0));
	return (int32_t)(uint32_t)(uint64_t)p;
}

static uint32_t obj_read(const struct cia402_emu *e, unsigned i, uint16_t idx, uint8_t sub)
{
	const struct cia402_emu_drive *d = &e->d[i];
	double unit = e->cfg[i].vel_unit_cps;
	if (idx >= 0x1400 && idx <= 0x1403) {
		const struct cia402_emu_pdo *p = &d->rpdo[idx - 0x1400];
		return sub == 0 ? 2u : sub == 1 ? p->cob : p->trans;
	}
	if (idx >= 0x1800 && idx <= 0x1803) {
		const struct cia402_emu_pdo *p = &d->tpdo[idx - 0x1800];
		return sub == 0 ? 2u : sub == 1 ? p->cob : p->trans;
	}
	if (idx >= 0x1600 && idx <= 0x1603) {
		const struct cia402_emu_pdo *p = &d->rpdo[idx - 0x1600];
		return sub == 0 ? p->n_map : p->map[sub - 1];
	}
	if (idx >= 0x1A00 && idx <= 0x1A03) {
		const struct cia402_emu_pdo *p = &d->tpdo[idx - 0x1A00];
		return sub == 0 ? p->n_map : p->map[sub - 1];
	}
	switch (idx) {
	case 0x1000: return 0x00020192u; /* CiA 402 (0x192), servo drive */
	case 0x1001: return d->error_reg;
	case 0x1017: return d->hb_ms;
	case 0x1016: return sub == 0 ? 1u : d->hb_consumer;
	case 0x1018: return sub == 0 ? 1u : 0x4E425655u; /* vendor id "NBVU" */
	case 0x603F: return d->error_code;
	case 0x6040: return d->cw;
	case 0x6041: return statusword(d);
	case 0x6060: return (uint8_t)d->mode;
	case 0x6061: return (uint8_t)d->mode_display;
	case 0x6064: return (uint32_t)pos_i32(d);
	case 0x606C: return (uint32_t)(int32_t)lround(d->vel_cps / unit);
	case 0x60FF: return (uint32_t)d->target_vel;
	case 0x6083: return d->accel;
	case 0x6084: return d->decel;
	case 0x6085: return d->qs_decel;
	case 0x6502: return 1u << (CIA402_MODE_PROFILE_VELOCITY - 1); /* pv only */
	default: return 0;
	}
}

static void controlword(struct cia402_emu *e, unsigned i, uint16_t cw);

/* Write after size/ro checks. Returns 0 or an abort code. */
static uint32_t obj_write(struct cia402_emu *e, unsigned i, uint16_t idx, uint8_t sub, uint32_t v)
{
	struct cia402_emu_drive *d = &e->d[i];
	if ((idx >= 0x1400 && idx <= 0x1403) || (idx >= 0x1800 && idx <= 0x1803)) {
		bool t = idx >= 0x1800;
		struct cia402_emu_pdo *p = t ? &d->tpdo[idx - 0x1800] : &d->rpdo[idx - 0x1400];
		if (sub == 1) {
			uint32_t cob = v & 0x7FFu;
			/* The id may only change while the PDO is disabled (CiA 301). */
			if (!(p->cob & CANOPEN_PDO_DISABLED) && !(v & CANOPEN_PDO_DISABLED) &&
			    cob != (p->cob & 0x7FFu))
				return CANOPEN_ABORT_RANGE;
			p->cob = v & (0x7FFu | CANOPEN_PDO_DISABLED);
		} else {
			if (v > 240 && v < 254)
				return CANOPEN_ABORT_RANGE; /* reserved */
			p->trans = (uint8_t)v;
		}
		return 0;
	}
	if ((idx >= 0x1600 && idx <= 0x1603) || (idx >= 0x1A00 && idx <= 0x1A03)) {
		bool t = idx >= 0x1A00;
		struct cia402_emu_pdo *p = t ? &d->tpdo[idx - 0x1A00] : &d->rpdo[idx - 0x1600];
		if (!(p->cob & CANOPEN_PDO_DISABLED))
			return CANOPEN_ABORT_STATE; /* mapping only while disabled */
		if (sub == 0) {
			if (v > CIA402_EMU_MAX_MAP)
				return CANOPEN_ABORT_RANGE;
			unsigned bits = 0;
			for (unsigned k = 0; k < v; k++)
				bits += p->map[k] & 0xFFu;
			if (bits > 64)
				return CANOPEN_ABORT_PARAM_INCOMPAT;
			p->n_map = (uint8_t)v;
			return 0;
		}
		if (p->n_map != 0)
			return CANOPEN_ABORT_STATE; /* count must be 0 while editing */
		uint16_t mi = (uint16_t)(v >> 16);
		uint8_t ms = (uint8_t)(v >> 8);
		unsigned bits = v & 0xFFu;
		bool ro, isx;
		unsigned sz = obj_info(d, mi, ms, &ro, &isx);
		if (sz == 0 || sz * 8 != bits || mi < 0x6000)
			return CANOPEN_ABORT_NOT_MAPPABLE;
		/* RPDOs may only map writable objects. */
		if (!t && ro)
			return CANOPEN_ABORT_NOT_MAPPABLE;
		p->map[sub - 1] = v;
		return 0;
	}
	switch (idx) {
	case 0x1017:
		d->hb_ms = (uint16_t)v;
		d->next_hb_s = e->t_s;
		return 0;
	case 0x1016:
		d->hb_consumer = v;
		d->ctrl_hb_seen = false;
		return 0;
	case 0x6040: controlword(e, i, (uint16_t)v); return 0;
	case 0x6060:
		if ((int8_t)v != CIA402_MODE_PROFILE_VELOCITY)
			return CANOPEN_ABORT_RANGE; /* this drive only does profile velocity */
		d->mode = (int8_t)v;
		d->mode_display = d->mode;
		return 0;
	case 0x60FF: d->target_vel = (int32_t)v; return 0;
	case 0x6083: d->accel = v; return 0;
	case 0x6084: d->decel = v; return 0;
	case 0x6085: d->qs_decel = v; return 0;
	default: return CANOPEN_ABORT_READ_ONLY;
	}
}

static void sdo_reply(struct cia402_emu *e, struct cia402_emu_drive *d, uint8_t cmd, uint16_t idx,
		      uint8_t sub, uint32_t v, uint8_t len)
{
	uint8_t b[8] = {cmd,        (uint8_t)idx,      (uint8_t)(idx >> 8), sub,
			(uint8_t)v, (uint8_t)(v >> 8), (uint8_t)(v >> 16),  (uint8_t)(v >> 24)};
	send(e, d, CANOPEN_COB_SDO_RESP(d->node), b, len);
}

static void sdo_server(struct cia402_emu *e, unsigned i, const struct canlink_frame *f)
{
	struct cia402_emu_drive *d = &e->d[i];
	if (d->nmt != CANOPEN_STATE_PREOP && d->nmt != CANOPEN_STATE_OPERATIONAL)
		return;
	d->sdo_requests++;
	if (f->dlc < 4) {
		d->sdo_aborts++;
		sdo_reply(e, d, 0x80, 0, 0, CANOPEN_ABORT_BAD_COMMAND, 8);
		return;
	}
	uint8_t cmd = f->data[0];
	uint16_t idx = (uint16_t)(f->data[1] | f->data[2] << 8);
	uint8_t sub = f->data[3];
	if (cmd == 0x80)
		return; /* client abort: nothing outstanding in an expedited server */
	bool ro, isx;
	unsigned size = obj_info(d, idx, sub, &ro, &isx);
	uint32_t abort_code = 0;
	unsigned ccs = cmd >> 5;
	if (ccs == 2 && (cmd & 0x1F) == 0) { /* upload */
		if (size == 0)
			abort_code = isx ? CANOPEN_ABORT_NO_SUBINDEX : CANOPEN_ABORT_NO_OBJECT;
		if (!abort_code) {
			uint32_t v = obj_read(e, i, idx, sub);
			uint8_t rc = (uint8_t)(0x43u | ((4u - size) << 2));
			/* Short response as some real devices send it (no padding). */
			sdo_reply(e, d, rc, idx, sub, v, (uint8_t)(4 + size));
			return;
		}
	} else if (ccs == 1 && (cmd & 0x02)) { /* expedited download */
		if (size == 0)
			abort_code = isx ? CANOPEN_ABORT_NO_SUBINDEX : CANOPEN_ABORT_NO_OBJECT;
		else if (ro)
			abort_code = CANOPEN_ABORT_READ_ONLY;
		else if ((cmd & 0x01) && 4u - ((cmd >> 2) & 3u) != size)
			abort_code = CANOPEN_ABORT_TYPE_LEN;
		else if (f->dlc < 4 + size)
			abort_code = CANOPEN_ABORT_TYPE_LEN;
		if (!abort_code) {
			uint32_t v = 0;
			for (unsigned k = 0; k < size; k++)
				v |= (uint32_t)f->data[4 + k] << (8 * k);
			abort_code = obj_write(e, i, idx, sub, v);
			if (!abort_code) {
				sdo_reply(e, d, 0x60, idx, sub, 0, 8);
				return;
			}
		}
	} else {
		abort_code = CANOPEN_ABORT_BAD_COMMAND; /* segmented or unknown */
	}
	d->sdo_aborts++;
	sdo_reply(e, d, 0x80, idx, sub, abort_code, 8);
}

/* ---- CiA 402 state machine (drive side, written independently of drivers/cia402.c) - */

static void controlword(struct cia402_emu *e, unsigned i, uint16_t cw)
{
	struct cia402_emu_drive *d = &e->d[i];
	uint16_t prev = d->cw;
	d->cw = cw;
	bool disable_voltage = !(cw & 0x02);
	bool quick_stop = (cw & 0x06) == 0x02;
	bool shutdown = (cw & 0x87) == 0x06;
	bool switch_on = (cw & 0x8F) == 0x07;
	bool enable_op = (cw & 0x8F) == 0x0F;
	switch (d->st) {
	case CIA402_FAULT:
		if ((cw & 0x80) && !(prev & 0x80)) { /* rising edge of bit 7 */
			if (d->sticky_resets) {
				d->sticky_resets--;
				emcy(e, d, d->error_code); /* still there */
			} else {
				d->st = CIA402_SWITCH_ON_DISABLED; /* 15 */
				d->error_code = 0;
				d->error_reg = 0;
				emcy(e, d, 0x0000);
			}
		}
		break;
	case CIA402_SWITCH_ON_DISABLED:
		if (shutdown)
			d->st = CIA402_READY_TO_SWITCH_ON; /* 2 */
		break;
	case CIA402_READY_TO_SWITCH_ON:
		if (disable_voltage || quick_stop)
			d->st = CIA402_SWITCH_ON_DISABLED; /* 7 */
		else if (switch_on)
			d->st = CIA402_SWITCHED_ON; /* 3 (strict: 0x0F is not accepted here) */
		break;
	case CIA402_SWITCHED_ON:
		if (disable_voltage || quick_stop)
			d->st = CIA402_SWITCH_ON_DISABLED; /* 10 */
		else if (shutdown)
			d->st = CIA402_READY_TO_SWITCH_ON; /* 6 */
		else if (enable_op)
			d->st = CIA402_OPERATION_ENABLED; /* 4 */
		break;
	case CIA402_OPERATION_ENABLED:
		if (disable_voltage)
			d->st = CIA402_SWITCH_ON_DISABLED; /* 9 */
		else if (quick_stop)
			d->st = CIA402_QUICK_STOP_ACTIVE; /* 11 */
		else if (shutdown)
			d->st = CIA402_READY_TO_SWITCH_ON; /* 8 */
		else if (switch_on)
			d->st = CIA402_SWITCHED_ON; /* 5 */
		break;
	case CIA402_QUICK_STOP_ACTIVE:
		if (disable_voltage)
			d->st = CIA402_SWITCH_ON_DISABLED; /* 12 */
		break;
	case CIA402_NOT_READY:
	case CIA402_FAULT_REACTION_ACTIVE:
	case CIA402_UNKNOWN: break;
	}
	if (d->st != CIA402_OPERATION_ENABLED && d->st != CIA402_QUICK_STOP_ACTIVE &&
	    d->st != CIA402_FAULT_REACTION_ACTIVE)
		d->vel_cps = 0; /* power stage off: the brake holds the wheel */
}

/* ---- PDOs ----------------------------------------------------------------------------- */

static void rpdo_apply(struct cia402_emu *e, unsigned i, struct cia402_emu_pdo *p,
		       const uint8_t *data, uint8_t len)
{
	unsigned off = 0;
	for (unsigned k = 0; k < p->n_map; k++) {
		uint16_t mi = (uint16_t)(p->map[k] >> 16);
		uint8_t ms = (uint8_t)(p->map[k] >> 8);
		unsigned bytes = (p->map[k] & 0xFFu) / 8u;
		if (off + bytes > len)
			return; /* too short: CiA 301 says ignore (and EMCY 0x8210) */
		uint32_t v = 0;
		for (unsigned b = 0; b < bytes; b++)
			v |= (uint32_t)data[off + b] << (8 * b);
		off += bytes;
		(void)obj_write(e, i, mi, ms, v);
	}
}

static void tpdo_send(struct cia402_emu *e, unsigned i, struct cia402_emu_pdo *p)
{
	struct cia402_emu_drive *d = &e->d[i];
	uint8_t b[8] = {0};
	unsigned off = 0;
	for (unsigned k = 0; k < p->n_map; k++) {
		uint16_t mi = (uint16_t)(p->map[k] >> 16);
		uint8_t ms = (uint8_t)(p->map[k] >> 8);
		unsigned bytes = (p->map[k] & 0xFFu) / 8u;
		uint32_t v = obj_read(e, i, mi, ms);
		for (unsigned q = 0; q < bytes && off < 8; q++)
			b[off++] = (uint8_t)(v >> (8 * q));
	}
	if (d->drop_tpdos) {
		d->drop_tpdos--;
		return;
	}
	send(e, d, p->cob & 0x7FFu, b, (uint8_t)off);
	d->tpdo_sent++;
}

static void on_sync(struct cia402_emu *e, unsigned i)
{
	struct cia402_emu_drive *d = &e->d[i];
	d->sync_seen++;
	if (d->nmt != CANOPEN_STATE_OPERATIONAL)
		return;
	for (unsigned k = 0; k < 4; k++) {
		struct cia402_emu_pdo *r = &d->rpdo[k];
		if (r->latched) {
			r->latched = false;
			rpdo_apply(e, i, r, r->latch, r->latch_len);
		}
	}
	for (unsigned k = 0; k < 4; k++) {
		struct cia402_emu_pdo *p = &d->tpdo[k];
		if ((p->cob & CANOPEN_PDO_DISABLED) || p->trans == 0 || p->trans > 240)
			continue;
		if (++p->sync_div >= p->trans) {
			p->sync_div = 0;
			tpdo_send(e, i, p);
		}
	}
}

static void nmt(struct cia402_emu *e, unsigned i, uint8_t cmd)
{
	struct cia402_emu_drive *d = &e->d[i];
	switch (cmd) {
	case CANOPEN_NMT_START: d->nmt = CANOPEN_STATE_OPERATIONAL; break;
	case CANOPEN_NMT_STOP: d->nmt = CANOPEN_STATE_STOPPED; break;
	case CANOPEN_NMT_PREOP: d->nmt = CANOPEN_STATE_PREOP; break;
	case CANOPEN_NMT_RESET_NODE: reset_app(e, i); return;
	case CANOPEN_NMT_RESET_COMM: {
		/* Communication objects back to defaults, the drive state stays. */
		enum cia402_state st = d->st;
		uint16_t cw = d->cw;
		int8_t mode = d->mode;
		int32_t tv = d->target_vel;
		double v = d->vel_cps;
		reset_app(e, i);
		d->st = st;
		d->cw = cw;
		d->mode = mode;
		d->mode_display = mode;
		d->target_vel = tv;
		d->vel_cps = v;
		return;
	}
	default: return;
	}
	/* Leaving operational while the motor runs: stop it (loss of PDO control). */
	if (d->nmt != CANOPEN_STATE_OPERATIONAL && d->st == CIA402_OPERATION_ENABLED)
		d->st = CIA402_QUICK_STOP_ACTIVE;
}

void cia402_emu_handle(struct cia402_emu *e, const struct canlink_frame *f)
{
	if (f->err || f->ext || f->rtr)
		return;
	e->frames_in++;
	for (unsigned i = 0; i < e->n; i++) {
		struct cia402_emu_drive *d = &e->d[i];
		if (f->id == CANOPEN_COB_NMT) {
			if (f->dlc == 2 && (f->data[1] == 0 || f->data[1] == d->node))
				nmt(e, i, f->data[0]);
			continue;
		}
		if (d->nmt == CANOPEN_STATE_STOPPED || d->nmt == CANOPEN_STATE_BOOTUP)
			continue;
		if (f->id == CANOPEN_COB_SYNC) {
			on_sync(e, i);
			continue;
		}
		if (f->id == CANOPEN_COB_SDO_REQ(d->node)) {
			sdo_server(e, i, f);
			continue;
		}
		uint8_t hb_node = (uint8_t)(d->hb_consumer >> 16);
		if (hb_node && f->id == CANOPEN_COB_HB(hb_node) && f->dlc >= 1) {
			d->ctrl_hb_seen = true;
			d->ctrl_hb_s = e->t_s;
			continue;
		}
		if (d->nmt != CANOPEN_STATE_OPERATIONAL)
			continue;
		for (unsigned k = 0; k < 4; k++) {
			struct cia402_emu_pdo *p = &d->rpdo[k];
			if ((p->cob & CANOPEN_PDO_DISABLED) || f->id != (p->cob & 0x7FFu))
				continue;
			d->rpdo_seen++;
			if (p->trans <= 240) {
				p->latched = true;
				memcpy(p->latch, f->data, f->dlc);
				p->latch_len = f->dlc;
			} else {
				rpdo_apply(e, i, p, f->data, f->dlc);
			}
		}
	}
}

/* ---- dynamics ------------------------------------------------------------------------ */

static double ramp(double v, double target, double rate, double dt)
{
	double dv = target - v;
	double max = rate * dt;
	if (dv > max)
		dv = max;
	if (dv < -max)
		dv = -max;
	return v + dv;
}

static void dynamics(struct cia402_emu *e, unsigned i, double dt)
{
	struct cia402_emu_drive *d = &e->d[i];
	double unit = e->cfg[i].vel_unit_cps;
	double v0 = d->vel_cps;
	switch (d->st) {
	case CIA402_NOT_READY:
		d->st = CIA402_SWITCH_ON_DISABLED; /* self-test done (transition 1) */
		break;
	case CIA402_OPERATION_ENABLED: {
		double target = (d->cw & CIA402_CW_HALT) ? 0.0 : (double)d->target_vel * unit;
		bool speeding_up = fabs(target) > fabs(v0) && (target * v0 >= 0);
		double rate = (speeding_up ? d->accel : d->decel) * unit;
		d->vel_cps = ramp(v0, target, rate, dt);
		break;
	}
	case CIA402_QUICK_STOP_ACTIVE:
		d->vel_cps = ramp(v0, 0.0, d->qs_decel * unit, dt);
		if (d->vel_cps == 0.0)
			d->st = CIA402_SWITCH_ON_DISABLED; /* quick-stop option code 2 */
		break;
	case CIA402_FAULT_REACTION_ACTIVE:
		d->vel_cps = ramp(v0, 0.0, d->qs_decel * unit, dt);
		if (d->vel_cps == 0.0)
			d->st = CIA402_FAULT; /* 14 */
		break;
	case CIA402_SWITCH_ON_DISABLED:
	case CIA402_READY_TO_SWITCH_ON:
	case CIA402_SWITCHED_ON:
	case CIA402_FAULT:
	case CIA402_UNKNOWN: d->vel_cps = 0; break;
	}
	d->pos_counts += 0.5 * (v0 + d->vel_cps) * dt;
}

static void timers(struct cia402_emu *e, unsigned i)
{
	struct cia402_emu_drive *d = &e->d[i];
	if (d->boot_pending) {
		uint8_t z = CANOPEN_STATE_BOOTUP;
		send(e, d, CANOPEN_COB_HB(d->node), &z, 1);
		d->boot_pending = false;
		d->nmt = CANOPEN_STATE_PREOP; /* initialisation -> pre-operational */
		d->next_hb_s = e->t_s;
	}
	if (d->hb_ms && e->t_s + 1e-9 >= d->next_hb_s) {
		uint8_t s = d->nmt;
		send(e, d, CANOPEN_COB_HB(d->node), &s, 1);
		d->next_hb_s += d->hb_ms * 1e-3;
		if (d->next_hb_s < e->t_s)
			d->next_hb_s = e->t_s + d->hb_ms * 1e-3;
	}
	uint32_t ms = d->hb_consumer & 0xFFFFu;
	if (ms && (d->hb_consumer >> 16) && d->ctrl_hb_seen && e->t_s - d->ctrl_hb_s > ms * 1e-3) {
		/* Consumer timeout: EMCY, then stop the motor (communication lost). */
		d->ctrl_hb_seen = false; /* re-armed by the next heartbeat */
		d->hb_timeout = true;
		d->error_reg |= 0x10; /* communication error */
		emcy(e, d, 0x8130);
		if (d->st == CIA402_OPERATION_ENABLED)
			d->st = CIA402_QUICK_STOP_ACTIVE;
	}
}

static int step(struct cia402_emu *e, double dt_s, const struct canlink_frame *first)
{
	if (!e || !(dt_s >= 0))
		return NBV_EINVAL;
	/* Time first, then the frames that came during the step, then the timers: a frame
	 * is handled at the end of the interval it arrived in (its read time), so an
	 * emulator that was not scheduled for a while does not take the heartbeats waiting
	 * in its queue for a silent controller. */
	e->t_s += dt_s;
	if (first)
		cia402_emu_handle(e, first);
	struct canlink_frame f;
	for (unsigned k = 0; k < EMU_RX_PER_STEP; k++) {
		if (canlink_recv(&e->link, &f, 0) != NBV_OK)
			break;
		cia402_emu_handle(e, &f);
	}
	for (unsigned i = 0; i < e->n; i++) {
		dynamics(e, i, dt_s);
		timers(e, i);
	}
	if (e->on_step)
		e->on_step(e->on_step_user, e, dt_s);
	return NBV_OK;
}

int cia402_emu_step(struct cia402_emu *e, double dt_s)
{
	return step(e, dt_s, NULL);
}

int cia402_emu_wheel(const struct cia402_emu *e, unsigned i, double *pos_counts, double *vel_cps)
{
	if (!e || i >= e->n)
		return NBV_EINVAL;
	if (pos_counts)
		*pos_counts = e->d[i].pos_counts;
	if (vel_cps)
		*vel_cps = e->d[i].vel_cps;
	return NBV_OK;
}

int cia402_emu_set_position(struct cia402_emu *e, unsigned i, double pos_counts)
{
	if (!e || i >= e->n)
		return NBV_EINVAL;
	e->d[i].pos_counts = pos_counts;
	return NBV_OK;
}

int cia402_emu_inject_fault(struct cia402_emu *e, unsigned i, uint16_t code, unsigned sticky_resets)
{
	if (!e || i >= e->n || code == 0)
		return NBV_EINVAL;
	struct cia402_emu_drive *d = &e->d[i];
	d->error_code = code;
	d->error_reg |= 0x01; /* generic error */
	d->sticky_resets = sticky_resets;
	d->pending_fault = code;
	if (d->st == CIA402_OPERATION_ENABLED || d->st == CIA402_QUICK_STOP_ACTIVE)
		d->st = CIA402_FAULT_REACTION_ACTIVE; /* 13 */
	else
		d->st = CIA402_FAULT;
	emcy(e, d, code);
	return NBV_OK;
}

int cia402_emu_drop_tpdos(struct cia402_emu *e, unsigned i, uint32_t n)
{
	if (!e || i >= e->n)
		return NBV_EINVAL;
	e->d[i].drop_tpdos = n;
	return NBV_OK;
}

int cia402_emu_set_silent(struct cia402_emu *e, unsigned i, bool silent)
{
	if (!e || i >= e->n)
		return NBV_EINVAL;
	e->d[i].silent = silent;
	return NBV_OK;
}

/* ---- real-time thread ---------------------------------------------------------------- */

static double mono_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* Sleep until the pump's fd or the bus is readable, or wait_ms passed. */
static void pump_wait(struct cia402_emu *e, uint32_t wait_ms)
{
	struct pollfd p[2] = {{.fd = e->pump_fd, .events = POLLIN}, {.fd = -1, .events = POLLIN}};
	int wfd = canbus_wake_fd(&e->link);
	if (wfd >= 0)
		p[1].fd = wfd;
	int pr = poll(p, 2, (int)wait_ms);
	bool hup_only = pr > 0 && !(p[0].revents & POLLIN) && !(p[1].revents & POLLIN);
	if (hup_only && wait_ms) {
		/* A pty master without a slave reports POLLHUP at once: sleep instead. */
		struct timespec ts = {0, (long)wait_ms * 1000000L};
		nanosleep(&ts, NULL);
	}
}

static void *emu_thread(void *arg)
{
	struct cia402_emu *e = arg;
	emu_thread_boost();
	double last = mono_s();
	double period = e->th_period_ms * 1e-3;
	while (e->run) {
		/* Sleep on the bus until a frame comes or the next step is due. */
		double left = last + period - mono_s();
		uint32_t wait_ms = left > 0 ? (uint32_t)ceil(left * 1e3) : 0u;
		struct canlink_frame f;
		int rc = NBV_ETIMEDOUT;
		if (e->pump)
			pump_wait(e, wait_ms);
		else
			rc = canlink_recv(&e->link, &f, wait_ms);
		pthread_mutex_lock(&e->mu);
		if (e->pump)
			e->pump(e->pump_user);
		double now = mono_s();
		if (e->pump || rc == NBV_OK || now - last >= period) {
			(void)step(e, now - last, rc == NBV_OK ? &f : NULL);
			last = now;
		}
		if (e->pump)
			e->pump(e->pump_user);
		pthread_mutex_unlock(&e->mu);
		/* A bus that went away (a kernel interface set down: ENETDOWN) may come back;
		 * a drive keeps its timers running meanwhile (its heartbeat consumer stops it),
		 * so the thread goes on, at its step period. */
		if (rc != NBV_OK && rc != NBV_ETIMEDOUT)
			(void)poll(NULL, 0, (int)e->th_period_ms);
	}
	return NULL;
}

void cia402_emu_set_pump(struct cia402_emu *e, void (*pump)(void *user), int fd, void *user)
{
	if (!e || e->th_started)
		return;
	e->pump = pump;
	e->pump_fd = fd;
	e->pump_user = user;
}

int cia402_emu_thread_start(struct cia402_emu *e, uint32_t period_ms)
{
	if (!e || e->th_started)
		return NBV_EINVAL;
	e->th_period_ms = period_ms ? period_ms : 1;
	e->run = true;
	if (pthread_create(&e->th, NULL, emu_thread, e)) {
		e->run = false;
		return NBV_EIO;
	}
	e->th_started = true;
	return NBV_OK;
}

void cia402_emu_thread_stop(struct cia402_emu *e)
{
	if (!e || !e->th_started)
		return;
	e->run = false;
	pthread_join(e->th, NULL);
	e->th_started = false;
}

void cia402_emu_lock(struct cia402_emu *e)
{
	pthread_mutex_lock(&e->mu);
}

void cia402_emu_unlock(struct cia402_emu *e)
{
	pthread_mutex_unlock(&e->mu);
}
