/*
 * The path the robot really drove, for the pictures and the report: a struct base that
 * forwards to the real (or simulated) base and samples every odometry reading, and on
 * simulated runs the true pose with it, every TRACK_STEP_M of travel. Pictures then
 * draw the sampled true trajectory (not straight lines between stops, which cross walls)
 * and the estimated path as driven (a blocked move ends where the robot stopped).
 *
 *     struct base b = track_wrap(&trk, dev->base, dev);   // the mission drives b
 *     track_begin(&trk);                                  // before a move
 *     ... motion_follow(&b, ...) ...
 *     n = track_end(&trk, est_pose, odom_at_scan, ...);    // samples in the world frame
 *
 * Memory: fixed (TRACK_CAP samples a move); samples beyond it are counted in dropped.
 */
#ifndef NBV_TRACK_H
#define NBV_TRACK_H

#include <stdbool.h>
#include <stddef.h>

#include "core/geom.h"
#include "drivers/base.h"
#include "firmware/devices.h"

#define TRACK_CAP    4096u /* samples kept a move: 400 m at TRACK_STEP_M */
#define TRACK_STEP_M 0.10  /* a sample every this much odometry travel (m) */

struct track {
	struct base inner; /* the wrapped base */
	const struct nbv_devices *dev;
	struct pose2 odom[TRACK_CAP];  /* odometry poses of the move (odometry frame) */
	struct pose2 truth[TRACK_CAP]; /* true poses at the same readings (simulated) */
	size_t n;
	bool have_truth;
	bool on;             /* between track_begin and track_end */
	struct pose2 latest; /* last odometry reading, sampled or not */
	struct pose2 latest_truth;
	unsigned long dropped; /* samples that did not fit */
};

/* A base that forwards every call to inner and samples read_odom into t. */
struct base track_wrap(struct track *t, struct base inner, const struct nbv_devices *dev);

/* Start recording a move. */
void track_begin(struct track *t);

/*
 * Stop recording; the samples (ending with the last reading, where the robot stopped)
 * are appended to est (mapped into the world frame: the estimate est_pose was at
 * odometry odom_at_scan) and, simulated, to tru; each list at most cap long (*n_est,
 * *n_tru updated). Returns the number of samples of the move.
 */
size_t track_end(struct track *t, struct pose2 est_pose, struct pose2 odom_at_scan,
		 struct vec2 *est, size_t *n_est, struct vec2 *tru, size_t *n_tru, size_t cap);

#endif
