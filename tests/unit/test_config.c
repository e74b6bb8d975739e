/* Configuration: table, file parser, flags, validation, print-config round trip. */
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

#include "core/explore.h"
#include "core/icp.h"
#include "core/mapper.h"
#include "core/nbv_err.h"
#include "firmware/config.h"

static struct nbv_config cfg, cfg2;
static char err[CFG_ERR_MAX];

static int parse_text(const char *text)
{
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	err[0] = '\0';
	return cfg_parse_buffer(&cfg, "robot.conf", text, strlen(text), err, sizeof err);
}

static void test_defaults_valid(void **state)
{
	(void)state;
	assert_true(cfg_table_len <= CFG_MAX_KEYS);
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	assert_int_equal(cfg_validate(&cfg, err, sizeof err), NBV_OK);
	assert_string_equal(cfg.world, "office");
	assert_string_equal(cfg.out, "out");
	assert_true(cfg.r_max_m == 8.0);
	assert_true(cfg.sigma_m == 0.01);
	assert_int_equal(cfg.k_circle, 16);
	assert_int_equal(cfg.k_rim, 32);
	assert_int_equal(cfg.strategy, EXPLORE_STRAT_J);
	assert_int_equal(cfg.generator, EXPLORE_GEN_CIRCLE);
	assert_true(cfg.map_length_p_m == 100.0);
	assert_true(cfg.k_theta_radpm == 0.02 && cfg.k_xy_mpm == 0.02);
	assert_true(cfg.gb_lambda_perm == 0.2);
	assert_true(fabs(cfg_d_fuse_m(&cfg) - 0.08) < 1e-12);
	/* every row: unique name, default inside its range, a help text */
	for (size_t i = 0; i < cfg_table_len; i++) {
		const struct cfg_entry *e = &cfg_table[i];
		assert_ptr_equal(cfg_find(e->name), e);
		assert_true(strlen(e->help) > 5);
		assert_true(e->type != CFG_ENUM || e->choices);
		for (size_t j = i + 1; j < cfg_table_len; j++)
			assert_string_not_equal(e->name, cfg_table[j].name);
	}
}

/* The table's defaults are the mapper's, and enum names are the core's. */
static void test_matches_core(void **state)
{
	(void)state;
	struct mapper_params a, b;
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	assert_int_equal(cfg_mapper_params(&cfg, &a, err, sizeof err), NBV_OK);
	mapper_params_default(&b);
	assert_true(a.r_max_m == b.r_max_m && a.sigma_m == b.sigma_m);
	assert_true(a.sigma_min_m == b.sigma_min_m && fabs(a.d_fuse_m - b.d_fuse_m) < 1e-15);
	assert_true(a.pmap_cell_m == b.pmap_cell_m && a.raster_cell_m == b.raster_cell_m);
	assert_true(a.noecho_free_m == b.noecho_free_m && a.icp_enable == b.icp_enable);
	assert_true(a.strategy == b.strategy && a.generator == b.generator);
	assert_true(a.k_circle == b.k_circle && a.k_rim == b.k_rim && a.p_m == b.p_m);
	assert_true(a.k_theta_radpm == b.k_theta_radpm && a.k_xy_mpm == b.k_xy_mpm);
	assert_true(a.v0_theta_rad == b.v0_theta_rad && a.v0_xy_m == b.v0_xy_m);
	assert_true(a.lambda_perm == b.lambda_perm && a.gain_min_nats == b.gain_min_nats);
	assert_true(a.gb_area_min_m2 == b.gb_area_min_m2 && a.view_rays == b.view_rays);
	assert_true(a.n_model == b.n_model && a.chain_gap_m == b.chain_gap_m);
	assert_true(a.robot_radius_m == b.robot_radius_m && a.margin_m == b.margin_m);
	assert_true(a.free_halfwidth_m == b.free_halfwidth_m && a.motion == b.motion);
	assert_true(a.plan_cell_m == b.plan_cell_m && a.step_limit == b.step_limit);
	assert_true(a.seed == b.seed && a.fuse_passes == b.fuse_passes);
	/* ICP: the configuration's defaults are icp_params_default's, field for field */
	assert_int_equal(a.icp.metric, b.icp.metric);
	assert_true(a.icp.d_max_m == b.icp.d_max_m && a.icp.d_min_m == b.icp.d_min_m);
	assert_true(a.icp.shrink_k == b.icp.shrink_k && a.icp.max_iter == b.icp.max_iter);
	assert_true(a.icp.eps_xy_m == b.icp.eps_xy_m && a.icp.eps_theta_rad == b.icp.eps_theta_rad);
	assert_true(a.icp.min_pairs == b.icp.min_pairs && a.icp.sigma_m == b.icp.sigma_m);
	assert_true(a.icp.max_corr_xy_m == b.icp.max_corr_xy_m);
	assert_true(a.icp.max_corr_theta_rad == b.icp.max_corr_theta_rad);
	assert_true(a.icp.degen_min == b.icp.degen_min);
	assert_true(a.icp.normal_radius_m == b.icp.normal_radius_m && a.icp.jump_m == b.icp.jump_m);
	/* each enum choice is the core's name for that value */
	const struct cfg_entry *e = cfg_find("strategy");
	for (int i = 0; i < EXPLORE_STRATEGIES; i++)
		assert_string_equal(e->choices[i], explore_strategy_name((enum explore_strategy)i));
	assert_null(e->choices[EXPLORE_STRATEGIES]);
	e = cfg_find("generator");
	for (int i = 0; i < 2; i++)
		assert_string_equal(e->choices[i],
				    explore_generator_name((enum explore_generator)i));
	e = cfg_find("n_model");
	for (int i = 0; i < 2; i++)
		assert_string_equal(e->choices[i], explore_nmodel_name((enum explore_nmodel)i));
	e = cfg_find("motion");
	for (int i = 0; i < 2; i++)
		assert_string_equal(e->choices[i], mapper_motion_name((enum mapper_motion_model)i));
	/* derived values follow r_max_m */
	assert_int_equal(parse_text("r_max_m = 4\n"), NBV_OK);
	assert_int_equal(cfg_mapper_params(&cfg, &a, err, sizeof err), NBV_OK);
	assert_true(fabs(a.d_fuse_m - 0.04) < 1e-15 && a.noecho_free_m == 4.0);
	assert_true(fabs(a.icp.d_max_m - 0.4) < 1e-15 && fabs(a.icp.max_corr_xy_m - 1.0) < 1e-15);
	assert_int_equal(parse_text("[icp]\nicp_d_max_m = 0.3\nicp_metric = point_to_point\n"),
			 NBV_OK);
	assert_int_equal(cfg_mapper_params(&cfg, &a, err, sizeof err), NBV_OK);
	assert_true(a.icp.d_max_m == 0.3 && a.icp.metric == ICP_POINT_TO_POINT);
}

static void test_file_ok(void **state)
{
	(void)state;
	const char *text = "# robot\n"
			   "r_max_m = 6.5\n"
			   "\n"
			   "[motion]\r\n"
			   "v_max_mps = 0.3  # slow\n"
			   "  omega_max_radps=0.7\n"
			   "[mission]\n"
			   "strategy = gb ; comment\n"
			   "world = my world.world\n"
			   "quiet = yes\n"
			   "seed = 18446744073709551615\n"
			   "start = 1.5 -2 90\n"
			   "step_limit = 7"; /* no final newline */
	assert_int_equal(parse_text(text), NBV_OK);
	assert_true(cfg.r_max_m == 6.5);
	assert_true(cfg.v_max_mps == 0.3);
	assert_true(cfg.omega_max_radps == 0.7);
	assert_int_equal(cfg.strategy, EXPLORE_STRAT_GB);
	assert_string_equal(cfg.world, "my world.world");
	assert_true(cfg.quiet);
	assert_true(cfg.seed == UINT64_MAX);
	assert_int_equal(cfg.step_limit, 7);
	double x, y, h;
	assert_true(cfg_start_pose(&cfg, &x, &y, &h));
	assert_true(x == 1.5 && y == -2.0 && fabs(h - M_PI / 2) < 1e-12);
	assert_int_equal(cfg_validate(&cfg, err, sizeof err), NBV_OK);
}

/* Every rejection path with its exact text (config.h's worked examples). */
static void test_file_errors(void **state)
{
	(void)state;
	static const struct {
		const char *text;
		int rc;
		const char *msg;
	} cases[] = {
		{"r_max_m = 8.0\n[motion]\nr_maxx = 8\n", NBV_ENOENT,
		 "robot.conf:3: unknown key 'r_maxx'"},
		{"\n\n\nr_max_m = 8m\n", NBV_EPARSE, "robot.conf:4: bad number '8m' for r_max_m"},
		{"r_max_m = 100\n", NBV_EINVAL,
		 "robot.conf:1: r_max_m = 100 out of range [0.5, 81.83] m"},
		{"r_max_m =\n", NBV_EPARSE, "robot.conf:1: missing value for r_max_m"},
		{"r_max_m =   # nothing\n", NBV_EPARSE, "robot.conf:1: missing value for r_max_m"},
		{"r_max_m = nan\n", NBV_EPARSE, "robot.conf:1: bad number 'nan' for r_max_m"},
		{"r_max_m = inf\n", NBV_EPARSE, "robot.conf:1: bad number 'inf' for r_max_m"},
		{"r_max_m = 0x10\n", NBV_EPARSE, "robot.conf:1: bad number '0x10' for r_max_m"},
		{"r_max_m = 1e999\n", NBV_EPARSE, "robot.conf:1: bad number '1e999' for r_max_m"},
		{"r_max_m = 0.2\n", NBV_EINVAL,
		 "robot.conf:1: r_max_m = 0.2 out of range [0.5, 81.83] m"},
		{"step_limit = 2.5\n", NBV_EPARSE,
		 "robot.conf:1: bad number '2.5' for step_limit (an integer)"},
		{"step_limit = 0\n", NBV_EINVAL,
		 "robot.conf:1: step_limit = 0 out of range [1, 100000]"},
		{"step_limit = 99999999999999999999\n", NBV_EPARSE,
		 "robot.conf:1: bad number '99999999999999999999' for step_limit (an integer)"},
		{"seed = -1\n", NBV_EPARSE, "robot.conf:1: bad number '-1' for seed (0 to 2^64-1)"},
		{"strategy = best\n", NBV_EPARSE,
		 "robot.conf:1: bad value 'best' for strategy (one of: j, gb, frontier, random)"},
		{"quiet = maybe\n", NBV_EPARSE,
		 "robot.conf:1: bad value 'maybe' for quiet (true or false)"},
		{"[motion\n", NBV_EPARSE, "robot.conf:1: expected ']' to close the section header"},
		{"[robot]\n", NBV_EPARSE,
		 "robot.conf:1: unknown section [robot] (mission, icp, motion, lms, can, sim)"},
		{"[motion]\nr_max_m = 8\n", NBV_EPARSE,
		 "robot.conf:2: r_max_m belongs in [mission], not [motion]"},
		{"r_max_m 8\n", NBV_EPARSE, "robot.conf:1: expected 'name = value'"},
		{"= 8\n", NBV_EPARSE, "robot.conf:1: expected 'name = value'"},
		{"r max = 8\n", NBV_EPARSE, "robot.conf:1: expected 'name = value'"},
		{"r_max_m = 8\nr_max_m = 7\n", NBV_EPARSE,
		 "robot.conf:2: r_max_m already set at line 1"},
		{"r_max_m = 8\x01\n", NBV_EPARSE, "robot.conf:1: invalid character 0x01"},
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		int rc = parse_text(cases[i].text);
		if (rc != cases[i].rc || strcmp(err, cases[i].msg) != 0)
			fail_msg("case %zu: rc %d err '%s', want %d '%s'", i, rc, err, cases[i].rc,
				 cases[i].msg);
	}
	/* a NUL byte inside the buffer */
	assert_int_equal(cfg_defaults(&cfg), NBV_OK);
	assert_int_equal(cfg_parse_buffer(&cfg, "f", "a\0b = 1\n", 8, err, sizeof err), NBV_EPARSE);
	assert_string_equal(err, "f:1: invalid character 0x00");
	/* an overlong line */
	static char big[CFG_LINE_MAX + 20];
	memset(big, 'x', sizeof big - 1);
	big[sizeof big - 1] = '\0';
	assert_int_equal(parse_text(big), NBV_EPARSE);
	assert_string_equal(err, "robot.conf:1: line too long (max 1024 characters)");
	/* an overlong string value */
	static char longval[CFG_STR_MAX + 32];
	memcpy(longval, "out = ", 6);
	memset(longval + 6, 'd', CFG_STR_MAX + 10);
	longval[6 + CFG_STR_MAX + 10] = '\0';
	assert_int_equal(parse_text(longval), NBV_EPARSE);
	assert_non_null(strstr(err, "robot.conf:1: value for out too long"));
}

static int args(const char *const *v, int n, struct cfg_cli *cli)
{
	err[0] = '\0';
	return cfg_parse_args(&cfg, cli, n, (char **)(uintptr_t)v, err, sizeof err);
}

static const char *write_tmp(const char *text)
{
	static char path[64];
	snprintf(path, sizeof path, "/tmp/nbv_test_config_%d.conf", (int)getpid());
	FILE *fp = fopen(path, "w");
	assert_non_null(fp);
	fputs(text, fp);
	fclose(fp);
	return path;
}

static void test_args(void **state)
{
	(void)state;
	struct cfg_cli cli;
	const char *path = write_tmp("r_max_m = 6\n[motion]\nv_max_mps = 0.2\n");
	/* the flag wins whether it comes before or after --config */
	const char *a1[] = {"explore", "--r_max_m", "7", "--config", path, NULL};
	assert_int_equal(args(a1, 5, &cli), NBV_OK);
	assert_true(cfg.r_max_m == 7.0 && cfg.v_max_mps == 0.2);
	const char *a2[] = {"explore", "--config=", NULL};
	assert_int_equal(args(a2, 2, &cli), NBV_EPARSE);
	assert_string_equal(err, "option --config: missing value");
	char cfgeq[128];
	snprintf(cfgeq, sizeof cfgeq, "--config=%s", path);
	const char *a3[] = {"explore",    cfgeq,      "--r-max-m=5",    "--quiet",
			    "--strategy", "frontier", "--print-config", NULL};
	assert_int_equal(args(a3, 7, &cli), NBV_OK);
	assert_true(cfg.r_max_m == 5.0 && cfg.quiet && cli.print_config);
	assert_int_equal(cfg.strategy, EXPLORE_STRAT_FRONTIER);
	const char *a4[] = {"explore", "--quiet", "false", "--seed", "42", NULL};
	assert_int_equal(args(a4, 5, &cli), NBV_OK);
	assert_true(!cfg.quiet && cfg.seed == 42);
	/* rejections */
	const char *b1[] = {"explore", "--r_max_m", NULL};
	assert_int_equal(args(b1, 2, &cli), NBV_EPARSE);
	assert_string_equal(err, "option --r_max_m: missing value for r_max_m");
	const char *b2[] = {"explore", "--bogus", "1", NULL};
	assert_int_equal(args(b2, 3, &cli), NBV_ENOENT);
	assert_string_equal(err, "option --bogus: unknown option (see nbvmap explore --help)");
	const char *b3[] = {"explore", "--sigma_m=abc", NULL};
	assert_int_equal(args(b3, 2, &cli), NBV_EPARSE);
	assert_string_equal(err, "option --sigma_m: bad number 'abc' for sigma_m");
	const char *b4[] = {"explore", "--sigma_m", "5", NULL};
	assert_int_equal(args(b4, 3, &cli), NBV_EINVAL);
	assert_string_equal(err, "option --sigma_m: sigma_m = 5 out of range [0.0001, 0.5] m");
	const char *b5[] = {"explore", "office", NULL};
	assert_int_equal(args(b5, 2, &cli), NBV_EPARSE);
	assert_string_equal(err, "unexpected argument 'office' (options start with --)");
	const char *b6[] = {"explore", "--config", "/nonexistent/x.conf", NULL};
	assert_int_equal(args(b6, 3, &cli), NBV_ENOENT);
	assert_string_equal(err, "/nonexistent/x.conf: cannot open: No such file or directory");
	const char *b7[] = {"explore", "--config", NULL};
	assert_int_equal(args(b7, 2, &cli), NBV_EPARSE);
	const char *h[] = {"explore", "--r_max_m", "bad", "--help", NULL};
	assert_int_equal(args(h, 4, &cli), NBV_OK);
	assert_true(cli.help);
	/* file errors come through cfg_parse_args with the file's name and line */
	path = write_tmp("[lms]\nlms_baud = 9600\nlms_baud = 19200\n");
	const char *c1[] = {"explore", "--config", path, NULL};
	assert_int_equal(args(c1, 3, &cli), NBV_EPARSE);
	char want[160];
	snprintf(want, sizeof want, "%s:3: lms_baud already set at line 2", path);
	assert_string_equal(err, want);
	unlink(path);
}

static void test_validate(void **state)
{
	(void)state;
	struct cfg_cli cli;
	const char *path = write_tmp("[lms]\nlms_baud = 12345\n");
	const char *a[] = {"explore", "--config", path, NULL};
	assert_int_equal(args(a, 3, &cli), NBV_EINVAL);
	char want[200];
	snprintf(want, sizeof want,
		 "%s:2: lms_baud = 12345 is not one of 9600, 19200, 38400, 500000", path);
	assert_string_equal(err, want);
	unlink(path);
	static const struct {
		const char *argv[4];
		const char *msg;
	} cases[] = {
		{{"explore", "--lms_res_deg", "0.25"},
		 "option --lms_res_deg: lms_res_deg = 0.25 needs lms_fov_deg = 100 (401 beams "
		 "max)"},
		{{"explore", "--lms_res_deg", "0.3"},
		 "option --lms_res_deg: lms_res_deg must be 1, 0.5 or 0.25"},
		{{"explore", "--lms_fov_deg", "150"},
		 "option --lms_fov_deg: lms_fov_deg = 150 is not 100 or 180"},
		{{"explore", "--r_max_m", "20"},
		 "option --r_max_m: r_max_m = 20 exceeds the LMS range 8.183 m in unit mm"},
		{{"explore", "--sigma_min_m", "0.05"},
		 "option --sigma_min_m: sigma_min_m = 0.05 must not exceed sigma_m = 0.01"},
		{{"explore", "--robot_radius_m", "2"},
		 "option --robot_radius_m: robot_radius_m + margin_m = 2.1 must be below "
		 "r_max_m/4 = 2"},
		{{"explore", "--can_right_node", "1"},
		 "option --can_right_node: can_left_node and can_right_node must differ (both 1)"},
		{{"explore", "--can_sign_left", "0"},
		 "option --can_sign_left: can_sign_left must be +1 or -1"},
		{{"explore", "--can_controller_node", "2"},
		 "option --can_controller_node: can_controller_node = 2 is a drive's node id"},
		{{"explore", "--lms", "/dev/ttyUSB0"},
		 "option --lms: set both lms and can (real robot) or neither (simulator): the "
		 "simulated scanner needs the simulated base"},
		{{"explore", "--world", ""},
		 "option --world: world is empty (a NAME or FILE is needed without lms/can)"},
		{{"explore", "--start", "1 2"},
		 "option --start: start = '1 2' is not 'x_m y_m heading_deg'"},
		{{"explore", "--out="},
		 "option --out: out is empty (an output directory is needed)"},
	};
	for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
		int n = cases[i].argv[2] ? 3 : 2;
		int rc = args(cases[i].argv, n, &cli);
		if (rc != NBV_EINVAL || strcmp(err, cases[i].msg) != 0)
			fail_msg("case %zu: rc %d '%s'", i, rc, err);
	}
	const char *ok[] = {"explore", "--lms_unit", "cm", "--r_max_m", "20", NULL};
	assert_int_equal(args(ok, 5, &cli), NBV_OK);
	const char *ok2[] = {"explore", "--lms", "/dev/ttyUSB0", "--can", "can0", NULL};
	assert_int_equal(args(ok2, 5, &cli), NBV_OK);
}

/* --print-config output parses back to the same values (every row). */
static void test_print_roundtrip(void **state)
{
	(void)state;
	const char *text = "r_max_m = 7.25\nsigma_m = 0.0123456789\nstrategy = random\n"
			   "generator = rim\nseed = 987654321987\nquiet = true\nworld = a b\n"
			   "start = 1 2 3\n[motion]\nmove_timeout_s = 33.3\n[lms]\nlms_unit = cm\n"
			   "[sim]\nsim_odom_bias_radpm = -0.1\n";
	assert_int_equal(parse_text(text), NBV_OK);
	char *buf = NULL;
	size_t len = 0;
	FILE *fp = open_memstream(&buf, &len);
	assert_non_null(fp);
	assert_int_equal(cfg_print(&cfg, fp), NBV_OK);
	fclose(fp);
	assert_int_equal(cfg_defaults(&cfg2), NBV_OK);
	assert_int_equal(cfg_parse_buffer(&cfg2, "printed", buf, len, err, sizeof err), NBV_OK);
	for (size_t i = 0; i < cfg_table_len; i++) {
		char a[CFG_STR_MAX], b[CFG_STR_MAX];
		cfg_format_value(&cfg, &cfg_table[i], a, sizeof a);
		cfg_format_value(&cfg2, &cfg_table[i], b, sizeof b);
		assert_string_equal(a, b);
		/* and the printed file names every key */
		char key[80];
		snprintf(key, sizeof key, "\n%s =", cfg_table[i].name);
		assert_non_null(strstr(buf, key));
	}
	assert_true(cfg2.sigma_m == 0.0123456789);
	assert_true(cfg2.seed == 987654321987ull);
	free(buf);
}

static void test_help_lists_every_option(void **state)
{
	(void)state;
	char *buf = NULL;
	size_t len = 0;
	FILE *fp = open_memstream(&buf, &len);
	assert_non_null(fp);
	cfg_print_help(fp);
	fclose(fp);
	for (size_t i = 0; i < cfg_table_len; i++) {
		char flag[80];
		snprintf(flag, sizeof flag, "  --%s ", cfg_table[i].name);
		if (!strstr(buf, flag))
			snprintf(flag, sizeof flag, "  --%s\n", cfg_table[i].name);
		assert_non_null(strstr(buf, flag));
	}
	assert_non_null(strstr(buf, "exit codes: 0 done, 2 usage/configuration"));
	free(buf);
	/* the markdown tables: one row per option, five cells each ('|' in text escaped) */
	fp = open_memstream(&buf, &len);
	assert_non_null(fp);
	cfg_print_markdown(fp);
	fclose(fp);
	size_t rows = 0;
	char *save = NULL;
	for (char *line = strtok_r(buf, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		if (strncmp(line, "| `--", 5) != 0)
			continue;
		unsigned bars = 0;
		for (const char *p = line; *p; p++)
			bars += *p == '|' && (p == line || p[-1] != '\\');
		assert_int_equal(bars, 6);
		rows++;
	}
	assert_int_equal(rows, cfg_table_len);
	free(buf);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_defaults_valid),
		cmocka_unit_test(test_matches_core),
		cmocka_unit_test(test_file_ok),
		cmocka_unit_test(test_file_errors),
		cmocka_unit_test(test_args),
		cmocka_unit_test(test_validate),
		cmocka_unit_test(test_print_roundtrip),
		cmocka_unit_test(test_help_lists_every_option),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
