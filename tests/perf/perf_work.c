/*
 * Fixed workloads for the instruction-count guard (make perf-check, issue 18): each is a
 * small, deterministic run of what a benchmark in tests/bench measures, on committed or
 * seeded inputs, so that valgrind --tool=callgrind counts the same instructions on every
 * run of one binary. tests/perf/perf_check.sh runs each under callgrind, collecting only
 * inside the function named in its table (the setup here is not counted), and compares
 * the counts with tests/perf/perf_baseline.txt.
 *
 * Usage: perf_work NAME (run from the repository root), NAME one of:
 *   icp_scans     icp_match_scans() on the first 150 scan pairs of the Intel log
 *                 (bench_match / nbvmap match)
 *   icp_map       icp_align() of 30 synthetic scans against a point map of the reference
 *                 scan (bench_icp, the map path)
 *   mapper_step   10 mission steps of the mapper in a synthetic building of 3 x 3 rooms,
 *                 the robot teleported to each selected goal (bench_mapper)
 *   lms_parse     the LMS telegram parser on 400 B0 frames and 64 KB of random bytes
 *                 (bench_lms)
 *   candump_parse candump_parse_line() on the committed Robuter drive log (bench_can)
 *   carmen_parse  carmen_parse_line() on the first 1500 lines of the Intel log
 * Prints one line of what it did (a checksum of the results, so that the work cannot be
 * optimised away and a changed result shows). Exit 0, or 2 on a bad name or missing
 * input.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "core/icp.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/pmap.h"
#include "core/rng.h"
#include "core/scan.h"
#include "drivers/candump.h"
#include "drivers/carmen.h"
#include "drivers/lms_proto.h"
#include "firmware/match.h"
/* The workloads link only the project libraries (Makefile): take the synthetic-world
 * helper's source directly, as the benches do. */
#include "tests/support/synth.c"

#define INTEL_LOG "tests/data/carmen/intel-corrected.log.gz"
#define CAN_LOG   "tests/data/robuter_drive.log"

static struct match_run run;
static struct synth_world world;
static struct scan sref, sdat, scans[MAPPER_SCANS];
static struct pmap map;
static struct icp_workspace mws;
static struct mapper mp;
static struct lms_parser parser;
static struct carmen_record rec;
static char line[CARMEN_LINE_MAX + 2];
static uint8_t buf[1 << 19];

static int icp_scans(void)
{
	match_params_default(&run.p);
	run.p.limit = 150;
	if (match_log(&run, INTEL_LOG) != NBV_OK) {
		fprintf(stderr, "perf_work: %s\n", run.err);
		return 2;
	}
	struct match_stats st;
	match_stats(&run, &st);
	printf("icp_scans: %u pairs, %u valid, median error %.4f m\n", st.n_pairs, st.n_valid,
	       st.icp_med_m);
	return 0;
}

static int icp_map(void)
{
	struct rng r;
	rng_seed(&r, 18);
	synth_world_cave(&world);
	struct icp_params p;
	icp_params_default(&p, 8.0, 0.01);
	icp_workspace_init(&mws);
	static struct vec2 pts[SCAN_MAX_BEAMS];
	unsigned valid = 0;
	double sum = 0;
	for (int k = 0; k < 30; k++) {
		struct pose2 a = pose_make(rng_range(&r, -1.0, 1.0), rng_range(&r, -1.0, 1.0),
					   rng_range(&r, -GEOM_PI, GEOM_PI));
		struct pose2 d = pose_make(rng_range(&r, -0.2, 0.2), rng_range(&r, -0.2, 0.2),
					   rng_range(&r, -0.1, 0.1));
		struct pose2 b = pose_compose(a, d);
		scan_init_lms(&sref, 180, 0.5, 8.0);
		scan_init_lms(&sdat, 180, 0.5, 8.0);
		synth_scan(&world, a, 0.01, &r, &sref);
		synth_scan(&world, b, 0.01, &r, &sdat);
		pmap_init(&map, 0.05);
		size_t n = scan_to_points(&sref, NULL, pts, SCAN_MAX_BEAMS, NULL);
		for (size_t i = 0; i < n; i++)
			pmap_add(&map, pts[i].x, pts[i].y, 0.01);
		n = scan_to_points(&sdat, NULL, pts, SCAN_MAX_BEAMS, NULL);
		struct icp_result res;
		struct pose2 guess = pose_make(d.x + 0.03, d.y - 0.03, d.theta + 0.02);
		icp_align(&map, pts, n, guess, &p, &mws, &res);
		valid += res.valid ? 1u : 0u;
		sum += hypot(res.t.x - d.x, res.t.y - d.y);
	}
	printf("icp_map: 30 alignments, %u valid, mean error %.5f m\n", valid, sum / 30.0);
	return 0;
}

static int mapper_steps(void)
{
	struct rng r;
	rng_seed(&r, 18);
	synth_clear(&world);
	/* 3 x 3 rooms of 4 m with 1.2 m doors in every inner wall */
	for (int i = 0; i <= 3; i++) {
		double c = -6.0 + 4.0 * i;
		for (int j = 0; j < 3; j++) {
			double s0 = -6.0 + 4.0 * j, s1 = s0 + 4.0, mid = s0 + 2.0;
			if (i == 0 || i == 3) {
				synth_seg(&world, c, s0, c, s1);
				synth_seg(&world, s0, c, s1, c);
			} else {
				synth_seg(&world, c, s0, c, mid - 0.6);
				synth_seg(&world, c, mid + 0.6, c, s1);
				synth_seg(&world, s0, c, mid - 0.6, c);
				synth_seg(&world, mid + 0.6, c, s1, c);
			}
		}
	}
	struct mapper_params p;
	mapper_params_default(&p);
	struct pose2 truth = pose_make(0.3, 0.2, 0.0);
	if (mapper_init(&mp, &p, truth) != NBV_OK) {
		fprintf(stderr, "perf_work: mapper_init failed\n");
		return 2;
	}
	const struct scan *sp[MAPPER_SCANS] = {&scans[0], &scans[1], &scans[2], &scans[3]};
	struct mapper_step_result res;
	unsigned steps = 0;
	while (steps < 10) {
		struct pose2 odom[MAPPER_SCANS];
		for (unsigned i = 0; i < MAPPER_SCANS; i++) {
			odom[i] = pose_make(truth.x, truth.y, truth.theta + i * GEOM_PI / 2.0);
			scan_init_lms(&scans[i], 180, 1.0, 8.0);
			synth_scan(&world, odom[i], 0.01, &r, &scans[i]);
		}
		int rc = mapper_step(&mp, sp, odom, &res);
		steps++;
		if (rc != NBV_OK || res.selected < 0 || res.motion.n_legs == 0)
			break;
		const struct mapper_leg *l = &res.motion.legs[res.motion.n_legs - 1];
		double heading = truth.theta;
		for (unsigned i = 0; i < res.motion.n_legs; i++)
			heading += res.motion.legs[i].turn_rad;
		truth = pose_make(l->to.x, l->to.y, heading);
	}
	printf("mapper_step: %u steps, %u map points, free area %.1f m2\n", steps,
	       (unsigned)mp.global.n, res.free_area_m2);
	return 0;
}

static int lms_parse(void)
{
	uint8_t d[2 + 2 * 181 + 2];
	d[0] = 181;
	d[1] = 0x40;
	for (int i = 0; i < 181; i++) {
		uint16_t v = (uint16_t)(1000 + 13 * i);
		d[2 + 2 * i] = (uint8_t)v;
		d[3 + 2 * i] = (uint8_t)(v >> 8);
	}
	d[364] = 1;
	d[365] = 2;
	size_t n = 0;
	for (int k = 0; k < 400 && n + LMS_FRAME_MAX < sizeof(buf) - 65536; k++)
		n += (size_t)lms_build_response(buf + n, sizeof(buf) - n, 0, 0xB0, d, sizeof(d),
						0x10);
	struct rng r;
	rng_seed(&r, 18);
	size_t end = n + 65536;
	for (size_t i = n; i < end; i++)
		buf[i] = (uint8_t)rng_below(&r, 256);
	lms_parser_init(&parser, LMS_PARSE_RESPONSES, 0);
	unsigned frames = 0;
	struct lms_event ev;
	for (size_t off = 0; off < end;) {
		off += lms_parser_feed(&parser, buf + off, end - off < 4096 ? end - off : 4096, 0);
		while (lms_parser_next(&parser, &ev) != LMS_EV_NONE)
			frames += ev.kind == LMS_EV_FRAME ? 1u : 0u;
	}
	printf("lms_parse: %zu bytes, %u frames\n", end, frames);
	return 0;
}

static int candump_parse(void)
{
	FILE *fp = fopen(CAN_LOG, "r");
	if (!fp) {
		fprintf(stderr, "perf_work: cannot open %s (run from the repository root)\n",
			CAN_LOG);
		return 2;
	}
	unsigned lines = 0, ok = 0;
	struct candump_line cl;
	while (fgets(line, (int)sizeof(line), fp)) {
		lines++;
		size_t len = strcspn(line, "\r\n");
		ok += candump_parse_line(line, len, CANDUMP_STRICT, &cl) == 1 ? 1u : 0u;
	}
	fclose(fp);
	printf("candump_parse: %u lines, %u frames\n", lines, ok);
	return 0;
}

static int carmen_parse(void)
{
	gzFile gz = gzopen(INTEL_LOG, "rb");
	if (!gz) {
		fprintf(stderr, "perf_work: cannot open %s (run from the repository root)\n",
			INTEL_LOG);
		return 2;
	}
	unsigned lines = 0, lasers = 0;
	while (lines < 1500 && gzgets(gz, line, (int)sizeof(line))) {
		lines++;
		lasers += carmen_parse_line(line, strlen(line), &rec) == CARMEN_FLASER ? 1u : 0u;
	}
	gzclose(gz);
	printf("carmen_parse: %u lines, %u laser scans\n", lines, lasers);
	return 0;
}

int main(int argc, char **argv)
{
	static const struct {
		const char *name;
		int (*fn)(void);
	} work[] = {
		{"icp_scans", icp_scans},         {"icp_map", icp_map},
		{"mapper_step", mapper_steps},    {"lms_parse", lms_parse},
		{"candump_parse", candump_parse}, {"carmen_parse", carmen_parse},
	};
	for (size_t i = 0; argc == 2 && i < sizeof(work) / sizeof(work[0]); i++)
		if (strcmp(argv[1], work[i].name) == 0)
			return work[i].fn();
	fprintf(stderr, "usage: perf_work NAME, NAME one of:");
	for (size_t i = 0; i < sizeof(work) / sizeof(work[0]); i++)
		fprintf(stderr, " %s", work[i].name);
	fprintf(stderr, "\n");
	return 2;
}
