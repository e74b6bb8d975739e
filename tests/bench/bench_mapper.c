/*
 * Mapper benchmark (make bench): time per mission step split by phase (partial map,
 * global ICP, fusion + raster, scoring) at global map sizes 1k .. 64k points, on a
 * synthetic building of square rooms with doors (ray-cast scans, 1 cm noise).
 *
 * Then whole missions on every bundled world per strategy, through the mission loop of
 * `nbvmap explore` (firmware/mission.h, outputs off; seed 1, step limit 60): steps,
 * distance, coverage, distance to 90 % coverage, map error, final pose error, wall time
 * (bench_explore has the seeds and the statistics). Run from the repository root (make
 * bench does); "--quick" prints the timing tables only.
 *
 * Two densities: "real" keeps the point spacing a fused map has (about d_fuse, 8 cm)
 * so a bigger map is a bigger building; "dense" keeps the building (40 m x 40 m) and
 * packs more points on the same walls, the worst case for A(q) (every candidate sees
 * more points).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/geom.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/rng.h"
#include "core/scan.h"
#include "firmware/config.h"
#include "firmware/mission.h"

#define MAX_SEGS 4096

struct seg {
	struct vec2 a, b;
};

static struct seg segs[MAX_SEGS];
static size_t n_segs;
static struct mapper mp;
static struct scan scans[MAPPER_SCANS];
static struct rng rng;
/* Known free space only this far around the building's centre (m), 0: all of it. A
 * smaller square leaves frontiers within the planner's window for the far search. */
static double known_half_m;
static double bench_r_max_m = 8.0; /* r_max of the step (m) */
static uint32_t mp_far;            /* far goals of the last step */

static double now_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void add_seg(double x0, double y0, double x1, double y1)
{
	if (n_segs < MAX_SEGS)
		segs[n_segs++] = (struct seg){{x0, y0}, {x1, y1}};
}

/* rooms x rooms square rooms of side room_m centred on the origin, 1.2 m doors. */
static double build_world(unsigned rooms, double room_m)
{
	n_segs = 0;
	double half = 0.5 * rooms * room_m, door = 1.2, len = 0;
	for (unsigned i = 0; i <= rooms; i++) {
		double c = -half + i * room_m;
		for (unsigned j = 0; j < rooms; j++) {
			double s0 = -half + j * room_m, s1 = s0 + room_m, mid = 0.5 * (s0 + s1);
			bool outer = i == 0 || i == rooms;
			if (outer) {
				add_seg(c, s0, c, s1);
				add_seg(s0, c, s1, c);
				len += 2 * room_m;
			} else {
				add_seg(c, s0, c, mid - door / 2);
				add_seg(c, mid + door / 2, c, s1);
				add_seg(s0, c, mid - door / 2, c);
				add_seg(mid + door / 2, c, s1, c);
				len += 2 * (room_m - door);
			}
		}
	}
	return len;
}

static void take_scan(struct scan *s, struct pose2 pose)
{
	scan_init_lms(s, 180, 1.0, 8.0);
	for (unsigned i = 0; i < s->n_beams; i++) {
		double a = pose.theta + scan_beam_angle(s, i);
		struct vec2 o = {pose.x, pose.y}, d = {8.0 * cos(a), 8.0 * sin(a)};
		double best = 2.0;
		for (size_t k = 0; k < n_segs; k++) {
			double t;
			if (geom_ray_seg(o, d, segs[k].a, segs[k].b, &t) && t < best)
				best = t;
		}
		if (best <= 1.0) {
			s->range_m[i] = best * 8.0 + 0.01 * rng_gauss(&rng);
			s->status[i] = SCAN_BEAM_OK;
		} else {
			s->status[i] = SCAN_BEAM_NO_ECHO;
		}
	}
}

/* Map points along every wall every spacing_m (1 cm noise), raster free inside. */
static void fill_maps(double spacing_m, double half_m)
{
	for (size_t k = 0; k < n_segs; k++) {
		double len = vec2_dist(segs[k].a, segs[k].b);
		unsigned n = (unsigned)(len / spacing_m);
		for (unsigned i = 0; i <= n; i++) {
			double t = n ? (double)i / n : 0.0;
			double x = segs[k].a.x + t * (segs[k].b.x - segs[k].a.x);
			double y = segs[k].a.y + t * (segs[k].b.y - segs[k].a.y);
			if (pmap_add(&mp.global, x + 0.01 * rng_gauss(&rng),
				     y + 0.01 * rng_gauss(&rng), 0.01) < 0)
				return;
		}
	}
	int32_t x0, y0, x1, y1;
	raster_cell_of(&mp.ras, -half_m, -half_m, &x0, &y0);
	raster_cell_of(&mp.ras, half_m, half_m, &x1, &y1);
	for (int32_t y = y0; y <= y1; y++)
		for (int32_t x = x0; x <= x1; x++)
			raster_set(&mp.ras, x, y, RASTER_FREE);
}

static int cmp_d(const void *a, const void *b)
{
	double x = *(const double *)a, y = *(const double *)b;
	return (x > y) - (x < y);
}

#define REPS 21

static void bench_size(const char *label, unsigned target, bool dense, bool icp,
		       enum mapper_motion_model motion, enum explore_strategy strat, uint32_t far_k)
{
	unsigned rooms;
	double room_m = 5.0, spacing;
	if (dense) {
		rooms = 8; /* 40 m x 40 m */
		double len = build_world(rooms, room_m);
		spacing = len / (double)target;
	} else {
		spacing = 0.08;
		rooms = 1;
		while (rooms < 40 && build_world(rooms, room_m) / spacing < (double)target)
			rooms++;
		double len = build_world(rooms, room_m);
		spacing = len / (double)target;
	}
	double half = 0.5 * rooms * room_m;
	struct mapper_params p;
	mapper_params_default(&p);
	p.icp_enable = icp;
	p.motion = motion;
	p.strategy = strat;
	p.far_k = far_k;
	if (bench_r_max_m != 8.0) {
		p.r_max_m = bench_r_max_m;
		p.noecho_free_m = bench_r_max_m;
		p.d_fuse_m = bench_r_max_m / 100.0;
		icp_params_default(&p.icp, p.r_max_m, p.sigma_m);
	}
	/* the robot in the middle of a room near the centre */
	struct pose2 start = pose_make(-half + (rooms / 2) * room_m + 2.5,
				       -half + (rooms / 2) * room_m + 2.5, 0.0);
	if (mapper_init(&mp, &p, start) != NBV_OK) {
		printf("%-6s %7u  (mapper_init failed)\n", label, target);
		return;
	}
	fill_maps(spacing, known_half_m > 0.0 && known_half_m < half ? known_half_m : half);
	unsigned n0 = mp.global.n;
	struct pose2 odom[MAPPER_SCANS];
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		odom[i] = pose_make(start.x, start.y, (double)i * GEOM_PI / 2.0);
		take_scan(&scans[i], odom[i]);
	}
	const struct scan *sp[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2], &scans[3]};
	double t[4][REPS];
	struct mapper_step_result res;
	for (int r = 0; r < REPS; r++) {
		double t0 = now_s();
		mapper_build_partial(&mp, sp, odom, &res);
		double t1 = now_s();
		mapper_localize(&mp, &res);
		double t2 = now_s();
		mapper_fuse(&mp, &res);
		double t3 = now_s();
		mapper_score(&mp, &res);
		double t4 = now_s();
		t[0][r] = t1 - t0;
		t[1][r] = t2 - t1;
		t[2][r] = t3 - t2;
		t[3][r] = t4 - t3;
	}
	double med[4], total = 0;
	for (int k = 0; k < 4; k++) {
		qsort(t[k], REPS, sizeof(double), cmp_d);
		med[k] = t[k][REPS / 2] * 1e3;
		total += med[k];
	}
	mp_far = res.n_far;
	printf("%-6s %7u %7u %6.1f %9.3f %9.3f %9.3f %9.3f %9.3f %5u %4u\n", label, target, n0,
	       2 * half, med[0], med[1], med[2], med[3], total, res.n_cands, res.n_reachable);
}

static const char *const worlds[] = {
	"sim/worlds/office.world",
	"sim/worlds/maze.world",
	"sim/worlds/cluttered_hall.world",
	"sim/worlds/open_hall.world",
	"sim/worlds/stage_cave.yaml",
	"sim/worlds/stage_autolab.yaml",
	"sim/worlds/stage_hospital_section.yaml",
	"sim/worlds/explorebench_loop.yaml",
	"sim/worlds/explorebench_corridor.yaml",
	"sim/worlds/explorebench_room_with_corner.yaml",
};

/* One mission: `nbvmap explore --world W --strategy S --motion M --n_model N --step_limit 60
 * --outputs false`, every other parameter at its default. */
static void explore_row(const char *world, enum explore_strategy strat,
			enum mapper_motion_model motion, enum explore_nmodel nm)
{
	static struct nbv_config c;
	static struct mission_summary r;
	char err[CFG_ERR_MAX];
	const char *kv[][2] = {{"world", world},
			       {"strategy", explore_strategy_name(strat)},
			       {"motion", mapper_motion_name(motion)},
			       {"n_model", explore_nmodel_name(nm)},
			       {"step_limit", "60"},
			       {"quiet", "true"},
			       {"outputs", "false"}};
	int rc = cfg_defaults(&c);
	for (size_t i = 0; rc == NBV_OK && i < sizeof kv / sizeof kv[0]; i++)
		rc = cfg_set(&c, kv[i][0], kv[i][1], "bench_mapper", CFG_FROM_FILE, 0, err,
			     sizeof err);
	if (rc != NBV_OK) {
		printf("%-30s (%s)\n", world, err);
		return;
	}
	double t0 = now_s();
	int code = mission_run_config(&c, &r);
	double wall = now_s() - t0;
	const char *base = strrchr(world, '/');
	printf("%-30s %-8s %-8s %-6s %-12s %5u %8.1f %6.3f %8.1f %8.4f %7.3f %7.3f %4u %6.2f%s\n",
	       base ? base + 1 : world, explore_strategy_name(strat), mapper_motion_name(motion),
	       explore_nmodel_name(nm), r.end, r.steps, r.true_distance_m, r.tm.coverage,
	       r.dist_to_cov_m[0], r.tm.map_err_rms_m, r.tm.completeness, r.pose_err_m,
	       r.blocked_moves, wall, code == 0 ? "" : " (error)");
}

static void explore_header(void)
{
	printf("%-30s %-8s %-8s %-6s %-12s %5s %8s %6s %8s %8s %7s %7s %4s %6s\n", "world",
	       "strategy", "motion", "N", "end", "steps", "dist_m", "cover", "d90_m", "rms_m",
	       "compl", "pose_m", "blk", "wall_s");
}

static void timing_header(void)
{
	printf("%-8s %7s %7s %6s %9s %9s %9s %9s %9s %5s %4s\n", "", "target", "points", "side_m",
	       "partial", "localize", "fuse", "score", "total", "cands", "reach");
}

int main(int argc, char **argv)
{
	rng_seed(&rng, 1);
	static const unsigned sizes[] = {1000, 4000, 16000, 64000};
	bool quick = argc > 1 && strcmp(argv[1], "--quick") == 0;
	if (argc > 1 && strcmp(argv[1], "--step") == 0) {
		/* one case for callgrind: 50 000 points on the 40 m building, planned motion, far
		 * goals on; "--step H R": free space known only within H m of the centre (the
		 * far-frontier search then has frontiers to go to), r_max R (default 8) */
		timing_header();
		known_half_m = argc > 2 ? atof(argv[2]) : 0.0;
		bench_r_max_m = argc > 3 ? atof(argv[3]) : 8.0;
		bench_size("dense", 50000, true, true, MAPPER_MOTION_PLANNED, EXPLORE_STRAT_J, 16);
		printf("planner: %u cells settled, %u exact clearance checks, %u goal cells, %u "
		       "goals, %u far\n",
		       mp.plan.expanded, mp.plan.exact_checks, mp.plan.n_goal_cells,
		       mp.plan.n_goals, mp_far);
		return 0;
	}
	printf("mapper step time by phase (median of %d, ms), 181-beam scans, ICP on (trimmed), "
	       "straight motion, strategy j\n",
	       REPS);
	timing_header();
	for (int d = 0; d < 2; d++)
		for (size_t i = 0; i < sizeof(sizes) / sizeof(sizes[0]); i++)
			bench_size(d ? "dense" : "real", sizes[i], d == 1, true,
				   MAPPER_MOTION_STRAIGHT, EXPLORE_STRAT_J, 16);
	printf("\nby strategy / motion model at 64k points (real density)\n");
	timing_header();
	for (int st = 0; st < EXPLORE_STRATEGIES; st++)
		bench_size(explore_strategy_name((enum explore_strategy)st), 64000, false, true,
			   MAPPER_MOTION_STRAIGHT, (enum explore_strategy)st, 16);
	bench_size("planned", 64000, false, true, MAPPER_MOTION_PLANNED, EXPLORE_STRAT_J, 16);
	bench_size("no-icp", 64000, false, false, MAPPER_MOTION_STRAIGHT, EXPLORE_STRAT_J, 16);
	/* the same position observed again and again: every rep finds its neighbourhood
	 * explored and runs the far-frontier search; without it, the local scoring alone */
	bench_size("no-far", 64000, false, true, MAPPER_MOTION_STRAIGHT, EXPLORE_STRAT_J, 0);
	bench_size("no-far", 64000, true, true, MAPPER_MOTION_STRAIGHT, EXPLORE_STRAT_J, 0);
	if (quick)
		return 0;

	printf("\nexploration per world and strategy (seed 1, robot 0.30 m, straight motion, "
	       "raster "
	       "N, step limit 60; cover = ground-truth coverage of the reachable free area, d90 = "
	       "distance at 90 %% coverage (-1: never), rms = map error, compl = completeness at "
	       "5 cm, pose = final position error, blk = moves stopped by an obstacle)\n");
	explore_header();
	for (size_t i = 0; i < sizeof(worlds) / sizeof(worlds[0]); i++)
		for (int st = 0; st < EXPLORE_STRATEGIES; st++)
			explore_row(worlds[i], (enum explore_strategy)st, MAPPER_MOTION_STRAIGHT,
				    EXPLORE_N_RASTER);
	printf("\nj: the paper's models (straight motion, count N) against the options\n");
	explore_header();
	for (size_t i = 0; i < sizeof(worlds) / sizeof(worlds[0]); i++) {
		explore_row(worlds[i], EXPLORE_STRAT_J, MAPPER_MOTION_STRAIGHT, EXPLORE_N_COUNT);
		explore_row(worlds[i], EXPLORE_STRAT_J, MAPPER_MOTION_PLANNED, EXPLORE_N_RASTER);
	}
	return 0;
}
