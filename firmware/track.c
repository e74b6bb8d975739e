/* The driven path (track.h). */
#include "firmware/track.h"

#include <math.h>
#include <string.h>

#include "core/nbv_err.h"

static int tr_enable(void *ctx)
{
	struct track *t = ctx;
	return base_enable(&t->inner);
}

static int tr_set_velocity(void *ctx, double v_mps, double omega_radps)
{
	struct track *t = ctx;
	return base_set_velocity(&t->inner, v_mps, omega_radps);
}

static void sample(struct track *t, struct pose2 odom)
{
	struct pose2 tp = {0, 0, 0};
	bool truth = dev_truth_pose(t->dev, &tp);
	t->latest = odom;
	t->latest_truth = tp;
	t->have_truth = truth;
	if (!t->on)
		return;
	if (t->n > 0 &&
	    hypot(odom.x - t->odom[t->n - 1].x, odom.y - t->odom[t->n - 1].y) < TRACK_STEP_M)
		return;
	if (t->n >= TRACK_CAP) {
		t->dropped++;
		return;
	}
	t->odom[t->n] = odom;
	t->truth[t->n] = tp;
	t->n++;
}

static int tr_read_odom(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	struct track *t = ctx;
	int rc = base_read_odom(&t->inner, out, timeout_ms);
	if (rc == NBV_OK && out)
		sample(t, out->pose);
	return rc;
}

static int tr_stop(void *ctx)
{
	struct track *t = ctx;
	return base_stop(&t->inner);
}

static int tr_quick_stop(void *ctx)
{
	struct track *t = ctx;
	return base_quick_stop(&t->inner);
}

static int tr_status(void *ctx, struct base_status *out)
{
	struct track *t = ctx;
	return base_status(&t->inner, out);
}

static const char *tr_last_error(void *ctx)
{
	struct track *t = ctx;
	return base_last_error(&t->inner);
}

static const struct base_ops track_ops = {
	.enable = tr_enable,
	.set_velocity = tr_set_velocity,
	.read_odom = tr_read_odom,
	.stop = tr_stop,
	.quick_stop = tr_quick_stop,
	.status = tr_status,
	.last_error = tr_last_error,
};

struct base track_wrap(struct track *t, struct base inner, const struct nbv_devices *dev)
{
	memset(t, 0, sizeof *t);
	t->inner = inner;
	t->dev = dev;
	struct base b = {&track_ops, t};
	return b;
}

void track_begin(struct track *t)
{
	t->n = 0;
	t->dropped = 0;
	t->on = true;
	sample(t, t->latest); /* the start of the move */
}

static void put(struct vec2 *arr, size_t *n, size_t cap, struct vec2 p)
{
	if (arr && n && *n < cap)
		arr[(*n)++] = p;
}

size_t track_end(struct track *t, struct pose2 est_pose, struct pose2 odom_at_scan,
		 struct vec2 *est, size_t *n_est, struct vec2 *tru, size_t *n_tru, size_t cap)
{
	t->on = false;
	/* the last reading is where the robot stopped, sampled or not */
	if (t->n < TRACK_CAP && (t->n == 0 || t->odom[t->n - 1].x != t->latest.x ||
				 t->odom[t->n - 1].y != t->latest.y)) {
		t->odom[t->n] = t->latest;
		t->truth[t->n] = t->latest_truth;
		t->n++;
	}
	/* world = est_pose (+) (odom_at_scan^-1 (+) odom) */
	struct pose2 to_world = pose_compose(est_pose, pose_inverse(odom_at_scan));
	for (size_t i = 0; i < t->n; i++) {
		struct pose2 w = pose_compose(to_world, t->odom[i]);
		put(est, n_est, cap, (struct vec2){w.x, w.y});
		if (t->have_truth)
			put(tru, n_tru, cap, (struct vec2){t->truth[i].x, t->truth[i].y});
	}
	return t->n;
}
