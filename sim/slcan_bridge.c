/* Device side of slcan bridged to a CAN transport (see sim/slcan_bridge.h). */
#include "sim/slcan_bridge.h"

#include <errno.h>
#include <poll.h>
#include <string.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "drivers/canbus.h"
#include "sim/emu_thread.h"

/* Bus frames forwarded to the host per poll: a 50 Hz cycle of a two-drive base is ~12. */
#define BRIDGE_BUS_PER_POLL 64u

int slcan_bridge_init(struct slcan_bridge *b, int fd, struct canlink bus)
{
	if (!b || fd < 0)
		return NBV_EINVAL;
	memset(b, 0, sizeof *b);
	b->fd = fd;
	b->bus = bus;
	b->bitrate_code = -1;
	return NBV_OK;
}

static void reply(struct slcan_bridge *b, const char *s)
{
	size_t n = strlen(s);
	if (write(b->fd, s, n) != (ssize_t)n)
		b->errors++;
}

static void host_line(struct slcan_bridge *b, const char *s, size_t n)
{
	if (n == 0)
		return; /* empty lines flush the command buffer */
	switch (s[0]) {
	case 'C':
		b->open = false;
		reply(b, "\r");
		return;
	case 'O':
	case 'L':
		if (b->bitrate_code < 0) {
			reply(b, "\a"); /* no bitrate set */
			return;
		}
		b->open = true;
		b->listen_only = s[0] == 'L';
		reply(b, "\r");
		return;
	case 'S':
		if (n == 2 && s[1] >= '0' && s[1] <= '8' && !b->open) {
			b->bitrate_code = s[1] - '0';
			reply(b, "\r");
		} else {
			reply(b, "\a");
		}
		return;
	case 'V': reply(b, "V1013\r"); return;
	case 'N': reply(b, "N4242\r"); return;
	case 'F': reply(b, "F00\r"); return;
	case 'Z': reply(b, "\r"); return;
	case 't':
	case 'T':
	case 'r':
	case 'R': {
		struct canlink_frame f;
		if (!b->open || b->listen_only ||
		    slcan_parse_line(s, n, '\r', &f) != SLCAN_LINE_FRAME) {
			reply(b, "\a");
			return;
		}
		int rc = canlink_send(&b->bus, &f, 0);
		if (rc && rc != NBV_EFULL) {
			/* Refused because the controller is bus-off: say so before refusing,
			 * as the state line would come first from an adapter that saw it. */
			if (rc == NBV_ESTATE)
				reply(b, "sb\r");
			reply(b, "\a");
			return;
		}
		b->frames_to_bus++;
		reply(b, f.ext ? "Z\r" : "z\r");
		return;
	}
	default: reply(b, "\a"); return;
	}
}

int slcan_bridge_poll(struct slcan_bridge *b, uint32_t timeout_ms)
{
	/* Sleep on both sides: the host's bytes and, on an in-process bus, its frames. */
	struct pollfd pf[2] = {{.fd = b->fd, .events = POLLIN}, {.fd = -1, .events = POLLIN}};
	int wfd = canbus_wake_fd(&b->bus);
	if (wfd >= 0)
		pf[1].fd = wfd;
	int pr = poll(pf, 2, (int)timeout_ms);
	struct pollfd p = pf[0];
	if (pr > 0 && (p.revents & POLLIN)) {
		char buf[256];
		ssize_t k = read(b->fd, buf, sizeof buf);
		if (k <= 0 && timeout_ms)
			usleep(1000); /* readable but nothing read (EIO: no slave): no spin */
		for (ssize_t i = 0; i < k; i++) {
			char c = buf[i];
			if (c == '\r') {
				host_line(b, b->line, b->line_len);
				b->line_len = 0;
			} else if (b->line_len + 1 < sizeof b->line) {
				b->line[b->line_len++] = c;
			} else {
				b->line_len = 0; /* overlong: drop it */
				b->errors++;
			}
		}
	} else if (pr > 0 && (p.revents & (POLLHUP | POLLERR)) && !(pf[1].revents & POLLIN)) {
		/* A pty master sees POLLHUP while no slave is open: not fatal, wait. */
		if (timeout_ms)
			usleep(1000);
	}
	struct canlink_frame f;
	for (unsigned i = 0; i < BRIDGE_BUS_PER_POLL; i++) {
		if (canlink_recv(&b->bus, &f, 0) != NBV_OK)
			break;
		if (!b->open)
			continue;
		if (f.err) {
			/* Report the adapter's bus state as a state line (slcan.h: "sX"), as
			 * newer firmware does; other error classes are not forwarded. */
			const char *st = (f.id & CANLINK_ERR_BUSOFF)      ? "sb\r"
					 : (f.id & CANLINK_ERR_RESTARTED) ? "sa\r"
									  : NULL;
			if (st && write(b->fd, st, 3) != 3)
				b->errors++;
			continue;
		}
		char line[SLCAN_MTU];
		int n = slcan_format_frame(&f, line, sizeof line);
		if (n > 0 && write(b->fd, line, (size_t)n) == n)
			b->frames_to_host++;
		else
			b->errors++;
	}
	return NBV_OK;
}

static void *bridge_thread(void *arg)
{
	struct slcan_bridge *b = arg;
	emu_thread_boost();
	/* Woken by either side; the timeout only bounds how late a stop is seen. A bus
	 * without a wake fd (another transport) is looked at every millisecond. */
	uint32_t idle_ms = canbus_wake_fd(&b->bus) >= 0 ? 20u : 1u;
	while (b->run)
		(void)slcan_bridge_poll(b, idle_ms);
	return NULL;
}

int slcan_bridge_start(struct slcan_bridge *b)
{
	if (!b || b->th_started)
		return NBV_EINVAL;
	b->run = true;
	if (pthread_create(&b->th, NULL, bridge_thread, b)) {
		b->run = false;
		return NBV_EIO;
	}
	b->th_started = true;
	return NBV_OK;
}

void slcan_bridge_stop(struct slcan_bridge *b)
{
	if (!b || !b->th_started)
		return;
	b->run = false;
	pthread_join(b->th, NULL);
	b->th_started = false;
}
