/* CAN test harness (see can_harness.h). */
#include "tests/support/can_harness.h"

#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"

static uint32_t idle(void *user, uint32_t max_ms)
{
	struct can_harness *h = user;
	uint32_t step = max_ms < h->step_ms ? max_ms : h->step_ms;
	if (step == 0)
		step = 1;
	h->idle_calls++;
	if (h->emu_running)
		cia402_emu_step(&h->emu, step * 1e-3);
	h->t_s += step * 1e-3;
	return step;
}

static void truth_update(void *user, const struct cia402_emu *e, double dt)
{
	(void)dt;
	struct can_harness *h = user;
	double p[2];
	for (unsigned i = 0; i < 2; i++)
		cia402_emu_wheel(e, i, &p[i], NULL);
	const struct robuter_config *c = &h->cfg;
	double cpm = c->counts_per_rev * c->gear_ratio / (2.0 * GEOM_PI * c->wheel_radius_m);
	double dl = c->sign_left * (p[0] - h->truth_pos[0]) / cpm;
	double dr = c->sign_right * (p[1] - h->truth_pos[1]) / cpm;
	robuter_odom_step(c, &h->truth, dl, dr);
	h->truth_pos[0] = p[0];
	h->truth_pos[1] = p[1];
}

double can_harness_clock(void *h)
{
	return ((struct can_harness *)h)->t_s;
}

void can_harness_init(struct can_harness *h, const struct robuter_config *cfg)
{
	memset(h, 0, sizeof *h);
	if (cfg)
		h->cfg = *cfg;
	else
		robuter_default_config(&h->cfg);
	if (canbus_init(&h->bus))
		abort();
	h->ctrl_ep = canbus_attach(&h->bus, &h->ctrl);
	h->drive_ep = canbus_attach(&h->bus, &h->drive);
	struct cia402_emu_config ec[2] = {cia402_emu_default_config(h->cfg.node_left),
					  cia402_emu_default_config(h->cfg.node_right)};
	ec[0].vel_unit_cps = ec[1].vel_unit_cps = h->cfg.vel_unit_cps;
	if (cia402_emu_init(&h->emu, h->drive, ec, 2))
		abort();
	h->emu.on_step = truth_update;
	h->emu.on_step_user = h;
	h->step_ms = 1;
	h->emu_running = true;
	h->truth = pose_identity();
	canbus_set_idle(&h->bus, idle, h);
}

void can_harness_destroy(struct can_harness *h)
{
	canbus_destroy(&h->bus);
	pthread_mutex_destroy(&h->emu.mu);
}

void can_harness_run(struct can_harness *h, uint32_t ms)
{
	for (uint32_t k = 0; k < ms; k++)
		idle(h, 1);
}
