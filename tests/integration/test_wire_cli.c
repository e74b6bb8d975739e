/*
 * The programs on the wire: `nbvmap explore --lms PTY --can slcan:PTY` as a child
 * process stopped by SIGTERM / SIGINT while the robot turns (base stopped within 10
 * cycles, exit 5, outputs whole and flushed), and `nbvmap sim` serving a world to the
 * `nbvmap lms` and `nbvmap base` tools until its stdin closes.
 */
#include <math.h>
#include <setjmp.h>
#include <signal.h>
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
#include "firmware/cmd.h"
#include "sim/wire.h"
#include "tests/support/wire_rig.h"

#define SIGNAL_MAX_CYCLES 10.0 /* stop flag seen at the next cycle, quick stop, ramp ~6 */

static struct wire_rig R;

static void signal_run(int sig, const char *name)
{
	wire_rig_start(&R, WIRE_WORLD, NULL);
	wire_rig_explore_child(&R, name, "--step_limit 1");
	double t0 = wire_rig_when_moving(&R);
	assert_int_equal(kill(R.pid, sig), 0);
	assert_int_equal(wire_rig_join(&R), NBV_EXIT_STOPPED);
	double cyc = wire_rig_stop_cycles(&R, t0);
	print_message("%s: base at standstill %.1f cycles after the signal\n", name, cyc);
	assert_true(cyc <= SIGNAL_MAX_CYCLES);
	(void)wire_rig_check_outputs(&R, name, NBV_EXIT_STOPPED, "interrupted");
	char path[160], *text;
	snprintf(path, sizeof path, "%s/err.txt", R.dir);
	(void)wire_rig_slurp(path, &text);
	assert_non_null(strstr(text, "(exit 5)"));
	wire_rig_stop(&R);
}

/* A test that fails leaves its rig running (cmocka leaves by longjmp): the next start
 * (or the exit) stops it and removes its nbv_wire_* directory. */
static void test_failed_rig_cleaned_up(void **state)
{
	(void)state;
	wire_rig_start(&R, WIRE_WORLD, NULL);
	char dir[sizeof R.dir];
	memcpy(dir, R.dir, sizeof dir);
	assert_int_equal(access(dir, F_OK), 0);
	/* no wire_rig_stop: as after a failed assertion */
	wire_rig_start(&R, WIRE_WORLD, NULL);
	assert_int_not_equal(access(dir, F_OK), 0);
	assert_string_not_equal(R.dir, dir);
	wire_rig_stop(&R);
	assert_int_equal(R.dir[0], '\0');
}

static void test_sigterm(void **state)
{
	(void)state;
	signal_run(SIGTERM, "sigterm");
}

static void test_sigint(void **state)
{
	(void)state;
	signal_run(SIGINT, "sigint");
}

static const char *prog(void)
{
	static char p[256];
	const char *b = getenv("NBV_BUILD");
	snprintf(p, sizeof p, "%s/nbvmap", b && b[0] ? b : "build");
	return p;
}

static void test_nbvmap_sim_serves_the_tools(void **state)
{
	(void)state;
	char dir[] = "/tmp/nbv_wire_cli_XXXXXX";
	assert_non_null(mkdtemp(dir));
	char errpath[64];
	snprintf(errpath, sizeof errpath, "%s/sim.err", dir);
	int in[2], out[2];
	assert_int_equal(pipe(in), 0);
	assert_int_equal(pipe(out), 0);
	pid_t pid = fork();
	assert_true(pid >= 0);
	if (pid == 0) {
		dup2(in[0], STDIN_FILENO);
		dup2(out[1], STDOUT_FILENO);
		close(in[1]);
		close(out[0]);
		if (!freopen(errpath, "w", stderr))
			_exit(126);
		execl(prog(), prog(), "sim", "--world", WIRE_WORLD, "--r_max_m", "4", (char *)NULL);
		_exit(127);
	}
	close(in[0]);
	close(out[1]);
	FILE *fp = fdopen(out[0], "r");
	assert_non_null(fp);
	char l1[200] = "", l2[200] = "";
	assert_non_null(fgets(l1, sizeof l1, fp));
	assert_non_null(fgets(l2, sizeof l2, fp));
	char lms[160], can[160];
	assert_int_equal(sscanf(l1, "lms %159s", lms), 1);
	assert_int_equal(sscanf(l2, "can %159s", can), 1);
	assert_true(strncmp(lms, "/dev/", 5) == 0);
	assert_true(strncmp(can, "slcan:/dev/", 11) == 0);
	char cmd[1024];
	snprintf(cmd, sizeof cmd, "'%s' lms info --dev %s --baud 500000 >%s/lms.out 2>&1", prog(),
		 lms, dir);
	int st = system(cmd);
	assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
	snprintf(cmd, sizeof cmd, "'%s' base status --can %s >%s/base.out 2>&1", prog(), can, dir);
	st = system(cmd);
	assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
	char path[96], *text;
	snprintf(path, sizeof path, "%s/lms.out", dir);
	(void)wire_rig_slurp(path, &text);
	assert_non_null(strstr(text, "LMS200"));
	snprintf(path, sizeof path, "%s/base.out", dir);
	(void)wire_rig_slurp(path, &text);
	assert_non_null(strstr(text, "node 1 (left)"));
	/* closing its stdin ends it */
	close(in[1]);
	assert_int_equal(waitpid(pid, &st, 0), pid);
	assert_true(WIFEXITED(st) && WEXITSTATUS(st) == 0);
	fclose(fp);
	(void)wire_rig_slurp(errpath, &text);
	assert_non_null(strstr(text, "stopped (end of stdin)"));
	assert_non_null(strstr(text, "true pose 1.000 1.000"));
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	assert_int_equal(system(cmd), 0);
	/* bad usage */
	snprintf(cmd, sizeof cmd, "'%s' sim --world no_such_world </dev/null >/dev/null 2>&1",
		 prog());
	st = system(cmd);
	assert_true(WIFEXITED(st) && WEXITSTATUS(st) == NBV_EXIT_USAGE);
	snprintf(cmd, sizeof cmd, "'%s' sim --lms-speedup 0.5 </dev/null >/dev/null 2>&1", prog());
	st = system(cmd);
	assert_true(WIFEXITED(st) && WEXITSTATUS(st) == NBV_EXIT_USAGE);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_failed_rig_cleaned_up),
		cmocka_unit_test(test_sigterm),
		cmocka_unit_test(test_sigint),
		cmocka_unit_test(test_nbvmap_sim_serves_the_tools),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
