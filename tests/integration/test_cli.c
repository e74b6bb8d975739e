/*
 * One CLI grammar, run as a user would (the built programs, NBV_BUILD): every
 * subcommand (walked from `nbvmap help`, and the second-level ones) takes --help with
 * exit 0; a second mission into a used directory is refused (exit 2, saying how to
 * resume) unless --overwrite; corrupt input to `match` is never a success.
 */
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

#include "firmware/cmd.h"
#include "firmware/config.h"

static char dir[64], prog[256], sim[256];
static char buf[1 << 20];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_cli_XXXXXX");
	if (!mkdtemp(dir))
		return -1;
	const char *b = getenv("NBV_BUILD");
	snprintf(prog, sizeof prog, "%s/nbvmap", b && b[0] ? b : "build");
	snprintf(sim, sizeof sim, "%s/nbvsim", b && b[0] ? b : "build");
	return access(prog, X_OK) == 0 && access(sim, X_OK) == 0 ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[160];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd) == 0 ? 0 : -1;
}

/* Run "exe args", output into dir/out.txt and dir/err.txt; the exit code. */
static int run(const char *exe, const char *args)
{
	char cmd[2048];
	snprintf(cmd, sizeof cmd, "'%s' %s >'%s/out.txt' 2>'%s/err.txt' </dev/null", exe, args, dir,
		 dir);
	int st = system(cmd);
	assert_true(WIFEXITED(st));
	return WEXITSTATUS(st);
}

static size_t slurp_in(const char *name)
{
	char p[256];
	snprintf(p, sizeof p, "%s/%s", dir, name);
	FILE *fp = fopen(p, "rb");
	if (!fp)
		fail_msg("cannot open %s", p);
	size_t n = fread(buf, 1, sizeof buf - 1, fp);
	fclose(fp);
	buf[n] = '\0';
	return n;
}

static void help_ok(const char *exe, const char *args)
{
	int rc = run(exe, args);
	if (rc != NBV_EXIT_OK)
		fail_msg("%s %s: exit %d", exe, args, rc);
	if (slurp_in("out.txt") == 0)
		fail_msg("%s %s: no help text on stdout", exe, args);
	assert_non_null(strstr(buf, "usage"));
}

static void test_every_help(void **state)
{
	(void)state;
	/* the commands nbvmap lists: "  NAME   summary" lines of `nbvmap help` */
	assert_int_equal(run(prog, "help"), NBV_EXIT_OK);
	slurp_in("out.txt");
	static char list[sizeof buf];
	memcpy(list, buf, sizeof list);
	unsigned walked = 0;
	char *save = NULL;
	for (char *line = strtok_r(list, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
		char name[32];
		if (strncmp(line, "  ", 2) != 0 || line[2] == '-' ||
		    sscanf(line, " %31s", name) != 1)
			continue;
		char args[96];
		snprintf(args, sizeof args, "%s --help", name);
		help_ok(prog, args);
		snprintf(args, sizeof args, "help %s", name);
		help_ok(prog, args);
		walked++;
	}
	assert_true(walked >= 7);
	/* second-level commands, and --help after other options */
	static const char *const sub[] = {
		"lms decode --help",
		"lms probe --help",
		"lms info --help",
		"lms stream --help",
		"lms emulate --help",
		"base status --help",
		"base drive --help",
		"base replay --help",
		"report --help",
		"help --help",
		"lms probe --lms /dev/null --help",
		"match --carmen x -h",
		"explore --r_max_m 4 --help",
	};
	for (size_t i = 0; i < sizeof sub / sizeof sub[0]; i++)
		help_ok(prog, sub[i]);
	help_ok(sim, "--help");
	help_ok(sim, "render --help");
	help_ok(sim, "scan --help");
}

static void test_used_dir_refused(void **state)
{
	(void)state;
	char args[512];
	snprintf(args, sizeof args, "explore --out '%s/run' --step_limit 2 --quiet", dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	/* the second mission into it: refused, the first one's files untouched */
	slurp_in("run/run.jsonl");
	size_t before = strlen(buf);
	assert_int_equal(run(prog, args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "already holds a mission"));
	assert_non_null(strstr(buf, "--resume"));
	assert_non_null(strstr(buf, "--overwrite"));
	assert_int_equal(slurp_in("run/run.jsonl"), before);
	/* explicit: replaced */
	snprintf(args, sizeof args, "explore --out '%s/run' --step_limit 1 --quiet --overwrite",
		 dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	/* state_dir: one new directory per mission, latest points at the newest */
	snprintf(args, sizeof args, "explore --state_dir '%s/state' --step_limit 1 --quiet", dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	char cmd[256];
	snprintf(cmd, sizeof cmd, "ls '%s/state' | grep -c '^2' > '%s/n.txt'", dir, dir);
	assert_int_equal(system(cmd), 0);
	slurp_in("n.txt");
	assert_int_equal(atoi(buf), 2);
	snprintf(cmd, sizeof cmd, "test -f '%s/state/latest/summary.json'", dir);
	assert_int_equal(system(cmd), 0);
	/* both finished: nothing to resume */
	snprintf(args, sizeof args, "explore --state_dir '%s/state' --resume last --quiet", dir);
	assert_int_equal(run(prog, args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "no unfinished mission"));
	/* a crash (no summary.json) leaves the newest unfinished: --resume last finds it */
	snprintf(cmd, sizeof cmd, "rm '%s/state/latest/summary.json'", dir);
	assert_int_equal(system(cmd), 0);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	snprintf(cmd, sizeof cmd, "test -f '%s/state/latest/summary.json'", dir);
	assert_int_equal(system(cmd), 0);
}

static void test_match_corrupt(void **state)
{
	(void)state;
	char cmd[1024], args[512];
	/* random bytes */
	snprintf(cmd, sizeof cmd, "head -c 4000 /dev/urandom > '%s/rand.log'", dir);
	assert_int_equal(system(cmd), 0);
	snprintf(args, sizeof args, "match --carmen '%s/rand.log' --quiet", dir);
	assert_int_equal(run(prog, args), NBV_EXIT_USAGE);
	/* a gzip without its trailer, a cut gzip, a broken gzip header */
	const char *log = "tests/data/carmen/aces-corrected.log.gz";
	snprintf(cmd, sizeof cmd,
		 "n=$(stat -c %%s %s) && head -c $((n - 8)) %s > '%s/notrailer.gz' && "
		 "head -c 20000 %s > '%s/cut.gz' && "
		 "(printf '\\037\\213\\010\\377'; tail -c +5 %s) > '%s/badhdr.gz'",
		 log, log, dir, log, dir, log, dir);
	assert_int_equal(system(cmd), 0);
	static const char *const bad[] = {"notrailer.gz", "cut.gz", "badhdr.gz"};
	for (size_t i = 0; i < 3; i++) {
		snprintf(args, sizeof args, "match --carmen '%s/%s' --quiet", dir, bad[i]);
		int rc = run(prog, args);
		if (rc == NBV_EXIT_OK)
			fail_msg("match on %s: exit 0", bad[i]);
		assert_int_equal(rc, NBV_EXIT_USAGE);
		slurp_in("err.txt");
		assert_non_null(strstr(buf, "corrupt gzip"));
	}
	/* the intact log still matches, with the config-key spelling and an alias */
	snprintf(args, sizeof args, "match --carmen %s --limit 5 --r_max_m 30 --iter 20 --quiet",
		 log);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
}

/* A log of two interfaces: replay warns, says which it used, and that one alone counts. */
static void test_replay_mixed(void **state)
{
	(void)state;
	char cmd[1024], args[512];
	const char *log = "tests/data/robuter_drive.log";
	snprintf(cmd, sizeof cmd,
		 "(cat %s; sed 's/ can0 / can1 /' %s | head -200) > '%s/mixed.log'", log, log, dir);
	assert_int_equal(system(cmd), 0);
	snprintf(args, sizeof args, "base replay --candump %s --out '%s/a.txt' --print-every 0",
		 log, dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("out.txt");
	static char clean[4096];
	memcpy(clean, strstr(buf, "final pose"), 60);
	snprintf(args, sizeof args,
		 "base replay --candump '%s/mixed.log' --out '%s/b.txt' "
		 "--print-every 0",
		 dir, dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "holds frames of 2 interfaces (can0 2187, can1 200 frames)"));
	assert_non_null(strstr(buf, "replaying can0 only"));
	slurp_in("out.txt");
	assert_memory_equal(strstr(buf, "final pose"), clean, 60);
}

/* The man page comes from the same tables as --help: every command, every key. */
/* One option grammar: base takes the configuration keys' names and the short spellings
 * alike, checks integers and ranges, and the command line overrides --config. */
static void test_base_options(void **state)
{
	(void)state;
	char args[512];
	const char *log = "tests/data/robuter_drive.log";
	snprintf(args, sizeof args, "base replay --candump %s --out '%s/a.txt' --print_every 0",
		 log, dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("out.txt");
	static char want[64];
	memcpy(want, strstr(buf, "final pose"), 60);
	/* the key names: same nodes, same wheels, same result */
	snprintf(args, sizeof args,
		 "base replay --candump %s --out '%s/b.txt' --print-every 0 --can_left_node 1 "
		 "--right_node 2 --wheel_radius_m 0.12 --can-drive-hb-timeout-ms 500",
		 log, dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("out.txt");
	assert_memory_equal(strstr(buf, "final pose"), want, 60);
	/* a different wheel on the command line overrides the file's, wherever --config is */
	snprintf(args, sizeof args, "printf '[can]\nwheel_radius_m = 0.12\n' > '%s/w.conf'", dir);
	assert_int_equal(system(args), 0);
	snprintf(args, sizeof args,
		 "base replay --wheel-radius 0.24 --candump %s --out '%s/c.txt' --print-every 0 "
		 "--config '%s/w.conf'",
		 log, dir, dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("out.txt");
	assert_true(memcmp(strstr(buf, "final pose"), want, 60) != 0);
	/* integers and ranges are checked, with the reason */
	snprintf(args, sizeof args, "base replay --candump %s --left-node 1.5", log);
	assert_int_equal(run(prog, args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "--left-node needs an integer in [1, 127], got '1.5'"));
	snprintf(args, sizeof args, "base drive --can candump:%s --drive-hb-timeout-ms 20", log);
	assert_int_equal(run(prog, args), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "needs a number in [50, 10000], got '20'"));
	assert_int_equal(run(prog, "base status --no-such-option 1"), NBV_EXIT_USAGE);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "unknown option '--no-such-option'"));
}

/* A world that fits the raster but reaches past its edge from the start: said at once. */
static void test_world_beyond_raster(void **state)
{
	(void)state;
	char args[512];
	snprintf(args, sizeof args,
		 "explore --world long_corridor --raster_cell_m 0.02 --step_limit 1 --quiet "
		 "--out '%s/wide'",
		 dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("err.txt");
	assert_non_null(strstr(buf, "warning: world long_corridor reaches"));
	assert_non_null(strstr(buf, "what lies beyond is not mapped"));
	snprintf(args, sizeof args,
		 "explore --world long_corridor --step_limit 1 --quiet --out '%s/fits'", dir);
	assert_int_equal(run(prog, args), NBV_EXIT_OK);
	slurp_in("err.txt");
	assert_null(strstr(buf, "what lies beyond is not mapped"));
}

static void test_man_page(void **state)
{
	(void)state;
	assert_int_equal(run(prog, "--man"), NBV_EXIT_OK);
	slurp_in("out.txt");
	assert_non_null(strstr(buf, ".TH NBVMAP 1"));
	assert_non_null(strstr(buf, ".SH EXIT STATUS"));
	for (size_t i = 0; i < cfg_table_len; i++) {
		char want[128], *o = want + snprintf(want, sizeof want, ".B \\-\\-");
		for (const char *p = cfg_table[i].name; *p && o < want + sizeof want - 3; p++) {
			if (*p == '-')
				*o++ = '\\';
			*o++ = *p;
		}
		*o = '\0';
		if (!strstr(buf, want))
			fail_msg("nbvmap --man: no %s", want);
	}
	static const char *const cmds[] = {"explore", "base", "match", "lms", "report", "sim"};
	for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++) {
		char want[64];
		snprintf(want, sizeof want, ".TP\n.B %s\n", cmds[i]);
		assert_non_null(strstr(buf, want));
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_every_help),          cmocka_unit_test(test_used_dir_refused),
		cmocka_unit_test(test_match_corrupt),       cmocka_unit_test(test_man_page),
		cmocka_unit_test(test_replay_mixed),        cmocka_unit_test(test_base_options),
		cmocka_unit_test(test_world_beyond_raster),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
