/*
 * Whole missions: the built program (NBV_BUILD/nbvmap, set by make test) on a small
 * world, checking every output file and the exit codes; and the mission in-process with
 * the simulator's fault injection for the device-failure and safety paths.
 */
#include <dirent.h>
#include <math.h>
#include <pty.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/base.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "firmware/mission.h"
#include "sim/sim.h"
#include "tests/support/json_check.h"
#include "tests/support/xml_check.h"

/* Two rooms joined by a 1.4 m door, a cupboard in the second. */
static const char world_text[] = "name tworooms\n"
				 "start 1.5 2.0 0\n"
				 "wall 0 0 10 0\nwall 10 0 10 5\nwall 10 5 0 5\nwall 0 5 0 0\n"
				 "wall 5 0 5 1.8\nwall 5 3.2 5 5\n"
				 "poly 7.5 3.5 8.5 3.5 8.5 4.2 7.5 4.2\n";

/* Mission options that keep a run small and quick on this world. */
#define SMALL_OPTS "--r_max_m 4 --strategy frontier --step_limit 12 --quiet"

static char dir[64], world[128], prog[256];
static char buf[8 << 20];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_explore_XXXXXX");
	if (!mkdtemp(dir))
		return -1;
	snprintf(world, sizeof world, "%s/tworooms.world", dir);
	FILE *fp = fopen(world, "w");
	if (!fp)
		return -1;
	fputs(world_text, fp);
	fclose(fp);
	const char *b = getenv("NBV_BUILD");
	snprintf(prog, sizeof prog, "%s/nbvmap", b && b[0] ? b : "build");
	return access(prog, X_OK) == 0 ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[160];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd) == 0 ? 0 : -1;
}

/* Run the program with args (a shell word list); stdout/stderr into dir/out.txt and
 * dir/err.txt. Returns the exit code. */
static int run(const char *args)
{
	char cmd[2048];
	snprintf(cmd, sizeof cmd, "'%s' %s >'%s/out.txt' 2>'%s/err.txt'", prog, args, dir, dir);
	int st = system(cmd);
	assert_true(WIFEXITED(st));
	return WEXITSTATUS(st);
}

static size_t slurp(const char *path)
{
	FILE *fp = fopen(path, "rb");
	if (!fp)
		fail_msg("cannot open %s", path);
	size_t n = fread(buf, 1, sizeof buf - 1, fp);
	fclose(fp);
	buf[n] = '\0';
	return n;
}

static size_t slurp_in(const char *name)
{
	char p[256];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	return slurp(p);
}

static double json_num(const char *s, size_t n, const char *key)
{
	size_t vl;
	const char *v = json_find_key(s, n, key, &vl);
	if (!v)
		fail_msg("no key %s", key);
	return strtod(v, NULL);
}

/* No temporaries (".name.tmp.XXXXXX") left behind in d. */
static void no_temporaries(const char *d)
{
	DIR *dd = opendir(d);
	assert_non_null(dd);
	struct dirent *e;
	while ((e = readdir(dd)) != NULL)
		if (strstr(e->d_name, ".tmp."))
			fail_msg("temporary left: %s", e->d_name);
	closedir(dd);
}

static void test_full_run(void **state)
{
	(void)state;
	char args[512];
	snprintf(args, sizeof args, "explore --world '%s' --out '%s/run' " SMALL_OPTS, world, dir);
	assert_int_equal(run(args), NBV_EXIT_OK);
	char out[128], p[256];
	snprintf(out, sizeof out, "%s/run", dir);
	no_temporaries(out);

	/* summary.json: valid, and the mission explored */
	snprintf(p, sizeof p, "%s/summary.json", out);
	size_t n = slurp(p);
	assert_true(json_check(buf, n));
	unsigned steps = (unsigned)json_num(buf, n, "steps");
	unsigned points = (unsigned)json_num(buf, n, "map_points");
	assert_true(steps >= 2 && steps <= 12);
	assert_true(points > 500);
	assert_int_equal((int)json_num(buf, n, "exit_code"), 0);
	size_t tl;
	const char *truth = json_find_key(buf, n, "truth", &tl);
	assert_non_null(truth);
	/* the real mapper with ICP on the simulator: nearly all of it, and accurately (seed 1
	 * gives 99.6 % and 14 mm in 12 steps; other seeds and versions 99-100 %, 6-64 mm) */
	double cov = json_num(truth, tl, "coverage");
	assert_true(cov > 0.9 && cov <= 1.0);
	double rms = json_num(truth, tl, "map_err_rms_m");
	assert_true(rms > 0.0 && rms < 0.08);
	assert_true(json_num(truth, tl, "pose_err_m") < 0.1);
	assert_true(json_num(truth, tl, "collisions") == 0);

	/* run.jsonl: every line valid JSON; start, one step record per step, end */
	snprintf(p, sizeof p, "%s/run.jsonl", out);
	n = slurp(p);
	assert_true(n > 0 && buf[n - 1] == '\n');
	unsigned lines = 0, step_lines = 0, starts = 0, ends = 0, chosen = 0;
	char *save = NULL;
	for (char *line = strtok_r(buf, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		size_t ln = strlen(line);
		if (!json_check(line, ln))
			fail_msg("run.jsonl line %u is not valid JSON", lines + 1);
		lines++;
		size_t vl;
		const char *type = json_find_key(line, ln, "type", &vl);
		assert_non_null(type);
		if (strncmp(type, "\"start\"", 7) == 0) {
			starts++;
			assert_non_null(json_find_key(line, ln, "config", &vl));
		} else if (strncmp(type, "\"end\"", 5) == 0) {
			ends++;
		} else if (strncmp(type, "\"trace\"", 7) == 0) {
			/* the report's record of the step just logged (firmware/report.h) */
			assert_int_equal((unsigned)json_num(line, ln, "step"), step_lines);
			assert_non_null(json_find_key(line, ln, "map", &vl));
		} else if (strncmp(type, "\"world\"", 7) == 0) {
			assert_non_null(json_find_key(line, ln, "walls", &vl));
		} else {
			assert_true(strncmp(type, "\"step\"", 6) == 0);
			step_lines++; /* numbered from 1, as on stderr and in map.svg */
			assert_int_equal((unsigned)json_num(line, ln, "step"), step_lines);
			assert_non_null(json_find_key(line, ln, "true_pose", &vl));
			assert_non_null(json_find_key(line, ln, "global", &vl));
			const char *cands = json_find_key(line, ln, "candidates", &vl);
			assert_non_null(cands);
			/* every candidate carries its terms (a step that ends the mission by
			 * the step limit has none) */
			if (json_num(line, ln, "n_cands") > 0) {
				assert_non_null(strstr(line, "\"EdH_nats\":"));
				assert_non_null(strstr(line, "\"sigma_unc_m\":"));
			}
			chosen += strstr(line, "\"chosen\":true") != NULL;
		}
	}
	assert_int_equal(starts, 1);
	assert_int_equal(ends, 1);
	assert_int_equal(step_lines, steps);
	assert_int_equal(chosen, steps - 1); /* the last step is the one that ends it */

	/* map.txt: header count equals the data lines, which reparse */
	snprintf(p, sizeof p, "%s/map.txt", out);
	n = slurp(p);
	unsigned header_points = 0, data = 0;
	save = NULL;
	for (char *line = strtok_r(buf, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		if (line[0] == '#') {
			sscanf(line, "# points: %u", &header_points);
			continue;
		}
		double x, y, s;
		assert_int_equal(sscanf(line, "%lf %lf %lf", &x, &y, &s), 3);
		/* inside the world, give or take the map error */
		assert_true(x > -0.5 && x < 10.5 && y > -0.5 && y < 5.5 && s > 0 && s < 0.05);
		data++;
	}
	assert_int_equal(header_points, points);
	assert_int_equal(data, points);

	/* map.svg: well formed, with the numbered positions and the walls */
	snprintf(p, sizeof p, "%s/map.svg", out);
	n = slurp(p);
	size_t elements = 0;
	assert_true(xml_check(buf, n, &elements));
	assert_non_null(strstr(buf, "id=\"walls\""));
	assert_non_null(strstr(buf, "id=\"positions\""));
	char label[32];
	snprintf(label, sizeof label, "%u</text>", steps); /* ">3<" or a revisit ", 3<" */
	assert_non_null(strstr(buf, label));

	/* the last stderr lines say how it ended, even with --quiet */
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "nbvmap explore: "));
	assert_non_null(strstr(buf, "(exit 0)"));
	assert_null(strstr(buf, "step 1/")); /* no progress lines with --quiet */
}

static void test_progress_lines(void **state)
{
	(void)state;
	char args[512];
	snprintf(args, sizeof args,
		 "explore --world '%s' --out '%s/p' --r_max_m 4 --strategy frontier "
		 "--step_limit 2 --start '7 1.5 90'",
		 world, dir);
	assert_int_equal(run(args), NBV_EXIT_OK);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "step 1/2: "));
	assert_non_null(strstr(buf, " pts, free "));
	assert_non_null(strstr(buf, "cov "));
	assert_non_null(strstr(buf, "step_limit after 2 steps"));
	/* the mission started where --start said (the first record after "start") */
	slurp_in("p/run.jsonl");
	assert_non_null(strstr(buf, "\"step\":1,"));
	assert_non_null(strstr(buf, "\"true_pose\":{\"x\":7.0000,\"y\":1.5000,"));
}

static void test_exit_codes(void **state)
{
	(void)state;
	char args[512], conf[160];
	assert_int_equal(run("explore --bogus 1"), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "option --bogus: unknown option"));
	assert_int_equal(run("explore --r_max_m"), NBV_EXIT_USAGE);
	assert_int_equal(run("explore --sigma_m -1"), NBV_EXIT_USAGE);
	/* a bad configuration file names its line */
	snprintf(conf, sizeof conf, "%s/bad.conf", dir);
	FILE *fp = fopen(conf, "w");
	assert_non_null(fp);
	fputs("[mission]\nr_max_m = 100\n", fp);
	fclose(fp);
	snprintf(args, sizeof args, "explore --config '%s'", conf);
	assert_int_equal(run(args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	char want[256];
	snprintf(want, sizeof want, "%s:2: r_max_m = 100 out of range [0.5, 81.83] m", conf);
	assert_non_null(strstr(buf, want));
	/* an unknown world is a configuration error */
	snprintf(args, sizeof args, "explore --world no_such_world --out '%s/x'", dir);
	assert_int_equal(run(args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "no world named 'no_such_world'"));
	/* a start pose inside a wall (x = 5 is the partition) is a configuration error */
	snprintf(args, sizeof args, "explore --world '%s' --start '5 1 0' --out '%s/x'", world,
		 dir);
	assert_int_equal(run(args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "is the start pose inside a wall?"));
	/* an 8000 x 8000 map world (400 m a side at 5 cm) does not fit the map raster: a
	 * clear world error, not a failing mapper step */
	char pgm[200], yaml[200];
	snprintf(pgm, sizeof pgm, "%s/huge.pgm", dir);
	snprintf(yaml, sizeof yaml, "%s/huge.yaml", dir);
	fp = fopen(pgm, "wb");
	assert_non_null(fp);
	fprintf(fp, "P5\n8000 8000\n255\n");
	static uint8_t row[8000];
	for (unsigned j = 0; j < 8000; j++) {
		memset(row, j == 0 || j == 7999 ? 0 : 254, sizeof row);
		row[0] = row[7999] = 0;
		fwrite(row, 1, sizeof row, fp);
	}
	fclose(fp);
	fp = fopen(yaml, "w");
	assert_non_null(fp);
	fputs("image: huge.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
	      "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
	      fp);
	fclose(fp);
	snprintf(args, sizeof args, "explore --world '%s' --out '%s/huge'", yaml, dir);
	assert_int_equal(run(args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "is 400.0 x 400.0 m: larger than the map raster"));
	remove(pgm);
	remove(yaml);
	/* real devices that cannot be opened are a device failure */
	snprintf(args, sizeof args, "explore --lms /dev/null --can vcan9 --out '%s/x'", dir);
	assert_int_equal(run(args), NBV_EXIT_DEVICE);
	/* help, print-config, version, the dispatcher */
	assert_int_equal(run("explore --help"), NBV_EXIT_OK);
	slurp_in("out.txt");
	assert_non_null(strstr(buf, "--r_max_m N"));
	assert_non_null(strstr(buf, "exit codes:"));
	assert_int_equal(run("explore --print-config --r_max_m 6.5 --strategy gb"), NBV_EXIT_OK);
	size_t n = slurp_in("out.txt");
	static struct nbv_config c;
	char err[CFG_ERR_MAX];
	assert_int_equal(cfg_defaults(&c), NBV_OK);
	assert_int_equal(cfg_parse_buffer(&c, "printed", buf, n, err, sizeof err), NBV_OK);
	assert_true(c.r_max_m == 6.5 && c.strategy == 1);
	assert_int_equal(run("--version"), NBV_EXIT_OK);
	assert_int_equal(run(""), NBV_EXIT_USAGE);
	assert_int_equal(run("frobnicate"), NBV_EXIT_USAGE);
	assert_int_equal(run("help"), NBV_EXIT_OK);
	assert_int_equal(run("help explore"), NBV_EXIT_OK);
	/* an output directory that cannot be created */
	snprintf(args, sizeof args, "explore --world '%s' --out /proc/nbv_no/x " SMALL_OPTS, world);
	assert_int_equal(run(args), NBV_EXIT_ERROR);
}

/*
 * The real drivers behind the seam: an LMS on a pty that never answers and a base on a
 * CAN transport. The devices open (the LMS driver talks only at bring-up), then the
 * mission fails at the scanner's bring-up with the driver's reason, and says so.
 */
static void test_real_devices(void **state)
{
	(void)state;
	int master, slave;
	char pty[128], args[1024], empty[160];
	assert_int_equal(openpty(&master, &slave, pty, NULL, NULL), 0);
	snprintf(args, sizeof args, "explore --lms %s --can bogus:x --out '%s/real'", pty, dir);
	assert_int_equal(run(args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "can = bogus:x: unknown CAN transport 'bogus'"));
	snprintf(empty, sizeof empty, "%s/empty.log", dir);
	FILE *fp = fopen(empty, "w");
	assert_non_null(fp);
	fclose(fp);
	snprintf(args, sizeof args, "explore --lms %s --can candump:%s --out '%s/real'", pty, empty,
		 dir);
	assert_int_equal(run(args), NBV_EXIT_DEVICE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "robot: LMS on "));
	assert_non_null(strstr(buf, "starting the scanner: timed out: lms: no answer"));
	size_t n = slurp_in("real/summary.json");
	assert_true(json_check(buf, n));
	assert_int_equal((int)json_num(buf, n, "exit_code"), NBV_EXIT_DEVICE);
	close(slave);
	close(master);
}

/* In-process: a mission on the simulator with the configuration of SMALL_OPTS. */
static struct nbv_config cfg;
static struct nbv_devices dev;
static struct mission_summary sum;

static void open_small(const char *out_name)
{
	char out[128];
	snprintf(out, sizeof out, "%s/%s", dir, out_name);
	const char *argv[] = {"explore", "--world",    world,      "--out",
			      out,       "--r_max_m",  "4",        "--icp",
			      "false",   "--strategy", "frontier", "--step_limit",
			      "12",      "--quiet",    NULL};
	struct cfg_cli cli;
	char err[CFG_ERR_MAX];
	assert_int_equal(cfg_parse_args(&cfg, &cli, 14, (char **)(uintptr_t)argv, err, sizeof err),
			 NBV_OK);
	assert_int_equal(dev_open(&cfg, &dev, err, sizeof err), NBV_OK);
}

static void check_stopped(void)
{
	struct base_status st;
	assert_int_equal(base_status(&dev.base, &st), NBV_OK);
	assert_true(st.quick_stopped);
	assert_true(sim_base_model(dev.sim)->v_mps == 0.0);
}

static void test_scanner_failure(void **state)
{
	(void)state;
	open_small("scanfail");
	sim_fail_scanner(dev.sim, 1000, NBV_EIO);
	assert_int_equal(mission_run(&cfg, &dev, &sum), NBV_EXIT_DEVICE);
	assert_string_equal(sum.end, "device_failure");
	assert_non_null(strstr(sum.message, "reading a scan: I/O error"));
	check_stopped();
	dev_close(&dev);
	size_t n = slurp_in("scanfail/summary.json");
	assert_true(json_check(buf, n));
	assert_int_equal((int)json_num(buf, n, "exit_code"), NBV_EXIT_DEVICE);
	n = slurp_in("scanfail/run.jsonl");
	assert_non_null(strstr(buf, "\"type\":\"start\""));
	assert_non_null(strstr(buf, "\"type\":\"end\""));
}

static void test_odometry_failure(void **state)
{
	(void)state;
	open_small("odomfail");
	sim_fail_odom(dev.sim, 1000, NBV_ETIMEDOUT);
	assert_int_equal(mission_run(&cfg, &dev, &sum), NBV_EXIT_DEVICE);
	assert_string_equal(sum.end, "device_failure");
	check_stopped();
	dev_close(&dev);
}

/*
 * blocked = continue (the default): a move that times out is quick-stopped, reported in
 * run.jsonl, the base re-enabled and the mission goes on from where the robot stands;
 * MISSION_BLOCKED_RUN_MAX such moves in a row end it as a safety stop (exit 4).
 */
static void test_move_timeout_continues(void **state)
{
	(void)state;
	open_small("blocked");
	cfg.v_max_mps = 0.05;
	cfg.move_timeout_s = 10.0;
	assert_int_equal(cfg.blocked, NBV_BLOCKED_CONTINUE);
	assert_int_equal(mission_run(&cfg, &dev, &sum), NBV_EXIT_SAFETY);
	assert_string_equal(sum.end, "safety_stop");
	assert_non_null(strstr(sum.message, "blocked too often"));
	assert_int_equal(sum.blocked_moves, MISSION_BLOCKED_RUN_MAX);
	assert_int_equal(sum.steps, MISSION_BLOCKED_RUN_MAX + 1u);
	check_stopped();
	dev_close(&dev);
	size_t n = slurp_in("blocked/summary.json");
	assert_true(json_check(buf, n));
	assert_int_equal((int)json_num(buf, n, "blocked_moves"), (int)MISSION_BLOCKED_RUN_MAX);
	n = slurp_in("blocked/run.jsonl");
	/* every blocked move is in the log with what the mission did about it (the start
	 * record's config has "blocked":"continue" too: count the moves' only) */
	size_t k = 0;
	const char *mark = "\"why\":\"timeout\",\"blocked\":\"continue\"";
	for (const char *q = buf; (q = strstr(q, mark)) != NULL; q++)
		k++;
	assert_int_equal(k, MISSION_BLOCKED_RUN_MAX);
	assert_non_null(strstr(buf, "\"why\":\"timeout\",\"blocked\":\"abort\""));
}

static void test_move_timeout_is_safety(void **state)
{
	(void)state;
	open_small("timeout");
	/* turning in place works, but a 2 m move at 5 cm/s cannot finish in 10 s */
	cfg.v_max_mps = 0.05;
	cfg.move_timeout_s = 10.0;
	cfg.blocked = NBV_BLOCKED_ABORT;
	assert_int_equal(mission_run(&cfg, &dev, &sum), NBV_EXIT_SAFETY);
	assert_string_equal(sum.end, "safety_stop");
	assert_int_equal(sum.steps, 1);
	check_stopped();
	dev_close(&dev);
	/* the map of the first position was still written, whole */
	size_t n = slurp_in("timeout/map.txt");
	assert_non_null(strstr(buf, "# points: "));
	assert_true(n > 1000);
	n = slurp_in("timeout/map.svg");
	assert_true(xml_check(buf, n, NULL));
	char d[128];
	snprintf(d, sizeof d, "%s/timeout", dir);
	no_temporaries(d);
}

static void test_interrupted(void **state)
{
	(void)state;
	open_small("intr");
	*mission_stop_flag() = 1;
	int code = mission_run(&cfg, &dev, &sum);
	*mission_stop_flag() = 0;
	assert_int_equal(code, NBV_EXIT_STOPPED);
	assert_string_equal(sum.end, "interrupted");
	dev_close(&dev);
	size_t n = slurp_in("intr/summary.json");
	assert_true(json_check(buf, n));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_full_run),
		cmocka_unit_test(test_progress_lines),
		cmocka_unit_test(test_exit_codes),
		cmocka_unit_test(test_real_devices),
		cmocka_unit_test(test_scanner_failure),
		cmocka_unit_test(test_odometry_failure),
		cmocka_unit_test(test_move_timeout_is_safety),
		cmocka_unit_test(test_move_timeout_continues),
		cmocka_unit_test(test_interrupted),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
