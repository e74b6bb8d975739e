/* CAN transport wrappers, frame helpers and the transport spec parser. */
#include "drivers/canlink.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"
#include "drivers/canlink_socketcan.h"
#include "drivers/slcan.h"

int canlink_send(const struct canlink *l, const struct canlink_frame *f, uint32_t timeout_ms)
{
	if (!l || !l->ops || !l->ops->send || !f)
		return NBV_EINVAL;
	return l->ops->send(l->ctx, f, timeout_ms);
}

int canlink_recv(const struct canlink *l, struct canlink_frame *f, uint32_t timeout_ms)
{
	if (!l || !l->ops || !l->ops->recv || !f)
		return NBV_EINVAL;
	return l->ops->recv(l->ctx, f, timeout_ms);
}

int canlink_status(const struct canlink *l, struct canlink_status *out)
{
	if (!l || !l->ops || !l->ops->status || !out)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	return l->ops->status(l->ctx, out);
}

int canlink_close(const struct canlink *l)
{
	if (!l || !l->ops || !l->ops->close)
		return NBV_EINVAL;
	return l->ops->close(l->ctx);
}

const char *canlink_last_error(const struct canlink *l)
{
	if (!l || !l->ops || !l->ops->last_error)
		return "";
	const char *s = l->ops->last_error(l->ctx);
	return s ? s : "";
}

struct canlink_frame canlink_frame_make(uint32_t id, const uint8_t *data, uint8_t len)
{
	struct canlink_frame f;
	memset(&f, 0, sizeof f);
	f.id = id;
	f.ext = id > CANLINK_SFF_MASK;
	f.dlc = len > CANLINK_MAX_DLEN ? (uint8_t)CANLINK_MAX_DLEN : len;
	if (data)
		memcpy(f.data, data, f.dlc);
	return f;
}

bool canlink_frame_equal(const struct canlink_frame *a, const struct canlink_frame *b)
{
	if (a->id != b->id || a->ext != b->ext || a->rtr != b->rtr || a->err != b->err ||
	    a->dlc != b->dlc)
		return false;
	if (a->rtr)
		return true;
	unsigned n = a->dlc > CANLINK_MAX_DLEN ? CANLINK_MAX_DLEN : a->dlc;
	return memcmp(a->data, b->data, n) == 0;
}

int canlink_frame_check(const struct canlink_frame *f)
{
	if (!f || f->err || f->dlc > CANLINK_MAX_DLEN)
		return NBV_EINVAL;
	if (f->id > (f->ext ? CANLINK_EFF_MASK : CANLINK_SFF_MASK))
		return NBV_EINVAL;
	return NBV_OK;
}

const char *canlink_state_name(enum canlink_state s)
{
	switch (s) {
	case CANLINK_STATE_ACTIVE: return "active";
	case CANLINK_STATE_WARNING: return "warning";
	case CANLINK_STATE_PASSIVE: return "passive";
	case CANLINK_STATE_BUSOFF: return "bus-off";
	case CANLINK_STATE_CLOSED: return "closed";
	case CANLINK_STATE_UNKNOWN: break;
	}
	return "unknown";
}

/* The backends a spec can name. Each entry knows its context size and how to prepare it. */
struct spec_backend {
	const char *scheme;
	const struct canlink_ops *ops;
	size_t ctx_size;
	void (*prepare)(void *ctx);
};

static void prep_socketcan(void *ctx)
{
	canlink_socketcan_init(ctx);
}
static void prep_slcan(void *ctx)
{
	slcan_init(ctx);
}
static void prep_candump_compat(void *ctx)
{
	memset(ctx, 0, sizeof(struct candump_reader));
	((struct candump_reader *)ctx)->mode = CANDUMP_COMPAT;
}
static void prep_candump_strict(void *ctx)
{
	memset(ctx, 0, sizeof(struct candump_reader));
	((struct candump_reader *)ctx)->mode = CANDUMP_STRICT;
}

static const struct spec_backend backends[] = {
	{"socketcan", &canlink_socketcan_ops, sizeof(struct canlink_socketcan), prep_socketcan},
	{"slcan", &slcan_ops, sizeof(struct slcan), prep_slcan},
	{"candump", &candump_reader_ops, sizeof(struct candump_reader), prep_candump_compat},
	{"candump-strict", &candump_reader_ops, sizeof(struct candump_reader), prep_candump_strict},
};

int canlink_open_spec(struct canlink *out, const char *spec, char *err_text, size_t err_len)
{
	if (err_text && err_len)
		err_text[0] = '\0';
	if (!out || !spec)
		return NBV_EINVAL;
	memset(out, 0, sizeof *out);
	const char *colon = strchr(spec, ':');
	if (!colon || colon == spec || !colon[1]) {
		if (err_text)
			snprintf(err_text, err_len,
				 "bad CAN transport '%s' (want socketcan:IFACE, "
				 "slcan:DEV[@BITRATE], candump:FILE)",
				 spec);
		return NBV_EINVAL;
	}
	size_t sl = (size_t)(colon - spec);
	for (size_t i = 0; i < sizeof backends / sizeof backends[0]; i++) {
		const struct spec_backend *b = &backends[i];
		if (strlen(b->scheme) != sl || memcmp(b->scheme, spec, sl) != 0)
			continue;
		void *ctx = calloc(1, b->ctx_size); /* start-up only */
		if (!ctx)
			return NBV_EFULL;
		b->prepare(ctx);
		int rc = b->ops->open(ctx, colon + 1);
		if (rc) {
			if (err_text)
				snprintf(err_text, err_len, "%s", b->ops->last_error(ctx));
			b->ops->close(ctx);
			free(ctx);
			return rc;
		}
		*out = (struct canlink){.ops = b->ops, .ctx = ctx, .owned = true};
		return NBV_OK;
	}
	if (err_text)
		snprintf(err_text, err_len, "unknown CAN transport '%.*s'", (int)sl, spec);
	return NBV_EINVAL;
}

void canlink_free(struct canlink *l)
{
	if (!l || !l->ops)
		return;
	canlink_close(l);
	if (l->owned)
		free(l->ctx);
	memset(l, 0, sizeof *l);
}
