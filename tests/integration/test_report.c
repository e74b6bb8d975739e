/*
 * report.html in a real headless browser: a mission of the built program writes it;
 * it is self-contained (no network, no external script, style or font); `nbvmap report`
 * rebuilds the same bytes from run.jsonl; Chromium (tests/support/cdp_report.py over the
 * DevTools protocol) loads it without a console error, the slider moved to step k shows
 * step k's candidates (table rows and circles, as many as run.jsonl has), and a
 * screenshot is taken (kept as NBV_BUILD/report_step.png to look at). Skipped, with the
 * reason, when chromium or python3 is not installed (tests/deps.sh installs them).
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
#include "tests/support/json_check.h"

#define STEP_K 2 /* the step (from 1) the slider is moved to */

static char dir[64], prog[256], build[200];
static char buf[16 << 20], buf2[16 << 20];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_report_XXXXXX");
	if (!mkdtemp(dir))
		return -1;
	const char *b = getenv("NBV_BUILD");
	snprintf(build, sizeof build, "%s", b && b[0] ? b : "build");
	snprintf(prog, sizeof prog, "%s/nbvmap", build);
	return access(prog, X_OK) == 0 ? 0 : -1;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[160];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd) == 0 ? 0 : -1;
}

static size_t slurp(const char *path, char *out, size_t cap)
{
	FILE *fp = fopen(path, "rb");
	if (!fp)
		fail_msg("cannot open %s", path);
	size_t n = fread(out, 1, cap - 1, fp);
	fclose(fp);
	out[n] = '\0';
	return n;
}

/* n_cands of the step record with "step":k in run.jsonl (-1 if none). */
static int cands_of_step(const char *log, int k)
{
	char want[48];
	snprintf(want, sizeof want, "{\"type\":\"step\",\"step\":%d,", k);
	const char *p = strstr(log, want);
	if (!p)
		return -1;
	const char *nl = strchr(p, '\n');
	size_t vl;
	const char *v = json_find_key(p, nl ? (size_t)(nl - p) : strlen(p), "n_cands", &vl);
	return v ? atoi(v) : -1;
}

static void test_report(void **state)
{
	(void)state;
	char cmd[2048], path[256];
	snprintf(cmd, sizeof cmd, "'%s' explore --out '%s/run' --step_limit 4 --quiet 2>/dev/null",
		 prog, dir);
	assert_int_equal(WEXITSTATUS(system(cmd)), NBV_EXIT_OK);
	snprintf(path, sizeof path, "%s/run/report.html", dir);
	size_t n = slurp(path, buf, sizeof buf);
	assert_true(n > 1000);
	/* self-contained: no URL but the SVG namespace, no external resource */
	assert_null(strstr(buf, "https://"));
	assert_null(strstr(buf, "<script src"));
	assert_null(strstr(buf, "<link"));
	assert_null(strstr(buf, "@import"));
	for (const char *p = buf; (p = strstr(p, "http://")) != NULL; p++)
		assert_int_equal(strncmp(p, "http://www.w3.org/2000/svg", 26), 0);
	/* rebuilt from run.jsonl alone: the same page */
	snprintf(cmd, sizeof cmd, "'%s' report '%s/run' >/dev/null", prog, dir);
	assert_int_equal(WEXITSTATUS(system(cmd)), NBV_EXIT_OK);
	assert_int_equal(slurp(path, buf2, sizeof buf2), n);
	assert_memory_equal(buf, buf2, n);
	snprintf(cmd, sizeof cmd, "'%s' report '%s/nothing' 2>/dev/null", prog, dir);
	assert_int_equal(WEXITSTATUS(system(cmd)), NBV_EXIT_USAGE);

	snprintf(path, sizeof path, "%s/run/run.jsonl", dir);
	slurp(path, buf2, sizeof buf2);
	int want = cands_of_step(buf2, STEP_K);
	assert_true(want > 0);

	if (system("command -v chromium >/dev/null 2>&1 && command -v python3 >/dev/null 2>&1") !=
	    0) {
		print_message("skipped the browser part: chromium or python3 not installed "
			      "(sh tests/deps.sh install)\n");
		skip();
	}
	char shot[300];
	snprintf(shot, sizeof shot, "%s/report_step.png", build);
	snprintf(cmd, sizeof cmd,
		 "timeout 120 python3 tests/support/cdp_report.py chromium '%s/run/report.html' %d "
		 "'%s' > '%s/cdp.json'",
		 dir, STEP_K - 1, shot, dir);
	int rc = system(cmd);
	snprintf(path, sizeof path, "%s/cdp.json", dir);
	size_t m = slurp(path, buf, sizeof buf);
	print_message("browser: %s", buf);
	assert_int_equal(WEXITSTATUS(rc), 0);
	assert_true(json_check(buf, m - (m && buf[m - 1] == '\n')));
	assert_non_null(strstr(buf, "\"errors\": []"));
	char rows[64];
	snprintf(rows, sizeof rows, "\"rows\": %d,", want);
	assert_non_null(strstr(buf, rows));
	snprintf(rows, sizeof rows, "\"circles\": %d,", want);
	assert_non_null(strstr(buf, rows));
	char head[64];
	snprintf(head, sizeof head, "Candidates of step %d:", STEP_K);
	assert_non_null(strstr(buf, head));
	/* every row belongs to step k */
	const char *rs = strstr(buf, "\"row_steps\": [");
	assert_non_null(rs);
	rs += strlen("\"row_steps\": [");
	for (int i = 0; i < want; i++) {
		assert_int_equal(atoi(rs), STEP_K);
		rs = strchr(rs, i + 1 < want ? ',' : ']');
		assert_non_null(rs);
		rs++;
	}
	/* the screenshot is a PNG */
	size_t k = slurp(shot, buf, sizeof buf);
	assert_true(k > 1000 && memcmp(buf, "\x89PNG", 4) == 0);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_report),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
