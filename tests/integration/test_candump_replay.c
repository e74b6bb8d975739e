/*
 * "vcan replay" without a kernel: the Robuter driver drives the emulator on the
 * in-process bus while every frame is recorded in candump format; the recording is
 * replayed through the candump transport into a listen-only driver, which must
 * reconstruct the same odometry, close to the emulator's true motion. The committed log
 * tests/data/robuter_drive.log (made by this file with NBV_WRITE_CAN_LOG=1) is replayed
 * the same way, by the library and by `nbvmap base replay`, against its committed
 * odometry tests/data/robuter_drive.odom.
 *
 * The recorded drive (50 Hz SYNC, default configuration): bring-up, 1.5 s straight at
 * 0.4 m/s, 1.5 s turn in place at 1 rad/s, 1.5 s arc at 0.3 m/s and 0.5 rad/s, then a
 * controlled stop.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"
#include "drivers/robuter.h"
#include "tests/support/can_harness.h"

#define LOG_PATH    "tests/data/robuter_drive.log"
#define ODOM_PATH   "tests/data/robuter_drive.odom"
#define LOG_T0_S    1765700000.0 /* absolute-looking log time at virtual t = 0 */
#define MAX_SAMPLES 1000u

struct traj {
	double t[MAX_SAMPLES];
	struct pose2 p[MAX_SAMPLES];
	unsigned n;
	struct pose2 truth; /* emulator truth at the end */
};

static struct can_harness H;
static struct robuter R;
static struct traj live, replayed, committed;

static double log_clock(void *user)
{
	return LOG_T0_S + ((struct can_harness *)user)->t_s;
}

static void record(struct traj *tr, const struct base_odom *o)
{
	if (tr->n < MAX_SAMPLES) {
		tr->t[tr->n] = o->t_s;
		tr->p[tr->n] = o->pose;
		tr->n++;
	}
}

/* Drive the scenario, recording the controller's view of the bus into fp. */
static void make_recording(FILE *fp, struct traj *tr)
{
	can_harness_init(&H, NULL);
	struct candump_writer w;
	assert_int_equal(candump_writer_init_fp(&w, fp, "can0"), NBV_OK);
	struct candump_tee tee;
	struct canlink l = candump_tee_link(&tee, H.ctrl, &w, log_clock, &H);
	assert_int_equal(robuter_init(&R, l, &H.cfg, can_harness_clock, &H), NBV_OK);
	struct base b = robuter_base(&R);
	assert_int_equal(base_enable(&b), NBV_OK);
	memset(tr, 0, sizeof *tr);
	static const struct {
		double v, w;
		unsigned cycles;
	} seg[] = {{0, 0, 2}, {0.4, 0, 75}, {0, 1.0, 75}, {0.3, 0.5, 75}};
	struct base_odom o;
	for (size_t s = 0; s < sizeof seg / sizeof seg[0]; s++) {
		assert_int_equal(base_set_velocity(&b, seg[s].v, seg[s].w), NBV_OK);
		for (unsigned k = 0; k < seg[s].cycles; k++) {
			assert_int_equal(base_read_odom(&b, &o, 200), NBV_OK);
			record(tr, &o);
			if (s == 0 && k == 0)
				H.truth = pose_identity(); /* the odometry's reference */
		}
	}
	/* Controlled stop, sampled like the mission would. */
	assert_int_equal(base_set_velocity(&b, 0, 0), NBV_OK);
	for (unsigned k = 0; k < 40; k++) {
		assert_int_equal(base_read_odom(&b, &o, 200), NBV_OK);
		record(tr, &o);
	}
	assert_true(fabs(o.v_mps) < 1e-3 && fabs(o.omega_radps) < 1e-3);
	tr->truth = H.truth;
	assert_int_equal(candump_writer_close(&w), NBV_OK);
	can_harness_destroy(&H);
}

/* Replay a log through the candump transport into a listen-only driver. */
static int replay(FILE *fp, enum candump_mode mode, struct traj *tr)
{
	static struct candump_reader rd;
	assert_int_equal(candump_reader_init_fp(&rd, fp, mode), NBV_OK);
	struct robuter_config c;
	robuter_default_config(&c);
	c.listen_only = true;
	static struct robuter r;
	assert_int_equal(robuter_init(&r, candump_reader_link(&rd), &c, candump_reader_clock, &rd),
			 NBV_OK);
	struct base b = robuter_base(&r);
	assert_int_equal(base_enable(&b), NBV_ESTATE); /* a recording cannot be commanded */
	assert_int_equal(base_set_velocity(&b, 1, 0), NBV_ESTATE);
	memset(tr, 0, sizeof *tr);
	struct base_odom o;
	int rc;
	for (unsigned k = 0; k < 2 * MAX_SAMPLES; k++) {
		rc = base_read_odom(&b, &o, 10000);
		if (rc)
			break;
		record(tr, &o);
	}
	if (rc != NBV_ECLOSED)
		print_error("replay ended with %d after %u samples: %s\n", rc, tr->n,
			    base_last_error(&b));
	struct base_status st;
	base_status(&b, &st);
	assert_false(st.fault);
	if (!strstr(st.text, "L:operation enabled R:operation enabled"))
		print_error("status: %s\n", st.text);
	assert_non_null(strstr(st.text, "L:operation enabled R:operation enabled"));
	return rc;
}

/* Same samples: times relative to each one's first sample, poses. */
static void same_traj(const struct traj *a, const struct traj *b)
{
	assert_int_equal(a->n, b->n);
	double dt_offset = a->n ? a->t[0] - b->t[0] : 0;
	for (unsigned i = 0; i < a->n; i++) {
		if (fabs(a->t[i] - (b->t[i] + dt_offset)) > 2e-6 ||
		    fabs(a->p[i].x - b->p[i].x) > 1e-6 || fabs(a->p[i].y - b->p[i].y) > 1e-6 ||
		    fabs(geom_angle_diff(a->p[i].theta, b->p[i].theta)) > 1e-6)
			print_error("sample %u: %.6f (%.6f %.6f %.6f) vs %.6f (%.6f %.6f %.6f)\n",
				    i, a->t[i], a->p[i].x, a->p[i].y, a->p[i].theta, b->t[i],
				    b->p[i].x, b->p[i].y, b->p[i].theta);
		assert_true(fabs(a->t[i] - (b->t[i] + dt_offset)) <= 2e-6);
		assert_true(fabs(a->p[i].x - b->p[i].x) <= 1e-6);
		assert_true(fabs(a->p[i].y - b->p[i].y) <= 1e-6);
		assert_true(fabs(geom_angle_diff(a->p[i].theta, b->p[i].theta)) <= 1e-6);
	}
}

static void near_truth(struct pose2 p, struct pose2 truth)
{
	assert_true(fabs(p.x - truth.x) < 0.003 && fabs(p.y - truth.y) < 0.003);
	assert_true(fabs(geom_angle_diff(p.theta, truth.theta)) < 0.003);
}

static void write_odom(const char *path, const struct traj *tr)
{
	FILE *fp = fopen(path, "w");
	assert_non_null(fp);
	fprintf(fp, "# Odometry of the recorded drive in robuter_drive.log (t x y theta, t from\n"
		    "# the first sample), as the live driver computed it.\n");
	fprintf(fp, "# truth %.6f %.6f %.6f\n", tr->truth.x, tr->truth.y, tr->truth.theta);
	for (unsigned i = 0; i < tr->n; i++)
		fprintf(fp, "%.6f %.6f %.6f %.6f\n", tr->t[i] - tr->t[0], tr->p[i].x, tr->p[i].y,
			tr->p[i].theta);
	assert_int_equal(fclose(fp), 0);
}

static void read_odom_file(const char *path, struct traj *tr)
{
	FILE *fp = fopen(path, "r");
	if (!fp)
		print_error("cannot open %s (run the tests from the repository root)\n", path);
	assert_non_null(fp);
	memset(tr, 0, sizeof *tr);
	char line[256];
	while (fgets(line, sizeof line, fp)) {
		double t, x, y, th;
		if (sscanf(line, "# truth %lf %lf %lf", &x, &y, &th) == 3)
			tr->truth = pose_make(x, y, th);
		if (line[0] == '#')
			continue;
		assert_int_equal(sscanf(line, "%lf %lf %lf %lf", &t, &x, &y, &th), 4);
		assert_true(tr->n < MAX_SAMPLES);
		tr->t[tr->n] = t;
		tr->p[tr->n] = pose_make(x, y, th);
		tr->n++;
	}
	fclose(fp);
}

static void test_record_and_replay(void **state)
{
	(void)state;
	FILE *fp = tmpfile();
	assert_non_null(fp);
	make_recording(fp, &live);
	assert_true(live.n > 250);
	near_truth(live.p[live.n - 1], live.truth);
	/* The known trajectory: ~0.5 m straight (0.4 m/s after a 1 m/s^2 ramp), +1.5 rad, then an
	 * arc. */
	print_message("after the straight: x %.4f y %.6f\n", live.p[76].x, live.p[76].y);
	assert_true(live.p[76].x > 0.45 && live.p[76].x < 0.56 && fabs(live.p[76].y) < 1e-3);
	rewind(fp);
	assert_int_equal(replay(fp, CANDUMP_STRICT, &replayed), NBV_ECLOSED);
	same_traj(&replayed, &live);
	near_truth(replayed.p[replayed.n - 1], live.truth);
	fclose(fp);
	if (getenv("NBV_WRITE_CAN_LOG")) {
		FILE *out = fopen(LOG_PATH, "w");
		assert_non_null(out);
		make_recording(out, &live);
		write_odom(ODOM_PATH, &live);
	}
}

static void test_committed_log(void **state)
{
	(void)state;
	read_odom_file(ODOM_PATH, &committed);
	assert_true(committed.n > 250);
	for (int m = 0; m < 2; m++) {
		FILE *fp = fopen(LOG_PATH, "r");
		assert_non_null(fp);
		assert_int_equal(replay(fp, m ? CANDUMP_STRICT : CANDUMP_COMPAT, &replayed),
				 NBV_ECLOSED);
		fclose(fp);
		same_traj(&replayed, &committed);
		near_truth(replayed.p[replayed.n - 1], committed.truth);
	}
}

static void test_cli_replay(void **state)
{
	(void)state;
	const char *build = getenv("NBV_BUILD");
	char cmd[512], out[] = "/tmp/nbv_replay_XXXXXX";
	int fd = mkstemp(out);
	assert_true(fd >= 0);
	snprintf(cmd, sizeof cmd,
		 "%s/nbvmap base replay --candump " LOG_PATH " --out %s --print-every 0 >/dev/null",
		 build ? build : "build", out);
	int rc = system(cmd);
	assert_int_equal(rc, 0);
	static struct traj cli;
	read_odom_file(out, &cli);
	read_odom_file(ODOM_PATH, &committed);
	same_traj(&cli, &committed);
	/* A missing log is a device failure (exit 3), not a crash or a pass. */
	snprintf(cmd, sizeof cmd,
		 "%s/nbvmap base replay --candump /nonexistent.log --out %s "
		 "2>/dev/null",
		 build ? build : "build", out);
	rc = system(cmd);
	assert_true(WIFEXITED(rc) && WEXITSTATUS(rc) == 3);
	remove(out);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_record_and_replay),
		cmocka_unit_test(test_committed_log),
		cmocka_unit_test(test_cli_replay),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
