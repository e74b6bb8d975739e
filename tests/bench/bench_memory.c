/*
 * Memory benchmark (make bench): the static footprint and the stack depth on the host.
 *
 * 1. sizeof of every core state structure at the default capacities (the Cortex-M4F
 *    numbers come from `make cross`, tests/cross/sizes.c);
 * 2. `size` of the program and of the core library (run through popen);
 * 3. the stack high-water mark: the call runs on a thread whose stack is a static buffer
 *    painted with a pattern (pthread_attr_setstack); after the join the lowest byte that
 *    no longer holds the pattern is the deepest one touched. The depth is reported from
 *    the thread function's entry (what the call itself used) and from the top of the
 *    buffer (including the thread start and glibc's TLS/descriptor, which glibc places at
 *    the top of a caller-given stack); an empty call gives the baseline.
 *    Measured: icp_match_scans (scan to scan), icp_align (a scan against the global map),
 *    each mapper phase, one whole mapper_step, and a whole mission (mission_run_config:
 *    the loop of `nbvmap explore`, outputs off). The map is warmed first by that mission
 *    on the office world (defaults: j, circle candidates, seed 1), and the four scans of
 *    the measured step are taken where it ended by turning the simulated base.
 *
 * Numbers are for this build (the Makefile's OPT, default -O2 -g, x86-64); sanitizers or
 * -O0 give deeper stacks. Run from the repository root (make bench does).
 */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/corr.h"
#include "core/explore.h"
#include "core/fuse.h"
#include "core/graph.h"
#include "core/icp.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/raster.h"
#include "core/reach.h"
#include "core/scan.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "firmware/mission.h"
#include "sim/sim.h"
#include "sim/world.h"

#define STACK_BYTES (4u * 1024u * 1024u) /* far above anything measured: overflow-safe */
#define PAINT       0xA5u

static _Alignas(4096) unsigned char stack_buf[STACK_BYTES];
static struct mapper *mpp; /* the mission's (mission_mapper()) */
static struct nbv_config mcfg;
static struct nbv_devices mdev;
static struct mission_summary msum;
static struct icp_scan_workspace sws;
static struct scan scans[MAPPER_SCANS], extra;
static struct vec2 pts[SCAN_MAX_BEAMS];

struct job {
	void (*fn)(void *arg);
	void *arg;
	uintptr_t entry; /* address of a local in the thread function: its frame */
};

static void *thread_main(void *a)
{
	struct job *j = a;
	volatile unsigned char here = 0;
	j->entry = (uintptr_t)&here;
	j->fn(j->arg);
	return NULL;
}

struct depth {
	size_t from_entry, from_top; /* bytes */
	int ok;
};

static struct depth measure(void (*fn)(void *), void *arg)
{
	struct depth d = {0, 0, 0};
	memset(stack_buf, PAINT, sizeof(stack_buf));
	pthread_attr_t at;
	pthread_t th;
	struct job j = {fn, arg, 0};
	if (pthread_attr_init(&at) != 0 || pthread_attr_setstack(&at, stack_buf, STACK_BYTES) != 0)
		return d;
	if (pthread_create(&th, &at, thread_main, &j) != 0) {
		pthread_attr_destroy(&at);
		return d;
	}
	pthread_join(th, NULL);
	pthread_attr_destroy(&at);
	size_t i = 0;
	while (i < STACK_BYTES && stack_buf[i] == PAINT)
		i++;
	uintptr_t low = (uintptr_t)&stack_buf[i];
	d.from_top = STACK_BYTES - i;
	d.from_entry = j.entry > low ? (size_t)(j.entry - low) : 0;
	d.ok = i > 0; /* i == 0: the whole buffer was used (overflow) */
	return d;
}

/* ---- the measured calls ------------------------------------------------------------- */

struct ctx {
	struct sim *s;
	struct pose2 odom[MAPPER_SCANS];
	struct mapper_step_result res;
	int rc;
	int code;
};

static void job_empty(void *a)
{
	(void)a;
}

static void job_match_scans(void *a)
{
	struct ctx *c = a;
	struct icp_result r;
	c->rc = icp_match_scans(&scans[0], &extra, pose_make(0, 0, 0), &mpp->prm.icp, &sws, &r);
}

static void job_align(void *a)
{
	struct ctx *c = a;
	struct icp_result r;
	size_t n = scan_to_points(&extra, NULL, pts, SCAN_MAX_BEAMS, NULL);
	/* the robot stands where the warm-up mission's last scan was taken: mpp->pose */
	c->rc = icp_align(&mpp->global, pts, n, mpp->pose, &mpp->prm.icp, &mpp->icpws, &r);
}

static const struct scan *const sp[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2], &scans[3]};

static void job_partial(void *a)
{
	struct ctx *c = a;
	c->rc = mapper_build_partial(mpp, sp, c->odom, &c->res);
}
static void job_localize(void *a)
{
	struct ctx *c = a;
	c->rc = mapper_localize(mpp, &c->res);
}
static void job_fuse(void *a)
{
	struct ctx *c = a;
	c->rc = mapper_fuse(mpp, &c->res);
}
static void job_score(void *a)
{
	struct ctx *c = a;
	c->rc = mapper_score(mpp, &c->res);
}
static void job_step(void *a)
{
	struct ctx *c = a;
	c->rc = mapper_step(mpp, sp, c->odom, &c->res);
}

static void job_mission(void *a)
{
	struct ctx *c = a;
	c->code = mission_run_config(&mcfg, &msum);
	c->rc = c->code == NBV_EXIT_OK ? NBV_OK : NBV_EIO;
}

/* ---- taking the four scans of a step at the robot's final pose ------------------------ */

static int settle(const struct base *b, struct base_odom *o)
{
	for (unsigned i = 0; i < 2000u; i++) {
		int rc = base_set_velocity(b, 0.0, 0.0);
		if (rc == NBV_OK)
			rc = base_read_odom(b, o, 1000u);
		if (rc != NBV_OK)
			return rc;
		if (fabs(o->v_mps) < 0.005 && fabs(o->omega_radps) < 0.01)
			return NBV_OK;
	}
	return NBV_ETIMEDOUT;
}

static int turn_to(const struct base *b, struct base_odom *o, double heading_rad)
{
	for (unsigned i = 0; i < 20000u; i++) {
		double err = geom_angle_diff(heading_rad, o->pose.theta);
		if (fabs(err) < 0.002)
			return settle(b, o);
		double w = fmax(-0.8, fmin(0.8, 3.0 * err));
		int rc = base_set_velocity(b, 0.0, w);
		if (rc == NBV_OK)
			rc = base_read_odom(b, o, 1000u);
		if (rc != NBV_OK)
			return rc;
	}
	return NBV_ETIMEDOUT;
}

static int take_four(struct ctx *c)
{
	struct base b = sim_base(c->s);
	struct scanner sc = sim_scanner(c->s);
	struct base_odom o;
	int rc = settle(&b, &o);
	double h0 = o.pose.theta;
	for (unsigned i = 0; rc == NBV_OK && i < MAPPER_SCANS; i++) {
		if (i > 0)
			rc = turn_to(&b, &o, geom_angle_norm(h0 + (double)i * GEOM_PI / 2.0));
		c->odom[i] = o.pose;
		if (rc == NBV_OK)
			rc = scanner_read(&sc, &scans[i], 1000u);
		if (rc == NBV_OK && i == 0)
			rc = scanner_read(&sc, &extra, 1000u); /* same pose: for the ICP calls */
	}
	return rc;
}

/* ---- report --------------------------------------------------------------------------- */

static void run_cmd(const char *cmd)
{
	printf("$ %s\n", cmd);
	fflush(stdout);
	FILE *p = popen(cmd, "r");
	if (!p) {
		printf("  (cannot run)\n");
		return;
	}
	char line[512];
	while (fgets(line, sizeof(line), p))
		printf("  %s", line);
	int st = pclose(p);
	if (st != 0)
		printf("  (exit status %d)\n", st);
}

static void row(const char *what, struct depth d, size_t base, int rc)
{
	if (!d.ok) {
		printf("| %s | overflow of the %u-byte measuring stack |\n", what, STACK_BYTES);
		return;
	}
	printf("| %s | %zu | %zu | %zu | %s |\n", what, d.from_entry, d.from_top,
	       d.from_top > base ? d.from_top - base : 0, nbv_strerror(rc));
}

int main(void)
{
	printf("sizeof of the core state structures at the default capacities (host, x86-64)\n\n");
	printf("| struct | bytes | KiB |\n|---|---:|---:|\n");
#define SZ(name, expr)                                                                             \
	printf("| %s | %zu | %.1f |\n", name, (size_t)(expr), (double)(expr) / 1024.0)
	SZ("scan", sizeof(struct scan));
	SZ("pmap (PMAP_CAPACITY points)", sizeof(struct pmap));
	SZ("raster", sizeof(struct raster));
	SZ("icp_workspace", sizeof(struct icp_workspace));
	SZ("icp_scan_workspace", sizeof(struct icp_scan_workspace));
	SZ("fuse_workspace", sizeof(struct fuse_workspace));
	SZ("corr_workspace (correlative matcher)", sizeof(struct corr_workspace));
	SZ("graph (1024 nodes, 4096 edges)", sizeof(struct graph));
	SZ("obsg (observation graph, 512 nodes: loop closure)", sizeof(struct obsg));
	SZ("cspace (planner)", sizeof(struct cspace));
	SZ("explore_cand x EXPLORE_MAX_CANDS", sizeof(struct explore_cand) * EXPLORE_MAX_CANDS);
	SZ("mapper_step_result", sizeof(struct mapper_step_result));
	SZ("mapper (all of the above it holds)", sizeof(struct mapper));
#undef SZ
	printf("\nof struct mapper: 2 pmap %.1f%%, raster %.1f%%, cspace %.1f%%, icp_workspace "
	       "%.1f%%, the rest %.1f%%\n",
	       200.0 * sizeof(struct pmap) / sizeof(struct mapper),
	       100.0 * sizeof(struct raster) / sizeof(struct mapper),
	       100.0 * sizeof(struct cspace) / sizeof(struct mapper),
	       100.0 * sizeof(struct icp_workspace) / sizeof(struct mapper),
	       100.0 *
		       (double)(sizeof(struct mapper) - 2 * sizeof(struct pmap) -
				sizeof(struct raster) - sizeof(struct cspace) -
				sizeof(struct icp_workspace)) /
		       sizeof(struct mapper));

	const char *bd = getenv("NBV_BUILD");
	char cmd[600];
	printf("\nprogram and core library on the host (text = code + constants; bss = static "
	       "state: the program's struct mapper (firmware/mission.c) and its other buffers):\n");
	snprintf(cmd, sizeof(cmd), "size %s/nbvmap %s/nbvsim", bd && *bd ? bd : "build",
		 bd && *bd ? bd : "build");
	run_cmd(cmd);
	snprintf(cmd, sizeof(cmd), "size -t %s/libcore.a | tail -n 1", bd && *bd ? bd : "build");
	run_cmd(cmd);

	/* warm-up: a whole mission on the office world, the devices kept open after it */
	struct ctx c;
	memset(&c, 0, sizeof(c));
	char err[CFG_ERR_MAX];
	int rc = cfg_defaults(&mcfg);
	if (rc == NBV_OK)
		rc = cfg_set(&mcfg, "world", "sim/worlds/office.world", "bench_memory",
			     CFG_FROM_FILE, 0, err, sizeof err);
	if (rc == NBV_OK)
		rc = cfg_set(&mcfg, "outputs", "false", "bench_memory", CFG_FROM_FILE, 0, err,
			     sizeof err);
	if (rc == NBV_OK)
		rc = cfg_set(&mcfg, "quiet", "true", "bench_memory", CFG_FROM_FILE, 0, err,
			     sizeof err);
	if (rc == NBV_OK)
		rc = dev_open(&mcfg, &mdev, err, sizeof err);
	if (rc != NBV_OK) {
		printf("\nstack: cannot set up the office mission (run from the repository root): "
		       "%s\n",
		       err);
		return 1;
	}
	int code = mission_run(&mcfg, &mdev, &msum);
	mpp = mission_mapper();
	c.s = mdev.sim;
	printf("\nstack high-water marks (bytes; host build). Warm-up: office mission (j, "
	       "circle, seed 1): %s, %u steps, %u map points, raster free area %.1f m^2\n",
	       msum.end, msum.steps, mpp->global.n, raster_free_area_m2(&mpp->ras));
	(void)code;
	/* the mission left the base stopped and disabled: enable it to turn for the scans */
	struct base b = sim_base(c.s);
	struct scanner scn = sim_scanner(c.s);
	if (base_enable(&b) != NBV_OK || scanner_start(&scn) != NBV_OK) {
		printf("cannot restart the simulated devices\n");
		return 1;
	}
	rc = take_four(&c);
	if (rc != NBV_OK) {
		printf("cannot take the scans of the measured step: %s\n", nbv_strerror(rc));
		return 1;
	}
	printf("\n| call | from its entry | from the stack top | minus the empty baseline | "
	       "returned |\n|---|---:|---:|---:|---|\n");
	struct depth base = measure(job_empty, &c);
	size_t b0 = base.from_top;
	row("(empty thread function: baseline)", base, b0, NBV_OK);
	struct depth d = measure(job_match_scans, &c);
	row("icp_match_scans (181 beams, scan to scan)", d, b0, c.rc);
	d = measure(job_align, &c);
	row("icp_align (one scan against the global map)", d, b0, c.rc);
	d = measure(job_step, &c);
	row("mapper_step (one whole step)", d, b0, c.rc);
	uint32_t pts_step = mpp->global.n;
	d = measure(job_partial, &c);
	row("mapper_build_partial", d, b0, c.rc);
	d = measure(job_localize, &c);
	row("mapper_localize", d, b0, c.rc);
	d = measure(job_fuse, &c);
	row("mapper_fuse", d, b0, c.rc);
	d = measure(job_score, &c);
	row("mapper_score", d, b0, c.rc);
	d = measure(job_mission, &c);
	dev_close(&mdev);
	d = measure(job_mission, &c);
	row("mission_run_config (office, j, seed 1: mission + mapper + simulator)", d, b0, c.rc);
	printf("\n(mapper_step ran on a map of %u points; the mission on the thread: %u steps, "
	       "%u points)\n",
	       pts_step, msum.steps, msum.map_points);
	return 0;
}
