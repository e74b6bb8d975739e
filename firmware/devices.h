/*
 * Where the mission's scanner and base come from: the seam between configuration and
 * devices. With lms and can empty (the default) both are the in-process simulator
 * (sim/sim.h) on a world; otherwise the real drivers are opened from the
 * configuration: the LMS 2xx on lms (a serial device or pty, [lms] settings) and the
 * Robuter base on can (a CAN transport spec, [can] settings), see firmware/hwdev.h.
 * Hardware runs have no ground truth (dev_truth_* say so). The mission sees only struct scanner and
 * struct base, plus ground truth when the devices are simulated (dev_truth_*).
 *
 * World names: "office" resolves to the first of, in order,
 *   $NBV_DATA_DIR/worlds/office.{world,yaml}
 *   <dir of the program>/../sim/worlds/office.{world,yaml}   (the build tree: build/nbvmap)
 *   <dir of the program>/../share/nbvmap/worlds/office.{...}  (an installed program)
 *   sim/worlds/office.{world,yaml}                            (relative to the cwd)
 * A name with a '/' or a .world/.yaml/.yml suffix is a file path and used as given.
 */
#ifndef NBV_DEVICES_H
#define NBV_DEVICES_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/geom.h"
#include "core/pmap.h"
#include "drivers/base.h"
#include "drivers/scanner.h"
#include "firmware/config.h"

#define DEV_PATH_MAX 4096u

struct sim;
struct sim_config;
struct sim_world;
struct hwdev_lms;
struct hwdev_base;

struct nbv_devices {
	struct scanner scanner;
	struct base base;
	bool simulated;          /* ground truth available */
	struct sim *sim;         /* in-process simulator, NULL on hardware */
	struct sim_world *world; /* its world */
	struct hwdev_lms *lms;   /* the real scanner (firmware/hwdev.h), NULL when simulated */
	struct hwdev_base *can;  /* the real base, NULL when simulated */
	char world_path[DEV_PATH_MAX];
	char desc[256]; /* one line for logs: "simulator, world office (path)" */
};

/* Ground-truth measures of a map (simulated runs only). */
struct dev_truth_metrics {
	double coverage;          /* fraction of the reachable free area seen, [0, 1] */
	double reachable_area_m2; /* the area coverage is relative to */
	double map_err_mean_m;    /* distance of map points to the true walls */
	double map_err_rms_m;
	double map_err_max_m;
	double completeness; /* fraction of true wall length within 5 cm of a point */
	uint32_t collisions; /* base steps refused because of a collision */
	double distance_m;   /* true distance travelled */
	unsigned scans;      /* scans taken */
};

/*
 * Resolve a world NAME or FILE (see above) into path. NBV_OK, or NBV_ENOENT with the
 * places tried in err.
 */
int dev_resolve_world(const char *name, char *path, size_t path_len, char *err, size_t err_len);

/*
 * Open the scanner and base of the configuration. NBV_OK, or an error with the reason
 * in err: NBV_ENOENT / NBV_EPARSE (world), NBV_EUNSUP (a real device whose driver is not
 * part of this build), or the driver's error.
 */
int dev_open(const struct nbv_config *c, struct nbv_devices *d, char *err, size_t err_len);

/*
 * The in-process simulator's configuration from c (world noise, odometry error, LMS
 * variant, base limits = the motion limits); `nbvmap sim` uses it for the wire too.
 */
void dev_sim_config(const struct nbv_config *c, struct sim_config *out);

/* Release everything dev_open() created. Safe on a closed or failed struct. */
void dev_close(struct nbv_devices *d);

/* True pose of the robot (simulated runs); false on hardware. */
bool dev_truth_pose(const struct nbv_devices *d, struct pose2 *out);

/* Coverage, map error and completeness of map (simulated runs). NBV_OK or NBV_EUNSUP. */
int dev_truth_metrics(const struct nbv_devices *d, const struct pmap *map,
		      struct dev_truth_metrics *out);

/*
 * The true walls as segments a[i]-b[i], at most cap of them (simulated runs; 0 on
 * hardware). Returns the number written.
 */
size_t dev_truth_walls(const struct nbv_devices *d, struct vec2 *a, struct vec2 *b, size_t cap);

#endif
