/* Opening the mission's devices: the simulator, or the real drivers (devices.h). */
#include "firmware/devices.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "core/raster.h"
#include "firmware/hwdev.h"
#include "sim/metrics.h"
#include "sim/sim.h"
#include "sim/world.h"

static void errf(char *err, size_t err_len, const char *fmt, ...)
	__attribute__((format(printf, 3, 4)));
static void errf(char *err, size_t err_len, const char *fmt, ...)
{
	if (!err || !err_len)
		return;
	va_list ap;
	va_start(ap, fmt);
	vsnprintf(err, err_len, fmt, ap);
	va_end(ap);
}

static bool is_file(const char *p)
{
	struct stat st;
	return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

static bool ends_with(const char *s, const char *suffix)
{
	size_t n = strlen(s), k = strlen(suffix);
	return n >= k && strcmp(s + n - k, suffix) == 0;
}

/* Directory of the running program (/proc/self/exe), "" if unknown. */
static void exe_dir(char *out, size_t len)
{
	out[0] = '\0';
	if (len < 2)
		return;
	ssize_t n = readlink("/proc/self/exe", out, len - 1);
	if (n <= 0) {
		out[0] = '\0';
		return;
	}
	out[n] = '\0';
	char *slash = strrchr(out, '/');
	if (slash)
		*slash = '\0';
	else
		out[0] = '\0';
}

int dev_resolve_world(const char *name, char *path, size_t path_len, char *err, size_t err_len)
{
	if (!name || !name[0] || !path || path_len == 0)
		return NBV_EINVAL;
	if (strchr(name, '/') || ends_with(name, ".world") || ends_with(name, ".yaml") ||
	    ends_with(name, ".yml")) {
		if (!is_file(name)) {
			errf(err, err_len, "world file %s: %s", name,
			     strerror(errno ? errno : ENOENT));
			return NBV_ENOENT;
		}
		snprintf(path, path_len, "%s", name);
		return NBV_OK;
	}
	char dirs[4][DEV_PATH_MAX];
	size_t nd = 0;
	const char *env = getenv("NBV_DATA_DIR");
	if (env && env[0])
		snprintf(dirs[nd++], DEV_PATH_MAX, "%s/worlds", env);
	char exe[DEV_PATH_MAX];
	exe_dir(exe, sizeof exe);
	if (exe[0]) {
		snprintf(dirs[nd++], DEV_PATH_MAX, "%.*s/../sim/worlds", (int)(DEV_PATH_MAX - 20),
			 exe);
		snprintf(dirs[nd++], DEV_PATH_MAX, "%.*s/../share/nbvmap/worlds",
			 (int)(DEV_PATH_MAX - 30), exe);
	}
	snprintf(dirs[nd++], DEV_PATH_MAX, "sim/worlds");
	static const char *const exts[] = {".world", ".yaml"};
	for (size_t i = 0; i < nd; i++) {
		for (size_t e = 0; e < 2; e++) {
			char cand[DEV_PATH_MAX + 80];
			int n = snprintf(cand, sizeof cand, "%s/%s%s", dirs[i], name, exts[e]);
			if (n <= 0 || (size_t)n >= sizeof cand || !is_file(cand))
				continue;
			/* Canonical for the logs: no "build/../" in the path. */
			char real[PATH_MAX];
			const char *use = realpath(cand, real) ? real : cand;
			if (strlen(use) >= path_len)
				continue;
			memcpy(path, use, strlen(use) + 1);
			return NBV_OK;
		}
	}
	errf(err, err_len, "no world named '%s' (looked for %s.world / %s.yaml in%s%s%s%s%s%s%s%s)",
	     name, name, name, nd > 0 ? " " : "", nd > 0 ? dirs[0] : "", nd > 1 ? ", " : "",
	     nd > 1 ? dirs[1] : "", nd > 2 ? ", " : "", nd > 2 ? dirs[2] : "", nd > 3 ? ", " : "",
	     nd > 3 ? dirs[3] : "");
	path[0] = '\0';
	return NBV_ENOENT;
}

void dev_sim_config(const struct nbv_config *c, struct sim_config *out)
{
	sim_config_default(out);
	out->seed = c->seed;
	out->lms.fov_deg = (unsigned)c->lms_fov_deg;
	out->lms.res_deg = c->lms_res_deg;
	out->lms.unit_cm = c->lms_unit == NBV_UNIT_CM;
	out->lms.sigma_m = c->sim_sigma_m;
	out->lms.noise_free = c->sim_sigma_m == 0.0;
	out->lms.r_max_m = c->r_max_m;
	out->lms.dropout_prob = c->sim_dropout;
	out->base.dt_s = 1.0 / (double)c->sync_hz;
	/* The simulated robot can do what the motion limits ask (its own clipping then
	 * never hides a controller that exceeds them: the controller is tested for that). */
	out->base.v_max_mps = c->v_max_mps;
	out->base.omega_max_radps = c->omega_max_radps;
	out->base.a_max_mps2 = c->acc_max_mps2;
	out->base.alpha_max_radps2 = c->alpha_max_radps2;
	out->base.wheel_radius_m = c->wheel_radius_m;
	out->base.track_m = c->track_m;
	out->base.robot_radius_m = c->robot_radius_m;
	out->base.scale_dist = c->sim_odom_scale_dist;
	out->base.scale_turn = c->sim_odom_scale_turn;
	out->base.bias_turn_rad_per_m = c->sim_odom_bias_radpm;
	out->base.sigma_dist_m_per_m = c->sim_odom_sigma_dist;
	out->base.sigma_turn_rad_per_rad = c->sim_odom_sigma_turn_rad;
	out->base.sigma_turn_rad_per_m = c->sim_odom_sigma_turn_m;
	double x, y, h;
	if (cfg_start_pose(c, &x, &y, &h)) {
		out->use_start = true;
		out->start = pose_make(x, y, h);
	}
}

static int open_sim(const struct nbv_config *c, struct nbv_devices *d, char *err, size_t err_len)
{
	char diag_text[512];
	int rc = dev_resolve_world(c->world, d->world_path, sizeof d->world_path, err, err_len);
	if (rc != NBV_OK)
		return rc;
	struct sim_diag diag;
	memset(&diag, 0, sizeof diag);
	rc = sim_world_load(d->world_path, &d->world, &diag);
	if (rc != NBV_OK) {
		errf(err, err_len, "world %s: %s", d->world_path,
		     sim_diag_format(&diag, diag_text, sizeof diag_text));
		return rc == NBV_EIO ? NBV_EIO : rc;
	}
	/* The mapper's free-space raster is fixed (RASTER_DIM cells a side, centred on the
	 * start): a world that does not fit in it cannot be mapped; say so here rather than
	 * let the mission fail on a scan that sees nothing. */
	double wx = d->world->hi.x - d->world->lo.x, wy = d->world->hi.y - d->world->lo.y;
	if (d->world->grid.w) {
		wx = fmax(wx, d->world->grid.w * d->world->grid.res_m);
		wy = fmax(wy, d->world->grid.h * d->world->grid.res_m);
	}
	double side = RASTER_DIM * c->raster_cell_m;
	if (wx > side || wy > side) {
		errf(err, err_len,
		     "world %s is %.1f x %.1f m: larger than the map raster (%u cells of %.2f m "
		     "= %.1f m a side; a larger raster_cell_m covers more)",
		     d->world_path, wx, wy, RASTER_DIM, c->raster_cell_m, side);
		return NBV_EPARSE;
	}
	struct sim_config sc;
	dev_sim_config(c, &sc);
	/* It fits, but the raster is centred on the start: from a start off the middle, part
	 * of the world lies beyond its edge (counted as raster_dropped and reported at the
	 * end). Say so now, with what would cover it. */
	struct pose2 st = sc.use_start ? sc.start : d->world->start;
	double lo_x = d->world->lo.x, lo_y = d->world->lo.y;
	double hi_x = lo_x + wx, hi_y = lo_y + wy;
	double reach = fmax(fmax(st.x - lo_x, hi_x - st.x), fmax(st.y - lo_y, hi_y - st.y));
	if (reach > 0.5 * side)
		fprintf(stderr,
			"nbvmap explore: warning: world %s reaches %.1f m from the start, the map "
			"raster %.1f m (%u cells of %.2f m, centred on the start): what lies "
			"beyond is not mapped (start nearer the middle, or a larger "
			"raster_cell_m)\n",
			d->world->name, reach, 0.5 * side, RASTER_DIM, c->raster_cell_m);
	/* A start pose in collision is refused: the robot disc must be free, not only its
	 * centre (the simulator would refuse every move, and the map would start wrong). */
	if (sc.use_start && !sim_world_is_free(d->world, (struct vec2){sc.start.x, sc.start.y},
					       c->robot_radius_m)) {
		errf(err, err_len,
		     "start pose %.2f %.2f in %s: the robot disc (robot_radius_m %.2f) overlaps "
		     "an obstacle (is the start pose inside a wall?)",
		     sc.start.x, sc.start.y, d->world->name, c->robot_radius_m);
		return NBV_EINVAL;
	}
	rc = sim_create(d->world, &sc, &d->sim);
	if (rc != NBV_OK) {
		errf(err, err_len, "simulator on %s: %s%s", d->world_path, nbv_strerror(rc),
		     rc == NBV_EINVAL ? " (is the start pose inside a wall?)" : "");
		return rc;
	}
	d->scanner = sim_scanner(d->sim);
	d->base = sim_base(d->sim);
	d->simulated = true;
	snprintf(d->desc, sizeof d->desc, "simulator, world %.60s (%.160s)", d->world->name,
		 d->world_path);
	return NBV_OK;
}

int dev_open(const struct nbv_config *c, struct nbv_devices *d, char *err, size_t err_len)
{
	if (!c || !d)
		return NBV_EINVAL;
	memset(d, 0, sizeof *d);
	if (!c->lms[0] && !c->can[0])
		return open_sim(c, d, err, err_len);
	/* The real devices (hwdev.h): the base guards against moving without the scanner. */
	int rc = hwdev_lms_open(c, &d->lms, &d->scanner, err, err_len);
	if (rc == NBV_OK)
		rc = hwdev_base_open(c, d->lms, &d->can, &d->base, err, err_len);
	if (rc == NBV_OK)
		snprintf(d->desc, sizeof d->desc, "robot: LMS on %.100s, base on %.100s", c->lms,
			 c->can);
	return rc;
}

void dev_close(struct nbv_devices *d)
{
	if (!d)
		return;
	/* The base first: it stops the drives and no longer looks at the scanner. */
	hwdev_base_close(d->can);
	hwdev_lms_close(d->lms);
	if (d->sim)
		sim_destroy(d->sim);
	if (d->world)
		sim_world_free(d->world);
	memset(d, 0, sizeof *d);
}

bool dev_truth_pose(const struct nbv_devices *d, struct pose2 *out)
{
	if (!d || !d->sim)
		return false;
	if (out)
		*out = sim_true_pose(d->sim);
	return true;
}

int dev_truth_metrics(const struct nbv_devices *d, const struct pmap *map,
		      struct dev_truth_metrics *out)
{
	if (!d || !d->sim || !out)
		return NBV_EUNSUP;
	memset(out, 0, sizeof *out);
	const struct sim_coverage *cov = sim_coverage(d->sim);
	out->coverage = sim_coverage_fraction(d->sim);
	out->reachable_area_m2 = cov ? sim_cov_area_m2(cov) : 0.0;
	out->collisions = sim_collisions(d->sim);
	out->distance_m = sim_base_model(d->sim)->dist_m;
	out->scans = sim_scans_taken(d->sim);
	if (!map)
		return NBV_OK;
	struct sim_map_error me;
	if (sim_map_error_pmap(d->world, map, &me) == NBV_OK) {
		out->map_err_mean_m = me.mean_m;
		out->map_err_rms_m = me.rms_m;
		out->map_err_max_m = me.max_m;
	}
	struct sim_completeness sc;
	if (sim_completeness_pmap(d->world, cov, map, SIM_COMPLETENESS_TOL_M, &sc) == NBV_OK)
		out->completeness = sc.fraction;
	return NBV_OK;
}

size_t dev_truth_walls(const struct nbv_devices *d, struct vec2 *a, struct vec2 *b, size_t cap)
{
	if (!d || !d->world || !a || !b)
		return 0;
	size_t n = d->world->n_seg < cap ? d->world->n_seg : cap;
	for (size_t i = 0; i < n; i++) {
		a[i] = d->world->seg[i].a;
		b[i] = d->world->seg[i].b;
	}
	return n;
}
