/* CANopen master side (see drivers/canopen.h). */
#include "drivers/canopen.h"

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"

/* Upper bound on frames handled by one canopen_wait: a 1 Mbit/s bus carries < 20 000
 * frames/s, so this covers a 10 s wait and keeps the loop bounded whatever the clock. */
#define CANOPEN_WAIT_MAX_ITER 200000u

double canopen_clock_monotonic(void *user)
{
	(void)user;
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

double canopen_now(const struct canopen_master *m)
{
	return m->clock(m->clock_user);
}

int canopen_init(struct canopen_master *m, struct canlink link, double (*clock)(void *user),
		 void *clock_user, uint8_t own_id, uint32_t hb_period_ms)
{
	if (!m || own_id < 1 || own_id > 127)
		return NBV_EINVAL;
	memset(m, 0, sizeof *m);
	m->link = link;
	m->clock = clock ? clock : canopen_clock_monotonic;
	m->clock_user = clock_user;
	m->own_id = own_id;
	m->hb_period_ms = hb_period_ms;
	m->next_hb_s = canopen_now(m);
	/* SocketCAN stamps on CLOCK_MONOTONIC (canlink.h): usable on the default clock only. */
	m->rx_stamps = m->clock == canopen_clock_monotonic;
	return NBV_OK;
}

int canopen_add_node(struct canopen_master *m, uint8_t id, uint32_t hb_timeout_ms)
{
	if (!m || id < 1 || id > 127 || canopen_node(m, id))
		return NBV_EINVAL;
	if (m->n_nodes >= CANOPEN_MAX_NODES)
		return NBV_EFULL;
	struct canopen_node *n = &m->nodes[m->n_nodes];
	memset(n, 0, sizeof *n);
	n->id = id;
	n->nmt_state = CANOPEN_STATE_UNKNOWN;
	n->hb_timeout_ms = hb_timeout_ms;
	n->hb_t_s = canopen_now(m);
	return (int)m->n_nodes++;
}

struct canopen_node *canopen_node(struct canopen_master *m, uint8_t id)
{
	for (unsigned i = 0; i < m->n_nodes; i++)
		if (m->nodes[i].id == id)
			return &m->nodes[i];
	return NULL;
}

void canopen_arm_heartbeat(struct canopen_master *m)
{
	double now = canopen_now(m);
	for (unsigned i = 0; i < m->n_nodes; i++) {
		m->nodes[i].hb_lost = false;
		m->nodes[i].hb_t_s = now;
	}
}

static int tx(struct canopen_master *m, const struct canlink_frame *f)
{
	if (m->listen_only)
		return NBV_OK;
	int rc = canlink_send(&m->link, f, 10);
	if (rc && rc != NBV_EFULL) {
		snprintf(m->err, sizeof m->err, "CAN send of 0x%03X failed: %s (%s)", f->id,
			 nbv_strerror(rc), canlink_last_error(&m->link));
		return rc;
	}
	return NBV_OK; /* EFULL: the frame reached the bus, a test receiver lagged */
}

int canopen_nmt(struct canopen_master *m, enum canopen_nmt_cmd cmd, uint8_t node)
{
	uint8_t d[2] = {(uint8_t)cmd, node};
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_NMT, d, 2);
	return tx(m, &f);
}

int canopen_sync(struct canopen_master *m)
{
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_SYNC, NULL, 0);
	int rc = tx(m, &f);
	if (rc == NBV_OK)
		m->sync_count++;
	return rc;
}

int canopen_send_rpdo(struct canopen_master *m, unsigned k, uint8_t node, const uint8_t *data,
		      uint8_t len)
{
	if (k < 1 || k > 4 || node < 1 || node > 127 || len > 8)
		return NBV_EINVAL;
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_RPDO(k, node), data, len);
	return tx(m, &f);
}

static void heartbeat_tick(struct canopen_master *m, double now)
{
	if (!m->hb_period_ms || m->listen_only)
		return;
	if (now + 1e-9 < m->next_hb_s)
		return;
	uint8_t st = CANOPEN_STATE_OPERATIONAL;
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_HB(m->own_id), &st, 1);
	(void)tx(m, &f);
	double p = m->hb_period_ms * 1e-3;
	m->next_hb_s += p;
	if (m->next_hb_s < now) /* fell behind (a long blocking call): do not burst */
		m->next_hb_s = now + p;
}

/* Call only after draining the receive queue: then no heartbeat arrived since hb_t_s. */
static void consumer_tick(struct canopen_master *m, double now)
{
	for (unsigned i = 0; i < m->n_nodes; i++) {
		struct canopen_node *n = &m->nodes[i];
		if (n->hb_timeout_ms && !n->hb_lost && now - n->hb_t_s > n->hb_timeout_ms * 1e-3)
			n->hb_lost = true;
	}
}

/* Arrival time of f: its receive stamp when it is on our clock and plausible, else now.
 * *stamped tells which (only a true stamp can prove a gap between two frames). */
static double arrival(const struct canopen_master *m, const struct canlink_frame *f, double now,
		      bool *stamped)
{
	*stamped = m->rx_stamps && f->t_s > 0.0 && f->t_s <= now + 1e-3 && f->t_s > now - 60.0;
	return *stamped ? fmin(f->t_s, now) : now;
}

void canopen_process(struct canopen_master *m, const struct canlink_frame *f)
{
	if (f->err) {
		m->rx_errors++;
		if (f->id & CANLINK_ERR_BUSOFF)
			m->busoff = true;
		if (f->id & CANLINK_ERR_RESTARTED)
			m->busoff = false;
		goto observe;
	}
	if (f->ext || f->rtr)
		goto observe;
	bool stamped;
	double now = arrival(m, f, canopen_now(m), &stamped);
	uint32_t id = f->id;
	if (id == CANOPEN_COB_SYNC) {
		m->sync_seen++;
		m->sync_seen_t_s = now;
		goto observe;
	}
	uint8_t node_id = (uint8_t)(id & 0x7Fu);
	uint32_t fn = id & 0x780u;
	struct canopen_node *n = canopen_node(m, node_id);
	if (!n)
		goto observe;
	if (fn == 0x700u && f->dlc >= 1) {
		n->nmt_state = f->data[0] & 0x7Fu;
		if (n->nmt_state == CANOPEN_STATE_BOOTUP)
			n->bootup_seen = true;
		n->hb_seen = true;
		/* A stamped heartbeat that came more than the consumer time after the previous
		 * one proves a silence, however late we read it. */
		if (stamped && n->hb_timeout_ms && now - n->hb_t_s > n->hb_timeout_ms * 1e-3)
			n->hb_lost = true;
		if (now > n->hb_t_s)
			n->hb_t_s = now;
	} else if (fn == 0x080u) {
		uint8_t src;
		if (canopen_emcy_decode(f, &src, &n->emcy) == NBV_OK) {
			n->emcy_count++;
			n->emcy_active = n->emcy.code != 0;
		}
	} else if (fn >= 0x180u && fn <= 0x480u && (fn & 0x7Fu) == 0 &&
		   ((fn - 0x180u) % 0x100u) == 0) {
		unsigned k = (fn - 0x180u) / 0x100u;
		memcpy(n->tpdo[k].data, f->data, f->dlc);
		n->tpdo[k].dlc = f->dlc;
		n->tpdo[k].seq++;
		n->tpdo[k].t_s = now;
	} else if (fn == 0x580u && m->sdo_pending && m->sdo_node == node_id) {
		m->sdo_resp = *f;
		m->sdo_have_resp = true;
	}
observe:
	if (m->on_frame)
		m->on_frame(m->on_frame_user, f);
}

/*
 * Receive and process the frames already waiting (no wait), until the queue is empty
 * (NBV_OK) or done() holds (1: frame by frame, as a log replay must stop at the frame
 * that completes the wait). A hard transport error is returned.
 */
static int drain(struct canopen_master *m, uint32_t *budget, bool (*done)(void *user), void *user)
{
	while (*budget) {
		(*budget)--;
		struct canlink_frame f;
		int rc = canlink_recv(&m->link, &f, 0);
		if (rc == NBV_ETIMEDOUT)
			return NBV_OK;
		if (rc != NBV_OK)
			return rc;
		canopen_process(m, &f);
		if (done && done(user))
			return 1;
	}
	return NBV_OK;
}

static int link_failed(struct canopen_master *m, int rc)
{
	m->link_err = rc;
	snprintf(m->err, sizeof m->err, "CAN receive failed: %s (%s)", nbv_strerror(rc),
		 canlink_last_error(&m->link));
	return rc;
}

int canopen_wait(struct canopen_master *m, uint32_t timeout_ms, bool (*done)(void *user),
		 void *user)
{
	double start = canopen_now(m);
	double deadline = start + timeout_ms * 1e-3;
	uint32_t budget = CANOPEN_WAIT_MAX_ITER;
	while (budget) {
		/* Drain first, then judge: what arrived while we were not looking counts. */
		int rc = drain(m, &budget, done, user);
		if (rc == 1)
			return NBV_OK;
		if (rc)
			return link_failed(m, rc);
		double now = canopen_now(m);
		heartbeat_tick(m, now);
		consumer_tick(m, now);
		if (done && done(user))
			return NBV_OK;
		if (now >= deadline - 1e-9 || !budget)
			return NBV_ETIMEDOUT;
		budget--;
		double until = deadline;
		if (m->hb_period_ms && !m->listen_only && m->next_hb_s < until)
			until = m->next_hb_s;
		double wait_s = until - now;
		uint32_t wait_ms = wait_s <= 0 ? 0 : (uint32_t)ceil(wait_s * 1e3 - 1e-6);
		if (wait_ms == 0)
			wait_ms = 1;
		struct canlink_frame f;
		rc = canlink_recv(&m->link, &f, wait_ms);
		if (rc == NBV_OK) {
			canopen_process(m, &f);
			continue;
		}
		if (rc == NBV_ETIMEDOUT) {
			/* A clock that did not move (a bus without an idle hook, on virtual
			 * time) cannot reach the deadline: give up rather than spin. */
			if (canopen_now(m) <= now)
				return done && done(user) ? NBV_OK : NBV_ETIMEDOUT;
			continue;
		}
		return link_failed(m, rc);
	}
	return NBV_ETIMEDOUT;
}

/* ---- SDO ---------------------------------------------------------------------------- */

int canopen_sdo_req_download(uint8_t node, uint16_t index, uint8_t sub, uint32_t value,
			     unsigned size, struct canlink_frame *out)
{
	static const uint8_t cmd[5] = {0, 0x2F, 0x2B, 0x27, 0x23};
	if (!out || size < 1 || size > 4 || node < 1 || node > 127)
		return NBV_EINVAL;
	uint8_t d[8] = {cmd[size], (uint8_t)index, (uint8_t)(index >> 8), sub, 0, 0, 0, 0};
	for (unsigned i = 0; i < size; i++)
		d[4 + i] = (uint8_t)(value >> (8 * i));
	*out = canlink_frame_make(CANOPEN_COB_SDO_REQ(node), d, 8);
	return NBV_OK;
}

int canopen_sdo_req_upload(uint8_t node, uint16_t index, uint8_t sub, struct canlink_frame *out)
{
	if (!out || node < 1 || node > 127)
		return NBV_EINVAL;
	uint8_t d[8] = {0x40, (uint8_t)index, (uint8_t)(index >> 8), sub, 0, 0, 0, 0};
	*out = canlink_frame_make(CANOPEN_COB_SDO_REQ(node), d, 8);
	return NBV_OK;
}

static uint32_t le32(const uint8_t *p, unsigned n)
{
	uint32_t v = 0;
	for (unsigned i = 0; i < n; i++)
		v |= (uint32_t)p[i] << (8 * i);
	return v;
}

int canopen_sdo_decode(const struct canlink_frame *f, bool upload, uint16_t index, uint8_t sub,
		       uint32_t *value, unsigned *size, uint32_t *abort_code)
{
	uint32_t dummy_v;
	unsigned dummy_s;
	uint32_t dummy_a;
	if (!value)
		value = &dummy_v;
	if (!size)
		size = &dummy_s;
	if (!abort_code)
		abort_code = &dummy_a;
	*abort_code = 0;
	if (!f || f->rtr || f->err || f->dlc < 1)
		return NBV_EPROTO;
	uint8_t cmd = f->data[0];
	if (f->dlc < 4)
		return NBV_EPROTO; /* every response carries the multiplexer */
	uint16_t idx = (uint16_t)(f->data[1] | f->data[2] << 8);
	uint8_t s = f->data[3];
	bool same = idx == index && s == sub;
	if (cmd == 0x80) {
		if (!same)
			return 1;
		*abort_code = f->dlc >= 8 ? le32(f->data + 4, 4) : CANOPEN_ABORT_GENERAL;
		return NBV_EPROTO;
	}
	if (!same)
		return 1;
	unsigned scs = cmd >> 5;
	if (!upload) {
		return scs == 3 ? NBV_OK : NBV_EPROTO; /* 0x60 (low bits reserved) */
	}
	if (scs != 2)
		return NBV_EPROTO;
	bool expedited = cmd & 0x02;
	bool size_ind = cmd & 0x01;
	if (!expedited)
		return NBV_EUNSUP; /* segmented transfer */
	unsigned n;
	if (size_ind) {
		n = 4u - ((cmd >> 2) & 3u);
		if (f->dlc < 4 + n)
			return NBV_EPROTO; /* short response missing announced bytes */
	} else {
		n = f->dlc > 4 ? f->dlc - 4u : 0u;
		if (n == 0)
			return NBV_EPROTO;
	}
	*value = le32(f->data + 4, n);
	*size = n;
	return NBV_OK;
}

static bool sdo_done(void *user)
{
	return ((struct canopen_master *)user)->sdo_have_resp;
}

static void sdo_abort(struct canopen_master *m, uint8_t node, uint16_t index, uint8_t sub,
		      uint32_t code)
{
	uint8_t d[8] = {
		0x80,          (uint8_t)index,       (uint8_t)(index >> 8), sub,
		(uint8_t)code, (uint8_t)(code >> 8), (uint8_t)(code >> 16), (uint8_t)(code >> 24)};
	struct canlink_frame f = canlink_frame_make(CANOPEN_COB_SDO_REQ(node), d, 8);
	(void)tx(m, &f);
}

static int sdo_xfer(struct canopen_master *m, uint8_t node, const struct canlink_frame *req,
		    bool upload, uint16_t index, uint8_t sub, uint32_t *value, unsigned *size,
		    uint32_t timeout_ms)
{
	if (m->listen_only)
		return NBV_ESTATE;
	m->last_abort = 0;
	m->sdo_pending = true;
	m->sdo_node = node;
	m->sdo_have_resp = false;
	int rc = tx(m, req);
	if (rc) {
		m->sdo_pending = false;
		return rc;
	}
	double deadline = canopen_now(m) + timeout_ms * 1e-3;
	/* Bounded: responses for other objects are skipped, at most 16 of them. */
	for (unsigned tries = 0; tries < 16; tries++) {
		double left = deadline - canopen_now(m);
		uint32_t left_ms = left > 0 ? (uint32_t)ceil(left * 1e3 - 1e-6) : 0;
		/* Even with no time left, a wait drains: a response already queued counts. */
		rc = canopen_wait(m, left_ms, sdo_done, m);
		if (rc == NBV_OK && !m->sdo_have_resp)
			rc = NBV_ETIMEDOUT;
		if (rc) {
			m->sdo_pending = false;
			if (rc == NBV_ETIMEDOUT) {
				sdo_abort(m, node, index, sub, CANOPEN_ABORT_TIMEOUT);
				snprintf(m->err, sizeof m->err,
					 "SDO %s 0x%04X:%02X of node %u: no response in %u ms",
					 upload ? "upload" : "download", index, sub, node,
					 timeout_ms);
			}
			return rc;
		}
		m->sdo_have_resp = false;
		uint32_t abort_code;
		int d = canopen_sdo_decode(&m->sdo_resp, upload, index, sub, value, size,
					   &abort_code);
		if (d == 1)
			continue;
		m->sdo_pending = false;
		if (d == NBV_OK)
			return NBV_OK;
		m->last_abort = abort_code;
		if (d == NBV_EUNSUP) {
			sdo_abort(m, node, index, sub, CANOPEN_ABORT_BAD_COMMAND);
			snprintf(m->err, sizeof m->err,
				 "SDO upload 0x%04X:%02X of node %u: segmented transfer not "
				 "supported",
				 index, sub, node);
		} else if (abort_code) {
			snprintf(m->err, sizeof m->err,
				 "SDO %s 0x%04X:%02X of node %u aborted: 0x%08X %s",
				 upload ? "upload" : "download", index, sub, node, abort_code,
				 canopen_abort_text(abort_code));
		} else {
			snprintf(m->err, sizeof m->err,
				 "SDO %s 0x%04X:%02X of node %u: malformed response",
				 upload ? "upload" : "download", index, sub, node);
		}
		return d;
	}
	m->sdo_pending = false;
	return NBV_EPROTO;
}

/* sdo_xfer, sent again after a timeout up to m->sdo_tries times in all. */
static int sdo_xfer_tries(struct canopen_master *m, uint8_t node, const struct canlink_frame *req,
			  bool upload, uint16_t index, uint8_t sub, uint32_t *value, unsigned *size,
			  uint32_t timeout_ms)
{
	unsigned tries = m->sdo_tries > 1 ? m->sdo_tries : 1;
	int rc = NBV_ETIMEDOUT;
	for (unsigned t = 0; t < tries && rc == NBV_ETIMEDOUT; t++)
		rc = sdo_xfer(m, node, req, upload, index, sub, value, size, timeout_ms);
	if (rc == NBV_ETIMEDOUT && tries > 1) {
		size_t k = strlen(m->err);
		snprintf(m->err + k, sizeof m->err - k, " (%u tries)", tries);
	}
	return rc;
}

int canopen_sdo_download(struct canopen_master *m, uint8_t node, uint16_t index, uint8_t sub,
			 uint32_t value, unsigned size, uint32_t timeout_ms)
{
	struct canlink_frame req;
	int rc = canopen_sdo_req_download(node, index, sub, value, size, &req);
	if (rc)
		return rc;
	return sdo_xfer_tries(m, node, &req, false, index, sub, NULL, NULL, timeout_ms);
}

int canopen_sdo_upload(struct canopen_master *m, uint8_t node, uint16_t index, uint8_t sub,
		       uint32_t *value, unsigned *size, uint32_t timeout_ms)
{
	struct canlink_frame req;
	int rc = canopen_sdo_req_upload(node, index, sub, &req);
	if (rc)
		return rc;
	uint32_t v = 0;
	unsigned s = 0;
	rc = sdo_xfer_tries(m, node, &req, true, index, sub, &v, &s, timeout_ms);
	if (rc == NBV_OK) {
		if (value)
			*value = v;
		if (size)
			*size = s;
	}
	return rc;
}

int canopen_config_pdo(struct canopen_master *m, uint8_t node, bool tpdo, unsigned k,
		       uint32_t cob_id, uint8_t trans_type, const uint32_t *map, unsigned n_map,
		       uint32_t timeout_ms)
{
	if (k < 1 || k > 4 || n_map > 8 || (n_map && !map))
		return NBV_EINVAL;
	uint16_t comm = (uint16_t)((tpdo ? 0x1800u : 0x1400u) + (k - 1));
	uint16_t mapi = (uint16_t)((tpdo ? 0x1A00u : 0x1600u) + (k - 1));
	unsigned bits = 0;
	for (unsigned i = 0; i < n_map; i++)
		bits += map[i] & 0xFFu;
	if (bits > 64)
		return NBV_EINVAL;
	int rc;
#define STEP(idx, sub, val, sz)                                                                    \
	do {                                                                                       \
		rc = canopen_sdo_download(m, node, idx, sub, val, sz, timeout_ms);                 \
		if (rc)                                                                            \
			return rc;                                                                 \
	} while (0)
	STEP(comm, 1, (cob_id & 0x7FFu) | CANOPEN_PDO_DISABLED, 4);
	STEP(mapi, 0, 0, 1);
	for (unsigned i = 0; i < n_map; i++)
		STEP(mapi, (uint8_t)(i + 1), map[i], 4);
	STEP(mapi, 0, n_map, 1);
	STEP(comm, 2, trans_type, 1);
	STEP(comm, 1, cob_id & 0x7FFu, 4);
#undef STEP
	return NBV_OK;
}

/* ---- EMCY ----------------------------------------------------------------------------- */

int canopen_emcy_decode(const struct canlink_frame *f, uint8_t *node, struct canopen_emcy *out)
{
	if (!f || !out || f->err || f->ext || f->rtr || f->id < 0x081u || f->id > 0x0FFu)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	if (f->dlc < 3)
		return NBV_EPROTO;
	uint8_t d[8] = {0};
	memcpy(d, f->data, f->dlc > 8 ? 8 : f->dlc);
	out->code = (uint16_t)(d[0] | d[1] << 8);
	out->reg = d[2];
	memcpy(out->msef, d + 3, 5);
	if (node)
		*node = (uint8_t)(f->id - 0x080u);
	return NBV_OK;
}

const char *canopen_emcy_text(uint16_t code)
{
	if (code == 0x0000)
		return "error reset or no error";
	if (code == 0x8130)
		return "life guard or heartbeat error";
	if (code == 0x8140)
		return "recovered from bus off";
	if (code == 0x8110)
		return "CAN overrun";
	if (code == 0x8120)
		return "CAN error passive";
	switch (code >> 12) {
	case 0x1: return "generic error";
	case 0x2: return "current";
	case 0x3: return "voltage";
	case 0x4: return "temperature";
	case 0x5: return "device hardware";
	case 0x6: return "device software";
	case 0x7: return "additional modules";
	case 0x8: return (code >> 8) == 0x84 ? "velocity or speed controller" : "monitoring";
	case 0x9: return "external error";
	case 0xF: return "additional functions";
	case 0xA:
	case 0xB:
	case 0xC:
	case 0xD:
	case 0xE:
	default: return "unknown error class";
	}
}

const char *canopen_abort_text(uint32_t code)
{
	switch (code) {
	case CANOPEN_ABORT_TIMEOUT: return "SDO protocol timed out";
	case CANOPEN_ABORT_BAD_COMMAND: return "command specifier not valid";
	case CANOPEN_ABORT_WRITE_ONLY: return "attempt to read a write-only object";
	case CANOPEN_ABORT_READ_ONLY: return "attempt to write a read-only object";
	case CANOPEN_ABORT_NO_OBJECT: return "object does not exist";
	case CANOPEN_ABORT_NOT_MAPPABLE: return "object cannot be mapped to the PDO";
	case CANOPEN_ABORT_PARAM_INCOMPAT: return "general parameter incompatibility";
	case CANOPEN_ABORT_TYPE_LEN: return "data type does not match, length mismatch";
	case CANOPEN_ABORT_NO_SUBINDEX: return "sub-index does not exist";
	case CANOPEN_ABORT_RANGE: return "value range of parameter exceeded";
	case CANOPEN_ABORT_GENERAL: return "general error";
	case CANOPEN_ABORT_STATE: return "not possible in the present device state";
	default: return "abort";
	}
}
