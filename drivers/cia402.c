/* CiA 402 controller side (see drivers/cia402.h). */
#include "drivers/cia402.h"

#include <stdio.h>

#include "core/nbv_err.h"

enum cia402_state cia402_decode(uint16_t sw)
{
	switch (sw & 0x4Fu) {
	case 0x00: return CIA402_NOT_READY;
	case 0x40: return CIA402_SWITCH_ON_DISABLED;
	case 0x0F: return CIA402_FAULT_REACTION_ACTIVE;
	case 0x08: return CIA402_FAULT;
	default: break;
	}
	switch (sw & 0x6Fu) {
	case 0x21: return CIA402_READY_TO_SWITCH_ON;
	case 0x23: return CIA402_SWITCHED_ON;
	case 0x27: return CIA402_OPERATION_ENABLED;
	case 0x07: return CIA402_QUICK_STOP_ACTIVE;
	default: return CIA402_UNKNOWN;
	}
}

const char *cia402_state_name(enum cia402_state s)
{
	switch (s) {
	case CIA402_NOT_READY: return "not ready to switch on";
	case CIA402_SWITCH_ON_DISABLED: return "switch on disabled";
	case CIA402_READY_TO_SWITCH_ON: return "ready to switch on";
	case CIA402_SWITCHED_ON: return "switched on";
	case CIA402_OPERATION_ENABLED: return "operation enabled";
	case CIA402_QUICK_STOP_ACTIVE: return "quick stop active";
	case CIA402_FAULT_REACTION_ACTIVE: return "fault reaction active";
	case CIA402_FAULT: return "fault";
	case CIA402_UNKNOWN: break;
	}
	return "unknown";
}

uint16_t cia402_next_controlword(enum cia402_state s, bool *wait)
{
	bool w = false;
	uint16_t cw = 0;
	switch (s) {
	case CIA402_SWITCH_ON_DISABLED: cw = CIA402_CW_SHUTDOWN; break;       /* 2 */
	case CIA402_READY_TO_SWITCH_ON: cw = CIA402_CW_SWITCH_ON; break;      /* 3 */
	case CIA402_SWITCHED_ON: cw = CIA402_CW_ENABLE_OP; break;             /* 4 */
	case CIA402_OPERATION_ENABLED: cw = CIA402_CW_ENABLE_OP; break;       /* stay */
	case CIA402_QUICK_STOP_ACTIVE: cw = CIA402_CW_DISABLE_VOLTAGE; break; /* 12 */
	case CIA402_FAULT: cw = CIA402_CW_FAULT_RESET; break;                 /* 15 */
	case CIA402_NOT_READY:
	case CIA402_FAULT_REACTION_ACTIVE:
	case CIA402_UNKNOWN: w = true; break;
	}
	if (wait)
		*wait = w;
	return cw;
}

static int read_state(struct canopen_master *m, uint8_t node, uint32_t sdo_ms, enum cia402_state *s,
		      uint16_t *sw_out)
{
	uint32_t sw = 0;
	int rc = canopen_sdo_upload(m, node, CIA402_OBJ_STATUSWORD, 0, &sw, NULL, sdo_ms);
	if (rc)
		return rc;
	*s = cia402_decode((uint16_t)sw);
	*sw_out = (uint16_t)sw;
	return NBV_OK;
}

int cia402_enable(struct canopen_master *m, uint8_t node, const struct cia402_enable_params *p,
		  enum cia402_state *final)
{
	if (!m || !p)
		return NBV_EINVAL;
	double deadline = canopen_now(m) + p->timeout_ms * 1e-3;
	unsigned resets = 0;
	enum cia402_state s = CIA402_UNKNOWN;
	uint16_t sw = 0;
	int rc = NBV_ETIMEDOUT;
	/* Bounded: each pass writes one controlword; 64 passes cover any path (at most 5
	 * steps per attempt, max_fault_resets attempts) plus waits in automatic states. */
	for (unsigned pass = 0; pass < 64; pass++) {
		rc = read_state(m, node, p->sdo_timeout_ms, &s, &sw);
		if (rc)
			break;
		if (s == CIA402_OPERATION_ENABLED) {
			rc = NBV_OK;
			break;
		}
		if (canopen_now(m) > deadline) {
			rc = NBV_ETIMEDOUT;
			snprintf(m->err, sizeof m->err,
				 "node %u: still '%s' (statusword 0x%04X) after %u ms", node,
				 cia402_state_name(s), sw, p->timeout_ms);
			break;
		}
		bool wait;
		uint16_t cw = cia402_next_controlword(s, &wait);
		if (s == CIA402_FAULT) {
			if (resets >= p->max_fault_resets) {
				rc = NBV_EFAULT;
				struct canopen_node *n = canopen_node(m, node);
				snprintf(m->err, sizeof m->err,
					 "node %u: fault persists after %u reset(s) (EMCY 0x%04X "
					 "%s)",
					 node, resets, n ? n->emcy.code : 0,
					 canopen_emcy_text(n ? n->emcy.code : 0));
				break;
			}
			resets++;
			/* The edge: bit 7 low first, whatever was written before. */
			rc = canopen_sdo_download(m, node, CIA402_OBJ_CONTROLWORD, 0,
						  CIA402_CW_DISABLE_VOLTAGE, 2, p->sdo_timeout_ms);
			if (rc)
				break;
		}
		if (!wait) {
			rc = canopen_sdo_download(m, node, CIA402_OBJ_CONTROLWORD, 0, cw, 2,
						  p->sdo_timeout_ms);
			if (rc)
				break;
		}
		(void)canopen_wait(m, p->settle_ms ? p->settle_ms : 1, NULL, NULL);
		rc = NBV_ETIMEDOUT;
	}
	if (final)
		*final = s;
	return rc;
}
