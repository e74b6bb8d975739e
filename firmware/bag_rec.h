/*
 * The mission as a ROS bag (`--bag FILE`, config key bag): what RViz, Foxglove or
 * PlotJuggler show of a run, written through firmware/bag_write.h.
 *
 * Topics (frames: map -> odom -> base_link -> laser; the laser sits at the base origin):
 *   /scan               sensor_msgs/LaserScan, every scan the mapper uses (4 a step):
 *                       the LMS fan (angle_min, angle_increment), range_min 0.01 m,
 *                       range_max the device's range, ranges in metres; REP 117 for
 *                       beams without a range: no echo and beyond the device range +inf,
 *                       dazzle/error/missing beams NaN. Beams beyond the mission's r_max
 *                       keep their measured range (the cap is the mapper's choice).
 *   /odom               nav_msgs/Odometry, the odometry pose at each scan (odom ->
 *                       base_link)
 *   /tf                 tf2_msgs/TFMessage at each scan: map -> odom (the mapper's
 *                       correction: world pose of the scan times the inverse odometry),
 *                       odom -> base_link, base_link -> laser (identity)
 *   /map                nav_msgs/OccupancyGrid after each step (firmware/gridmap.h)
 *   /nbvmap/candidates  visualization_msgs/MarkerArray after each step: a DELETEALL,
 *                       then per candidate a sphere coloured by J (blue best .. yellow
 *                       worst among the reachable ones; unreachable grey) and a text
 *                       with J; the chosen one red and larger (namespace "chosen")
 *   /nbvmap/path        nav_msgs/Path of the planned motion (the step's pose, then the
 *                       end of every leg), when the step chose a candidate
 * Times: header stamps and record times are the scan's clock plus the wall-clock second
 * the recording started (the simulator's clock starts at 0), so bags of different runs
 * do not all start in 1970.
 *
 * Crash safety: the chunk is flushed after every step (firmware/bag_write.h).
 * Not reentrant: one recording a process (static state, ~6 MiB with the message buffer).
 */
#ifndef NBV_BAG_REC_H
#define NBV_BAG_REC_H

#include <stddef.h>
#include <stdint.h>

#include "core/mapper.h"
#include "core/scan.h"
#include "drivers/rosmsg.h"
#include "drivers/scanner.h"
#include "firmware/gridmap.h"

#define BAGREC_RANGE_MIN_M 0.01 /* LMS 2xx: no echo closer than this is reported */
#define BAGREC_LMS_HZ      75.0 /* mirror rotations per second (one beam sweep each) */

enum bagrec_topic {
	BAGREC_SCAN,
	BAGREC_ODOM,
	BAGREC_TF,
	BAGREC_MAP,
	BAGREC_CANDS,
	BAGREC_PATH,
	BAGREC_N_TOPICS
};

extern const char *const bagrec_topic_names[BAGREC_N_TOPICS];

/* Message builders (also used by the tests): serialize into s; check s->full. */
void bagrec_put_scan(struct rosser *s, uint32_t seq, struct rostime stamp, const struct scan *sc,
		     double range_max_m);
void bagrec_put_odom(struct rosser *s, uint32_t seq, struct rostime stamp, struct pose2 odom);
void bagrec_put_tf(struct rosser *s, struct rostime stamp, struct pose2 map_odom,
		   struct pose2 odom_base);
void bagrec_put_map(struct rosser *s, uint32_t seq, struct rostime stamp, const struct gridmap *g);
void bagrec_put_cands(struct rosser *s, struct rostime stamp, const struct explore_cand *c,
		      uint32_t n, int selected);
void bagrec_put_path(struct rosser *s, uint32_t seq, struct rostime stamp, struct pose2 from,
		     const struct mapper_motion *m);

/*
 * Start recording to path. si (may be NULL) gives the device range for range_max
 * (default 8.183 m). NBV_OK or the writer's error (bagrec_error() says why).
 */
int bagrec_open(const char *path, const struct scanner_info *si);

/* One mapper step: its scans with their odometry poses, the map, candidates and path;
 * then the chunk is flushed. NBV_OK or the writer's sticky error. */
int bagrec_step(const struct mapper *mp, const struct mapper_step_result *r,
		const struct scan *const scans[MAPPER_SCANS],
		const struct pose2 odom[MAPPER_SCANS]);

/*
 * The mission's hooks (firmware/mission.c): open cfg->bag if set (NBV_OK when not set;
 * an error otherwise, bagrec_error() says why), and record a step; a failing step is
 * reported once on stderr and recording stops (the bag is an output: it must not end the
 * mission), the error then comes back from bagrec_close().
 */
struct nbv_config;
int bagrec_mission_open(const struct nbv_config *cfg, const struct scanner *sc);
void bagrec_mission_step(const struct mapper *mp, const struct mapper_step_result *r,
			 const struct scan *const scans[MAPPER_SCANS],
			 const struct pose2 odom[MAPPER_SCANS]);

/* Messages written so far on a topic. */
uint64_t bagrec_count(enum bagrec_topic t);

/* Finish the bag (index, header). NBV_OK or the first error. Safe when not open. */
int bagrec_close(void);

/* The reason of the last failure ("path: what: strerror"). */
const char *bagrec_error(void);

#endif
