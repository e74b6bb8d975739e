/*
 * ROS bags: the writer (firmware/bag_write.h, the message builders of
 * firmware/bag_rec.h) against the real rosbag and genpy (tests/ros/check_bag.py, skipped
 * with the reason when python3-rosbag is not installed), and the reader
 * (drivers/rosbag.h) on the same bags: round trip, a message larger than a chunk, a
 * crashed (unindexed) recording before and after `rosbag reindex`, truncation.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/explore.h"
#include "core/nbv_err.h"
#include "drivers/rosbag.h"
#include "firmware/bag_rec.h"
#include "firmware/bag_write.h"
#include "tests/support/cmdrun.h"

static char dir[64];
static const char *python;
static struct bagw W;
static struct rosbag_reader R;
static struct gridmap G;
static uint8_t buf[4u << 20];

static int setup(void **state)
{
	(void)state;
	python = cmdrun_python();
	return cmdrun_tmpdir(dir, sizeof dir, "bag");
}

static int teardown(void **state)
{
	(void)state;
	return cmdrun_rmdir(dir);
}

#define run cmdrun

#define SKIP_NO_ROSBAG()                                                                           \
	do {                                                                                       \
		if (!cmdrun_have_rosbag())                                                         \
			skip();                                                                    \
	} while (0)

static void scan_of(struct scan *s, unsigned k)
{
	memset(s, 0, sizeof *s);
	s->n_beams = 181;
	s->start_rad = -GEOM_PI / 2.0;
	s->step_rad = GEOM_PI / 180.0;
	s->r_max_m = 8.0;
	s->t_s = 10.0 + k;
	for (unsigned i = 0; i < s->n_beams; i++) {
		s->range_m[i] = 0.5 + 0.01 * i + 0.001 * k;
		s->status[i] = SCAN_BEAM_OK;
	}
	s->status[1] = SCAN_BEAM_NO_ECHO;
	s->status[2] = SCAN_BEAM_DAZZLE;
	s->status[3] = SCAN_BEAM_ERROR;
	s->status[4] = SCAN_BEAM_OUT_OF_RANGE; /* keeps its range */
	s->range_m[5] = 9.0;                   /* beyond the device range: +inf */
}

static struct pose2 odom_of(unsigned k)
{
	return pose_make(0.25 * k, -0.1 * k, 0.3 * k - 1.0);
}

static void jnum(FILE *f, double v)
{
	if (isnan(v))
		fputs("null", f);
	else if (isinf(v))
		fputs("1e308", f);
	else
		fprintf(f, "%.17g", v);
}

/* A bag of nscans scan/odom/tf triples, a map of w x h cells, candidates and a path;
 * the expected values into expect (NULL: none); closed when close_it. */
static void write_bag(const char *path, const char *expect, unsigned nscans, uint32_t w, uint32_t h,
		      bool close_it)
{
	assert_int_equal(bagw_open(&W, path), NBV_OK);
	int c[BAGREC_N_TOPICS];
	static const enum rosmsg_type types[BAGREC_N_TOPICS] = {
		ROSMSG_LASERSCAN,     ROSMSG_ODOMETRY,    ROSMSG_TFMESSAGE,
		ROSMSG_OCCUPANCYGRID, ROSMSG_MARKERARRAY, ROSMSG_PATH};
	for (int t = 0; t < BAGREC_N_TOPICS; t++)
		assert_int_equal(c[t] = bagw_connection(&W, bagrec_topic_names[t], types[t]), t);
	FILE *f = expect ? fopen(expect, "w") : NULL;
	if (f)
		fputs("{\"scans\": [", f);
	static struct scan s;
	for (unsigned k = 0; k < nscans; k++) {
		scan_of(&s, k);
		struct rostime st = rostime_of(1.7e9 + s.t_s + 0.123456789);
		struct rosser r = {buf, sizeof buf, 0, false};
		bagrec_put_scan(&r, k, st, &s, 8.183);
		assert_false(r.full);
		assert_int_equal(bagw_write(&W, c[BAGREC_SCAN], st, buf, r.len), NBV_OK);
		r = (struct rosser){buf, sizeof buf, 0, false};
		bagrec_put_odom(&r, k, st, odom_of(k));
		assert_int_equal(bagw_write(&W, c[BAGREC_ODOM], st, buf, r.len), NBV_OK);
		r = (struct rosser){buf, sizeof buf, 0, false};
		bagrec_put_tf(&r, st, pose_make(1.0, 2.0, 0.1 * k), odom_of(k));
		assert_int_equal(bagw_write(&W, c[BAGREC_TF], st, buf, r.len), NBV_OK);
		if (k % 8 == 7)
			assert_int_equal(bagw_flush(&W), NBV_OK);
		if (!f)
			continue;
		fprintf(f, "%s{\"seq\": %u, \"sec\": %u, \"nsec\": %u, ", k ? ", " : "", k, st.sec,
			st.nsec);
		fprintf(f,
			"\"angle_min\": %.17g, \"angle_max\": %.17g, \"angle_increment\": %.17g, ",
			s.start_rad, s.start_rad + 180 * s.step_rad, s.step_rad);
		fprintf(f, "\"range_min\": %.17g, \"range_max\": 8.183, \"ranges\": [",
			BAGREC_RANGE_MIN_M);
		for (unsigned i = 0; i < s.n_beams; i++) {
			double v =
				s.status[i] == SCAN_BEAM_OK || s.status[i] == SCAN_BEAM_OUT_OF_RANGE
					? (s.range_m[i] > 8.183 ? INFINITY : s.range_m[i])
				: s.status[i] == SCAN_BEAM_NO_ECHO ? INFINITY
								   : NAN;
			fputs(i ? ", " : "", f);
			jnum(f, v);
		}
		fputs("]}", f);
	}
	if (f) {
		fputs("], \"odoms\": [", f);
		for (unsigned k = 0; k < nscans; k++)
			fprintf(f, "%s{\"x\": %.17g, \"y\": %.17g, \"theta\": %.17g}",
				k ? ", " : "", odom_of(k).x, odom_of(k).y, odom_of(k).theta);
		fputs("], \"tfs\": [", f);
		for (unsigned k = 0; k < nscans; k++)
			fprintf(f, "%s{\"map_odom\": [1.0, 2.0, %.17g]}", k ? ", " : "", 0.1 * k);
		fputs("], ", f);
	}
	/* a map (larger than a chunk when w * h > BAGW_CHUNK_BYTES) */
	G.w = w;
	G.h = h;
	G.res_m = 0.05;
	G.ox_m = -3.25;
	G.oy_m = 1.5;
	for (size_t i = 0; i < (size_t)w * h; i++)
		G.cell[i] = (int8_t)(i % 7 == 0 ? 100 : i % 3 == 0 ? -1 : 0);
	struct rostime st = rostime_of(1.7e9 + 100.0);
	struct rosser r = {buf, sizeof buf, 0, false};
	bagrec_put_map(&r, 0, st, &G);
	assert_false(r.full);
	assert_int_equal(bagw_write(&W, c[BAGREC_MAP], st, buf, r.len), NBV_OK);
	struct explore_cand cand[3];
	memset(cand, 0, sizeof cand);
	for (int i = 0; i < 3; i++) {
		cand[i].q = (struct vec2){1.0 + i, -2.0 * i};
		cand[i].reachable = i != 2;
		cand[i].j = 10.0 * i - 3.25;
	}
	r = (struct rosser){buf, sizeof buf, 0, false};
	bagrec_put_cands(&r, st, cand, 3, 1);
	assert_int_equal(bagw_write(&W, c[BAGREC_CANDS], st, buf, r.len), NBV_OK);
	struct mapper_motion mo;
	memset(&mo, 0, sizeof mo);
	mo.n_legs = 2;
	mo.legs[0].to = (struct vec2){2.0, 0.5};
	mo.legs[1].to = (struct vec2){3.0, -1.5};
	r = (struct rosser){buf, sizeof buf, 0, false};
	bagrec_put_path(&r, 0, st, pose_make(0.5, 0.25, 0.0), &mo);
	assert_int_equal(bagw_write(&W, c[BAGREC_PATH], st, buf, r.len), NBV_OK);
	if (f) {
		fprintf(f,
			"\"maps\": [{\"w\": %u, \"h\": %u, \"res\": 0.05, \"ox\": -3.25, \"oy\": "
			"1.5, "
			"\"data\": [",
			w, h);
		for (size_t i = 0; i < (size_t)w * h; i++)
			fprintf(f, "%s%d", i ? "," : "", G.cell[i]);
		fputs("]}], \"cands\": [{\"q\": [[1, 0], [2, -2], [3, -4]], \"j\": [-3.25, 6.75, "
		      "16.75], \"selected\": 1}], \"paths\": [[[0.5, 0.25], [2, 0.5], [3, "
		      "-1.5]]]}\n",
		      f);
		fclose(f);
	}
	if (close_it) {
		assert_int_equal(bagw_close(&W), NBV_OK);
	} else {
		assert_int_equal(bagw_flush(&W), NBV_OK);
		close(W.fd); /* a crash: no index, header index_pos still 0 */
		W.fd = -1;
	}
}

/* Read path with drivers/rosbag.h; counts of /scan messages, all, and the rc. */
static int read_bag(const char *path, unsigned *scans, unsigned *all)
{
	int rc = rosbag_open(&R, path, NULL, 0);
	*scans = *all = 0;
	if (rc != NBV_OK)
		return rc;
	struct rosbag_msg m;
	while ((rc = rosbag_next(&R, &m)) == 1) {
		(*all)++;
		if (strcmp(m.conn->topic, "/scan") != 0)
			continue;
		static struct rosbag_scan s;
		static struct scan want;
		assert_int_equal(rosbag_decode_scan(m.data, m.len, &s), NBV_OK);
		scan_of(&want, *scans);
		assert_int_equal(s.n, 181);
		assert_true(fabs(s.range_m[0] - want.range_m[0]) < 1e-9); /* decimal back */
		assert_true(isinf(s.range_m[1]) && isnan(s.range_m[2]) && isnan(s.range_m[3]));
		assert_true(fabs(s.range_m[4] - want.range_m[4]) < 1e-9);
		assert_true(isinf(s.range_m[5]));
		assert_true(fabs(s.angle_inc_rad - want.step_rad) < 1e-7);
		(*scans)++;
	}
	rosbag_close(&R);
	if (rc < 0)
		fprintf(stderr, "%s: %s\n", path, R.err);
	return rc;
}

static void test_write_check(void **state)
{
	(void)state;
	char bag[128], expect[128];
	snprintf(bag, sizeof bag, "%s/w.bag", dir);
	snprintf(expect, sizeof expect, "%s/w.json", dir);
	write_bag(bag, expect, 20, 1100, 900, true); /* the map (990 kB) is a chunk of its own */
	unsigned scans, all;
	assert_int_equal(read_bag(bag, &scans, &all), 0);
	assert_int_equal(scans, 20);
	assert_int_equal(all, 63);
	SKIP_NO_ROSBAG();
	assert_int_equal(
		run("%s tests/ros/check_bag.py %s --expect %s --defs drivers/rosmsg_defs.c", python,
		    bag, expect),
		0);
	/* rosbag info (the CLI's code, as python -m would run it) */
	assert_int_equal(run("%s -c 'import sys, rosbag.rosbag_main as m; sys.argv = [\"rosbag\", "
			     "\"info\", \"%s\"]; m.rosbagmain()' >%s/info.txt 2>&1",
			     python, bag, dir),
			 0);
	assert_int_equal(run("grep -q 'messages: *63' %s/info.txt", dir), 0);
}

static void test_crash_reindex(void **state)
{
	(void)state;
	char bag[128];
	snprintf(bag, sizeof bag, "%s/crash.bag", dir);
	write_bag(bag, NULL, 20, 40, 30, false);
	unsigned scans, all;
	assert_int_equal(rosbag_open(&R, bag, NULL, 0), NBV_EPARSE);
	assert_non_null(strstr(R.err, "unindexed bag"));
	assert_non_null(strstr(R.err, "rosbag reindex"));
	SKIP_NO_ROSBAG();
	/* what `rosbag reindex` does, through the library */
	assert_int_equal(run("%s -c 'import rosbag; b = rosbag.Bag(\"%s\", \"a\", "
			     "allow_unindexed=True); [0 for _ in b.reindex()]; b.close()' 2>&1",
			     python, bag),
			 0);
	assert_int_equal(read_bag(bag, &scans, &all), 0);
	assert_int_equal(scans, 20);
	assert_int_equal(all, 63);
	assert_int_equal(run("%s tests/ros/check_bag.py %s", python, bag), 0);
}

/* A mission that ends before its first step: connections, no chunk. */
static void test_empty(void **state)
{
	(void)state;
	char bag[128];
	snprintf(bag, sizeof bag, "%s/empty.bag", dir);
	assert_int_equal(bagw_open(&W, bag), NBV_OK);
	assert_int_equal(bagw_connection(&W, "/scan", ROSMSG_LASERSCAN), 0);
	assert_int_equal(bagw_flush(&W), NBV_OK);
	assert_int_equal(bagw_close(&W), NBV_OK);
	unsigned scans, all;
	assert_int_equal(read_bag(bag, &scans, &all), 0);
	assert_int_equal(all, 0);
	SKIP_NO_ROSBAG();
	assert_int_equal(run("%s tests/ros/check_bag.py %s", python, bag), 0);
}

static void test_truncated(void **state)
{
	(void)state;
	char bag[128], cut[128];
	snprintf(bag, sizeof bag, "%s/t.bag", dir);
	snprintf(cut, sizeof cut, "%s/cut.bag", dir);
	write_bag(bag, NULL, 20, 40, 30, true);
	struct stat st;
	assert_int_equal(stat(bag, &st), 0);
	/* cut inside the index section and inside the chunks */
	const off_t at[] = {st.st_size - 10, st.st_size / 2, 4200, 30};
	for (size_t i = 0; i < sizeof at / sizeof at[0]; i++) {
		assert_int_equal(run("head -c %lld %s > %s", (long long)at[i], bag, cut), 0);
		unsigned scans, all;
		int rc = read_bag(cut, &scans, &all);
		assert_int_equal(rc, NBV_EPARSE);
		assert_true(strstr(R.err, "truncated") || strstr(R.err, "outside the file") ||
			    strstr(R.err, "header record"));
	}
	/* a memory image with a flipped byte in a chunk: an error or a message, no crash */
	FILE *f = fopen(bag, "rb");
	assert_non_null(f);
	size_t n = fread(buf, 1, sizeof buf, f);
	fclose(f);
	for (size_t k = 4117; k < n; k += 97) {
		buf[k] ^= 0x5a;
		if (rosbag_open(&R, NULL, buf, n) == NBV_OK) {
			struct rosbag_msg m;
			for (unsigned g = 0; g < 1000 && rosbag_next(&R, &m) == 1; g++)
				;
			rosbag_close(&R);
		}
		buf[k] ^= 0x5a;
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_write_check),
		cmocka_unit_test(test_crash_reindex),
		cmocka_unit_test(test_truncated),
		cmocka_unit_test(test_empty),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
