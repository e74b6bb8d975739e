/*
 * CiA 402 drive profile, controller side (reference/can.md section 4): statusword
 * decoding, the controlword that takes each state one step towards Operation Enabled,
 * and the SDO bring-up of one drive with timeouts and fault reset.
 *
 * Statusword (mask -> value): not ready 0x4F->0x00, switch on disabled 0x4F->0x40,
 * ready to switch on 0x6F->0x21, switched on 0x6F->0x23, operation enabled 0x6F->0x27,
 * quick stop active 0x6F->0x07, fault reaction active 0x4F->0x0F, fault 0x4F->0x08.
 * Controlword: shutdown 0x06 (transitions 2, 6, 8), switch on 0x07 (3), enable operation
 * 0x0F (4, 16), disable voltage 0x00 (7, 9, 10, 12), quick stop 0x02 (11), fault reset =
 * rising edge of bit 7 (15): write 0x00, then 0x80.
 */
#ifndef NBV_CIA402_H
#define NBV_CIA402_H

#include <stdbool.h>
#include <stdint.h>

#include "drivers/canopen.h"

#define CIA402_OBJ_CONTROLWORD       0x6040u
#define CIA402_OBJ_STATUSWORD        0x6041u
#define CIA402_OBJ_ERROR_CODE        0x603Fu
#define CIA402_OBJ_MODE              0x6060u
#define CIA402_OBJ_MODE_DISPLAY      0x6061u
#define CIA402_OBJ_POSITION_ACTUAL   0x6064u
#define CIA402_OBJ_VELOCITY_ACTUAL   0x606Cu
#define CIA402_OBJ_TARGET_VELOCITY   0x60FFu
#define CIA402_OBJ_PROFILE_ACCEL     0x6083u
#define CIA402_OBJ_PROFILE_DECEL     0x6084u
#define CIA402_OBJ_QUICKSTOP_DECEL   0x6085u
#define CIA402_OBJ_SUPPORTED_MODES   0x6502u
#define CIA402_MODE_PROFILE_VELOCITY 3

#define CIA402_CW_DISABLE_VOLTAGE 0x0000u
#define CIA402_CW_QUICK_STOP      0x0002u
#define CIA402_CW_SHUTDOWN        0x0006u
#define CIA402_CW_SWITCH_ON       0x0007u
#define CIA402_CW_ENABLE_OP       0x000Fu
#define CIA402_CW_FAULT_RESET     0x0080u /* bit 7: acts on its rising edge */
#define CIA402_CW_HALT            0x0100u /* bit 8 */

#define CIA402_SW_FAULT          0x0008u
#define CIA402_SW_WARNING        0x0080u
#define CIA402_SW_REMOTE         0x0200u
#define CIA402_SW_TARGET_REACHED 0x0400u

enum cia402_state {
	CIA402_NOT_READY = 0,
	CIA402_SWITCH_ON_DISABLED,
	CIA402_READY_TO_SWITCH_ON,
	CIA402_SWITCHED_ON,
	CIA402_OPERATION_ENABLED,
	CIA402_QUICK_STOP_ACTIVE,
	CIA402_FAULT_REACTION_ACTIVE,
	CIA402_FAULT,
	CIA402_UNKNOWN, /* a statusword that matches no state */
};

/* State of a statusword. */
enum cia402_state cia402_decode(uint16_t statusword);
const char *cia402_state_name(enum cia402_state s);
/*
 * The controlword for the next step from s towards Operation Enabled; for FAULT this is
 * CIA402_CW_FAULT_RESET (the caller must have sent bit 7 = 0 before: the edge); for the
 * automatic states (not ready, fault reaction) 0 (wait). *wait (may be NULL) is set true
 * when nothing should be written.
 */
uint16_t cia402_next_controlword(enum cia402_state s, bool *wait);

/* Bring-up parameters. */
struct cia402_enable_params {
	uint32_t timeout_ms;       /* whole bring-up, e.g. 2000 */
	uint32_t sdo_timeout_ms;   /* per SDO, e.g. 100 */
	uint32_t settle_ms;        /* wait between writing and re-reading, e.g. 5 */
	unsigned max_fault_resets; /* give up after this many fault resets, e.g. 2 */
};

/*
 * Take node to Operation Enabled by SDO: read the statusword, write the next controlword,
 * re-read, until enabled; a fault is reset with a rising edge of bit 7 (0x00 then 0x80).
 * *final (may be NULL) gets the last state. NBV_OK; NBV_EFAULT (fault persists after
 * max_fault_resets); NBV_ETIMEDOUT; an SDO error (m->err says which).
 */
int cia402_enable(struct canopen_master *m, uint8_t node, const struct cia402_enable_params *p,
		  enum cia402_state *final);

#endif
