/*
 * Test harness for the CAN stack: an in-process bus with the controller on one endpoint
 * and a two-drive CiA 402 emulator on another, on virtual time. Every receive that finds
 * its queue empty steps the emulator by 1 ms and advances the clock, so tests are
 * deterministic and fast. The emulator's true wheel motion is integrated into a truth
 * pose at 1 kHz.
 */
#ifndef NBV_TEST_CAN_HARNESS_H
#define NBV_TEST_CAN_HARNESS_H

#include <stdbool.h>
#include <stdint.h>

#include "core/geom.h"
#include "drivers/canbus.h"
#include "drivers/robuter.h"
#include "sim/cia402_emu.h"

struct can_harness {
	struct canbus bus;
	struct canlink ctrl;  /* controller's endpoint */
	struct canlink drive; /* emulator's endpoint */
	int ctrl_ep, drive_ep;
	struct cia402_emu emu;
	struct robuter_config cfg;
	double t_s;       /* virtual time */
	uint32_t step_ms; /* emulator step per idle call */
	bool emu_running; /* false: the drives are unplugged (idle only advances time) */
	struct pose2 truth;
	double truth_pos[2]; /* wheel counts at the last truth update */
	uint64_t idle_calls;
};

/* Build bus + emulator for cfg's node ids (cfg NULL = defaults). Asserts on failure. */
void can_harness_init(struct can_harness *h, const struct robuter_config *cfg);
void can_harness_destroy(struct can_harness *h);
/* The virtual clock (argument: the harness). */
double can_harness_clock(void *h);
/* Advance virtual time by ms, stepping the emulator (controller frames are not read). */
void can_harness_run(struct can_harness *h, uint32_t ms);

#endif
