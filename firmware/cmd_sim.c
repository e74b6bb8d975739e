/* `nbvmap sim`: serve the wire-level emulators for a world (see cmd_sim.h). */
#include "firmware/cmd_sim.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "core/nbv_err.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/devices.h"
#include "sim/sim.h"
#include "sim/wire.h"
#include "sim/world.h"

#define SIM_ARGS_MAX  256 /* command-line words accepted */
#define SIM_POLL_MS   100 /* how often the loop looks at signals and the clock */
#define SIM_MAX_SPEED 64.0

static volatile sig_atomic_t sim_stop;

static void on_signal(int sig)
{
	(void)sig;
	sim_stop = 1;
}

static void usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap sim [--world NAME|FILE] [explore options] [--duration S]\n"
		"                  [--speedup X] [--dev_baud B] [--no_power_on]\n"
		"\n"
		"Serves a simulated LMS 2xx on a pty and two CiA 402 drives behind an slcan\n"
		"adapter on a second pty, moving in the world. Prints the device paths:\n"
		"    lms /dev/pts/N\n"
		"    can slcan:/dev/pts/M\n"
		"then runs until SIGINT/SIGTERM, end of stdin, or --duration S.\n"
		"\n"
		"  --duration S      run S seconds (stdin is then not watched); 0: no limit\n"
		"  --speedup X       compress the LMS emulator's clocks (tests; 1 = real time);\n"
		"                    alias --lms-speedup\n"
		"  --dev_baud B      the scanner's line rate at start (9600, as after power-on;\n"
		"                    as lms emulate); alias --lms-baud\n"
		"  --no_power_on     no power-on telegram at start\n"
		"  explore options   world, start, seed, r_max_m, sim_* (noise, odometry error),\n"
		"                    can_left_node, can_right_node, wheel_radius_m, track_m,\n"
		"                    --config FILE: see `nbvmap explore --help`\n");
}

static int number(const char *s, double *out)
{
	char *end;
	errno = 0;
	double v = strtod(s, &end);
	if (errno || end == s || *end || !isfinite(v))
		return NBV_EPARSE;
	*out = v;
	return NBV_OK;
}

static double mono_s(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int cmd_sim(int argc, char **argv)
{
	static struct nbv_config cfg;
	static char *rest[SIM_ARGS_MAX + 1];
	double duration_s = 0.0, speedup = 1.0, baud = 9600;
	int power_on = 1, nrest = 0;
	if (argc > SIM_ARGS_MAX) {
		fprintf(stderr, "nbvmap sim: too many arguments\n");
		return NBV_EXIT_USAGE;
	}
	rest[nrest++] = argv[0];
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		/* the spellings of `lms emulate`; the older --lms-* ones are aliases */
		double *dst = cmd_opt(a, "duration", NULL)           ? &duration_s
			      : cmd_opt(a, "speedup", "lms_speedup") ? &speedup
			      : cmd_opt(a, "dev_baud", "lms_baud")   ? &baud
								     : NULL;
		if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
			usage(stdout);
			return NBV_EXIT_OK;
		} else if (cmd_opt(a, "no_power_on", NULL)) {
			power_on = 0;
		} else if (dst) {
			if (i + 1 >= argc || number(argv[i + 1], dst) != NBV_OK) {
				fprintf(stderr, "nbvmap sim: %s needs a number\n", a);
				return NBV_EXIT_USAGE;
			}
			i++;
		} else {
			rest[nrest++] = argv[i];
		}
	}
	rest[nrest] = NULL;
	if (duration_s < 0 || speedup < 1.0 || speedup > SIM_MAX_SPEED ||
	    (baud != 9600 && baud != 19200 && baud != 38400 && baud != 500000)) {
		fprintf(stderr,
			"nbvmap sim: --duration >= 0, --speedup in [1, %g], "
			"--dev_baud one of 9600 19200 38400 500000\n",
			SIM_MAX_SPEED);
		return NBV_EXIT_USAGE;
	}
	struct cfg_cli cli;
	char err[CFG_ERR_MAX];
	int rc = cfg_parse_args(&cfg, &cli, nrest, rest, err, sizeof err);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap sim: %s\n", err);
		return NBV_EXIT_USAGE;
	}
	if (cli.help) {
		usage(stdout);
		return NBV_EXIT_OK;
	}
	char path[DEV_PATH_MAX];
	rc = dev_resolve_world(cfg.world, path, sizeof path, err, sizeof err);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap sim: %s\n", err);
		return NBV_EXIT_USAGE;
	}
	struct sim_world *w = NULL;
	struct sim_diag diag;
	memset(&diag, 0, sizeof diag);
	if (sim_world_load(path, &w, &diag) != NBV_OK) {
		char text[512];
		fprintf(stderr, "nbvmap sim: world %s: %s\n", path,
			sim_diag_format(&diag, text, sizeof text));
		return NBV_EXIT_USAGE;
	}
	struct sim_wire_params wp;
	sim_wire_params_default(&wp);
	dev_sim_config(&cfg, &wp.sim);
	wp.lms_initial_baud = (unsigned)baud;
	wp.lms_power_on = power_on;
	wp.lms_speedup = speedup;
	wp.node_left = (uint8_t)cfg.can_left_node;
	wp.node_right = (uint8_t)cfg.can_right_node;
	wp.wheel_radius_m = cfg.wheel_radius_m;
	wp.track_m = cfg.track_m;

	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = on_signal;
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
	/* The emulator threads inherit this mask: the signals come to this thread. */
	sigset_t sigs, old;
	sigemptyset(&sigs);
	sigaddset(&sigs, SIGINT);
	sigaddset(&sigs, SIGTERM);
	pthread_sigmask(SIG_BLOCK, &sigs, &old);
	struct sim_wire *sw = NULL;
	rc = sim_wire_start(w, &wp, &sw, err, sizeof err);
	pthread_sigmask(SIG_SETMASK, &old, NULL);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap sim: %s\n", err);
		sim_world_free(w);
		return rc == NBV_EINVAL ? NBV_EXIT_USAGE : NBV_EXIT_ERROR;
	}
	printf("lms %s\ncan slcan:%s\n", sim_wire_lms_path(sw), sim_wire_can_path(sw));
	fflush(stdout);
	fprintf(stderr, "nbvmap sim: world %s (%s), start %.2f %.2f %.0f deg\n", w->name, path,
		sim_wire_sim(sw) ? sim_true_pose(sim_wire_sim(sw)).x : 0.0,
		sim_wire_sim(sw) ? sim_true_pose(sim_wire_sim(sw)).y : 0.0,
		sim_wire_sim(sw) ? sim_true_pose(sim_wire_sim(sw)).theta * 180.0 / M_PI : 0.0);

	double t_end = duration_s > 0 ? mono_s() + duration_s : INFINITY;
	bool watch_stdin = !(duration_s > 0);
	const char *why = "signal";
	/* Bounded by the signal, stdin or the clock; each turn waits SIM_POLL_MS. */
	while (!sim_stop) {
		if (mono_s() >= t_end) {
			why = "duration";
			break;
		}
		struct pollfd p = {.fd = STDIN_FILENO, .events = POLLIN};
		int pr = poll(watch_stdin ? &p : NULL, watch_stdin ? 1u : 0u, SIM_POLL_MS);
		if (pr > 0 && (p.revents & (POLLIN | POLLHUP | POLLERR))) {
			char buf[256];
			ssize_t n = read(STDIN_FILENO, buf, sizeof buf);
			if (n <= 0) {
				why = "end of stdin";
				break;
			}
		}
	}
	struct sim_wire_truth t;
	sim_wire_truth(sw, &t);
	fprintf(stderr,
		"nbvmap sim: stopped (%s): true pose %.3f %.3f %.1f deg, coverage %.1f %% "
		"(%u scans at rest, %u moving), %u collisions, %.1f s simulated\n",
		why, t.pose.x, t.pose.y, t.pose.theta * 180.0 / M_PI, 100.0 * t.coverage,
		t.scans_at_rest, t.scans_moving, t.collisions, t.t_s);
	sim_wire_stop(sw);
	sim_world_free(w);
	return NBV_EXIT_OK;
}
