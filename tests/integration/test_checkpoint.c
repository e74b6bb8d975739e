/*
 * Checkpoints and --resume (firmware/checkpoint.h):
 *   - round trip: a mapper with a real map and raster, bookkeeping, paths and a moved
 *     simulator saved and loaded back, every field compared, and the restored
 *     simulator's next scan equal to the original's;
 *   - corrupt and truncated files are rejected with a message (every truncation
 *     length, every single-byte flip of a small checkpoint);
 *   - crash safety: the built program (NBV_BUILD/nbvmap) on a small bundled world,
 *     killed with SIGKILL at random points and resumed until done; at every kill point
 *     every run.jsonl line is whole JSON, map.txt parses and the checkpoint loads; the
 *     final map's quality matches the uninterrupted run's (coverage within 0.02, map
 *     RMS within 5 mm; measured: identical).
 */
#include <fcntl.h>
#include <math.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "core/mapper.h"
#include "core/nbv_err.h"
#include "core/raster.h"
#include "core/rng.h"
#include "drivers/base.h"
#include "drivers/scanner.h"
#include "firmware/atomic.h"
#include "firmware/checkpoint.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "sim/sim.h"
#include "tests/support/json_check.h"

#define PATH_CAP 64u
/* The mission of the crash test: a bundled world where 6 steps take ~0.1 s. */
#define MISSION_ARGS "--world open_hall --step_limit 6 --quiet"

static char dir[64], prog[256];
static struct mapper ma, mb;
static struct ckpt_state sa, sb;
static struct atomic_file af;
static uint8_t seen[CKPT_SEEN_BYTES];
static struct vec2 pa[3][PATH_CAP], pb[3][PATH_CAP];
static char fbuf[CKPT_FILE_MAX];
static uint8_t img[CKPT_FILE_MAX];

static int setup(void **state)
{
	(void)state;
	snprintf(dir, sizeof dir, "/tmp/nbv_test_ckpt_XXXXXX");
	if (!mkdtemp(dir))
		return -1;
	const char *b = getenv("NBV_BUILD");
	snprintf(prog, sizeof prog, "%s/nbvmap", b && b[0] ? b : "build");
	return 0;
}

static int teardown(void **state)
{
	(void)state;
	char cmd[160];
	snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
	return system(cmd) == 0 ? 0 : -1;
}

static size_t slurp(const char *path, void *buf, size_t cap)
{
	int fd = open(path, O_RDONLY);
	if (fd < 0)
		return 0;
	size_t n = 0;
	for (;;) {
		ssize_t k = read(fd, (char *)buf + n, cap - n);
		if (k <= 0)
			break;
		n += (size_t)k;
		if (n == cap)
			break;
	}
	close(fd);
	return n;
}

static void spit(const char *path, const void *buf, size_t n)
{
	FILE *fp = fopen(path, "wb");
	assert_non_null(fp);
	assert_int_equal(fwrite(buf, 1, n, fp), n);
	fclose(fp);
}

/* The configuration and mapper of the crash test's mission (for loading checkpoints). */
static void mission_mapper(struct nbv_config *cfg, struct mapper *m)
{
	static char a0[] = "explore", a1[] = "--world", a2[] = "open_hall", a3[] = "--step_limit",
		    a4[] = "6";
	char *argv[] = {a0, a1, a2, a3, a4, NULL};
	struct cfg_cli cli;
	char err[CFG_ERR_MAX];
	assert_int_equal(cfg_parse_args(cfg, &cli, 5, argv, err, sizeof err), NBV_OK);
	struct mapper_params prm;
	assert_int_equal(cfg_mapper_params(cfg, &prm, err, sizeof err), NBV_OK);
	assert_int_equal(mapper_init(m, &prm, (struct pose2){0, 0, 0}), NBV_OK);
}

static void state_view(struct ckpt_state *s, struct mapper *m, struct vec2 p[3][PATH_CAP])
{
	s->mp = m;
	s->est = p[0];
	s->tru = p[1];
	s->obs = p[2];
	s->path_cap = PATH_CAP;
	s->seen = seen;
}

/* Four scans from the simulator and one mapper step: a real map and raster. */
static void sim_step_mapper(struct nbv_devices *d, struct mapper *m)
{
	static struct scan sc[MAPPER_SCANS];
	struct pose2 od[MAPPER_SCANS];
	const struct scan *sp[MAPPER_SCANS];
	for (unsigned i = 0; i < MAPPER_SCANS; i++) {
		assert_int_equal(scanner_read(&d->scanner, &sc[i], 1000), NBV_OK);
		od[i] = sim_odom_pose(d->sim);
		sp[i] = &sc[i];
	}
	struct mapper_step_result res;
	assert_int_equal(mapper_step(m, sp, od, &res), NBV_OK);
}

static void test_roundtrip(void **state)
{
	(void)state;
	static struct nbv_config cfg;
	static struct nbv_devices d1, d2;
	char err[CFG_ERR_MAX];
	mission_mapper(&cfg, &ma);
	mission_mapper(&cfg, &mb);
	assert_int_equal(dev_open(&cfg, &d1, err, sizeof err), NBV_OK);
	assert_int_equal(dev_open(&cfg, &d2, err, sizeof err), NBV_OK);
	assert_int_equal(scanner_start(&d1.scanner), NBV_OK);
	assert_int_equal(scanner_start(&d2.scanner), NBV_OK);
	assert_int_equal(base_enable(&d1.base), NBV_OK);
	/* move the first simulator: speeds, odometry noise, virtual time */
	assert_int_equal(base_set_velocity(&d1.base, 0.3, 0.2), NBV_OK);
	for (int i = 0; i < 40; i++) {
		struct base_odom o;
		assert_int_equal(base_read_odom(&d1.base, &o, 100), NBV_OK);
	}
	sim_step_mapper(&d1, &ma);
	(void)rng_next(&ma.rng);
	(void)rng_gauss(&ma.rng); /* leaves a spare */
	assert_true(ma.global.n > 10);
	assert_true(ma.ras.n_free > 100);

	memset(&sa, 0, sizeof sa);
	state_view(&sa, &ma, pa);
	long cl = ckpt_config_text(&cfg, sa.config, sizeof sa.config);
	assert_true(cl > 100);
	sa.config_len = (uint32_t)cl;
	sa.steps = ma.step;
	sa.distance_m = 1.25;
	sa.turned_rad = 3.5;
	sa.t_first_s = 0.02;
	sa.t_last_s = 0.8;
	sa.have_t = true;
	sa.have_truth = true;
	sa.truth_at_scan = sim_true_pose(d1.sim);
	sa.odom_now = sim_odom_pose(d1.sim);
	sa.log_size = 12345;
	sa.log_lines = 3;
	sa.blocked_run = 1;
	sa.blocked_moves = 1;
	sa.ended = true;
	sa.status = NBV_OK;
	sa.exit_code = NBV_EXIT_OK;
	snprintf(sa.end, sizeof sa.end, "low_gain");
	snprintf(sa.message, sizeof sa.message, "mission complete: low_gain");
	sa.n_est = 7;
	sa.n_true = 5;
	sa.n_obs = 3;
	for (unsigned k = 0; k < 3; k++)
		for (unsigned i = 0; i < PATH_CAP; i++)
			pa[k][i] = (struct vec2){0.1 * i + k, -0.2 * i};
	char path[128];
	snprintf(path, sizeof path, "%s/checkpoint", dir);
	uint64_t bytes = 0;
	assert_int_equal(ckpt_save(path, &af, &sa, d1.sim, &bytes), NBV_OK);
	struct stat stt;
	assert_int_equal(stat(path, &stt), 0);
	assert_int_equal((uint64_t)stt.st_size, bytes);

	memset(&sb, 0, sizeof sb);
	state_view(&sb, &mb, pb);
	assert_int_equal(ckpt_load(path, &sb, err, sizeof err), NBV_OK);
	/* configuration and bookkeeping */
	assert_int_equal(sb.config_len, sa.config_len);
	assert_memory_equal(sb.config, sa.config, sa.config_len);
	assert_int_equal(sb.steps, sa.steps);
	assert_true(sb.distance_m == sa.distance_m && sb.turned_rad == sa.turned_rad);
	assert_true(sb.t_first_s == sa.t_first_s && sb.t_last_s == sa.t_last_s);
	assert_true(sb.have_t && sb.have_truth && sb.ended);
	assert_memory_equal(&sb.truth_at_scan, &sa.truth_at_scan, sizeof sa.truth_at_scan);
	assert_memory_equal(&sb.odom_now, &sa.odom_now, sizeof sa.odom_now);
	assert_true(sb.log_size == 12345 && sb.log_lines == 3);
	assert_true(sb.blocked_run == 1 && sb.blocked_moves == 1);
	assert_int_equal(sb.status, sa.status);
	assert_int_equal(sb.exit_code, sa.exit_code);
	assert_string_equal(sb.end, sa.end);
	assert_string_equal(sb.message, sa.message);
	assert_int_equal(sb.n_est, 7);
	assert_int_equal(sb.n_true, 5);
	assert_int_equal(sb.n_obs, 3);
	for (unsigned k = 0; k < 3; k++)
		assert_memory_equal(pb[k], pa[k],
				    sizeof(struct vec2) * (k == 0   ? 7
							   : k == 1 ? 5
								    : 3));
	/* mapper */
	assert_int_equal(mb.step, ma.step);
	assert_memory_equal(&mb.obs_pose, &ma.obs_pose, sizeof ma.obs_pose);
	assert_memory_equal(&mb.pose, &ma.pose, sizeof ma.pose);
	assert_memory_equal(&mb.odom_last, &ma.odom_last, sizeof ma.odom_last);
	assert_true(mb.v_theta_rad == ma.v_theta_rad && mb.v_xy_m == ma.v_xy_m);
	assert_int_equal(mb.n_k, ma.n_k);
	assert_true(mb.a_m == ma.a_m);
	assert_memory_equal(mb.rng.s, ma.rng.s, sizeof ma.rng.s);
	assert_true(mb.rng.spare == ma.rng.spare && mb.rng.has_spare == ma.rng.has_spare);
	assert_int_equal(rng_next(&mb.rng), rng_next(&ma.rng));
	assert_int_equal(mb.global.n, ma.global.n);
	for (uint32_t i = 0; i < ma.global.n; i++)
		assert_memory_equal(&mb.global.pts[i], &ma.global.pts[i], sizeof ma.global.pts[i]);
	struct pmap_point q = ma.global.pts[ma.global.n / 2];
	assert_int_equal(pmap_nearest(&mb.global, q.x, q.y, 0.01, PMAP_NIL, NULL),
			 pmap_nearest(&ma.global, q.x, q.y, 0.01, PMAP_NIL, NULL));
	assert_true(mb.ras.origin_x == ma.ras.origin_x && mb.ras.origin_y == ma.ras.origin_y);
	assert_int_equal(mb.ras.n_free, ma.ras.n_free);
	assert_int_equal(mb.ras.n_occ, ma.ras.n_occ);
	assert_int_equal(mb.ras.bb_x0, ma.ras.bb_x0);
	assert_int_equal(mb.ras.bb_y0, ma.ras.bb_y0);
	assert_int_equal(mb.ras.bb_x1, ma.ras.bb_x1);
	assert_int_equal(mb.ras.bb_y1, ma.ras.bb_y1);
	assert_memory_equal(mb.ras.bits, ma.ras.bits, RASTER_BYTES);
	/* simulator: state equal, and the next scan identical */
	assert_true(sb.sim);
	assert_int_equal(ckpt_apply_sim(&sb, d2.sim), NBV_OK);
	struct pose2 t1 = sim_true_pose(d1.sim), t2 = sim_true_pose(d2.sim);
	assert_memory_equal(&t1, &t2, sizeof t1);
	struct pose2 o1 = sim_odom_pose(d1.sim), o2 = sim_odom_pose(d2.sim);
	assert_memory_equal(&o1, &o2, sizeof o1);
	assert_true(sim_time_s(d1.sim) == sim_time_s(d2.sim));
	assert_int_equal(sim_steps(d1.sim), sim_steps(d2.sim));
	assert_int_equal(sim_scans_taken(d1.sim), sim_scans_taken(d2.sim));
	assert_true(sim_coverage_fraction(d1.sim) > 0.0);
	assert_true(sim_coverage_fraction(d1.sim) == sim_coverage_fraction(d2.sim));
	static struct scan s1, s2;
	assert_int_equal(base_enable(&d2.base), NBV_OK);
	struct base_odom ob1, ob2;
	assert_int_equal(base_read_odom(&d1.base, &ob1, 100), NBV_OK);
	assert_int_equal(base_read_odom(&d2.base, &ob2, 100), NBV_OK);
	assert_true(ob1.pose.x == ob2.pose.x && ob1.pose.theta == ob2.pose.theta);
	assert_int_equal(scanner_read(&d1.scanner, &s1, 1000), NBV_OK);
	assert_int_equal(scanner_read(&d2.scanner, &s2, 1000), NBV_OK);
	assert_int_equal(s1.n_beams, s2.n_beams);
	assert_memory_equal(s1.range_m, s2.range_m, sizeof(double) * s1.n_beams);
	/* rebase: a new odometry frame keeps the relative motion since the last scan */
	struct pose2 before = pose_between(mb.odom_last, sb.odom_now);
	struct pose2 now = {5, -3, 1};
	ckpt_rebase_odom(&sb, now);
	struct pose2 after = pose_between(mb.odom_last, now);
	assert_true(fabs(after.x - before.x) < 1e-9 && fabs(after.y - before.y) < 1e-9);
	assert_true(fabs(geom_angle_diff(after.theta, before.theta)) < 1e-9);
	dev_close(&d1);
	dev_close(&d2);
}

/* Truncations and byte flips of a real checkpoint are all rejected, with a reason. */
static void test_corrupt(void **state)
{
	(void)state;
	static struct nbv_config cfg;
	mission_mapper(&cfg, &ma);
	mission_mapper(&cfg, &mb);
	char path[128], bad[128], err[512];
	snprintf(path, sizeof path, "%s/small.ckpt", dir);
	snprintf(bad, sizeof bad, "%s/bad.ckpt", dir);
	memset(&sa, 0, sizeof sa);
	state_view(&sa, &ma, pa);
	sa.config_len = (uint32_t)snprintf(sa.config, sizeof sa.config, "step_limit = 6\n");
	for (int i = 0; i < 20; i++)
		assert_true(pmap_add(&ma.global, 0.1 * i, 1.0, 0.01) >= 0);
	raster_set(&ma.ras, 500, 500, RASTER_FREE);
	raster_set(&ma.ras, 501, 500, RASTER_OCCUPIED);
	sa.n_est = 2;
	assert_int_equal(ckpt_save(path, &af, &sa, NULL, NULL), NBV_OK);
	size_t n = slurp(path, img, sizeof img);
	assert_true(n > CKPT_HEADER + RASTER_BYTES);
	memset(&sb, 0, sizeof sb);
	state_view(&sb, &mb, pb);
	assert_int_equal(ckpt_parse(img, n, &sb, err, sizeof err), NBV_OK);
	assert_int_equal(mb.global.n, 20);
	/* every truncation (the raster's middle sampled: about 260 lengths of the 1 MiB) */
	size_t mid_step = n / 263u | 1u, flip_step = n / 69u | 1u;
	for (size_t len = 0; len < n; len += len < 2048 || len > n - 2048 ? 1u : mid_step) {
		err[0] = '\0';
		assert_int_equal(ckpt_parse(img, len, &sb, err, sizeof err), NBV_EPARSE);
		assert_true(err[0] != '\0');
	}
	/* a flipped byte anywhere (sampled: each parse CRCs the whole 1 MiB): the CRC or
	 * the header check catches it */
	for (size_t at = 0; at < n; at += at < 64 ? 1u : at < 4096 ? 37u : flip_step) {
		img[at] ^= 0x20;
		err[0] = '\0';
		assert_int_equal(ckpt_parse(img, n, &sb, err, sizeof err), NBV_EPARSE);
		assert_true(err[0] != '\0');
		img[at] ^= 0x20;
	}
	/* an extra byte: length mismatch; a file of garbage; a missing file */
	assert_int_equal(ckpt_parse(img, n + 1, &sb, err, sizeof err), NBV_EPARSE);
	assert_non_null(strstr(err, "length"));
	memcpy(img, "NOTACKPT", 8);
	assert_int_equal(ckpt_parse(img, n, &sb, err, sizeof err), NBV_EPARSE);
	assert_non_null(strstr(err, "magic"));
	spit(bad, "hello\n", 6);
	assert_int_equal(ckpt_load(bad, &sb, err, sizeof err), NBV_EPARSE);
	snprintf(bad, sizeof bad, "%s/none.ckpt", dir);
	assert_int_equal(ckpt_load(bad, &sb, err, sizeof err), NBV_ENOENT);
	/* a FIFO by the checkpoint's name: refused at once (no writer would block the open
	 * forever), with the reason; also for --resume on its directory */
	char fifo_dir[160], fifo[200];
	snprintf(fifo_dir, sizeof fifo_dir, "%s/fifo_run", dir);
	assert_int_equal(mkdir(fifo_dir, 0700), 0);
	snprintf(fifo, sizeof fifo, "%s/%s", fifo_dir, CKPT_NAME);
	assert_int_equal(mkfifo(fifo, 0600), 0);
	assert_int_equal(ckpt_load(fifo, &sb, err, sizeof err), NBV_EPARSE);
	assert_non_null(strstr(err, "not a regular file"));
	static struct nbv_config rcfg;
	assert_int_equal(ckpt_resume_config(fifo_dir, &rcfg, err, sizeof err), NBV_EPARSE);
	assert_non_null(strstr(err, "not a regular file"));
	remove(fifo);
	rmdir(fifo_dir);
	/* a checkpoint whose map cell does not match the configuration */
	struct mapper_params prm = ma.prm;
	prm.pmap_cell_m = 0.5;
	assert_int_equal(mapper_init(&mb, &prm, (struct pose2){0, 0, 0}), NBV_OK);
	n = slurp(path, img, sizeof img);
	assert_int_equal(ckpt_parse(img, n, &sb, err, sizeof err), NBV_EPARSE);
	assert_non_null(strstr(err, "map cell"));
}

/* ---- crash test --------------------------------------------------------------------- */

/* Every line whole JSON; returns the number of lines (-1 on a torn or bad line). */
static long check_jsonl(const char *path)
{
	size_t n = slurp(path, fbuf, sizeof fbuf - 1);
	fbuf[n] = '\0';
	if (n == 0)
		return 0;
	if (fbuf[n - 1] != '\n')
		return -1;
	long lines = 0;
	size_t s = 0;
	for (size_t i = 0; i < n; i++) {
		if (fbuf[i] != '\n')
			continue;
		if (!json_check(fbuf + s, i - s))
			return -1;
		lines++;
		s = i + 1;
	}
	return lines;
}

/* map.txt: the header, "# points: N", then N lines of three numbers. */
static bool check_map_txt(const char *path)
{
	size_t n = slurp(path, fbuf, sizeof fbuf - 1);
	if (n == 0)
		return access(path, F_OK) != 0; /* absent is fine, empty is torn */
	fbuf[n] = '\0';
	if (strncmp(fbuf, "# nbvmap map v1\n", 16) != 0 || fbuf[n - 1] != '\n')
		return false;
	const char *p = strstr(fbuf, "# points: ");
	if (!p)
		return false;
	long want = strtol(p + 10, NULL, 10), got = 0;
	for (char *line = fbuf; *line; line = strchr(line, '\n') + 1) {
		if (*line != '#') {
			char *e;
			for (int k = 0; k < 3; k++) {
				(void)strtod(line, &e);
				if (e == line)
					return false;
				line = e;
			}
			if (*line != '\n')
				return false;
			got++;
		}
	}
	return got == want;
}

static bool check_checkpoint(const char *d)
{
	static struct nbv_config cfg;
	char path[160], err[512];
	snprintf(path, sizeof path, "%s/checkpoint", d);
	if (access(path, F_OK) != 0)
		return true;
	mission_mapper(&cfg, &mb);
	memset(&sb, 0, sizeof sb);
	static struct vec2 big[3][16384];
	sb.mp = &mb;
	sb.est = big[0];
	sb.tru = big[1];
	sb.obs = big[2];
	sb.path_cap = 16384;
	sb.seen = seen;
	int rc = ckpt_load(path, &sb, err, sizeof err);
	if (rc != NBV_OK)
		print_error("%s\n", err);
	return rc == NBV_OK;
}

static int run_wait(const char *args)
{
	char cmd[1024];
	snprintf(cmd, sizeof cmd, "'%s' explore %s >/dev/null 2>>'%s/err.txt'", prog, args, dir);
	int st = system(cmd);
	assert_true(WIFEXITED(st));
	return WEXITSTATUS(st);
}

/* Start nbvmap explore with args; SIGKILL it when run.jsonl has `lines` lines or after
 * delay_us, whichever comes first. Returns true if it was killed (not finished). */
static bool run_kill(const char *out, const char *args, long lines, long delay_us)
{
	char jsonl[160];
	snprintf(jsonl, sizeof jsonl, "%s/run.jsonl", out);
	pid_t pid = fork();
	assert_true(pid >= 0);
	if (pid == 0) {
		char cmd[1024];
		snprintf(cmd, sizeof cmd, "exec '%s' explore %s >/dev/null 2>/dev/null", prog,
			 args);
		execl("/bin/sh", "sh", "-c", cmd, (char *)NULL);
		_exit(127);
	}
	struct timespec t0;
	clock_gettime(CLOCK_MONOTONIC, &t0);
	for (int it = 0; it < 200000; it++) { /* bounded: 200000 x 50 us = 10 s */
		int st;
		if (waitpid(pid, &st, WNOHANG) == pid)
			return false;
		struct timespec t;
		clock_gettime(CLOCK_MONOTONIC, &t);
		long el = (t.tv_sec - t0.tv_sec) * 1000000L + (t.tv_nsec - t0.tv_nsec) / 1000L;
		long nl = 0;
		size_t n = slurp(jsonl, fbuf, sizeof fbuf);
		for (size_t i = 0; i < n; i++)
			nl += fbuf[i] == '\n';
		if (el >= delay_us || nl >= lines)
			break;
		usleep(50);
	}
	kill(pid, SIGKILL);
	int st;
	assert_int_equal(waitpid(pid, &st, 0), pid);
	return WIFSIGNALED(st);
}

static double json_num(const char *path, const char *key)
{
	size_t n = slurp(path, fbuf, sizeof fbuf);
	assert_true(n > 0 && json_check(fbuf, n));
	size_t vl;
	const char *v = json_find_key(fbuf, n, "truth", &vl);
	assert_non_null(v);
	const char *k = json_find_key(v, vl, key, &vl);
	assert_non_null(k);
	return strtod(k, NULL);
}

static void test_kill_resume(void **state)
{
	(void)state;
	if (access(prog, X_OK) != 0) {
		print_error("%s not built\n", prog);
		fail();
	}
	char ref[128], out[128], args[512], f[192];
	snprintf(ref, sizeof ref, "%s/ref", dir);
	snprintf(out, sizeof out, "%s/crash", dir);
	snprintf(args, sizeof args, "%s --out '%s'", MISSION_ARGS, ref);
	assert_int_equal(run_wait(args), NBV_EXIT_OK);
	snprintf(f, sizeof f, "%s/summary.json", ref);
	double cov_ref = json_num(f, "coverage"), rms_ref = json_num(f, "map_err_rms_m");
	assert_true(cov_ref > 0.3);

	/* resume without a checkpoint: exit 2 with a reason */
	snprintf(args, sizeof args, "--resume '%s/nothing'", dir);
	assert_int_equal(run_wait(args), NBV_EXIT_USAGE);

	struct rng r;
	rng_seed(&r, 8);
	unsigned kills = 0;
	for (int attempt = 0; attempt < 40 && kills < 6; attempt++) {
		snprintf(f, sizeof f, "%s/checkpoint", out);
		bool have = access(f, F_OK) == 0;
		if (have)
			snprintf(args, sizeof args, "--resume '%s' --quiet", out);
		else /* a run killed before its first checkpoint left run.jsonl: replace it */
			snprintf(args, sizeof args, "%s --overwrite --out '%s'", MISSION_ARGS, out);
		long lines = 1 + (long)rng_below(&r, 8);
		long delay = (long)rng_below(&r, 120000);
		bool killed = run_kill(out, args, attempt % 2 ? lines : 1000,
				       attempt % 2 ? 10000000L : delay);
		kills += killed;
		/* at every stop: no torn file */
		snprintf(f, sizeof f, "%s/run.jsonl", out);
		assert_true(check_jsonl(f) >= 0);
		snprintf(f, sizeof f, "%s/map.txt", out);
		assert_true(check_map_txt(f));
		assert_true(check_checkpoint(out));
		snprintf(f, sizeof f, "%s/summary.json", out);
		size_t sn = slurp(f, fbuf, sizeof fbuf);
		assert_true(sn == 0 || json_check(fbuf, sn));
		if (!killed) {
			/* finished by itself: start over (a fresh run) to get more kill points */
			char cmd[200];
			snprintf(cmd, sizeof cmd, "rm -rf '%s'", out);
			assert_int_equal(system(cmd), 0);
		}
	}
	assert_true(kills >= 3);
	/* resume until done */
	snprintf(f, sizeof f, "%s/checkpoint", out);
	if (access(f, F_OK) == 0)
		snprintf(args, sizeof args, "--resume '%s' --quiet", out);
	else /* killed before the first checkpoint: the directory is refused without --overwrite */
		snprintf(args, sizeof args, "%s --overwrite --out '%s'", MISSION_ARGS, out);
	assert_int_equal(run_wait(args), NBV_EXIT_OK);
	snprintf(f, sizeof f, "%s/summary.json", out);
	double cov = json_num(f, "coverage"), rms = json_num(f, "map_err_rms_m");
	print_message("coverage %.4f (uninterrupted %.4f), map rms %.4f m (%.4f m), %u kills\n",
		      cov, cov_ref, rms, rms_ref, kills);
	assert_true(fabs(cov - cov_ref) <= 0.02);
	assert_true(fabs(rms - rms_ref) <= 0.005);
	/* run.jsonl: whole lines, every step logged, ends with the end record */
	snprintf(f, sizeof f, "%s/run.jsonl", out);
	long nl = check_jsonl(f);
	assert_true(nl >= 8);
	assert_non_null(strstr(fbuf, "\"step\":5,"));
	size_t n = strlen(fbuf);
	assert_true(n > 2);
	const char *last = fbuf + n - 2;
	while (last > fbuf && last[-1] != '\n')
		last--;
	assert_non_null(strstr(last, "\"type\":\"end\""));
	snprintf(f, sizeof f, "%s/map.txt", out);
	assert_true(check_map_txt(f));
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_roundtrip),
		cmocka_unit_test(test_corrupt),
		cmocka_unit_test(test_kill_resume),
	};
	return cmocka_run_group_tests(tests, setup, teardown);
}
