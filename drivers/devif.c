/* Thin wrappers over the scanner and base operation tables. */
#include "core/nbv_err.h"
#include "drivers/base.h"
#include "drivers/scanner.h"

#define CALL(obj, op, ...)                                                                         \
	((obj) && (obj)->ops && (obj)->ops->op ? (obj)->ops->op(__VA_ARGS__) : NBV_EUNSUP)

int scanner_start(const struct scanner *s)
{
	return CALL(s, start, s->ctx);
}
int scanner_read(const struct scanner *s, struct scan *out, uint32_t timeout_ms)
{
	return CALL(s, read, s->ctx, out, timeout_ms);
}
int scanner_stop(const struct scanner *s)
{
	return CALL(s, stop, s->ctx);
}
int scanner_info(const struct scanner *s, struct scanner_info *out)
{
	return CALL(s, info, s->ctx, out);
}
const char *scanner_last_error(const struct scanner *s)
{
	return s && s->ops && s->ops->last_error ? s->ops->last_error(s->ctx) : "";
}

int base_enable(const struct base *b)
{
	return CALL(b, enable, b->ctx);
}
int base_set_velocity(const struct base *b, double v_mps, double omega_radps)
{
	return CALL(b, set_velocity, b->ctx, v_mps, omega_radps);
}
int base_read_odom(const struct base *b, struct base_odom *out, uint32_t timeout_ms)
{
	return CALL(b, read_odom, b->ctx, out, timeout_ms);
}
int base_stop(const struct base *b)
{
	return CALL(b, stop, b->ctx);
}
int base_quick_stop(const struct base *b)
{
	return CALL(b, quick_stop, b->ctx);
}
int base_status(const struct base *b, struct base_status *out)
{
	return CALL(b, status, b->ctx, out);
}
const char *base_last_error(const struct base *b)
{
	return b && b->ops && b->ops->last_error ? b->ops->last_error(b->ctx) : "";
}
