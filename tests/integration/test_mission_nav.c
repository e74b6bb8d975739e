/*
 * Driving with eyes open and recovery (issue 13), on the mission of `nbvmap explore`
 * (firmware/mission.h) with the in-process simulator, its base wrapped by the test:
 * - an obstacle that appears on the path while the robot drives (the simulator's world is
 *   swapped for a copy with a box 1.6 m ahead of the robot) is seen by the streamed scans
 *   and stops the robot before contact (protective stop); the mission replans around it
 *   and goes on; with the protective field off the same run touches the box (so the test
 *   can fail);
 * - a move whose wheels are held (commands swallowed until the motion gives up: a stall)
 *   is recovered: the robot backs off along its path, scans and replans, and the mission
 *   goes on.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "drivers/base.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "firmware/mission.h"
#include "sim/sim.h"
#include "sim/world.h"

/* A long room: 14 m x 6 m, start at one end facing along it. */
#define ROOM                                                                                       \
	"name longroom\n"                                                                          \
	"start 1.5 3.0 0\n"                                                                        \
	"wall 0 0 14 0\nwall 14 0 14 6\nwall 14 6 0 6\nwall 0 6 0 0\n"

/* Two rooms joined by a 0.5 m door: narrower than 2 x (robot radius + margin) = 0.8 m. */
#define TWO_ROOMS                                                                                  \
	"name narrowdoor\n"                                                                        \
	"start 2.0 2.5 0\n"                                                                        \
	"wall 0 0 12 0\nwall 12 0 12 5\nwall 12 5 0 5\nwall 0 5 0 0\n"                             \
	"wall 6 0 6 2.25\nwall 6 2.75 6 5\n"

static char dir[64], world_path[128], rooms_path[128];
static struct nbv_config cfg;
static struct nbv_devices dev;
static struct mission_summary sum;

/* The wrapped base: the simulator's, plus the test's events. */
static struct {
	struct base inner;
	int mode; /* 0: pass through, 1: obstacle appears, 2: wheels held */
	bool fired, holding;
	struct sim_world *box_world;
	struct vec2 box;      /* centre of the box that appeared */
	double dist_at_fire;  /* true distance when it fired */
	uint32_t coll_before; /* contact cycles before it fired */
} W;

static int w_enable(void *ctx)
{
	(void)ctx;
	return base_enable(&W.inner);
}

static int w_set_velocity(void *ctx, double v, double w)
{
	(void)ctx;
	if (W.holding) /* wheels held: the drives get nothing */
		return base_set_velocity(&W.inner, 0.0, 0.0);
	return base_set_velocity(&W.inner, v, w);
}

/* Obstacle: a 0.5 m box 1.6 m ahead of the true robot, if it fits inside the room. */
static void maybe_place_box(void)
{
	struct pose2 t = sim_true_pose(dev.sim);
	struct vec2 c = {t.x + 1.6 * cos(t.theta), t.y + 1.6 * sin(t.theta)};
	if (c.x < 0.8 || c.x > 13.2 || c.y < 0.8 || c.y > 5.2)
		return;
	char text[512];
	snprintf(text, sizeof text, ROOM "poly %.3f %.3f %.3f %.3f %.3f %.3f %.3f %.3f\n",
		 c.x - 0.25, c.y - 0.25, c.x + 0.25, c.y - 0.25, c.x + 0.25, c.y + 0.25, c.x - 0.25,
		 c.y + 0.25);
	struct sim_diag d;
	assert_int_equal(sim_world_parse_text(text, strlen(text), "box", &W.box_world, &d), NBV_OK);
	assert_int_equal(sim_set_world(dev.sim, W.box_world), NBV_OK);
	W.box = c;
	W.fired = true;
	struct dev_truth_metrics tm;
	assert_int_equal(dev_truth_metrics(&dev, NULL, &tm), NBV_OK);
	W.dist_at_fire = tm.distance_m;
	W.coll_before = tm.collisions;
}

static int w_read_odom(void *ctx, struct base_odom *out, uint32_t timeout_ms)
{
	(void)ctx;
	int rc = base_read_odom(&W.inner, out, timeout_ms);
	if (rc != NBV_OK || W.fired || fabs(out->v_mps) < 0.4)
		return rc;
	if (W.mode == 1) {
		maybe_place_box();
	} else if (W.mode == 2) {
		W.fired = W.holding = true;
		struct dev_truth_metrics tm;
		assert_int_equal(dev_truth_metrics(&dev, NULL, &tm), NBV_OK);
		W.dist_at_fire = tm.distance_m;
	}
	return rc;
}

static int w_stop(void *ctx)
{
	(void)ctx;
	return base_stop(&W.inner);
}

static int w_quick_stop(void *ctx)
{
	(void)ctx;
	W.holding = false; /* the motion gave up: the wheels are free again */
	return base_quick_stop(&W.inner);
}

static int w_status(void *ctx, struct base_status *out)
{
	(void)ctx;
	return base_status(&W.inner, out);
}

static const char *w_last_error(void *ctx)
{
	(void)ctx;
	return base_last_error(&W.inner);
}

static const struct base_ops wrap_ops = {w_enable,     w_set_velocity, w_read_odom, w_stop,
					 w_quick_stop, w_status,       w_last_error};

static void set(const char *k, const char *v)
{
	char err[CFG_ERR_MAX];
	if (cfg_set(&cfg, k, v, "test", CFG_FROM_FILE, 0, err, sizeof err) != NBV_OK)
		fail_msg("%s", err);
}

/* The mission on the long room with the base wrapped in mode; protect on or off. */
static void run_in(const char *world, int mode, bool protect)
{
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	set("world", world);
	set("strategy", "frontier");
	set("step_limit", "12");
	set("quiet", "true");
	set("outputs", "false");
	set("protect", protect ? "true" : "false");
	char err[256];
	assert_int_equal(dev_open(&cfg, &dev, err, sizeof err), NBV_OK);
	memset(&W, 0, sizeof W);
	W.inner = dev.base;
	W.mode = mode;
	dev.base = (struct base){&wrap_ops, NULL};
	(void)mission_run(&cfg, &dev, &sum);
	dev_close(&dev);
	sim_world_free(W.box_world);
	W.box_world = NULL;
}

static void run(int mode, bool protect)
{
	run_in(world_path, mode, protect);
}

static void test_obstacle_on_path_stops_before_contact(void **state)
{
	(void)state;
	run(1, true);
	assert_true(W.fired);
	print_message("box at (%.2f, %.2f) after %.1f m; end %s after %u steps, %.1f m; "
		      "protective stops %u, contacts %u, blocked %u\n",
		      W.box.x, W.box.y, W.dist_at_fire, sum.end, sum.steps, sum.true_distance_m,
		      sum.protective_stops, sum.tm.collisions, sum.blocked_moves);
	assert_int_equal(sum.exit_code, NBV_EXIT_OK);
	assert_true(sum.protective_stops >= 1);
	assert_int_equal(sum.tm.collisions, 0); /* never touched the box (or anything) */
	assert_int_equal(sum.blocked_moves, 0);
	/* the mission went on past the stop: it travelled on and mapped the box */
	assert_true(sum.true_distance_m > W.dist_at_fire + 1.0);
	const struct mapper *m = mission_mapper();
	unsigned near = 0;
	for (uint32_t i = 0; i < m->global.n; i++)
		near += hypot(m->global.pts[i].x - W.box.x, m->global.pts[i].y - W.box.y) < 0.45;
	assert_true(near >= 3);
}

/* The same with the protective field off: the robot drives into the box. */
static void test_without_field_it_touches(void **state)
{
	(void)state;
	run(1, false);
	assert_true(W.fired);
	print_message("protect off: contacts %u, blocked %u, protective stops %u\n",
		      sum.tm.collisions, sum.blocked_moves, sum.protective_stops);
	assert_int_equal(sum.protective_stops, 0);
	assert_true(sum.tm.collisions > W.coll_before || sum.blocked_moves > 0);
}

static void test_blocked_move_is_recovered(void **state)
{
	(void)state;
	run(2, true);
	assert_true(W.fired);
	print_message("held after %.1f m; end %s after %u steps, %.1f m; blocked %u, "
		      "recoveries %u\n",
		      W.dist_at_fire, sum.end, sum.steps, sum.true_distance_m, sum.blocked_moves,
		      sum.recoveries);
	assert_int_equal(sum.exit_code, NBV_EXIT_OK);
	assert_int_equal(sum.blocked_moves, 1);
	assert_true(sum.recoveries >= 1); /* it backed off along its path */
	assert_true(strcmp(sum.end, "safety_stop") != 0);
	assert_true(sum.true_distance_m > W.dist_at_fire + 1.0); /* and went on exploring */
	assert_int_equal(sum.tm.collisions, 0);
}

/*
 * The mission ends with the frontiers it leaves and why: the second room is seen through
 * the door (its free cells next to unknown are frontiers) but no way leads there.
 */
static void test_ends_with_remaining_frontiers(void **state)
{
	(void)state;
	run_in(rooms_path, 0, true);
	print_message("end %s after %u steps; %u frontier cells, %u clusters:\n", sum.end,
		      sum.steps, sum.frontier_cells, sum.frontiers_total);
	for (uint32_t i = 0; i < sum.n_frontiers; i++)
		print_message("  (%.2f, %.2f) %u cells %s\n", sum.frontiers[i].at.x,
			      sum.frontiers[i].at.y, sum.frontiers[i].cells,
			      sum.frontiers[i].verdict);
	assert_int_equal(sum.exit_code, NBV_EXIT_OK);
	assert_true(sum.n_frontiers >= 1);
	bool beyond = false;
	for (uint32_t i = 0; i < sum.n_frontiers; i++) {
		const struct mission_frontier *f = &sum.frontiers[i];
		/* the mission does not end while a frontier is reachable */
		assert_true(strcmp(f->verdict, "reachable") != 0);
		/* the other room: no way through the door, or (its cells within the 0.5 m
		 * goal reach of this side's) driven to the door and still a frontier */
		if (f->at.x > 6.0 &&
		    (strcmp(f->verdict, "no_path") == 0 || strcmp(f->verdict, "tried") == 0))
			beyond = true;
	}
	assert_true(beyond);
}

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_nav_XXXXXX");
	if (!mkdtemp(dir))
		return -1;
	snprintf(world_path, sizeof world_path, "%s/longroom.world", dir);
	FILE *f = fopen(world_path, "w");
	if (!f)
		return -1;
	fputs(ROOM, f);
	if (fclose(f) != 0)
		return -1;
	snprintf(rooms_path, sizeof rooms_path, "%s/narrowdoor.world", dir);
	f = fopen(rooms_path, "w");
	if (!f)
		return -1;
	fputs(TWO_ROOMS, f);
	return fclose(f) == 0 ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	unlink(world_path);
	unlink(rooms_path);
	return rmdir(dir) == 0 ? 0 : -1;
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_obstacle_on_path_stops_before_contact),
		cmocka_unit_test(test_without_field_it_touches),
		cmocka_unit_test(test_blocked_move_is_recovered),
		cmocka_unit_test(test_ends_with_remaining_frontiers),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
