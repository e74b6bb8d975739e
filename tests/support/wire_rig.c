/* Wire-level mission rig (see wire_rig.h). */
#include "tests/support/wire_rig.h"

#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "sim/textio.h"
#include "tests/support/json_check.h"

#define RIG_POLL_US    2000u
#define RIG_MAP_POINTS 65536u

/* The rig a failed assertion left running (cmocka leaves the test by longjmp): stopped,
 * and its temporary directory removed, by the next start or at exit. */
static struct wire_rig *live;

static void stop_live(void)
{
	if (live)
		wire_rig_stop(live);
}

void wire_rig_start(struct wire_rig *r, const char *world_path,
		    void (*tweak)(struct sim_wire_params *p))
{
	static bool registered;
	if (!registered) {
		registered = true;
		atexit(stop_live);
	}
	stop_live();
	memset(r, 0, sizeof *r);
	live = r;
	r->pid = -1;
	snprintf(r->dir, sizeof r->dir, "/tmp/nbv_wire_XXXXXX");
	assert_non_null(mkdtemp(r->dir));
	struct sim_diag d;
	memset(&d, 0, sizeof d);
	assert_int_equal(sim_world_load(world_path, &r->world, &d), NBV_OK);
	struct sim_wire_params p;
	sim_wire_params_default(&p);
	p.sim.seed = 1;
	p.sim.lms.r_max_m = 4.0; /* WIRE_OPTS' r_max_m: the coverage footprint */
	if (tweak)
		tweak(&p);
	char err[256];
	int rc = sim_wire_start(r->world, &p, &r->sw, err, sizeof err);
	if (rc != NBV_OK)
		fail_msg("sim_wire_start: %s", err);
	struct sim_wire_truth t;
	sim_wire_truth(r->sw, &t);
	r->start = t.pose;
}

void wire_rig_stop(struct wire_rig *r)
{
	if (live == r)
		live = NULL;
	if (!r->dir[0])
		return; /* stopped already */
	if (r->th_started || r->pid > 0)
		(void)wire_rig_join(r);
	sim_wire_stop(r->sw);
	r->sw = NULL;
	sim_world_free(r->world);
	r->world = NULL;
	char cmd[160];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", r->dir);
	if (system(cmd) != 0)
		print_error("could not remove %s\n", r->dir);
	r->dir[0] = '\0';
}

/* Split "explore --lms .. WIRE_OPTS extra" into r->argv (words separated by spaces). */
static void build_args(struct wire_rig *r, const char *name, const char *extra)
{
	snprintf(r->out, sizeof r->out, "%s/%s", r->dir, name);
	int n = snprintf(r->args, sizeof r->args, "explore --lms %s --can slcan:%s --out %s %s %s",
			 sim_wire_lms_path(r->sw), sim_wire_can_path(r->sw), r->out, WIRE_OPTS,
			 extra ? extra : "");
	assert_true(n > 0 && (size_t)n < sizeof r->args);
	r->argc = 0;
	char *save = NULL;
	for (char *w = strtok_r(r->args, " ", &save); w; w = strtok_r(NULL, " ", &save)) {
		assert_true(r->argc + 1 < (int)(sizeof r->argv / sizeof r->argv[0]));
		r->argv[r->argc++] = w;
	}
	r->argv[r->argc] = NULL;
}

static void *controller(void *arg)
{
	struct wire_rig *r = arg;
	r->exit_code = cmd_explore(r->argc, r->argv);
	r->done = true;
	return NULL;
}

void wire_rig_explore(struct wire_rig *r, const char *name, const char *extra)
{
	build_args(r, name, extra);
	r->done = false;
	assert_int_equal(pthread_create(&r->th, NULL, controller, r), 0);
	r->th_started = true;
}

void wire_rig_explore_child(struct wire_rig *r, const char *name, const char *extra)
{
	build_args(r, name, extra);
	const char *b = getenv("NBV_BUILD");
	char prog[256], errpath[160];
	snprintf(prog, sizeof prog, "%s/nbvmap", b && b[0] ? b : "build");
	snprintf(errpath, sizeof errpath, "%s/err.txt", r->dir);
	assert_int_equal(access(prog, X_OK), 0);
	r->done = false;
	pid_t pid = fork();
	assert_true(pid >= 0);
	if (pid == 0) {
		if (!freopen(errpath, "w", stderr))
			_exit(126);
		/* argv[0] the program, then "explore" and its options */
		char *av[sizeof r->argv / sizeof r->argv[0] + 1];
		av[0] = prog;
		for (int i = 0; i <= r->argc; i++)
			av[i + 1] = r->argv[i];
		execv(prog, av);
		_exit(127);
	}
	r->pid = pid;
}

bool wire_rig_done(struct wire_rig *r)
{
	if (r->pid > 0) {
		int st;
		pid_t w = waitpid(r->pid, &st, WNOHANG);
		if (w == r->pid) {
			r->exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
			r->pid = -1;
			r->done = true;
		}
	}
	return r->done;
}

int wire_rig_join(struct wire_rig *r)
{
	if (r->th_started) {
		pthread_join(r->th, NULL);
		r->th_started = false;
	}
	if (r->pid > 0) {
		int st;
		assert_int_equal(waitpid(r->pid, &st, 0), r->pid);
		r->exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
		r->pid = -1;
		r->done = true;
	}
	return r->exit_code;
}

bool wire_rig_moving(struct wire_rig *r)
{
	struct sim_wire_truth t;
	sim_wire_truth(r->sw, &t);
	return fabs(t.v_mps) > 0.1 || fabs(t.omega_radps) > 0.3;
}

bool wire_rig_wait(struct wire_rig *r, bool (*cond)(struct wire_rig *r), unsigned max_polls)
{
	for (unsigned k = 0; k < max_polls; k++) {
		if (cond(r))
			return true;
		if (wire_rig_done(r))
			return false;
		struct timespec ts = {0, (long)RIG_POLL_US * 1000L};
		nanosleep(&ts, NULL);
	}
	return false;
}

size_t wire_rig_slurp(const char *path, char **text)
{
	static char buf[4 << 20];
	FILE *fp = fopen(path, "r");
	if (!fp)
		fail_msg("cannot open %s", path);
	size_t n = fread(buf, 1, sizeof buf - 1, fp);
	fclose(fp);
	buf[n] = '\0';
	*text = buf;
	return n;
}

double wire_rig_json_num(const char *s, size_t n, const char *dotted_key)
{
	char key[64];
	snprintf(key, sizeof key, "%s", dotted_key);
	char *dot = strchr(key, '.');
	size_t vl = 0;
	if (dot) {
		*dot = '\0';
		const char *obj = json_find_key(s, n, key, &vl);
		if (!obj || *obj != '{')
			return NAN;
		s = obj;
		n = vl;
		memmove(key, dot + 1, strlen(dot + 1) + 1);
	}
	const char *v = json_find_key(s, n, key, &vl);
	return v ? strtod(v, NULL) : NAN;
}

void wire_rig_map_error(struct wire_rig *r, const char *name, struct sim_map_error *me)
{
	static struct vec2 xy[RIG_MAP_POINTS];
	char path[200];
	snprintf(path, sizeof path, "%s/%s/map.txt", r->dir, name);
	char *text;
	size_t len = wire_rig_slurp(path, &text);
	size_t n = 0;
	struct sim_diag d;
	memset(&d, 0, sizeof d);
	assert_int_equal(sim_points_parse(text, len, path, xy, NULL, RIG_MAP_POINTS, &n, &d),
			 NBV_OK);
	assert_true(n > 0);
	/* The controller's frame is its odometry at the start: the true start pose. */
	for (size_t i = 0; i < n; i++)
		xy[i] = pose_apply(r->start, xy[i]);
	assert_int_equal(sim_map_error(r->world, xy, n, me), NBV_OK);
}

double wire_rig_emu_time(struct wire_rig *r)
{
	struct sim_wire_drives d;
	sim_wire_drives(r->sw, &d);
	return d.t_s;
}

double wire_rig_stop_cycles(struct wire_rig *r, double t_fault_s)
{
	/* The controller may end before the wheels have ramped down (it cannot always
	 * reach them: bus-off); wait, bounded by emulator time (100 cycles). */
	struct sim_wire_drives d;
	for (unsigned k = 0; k < 5000u; k++) {
		sim_wire_drives(r->sw, &d);
		bool disabled =
			d.st[0] != CIA402_OPERATION_ENABLED && d.st[1] != CIA402_OPERATION_ENABLED;
		if ((d.standstill && disabled) || d.t_s > t_fault_s + 100.0 / WIRE_SYNC_HZ)
			break;
		struct timespec ts = {0, (long)RIG_POLL_US * 1000L};
		nanosleep(&ts, NULL);
	}
	assert_true(d.standstill);
	assert_true(d.vel_cps[0] == 0.0 && d.vel_cps[1] == 0.0);
	for (unsigned i = 0; i < 2; i++)
		assert_true(d.st[i] != CIA402_OPERATION_ENABLED);
	double since = d.standstill_since_s > t_fault_s ? d.standstill_since_s : t_fault_s;
	return (since - t_fault_s) * WIRE_SYNC_HZ;
}

const char *wire_rig_check_outputs(struct wire_rig *r, const char *name, int code, const char *end)
{
	static char summary[65536];
	char path[200], *text;
	snprintf(path, sizeof path, "%s/%s/run.jsonl", r->dir, name);
	size_t n = wire_rig_slurp(path, &text);
	assert_true(n > 0 && text[n - 1] == '\n');
	size_t lines = 0;
	const char *last = text;
	for (const char *p = text; p < text + n;) {
		const char *nl = memchr(p, '\n', (size_t)(text + n - p));
		assert_non_null(nl);
		assert_true(json_check(p, (size_t)(nl - p)));
		last = p;
		lines++;
		p = nl + 1;
	}
	assert_true(lines >= 2); /* start ... end */
	assert_non_null(strstr(last, "\"type\":\"end\""));
	snprintf(path, sizeof path, "%s/%s/summary.json", r->dir, name);
	n = wire_rig_slurp(path, &text);
	assert_true(n < sizeof summary);
	memcpy(summary, text, n + 1);
	if ((int)wire_rig_json_num(summary, n, "exit_code") != code) {
		char st[512];
		print_error("summary: %s\n%s\n", summary,
			    sim_wire_stats_text(r->sw, st, sizeof st));
	}
	assert_true(json_check(summary, n));
	assert_int_equal((int)wire_rig_json_num(summary, n, "exit_code"), code);
	if (end) {
		char want[64];
		snprintf(want, sizeof want, "\"end\":\"%s\"", end);
		if (!strstr(summary, want))
			print_error("summary: %s\n", summary);
		assert_non_null(strstr(summary, want));
	}
	return summary;
}

/* Near cruise speed (WIRE_OPTS: 3 rad/s, 1 m/s), so that stopping takes a real ramp. */
static bool moving_fast(struct wire_rig *r)
{
	struct sim_wire_truth t;
	sim_wire_truth(r->sw, &t);
	return fabs(t.v_mps) > 0.5 || fabs(t.omega_radps) > 2.0;
}

double wire_rig_when_moving(struct wire_rig *r)
{
	/* 10000 polls of 2 ms: the first rotation starts ~1 s after the controller. */
	if (!wire_rig_wait(r, moving_fast, 10000)) {
		char path[160], *text = NULL;
		snprintf(path, sizeof path, "%s/err.txt", r->dir);
		if (r->pid > 0 || access(path, R_OK) == 0) {
			(void)wire_rig_slurp(path, &text);
			print_error("controller stderr:\n%s\n", text ? text : "");
		}
		fail_msg("the robot never moved (controller exit %d)", r->exit_code);
	}
	return wire_rig_emu_time(r);
}
