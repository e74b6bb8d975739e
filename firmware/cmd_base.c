/*
 * `nbvmap base status|drive|replay` (see firmware/cmd_base.h): the Robuter driver
 * (drivers/robuter.h) on a transport chosen by a spec string, for bring-up on the robot,
 * a guarded test drive, and odometry reconstruction from a recorded bus.
 */
#include "firmware/cmd_base.h"

#include <errno.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/nbv_err.h"
#include "drivers/candump.h"
#include "drivers/canlink.h"
#include "drivers/robuter.h"
#include "firmware/cmd.h"
#include "firmware/config.h"
#include "firmware/hwdev.h"

/* Guard rails of the test drive (a person stands next to the robot). */
#define BASE_DRIVE_MAX_MPS   0.5
#define BASE_DRIVE_MAX_RADPS 1.0
#define BASE_DRIVE_MAX_S     30.0
#define BASE_REPLAY_IDLE_MS  1000u  /* live replay ends after this long without a cycle */
#define BASE_REPLAY_START_MS 30000u /* ... and waits this long for the first (canplayer) */

static volatile sig_atomic_t stop_requested;

static void on_signal(int sig)
{
	(void)sig;
	stop_requested = 1;
}

static void install_signals(void)
{
	struct sigaction sa;
	memset(&sa, 0, sizeof sa);
	sa.sa_handler = on_signal;
	sigemptyset(&sa.sa_mask);
	sigaction(SIGINT, &sa, NULL);
	sigaction(SIGTERM, &sa, NULL);
}

static void usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap base status [--can SPEC] [--record FILE] [options]\n"
		"       nbvmap base drive  [--can SPEC] [--v MPS] [--omega RADPS] [--duration S]\n"
		"                          [--record FILE] [options]\n"
		"       nbvmap base replay (--candump FILE | --can SPEC) [--out FILE] [--strict]\n"
		"                          [--print-every N] [options]\n"
		"\n"
		"  --can SPEC          socketcan:IFACE | slcan:DEV[@BITRATE] | candump:FILE\n"
		"                      (default socketcan:can0; slcan default 500000 bit/s)\n"
		"  --record FILE       write every frame sent and received (candump -l format)\n"
		"  --candump FILE      replay: read this candump log (same as --can candump:FILE)\n"
		"  --strict            replay: any malformed log line is an error\n"
		"  --iface NAME        replay: only frames logged on NAME (candump -l any logs)\n"
		"  --out FILE          replay: trajectory file 't x y theta' (default "
		"odom_replay.txt)\n"
		"  --print-every N     replay: print every N-th sample (default 10; 0 = summary "
		"only)\n"
		"  --v MPS --omega RADPS --duration S   drive: command (limits %.1f m/s, %.1f "
		"rad/s,\n"
		"                      %.0f s); Ctrl-C quick-stops\n"
		"  --config FILE       read the [can] section of an nbvmap configuration file\n"
		"  --left-node N --right-node N --controller-node N      (1, 2, 5)\n"
		"  --wheel-radius M --track M --cpr COUNTS --gear RATIO  (0.12, 0.60, 8024, 1)\n"
		"  --sign-left S --sign-right S --vel-unit CPS           (+1, -1, 1)\n"
		"  --sync-hz HZ --stale-cycles N --no-pdo-config         (50, 5)\n"
		"  --sdo-timeout-ms MS --hb-timeout-ms MS                (100, 300: a drive\n"
		"                      silent this long quick-stops the base)\n"
		"  --drive-hb-timeout-ms MS  the drives quick-stop when the controller is silent\n"
		"                      this long (0x1016; 250)\n"
		"  --hb-period-ms MS --drive-hb-period-ms MS   heartbeat producer times of the\n"
		"                      controller and the drives (0x1017; 100, 100)\n"
		"  --rt-cycle-prio N   drive: SCHED_FIFO priority of the cycling thread (0 = "
		"normal\n"
		"                      scheduling; the robot's configuration: 80)\n"
		"  Every option also takes its configuration key's name, dashes or underscores\n"
		"  (--can_left_node, --wheel_radius_m, ...); the command line overrides "
		"--config.\n",
		BASE_DRIVE_MAX_MPS, BASE_DRIVE_MAX_RADPS, BASE_DRIVE_MAX_S);
}

struct base_opts {
	const char *can;
	const char *record;
	const char *candump;
	const char *out;
	const char *iface;
	bool strict;
	unsigned print_every;
	double v, omega, duration_s;
	struct robuter_config rc;
	unsigned rt_prio; /* SCHED_FIFO priority of the cycling thread (rt_cycle_prio), 0: none */
};

static int apply_config_file(struct base_opts *o, const char *path)
{
	static struct nbv_config c; /* large; start-up only */
	char err[256];
	if (cfg_defaults(&c) != NBV_OK || cfg_load_file(&c, path, err, sizeof err) != NBV_OK) {
		fprintf(stderr, "nbvmap base: %s\n", err);
		return NBV_EPARSE;
	}
	static char can[CFG_STR_MAX + 16];
	if (c.can[0]) {
		/* A bare interface name in the configuration means SocketCAN. */
		if (strchr(c.can, ':'))
			snprintf(can, sizeof can, "%s", c.can);
		else
			snprintf(can, sizeof can, "socketcan:%s", c.can);
		o->can = can;
	}
	o->rc.node_left = (uint8_t)c.can_left_node;
	o->rc.node_right = (uint8_t)c.can_right_node;
	o->rc.wheel_radius_m = c.wheel_radius_m;
	o->rc.track_m = c.track_m;
	o->rc.sync_hz = (double)c.sync_hz;
	o->rc.stale_cycles = (unsigned)c.can_stale_cycles;
	o->rc.sdo_timeout_ms = (uint32_t)c.can_sdo_timeout_ms;
	o->rc.controller_consumer_ms = (uint32_t)c.can_hb_timeout_ms;
	o->rc.drive_consumer_ms = (uint32_t)c.can_drive_hb_timeout_ms;
	o->rc.controller_hb_ms = (uint32_t)c.can_hb_period_ms;
	o->rc.drive_hb_ms = (uint32_t)c.can_drive_hb_period_ms;
	o->rt_prio = (unsigned)c.rt_cycle_prio;
	return NBV_OK;
}

/*
 * The options: the configuration keys' names ([can] section; dashes and underscores
 * alike) with the older short spellings as aliases. --config FILE is read first,
 * wherever it stands: options on the command line override the file.
 */
static int parse(struct base_opts *o, int argc, char **argv)
{
	const char *config = NULL;
	for (int i = 1; i + 1 < argc; i++)
		if (cmd_opt(argv[i], "config", NULL))
			config = argv[++i];
	if (config && apply_config_file(o, config))
		return NBV_EPARSE;
	struct robuter_config *rc = &o->rc;
	const struct cmd_optdef opts[] = {
		{"strict", NULL, CMD_SET, &o->strict, 0, 0},
		{"no_pdo_config", NULL, CMD_CLEAR, &rc->configure_pdos, 0, 0},
		{"can", NULL, CMD_STR, &o->can, 0, 0},
		{"record", NULL, CMD_STR, &o->record, 0, 0},
		{"candump", NULL, CMD_STR, &o->candump, 0, 0},
		{"out", NULL, CMD_STR, &o->out, 0, 0},
		{"iface", NULL, CMD_STR, &o->iface, 0, 0},
		{"config", NULL, CMD_STR, &config, 0, 0},
		{"print_every", NULL, CMD_UINT, &o->print_every, 0, 1e9},
		{"v", NULL, CMD_NUM, &o->v, -10, 10},
		{"omega", NULL, CMD_NUM, &o->omega, -10, 10},
		{"duration", NULL, CMD_NUM, &o->duration_s, 0, 3600},
		{"can_left_node", "left_node", CMD_U8, &rc->node_left, 1, 127},
		{"can_right_node", "right_node", CMD_U8, &rc->node_right, 1, 127},
		{"can_controller_node", "controller_node", CMD_U8, &rc->controller_node, 1, 127},
		{"wheel_radius_m", "wheel_radius", CMD_NUM, &rc->wheel_radius_m, 0.01, 1.0},
		{"track_m", "track", CMD_NUM, &rc->track_m, 0.05, 5.0},
		{"can_counts_per_rev", "cpr", CMD_NUM, &rc->counts_per_rev, 1, 1e7},
		{"can_gear_ratio", "gear", CMD_NUM, &rc->gear_ratio, 0.001, 1000},
		{"can_sign_left", "sign_left", CMD_INT, &rc->sign_left, -1, 1},
		{"can_sign_right", "sign_right", CMD_INT, &rc->sign_right, -1, 1},
		{"vel_unit", NULL, CMD_NUM, &rc->vel_unit_cps, 1e-6, 1e6},
		{"sync_hz", NULL, CMD_NUM, &rc->sync_hz, 1, 1000},
		{"can_stale_cycles", "stale_cycles", CMD_UINT, &rc->stale_cycles, 1, 1000},
		{"can_sdo_timeout_ms", "sdo_timeout_ms", CMD_U32, &rc->sdo_timeout_ms, 10, 10000},
		{"can_hb_timeout_ms", "hb_timeout_ms", CMD_U32, &rc->controller_consumer_ms, 50,
		 10000},
		{"can_drive_hb_timeout_ms", "drive_hb_timeout_ms", CMD_U32, &rc->drive_consumer_ms,
		 50, 10000},
		{"can_hb_period_ms", "hb_period_ms", CMD_U32, &rc->controller_hb_ms, 10, 5000},
		{"can_drive_hb_period_ms", "drive_hb_period_ms", CMD_U32, &rc->drive_hb_ms, 10,
		 5000},
		{"rt_cycle_prio", NULL, CMD_UINT, &o->rt_prio, 0, 99},
	};
	int pr = cmd_parse("base", argc, argv, opts, sizeof opts / sizeof opts[0], NULL, usage);
	if (pr == NBV_EXIT_OK)
		return 1;
	if (pr >= 0)
		return NBV_EPARSE;
	char why[160];
	if (robuter_check_config(&o->rc, why, sizeof why)) {
		fprintf(stderr, "nbvmap base: %s\n", why);
		return NBV_EPARSE;
	}
	return NBV_OK;
}

/* Wall-clock seconds for records: candump -l stamps frames with the real time too, so a
 * record and a candump capture of the same bus line up. */
static double wall_clock(void *user)
{
	(void)user;
	struct timespec ts;
	clock_gettime(CLOCK_REALTIME, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* An open transport, optionally wrapped by the recorder. */
struct link_set {
	struct canlink raw;
	struct candump_writer w;
	struct candump_tee tee;
	struct canlink use;
	bool recording;
};

static int open_link(struct link_set *ls, const char *spec, const char *record)
{
	memset(ls, 0, sizeof *ls);
	char why[700];
	int rc = canlink_open_spec(&ls->raw, spec, why, sizeof why);
	if (rc) {
		fprintf(stderr, "nbvmap base: cannot open %s: %s\n", spec, why);
		/* A missing device or log is a device failure, a bad spec is usage. */
		return rc == NBV_EINVAL ? NBV_EPARSE : rc == NBV_ENOENT ? NBV_EIO : rc;
	}
	ls->use = ls->raw;
	if (record) {
		/* The record names the interface of a socketcan spec, else "can0". */
		const char *ifn = "can0";
		if (strncmp(spec, "socketcan:", 10) == 0 && strlen(spec + 10) < CANDUMP_IFNAMSIZ)
			ifn = spec + 10;
		rc = candump_writer_open(&ls->w, record, ifn);
		if (rc) {
			fprintf(stderr, "nbvmap base: cannot write %s: %s\n", record,
				strerror(ls->w.last_errno));
			canlink_free(&ls->raw);
			return rc;
		}
		ls->use = candump_tee_link(&ls->tee, ls->raw, &ls->w, wall_clock, NULL);
		ls->recording = true;
	}
	return NBV_OK;
}

static void close_link(struct link_set *ls)
{
	if (ls->recording) {
		if (candump_writer_close(&ls->w))
			fprintf(stderr, "nbvmap base: writing the record failed\n");
		else
			fprintf(stderr, "nbvmap base: recorded %u frames\n", ls->w.lines);
	}
	canlink_free(&ls->raw);
}

static int cmd_status(struct base_opts *o)
{
	struct link_set ls;
	int rc = open_link(&ls, o->can, o->record);
	if (rc)
		return nbv_exit_code(rc);
	static struct robuter r;
	rc = robuter_init(&r, ls.use, &o->rc, NULL, NULL);
	if (rc) {
		fprintf(stderr, "nbvmap base: %s\n", r.err);
		close_link(&ls);
		return NBV_EXIT_USAGE;
	}
	/* Read-only: listen to heartbeats for a while, then read the drives by SDO. */
	(void)canopen_wait(&r.co, 300, NULL, NULL);
	int worst = NBV_OK;
	for (int i = 0; i < 2; i++) {
		uint8_t n = r.node[i];
		struct canopen_node *cn = canopen_node(&r.co, n);
		printf("node %u (%s): heartbeat %s", n, i ? "right" : "left",
		       cn->hb_seen ? "" : "none heard");
		if (cn->hb_seen)
			printf("state 0x%02X", cn->nmt_state);
		uint32_t sw = 0, ec = 0, dt = 0, pos = 0;
		int a = canopen_sdo_upload(&r.co, n, 0x1000, 0, &dt, NULL, o->rc.sdo_timeout_ms);
		int b = a ? a : canopen_sdo_upload(&r.co, n, 0x6041, 0, &sw, NULL, 100);
		int c = b ? b : canopen_sdo_upload(&r.co, n, 0x603F, 0, &ec, NULL, 100);
		int d = c ? c : canopen_sdo_upload(&r.co, n, 0x6064, 0, &pos, NULL, 100);
		if (d) {
			printf(", SDO: %s\n", r.co.err);
			worst = d;
			continue;
		}
		printf(", device type 0x%08X, statusword 0x%04X (%s), error 0x%04X (%s), "
		       "position %d\n",
		       dt, sw, cia402_state_name(cia402_decode((uint16_t)sw)), ec,
		       canopen_emcy_text((uint16_t)ec), (int32_t)pos);
		if (cn->emcy_count)
			printf("  last EMCY 0x%04X (%s), register 0x%02X\n", cn->emcy.code,
			       canopen_emcy_text(cn->emcy.code), cn->emcy.reg);
	}
	struct canlink_status st;
	canlink_status(&ls.use, &st);
	printf("bus: %s, rx %u, tx %u, error frames %u, dropped %u\n", canlink_state_name(st.state),
	       st.rx_frames, st.tx_frames, st.err_frames, st.rx_dropped);
	close_link(&ls);
	return nbv_exit_code(worst);
}

static int cmd_drive(struct base_opts *o)
{
	if (fabs(o->v) > BASE_DRIVE_MAX_MPS || fabs(o->omega) > BASE_DRIVE_MAX_RADPS ||
	    !(o->duration_s >= 0 && o->duration_s <= BASE_DRIVE_MAX_S)) {
		fprintf(stderr,
			"nbvmap base drive: refused: limits are |v| <= %.1f m/s, |omega| <= %.1f "
			"rad/s, duration <= %.0f s\n",
			BASE_DRIVE_MAX_MPS, BASE_DRIVE_MAX_RADPS, BASE_DRIVE_MAX_S);
		return NBV_EXIT_USAGE;
	}
	struct link_set ls;
	int rc = open_link(&ls, o->can, o->record);
	if (rc)
		return nbv_exit_code(rc);
	static struct robuter r;
	o->rc.max_wheel_mps = BASE_DRIVE_MAX_MPS + BASE_DRIVE_MAX_RADPS * o->rc.track_m / 2;
	rc = robuter_init(&r, ls.use, &o->rc, NULL, NULL);
	struct base b = robuter_base(&r);
	install_signals();
	/* this thread runs the drives' cycle (heartbeat, SYNC): the robot's priority */
	hwdev_rt_thread("base drive", (int)o->rt_prio);
	if (!rc)
		rc = base_enable(&b);
	if (rc) {
		fprintf(stderr, "nbvmap base drive: enable failed: %s\n", base_last_error(&b));
		close_link(&ls);
		return nbv_exit_code(rc);
	}
	printf("enabled; driving v=%.3f m/s omega=%.3f rad/s for %.1f s\n", o->v, o->omega,
	       o->duration_s);
	rc = base_set_velocity(&b, o->v, o->omega);
	struct base_odom od;
	memset(&od, 0, sizeof od);
	double t0 = -1;
	unsigned k = 0;
	while (!rc && !stop_requested) {
		rc = base_read_odom(&b, &od, 500);
		if (rc)
			break;
		if (t0 < 0)
			t0 = od.t_s;
		if (k++ % 25 == 0)
			printf("t %.2f  x %.3f y %.3f theta %.3f  v %.3f omega %.3f\n", od.t_s - t0,
			       od.pose.x, od.pose.y, od.pose.theta, od.v_mps, od.omega_radps);
		if (od.t_s - t0 >= o->duration_s)
			break;
	}
	int exit_code;
	if (rc || stop_requested) {
		if (rc)
			fprintf(stderr, "nbvmap base drive: %s\n", base_last_error(&b));
		base_quick_stop(&b);
		fprintf(stderr, "nbvmap base drive: quick stop%s\n",
			stop_requested ? " (interrupted)" : "");
		/* Keep the cycle (and heartbeat) alive briefly so the drives see the command. */
		for (int i = 0; i < 10; i++)
			(void)base_read_odom(&b, &od, 100);
		exit_code = rc ? nbv_exit_code(rc) : NBV_EXIT_STOPPED;
	} else {
		rc = base_stop(&b);
		if (rc) {
			fprintf(stderr, "nbvmap base drive: stop: %s\n", base_last_error(&b));
			base_quick_stop(&b);
		}
		exit_code = nbv_exit_code(rc);
	}
	printf("final pose x %.3f y %.3f theta %.3f\n", r.pose.x, r.pose.y, r.pose.theta);
	close_link(&ls);
	return exit_code;
}

#define REPLAY_IFACES_MAX 8u   /* interfaces told apart in a log (more are "others") */
#define REPLAY_LINE_MAX   512u /* longest log line looked at (longer: skipped) */

/*
 * The interfaces a candump log holds and how many frames each (a "candump -l any" log
 * mixes them). Fills names/counts, returns how many names (0 if unreadable).
 */
static size_t log_ifaces(const char *path, char names[][CANDUMP_IFNAMSIZ], unsigned long *counts)
{
	FILE *fp = fopen(path, "r");
	if (!fp)
		return 0;
	static char line[REPLAY_LINE_MAX];
	static struct candump_line cl;
	size_t n = 0;
	while (fgets(line, sizeof line, fp)) {
		size_t len = strcspn(line, "\r\n");
		if (candump_parse_line(line, len, CANDUMP_COMPAT, &cl) <= 0) /* 1: a frame */
			continue;
		size_t i = 0;
		while (i < n && strcmp(names[i], cl.ifname) != 0)
			i++;
		if (i == n && n < REPLAY_IFACES_MAX) {
			snprintf(names[n], CANDUMP_IFNAMSIZ, "%s", cl.ifname);
			counts[n++] = 0;
		}
		if (i < n)
			counts[i]++;
	}
	fclose(fp);
	return n;
}

/* Several interfaces and no --iface: replay the busiest and say so. */
static void pick_iface(struct base_opts *o, const char *spec, void *reader)
{
	const char *colon = strchr(spec, ':');
	if (o->iface || !colon)
		return;
	static char names[REPLAY_IFACES_MAX][CANDUMP_IFNAMSIZ];
	static unsigned long counts[REPLAY_IFACES_MAX];
	size_t n = log_ifaces(colon + 1, names, counts);
	if (n < 2)
		return;
	size_t best = 0;
	char list[256] = "";
	size_t used = 0;
	for (size_t i = 0; i < n; i++) {
		if (counts[i] > counts[best])
			best = i;
		int k = snprintf(list + used, sizeof list - used, "%s%s %lu", i ? ", " : "",
				 names[i], counts[i]);
		if (k > 0 && (size_t)k < sizeof list - used)
			used += (size_t)k;
	}
	(void)candump_reader_only_iface(reader, names[best]);
	fprintf(stderr,
		"nbvmap base replay: warning: the log holds frames of %zu interfaces (%s "
		"frames); replaying %s only (choose another with --iface NAME)\n",
		n, list, names[best]);
}

static int cmd_replay(struct base_opts *o)
{
	static char spec[1100];
	if (o->candump) {
		if (strlen(o->candump) > 1000) {
			fprintf(stderr, "nbvmap base replay: path too long\n");
			return NBV_EXIT_USAGE;
		}
		snprintf(spec, sizeof spec, "%s:%s", o->strict ? "candump-strict" : "candump",
			 o->candump);
	} else if (o->can) {
		snprintf(spec, sizeof spec, "%s", o->can);
	} else {
		fprintf(stderr, "nbvmap base replay: give --candump FILE or --can SPEC\n");
		return NBV_EXIT_USAGE;
	}
	struct link_set ls;
	int rc = open_link(&ls, spec, NULL);
	if (rc)
		return nbv_exit_code(rc);
	bool from_log = ls.raw.ops == &candump_reader_ops;
	if (o->iface && (!from_log || candump_reader_only_iface(ls.raw.ctx, o->iface))) {
		fprintf(stderr,
			"nbvmap base replay: --iface needs --candump and a name < 16 chars\n");
		close_link(&ls);
		return NBV_EXIT_USAGE;
	}
	if (from_log)
		pick_iface(o, spec, ls.raw.ctx);
	const char *out = o->out ? o->out : "odom_replay.txt";
	FILE *fp = fopen(out, "w");
	if (!fp) {
		fprintf(stderr, "nbvmap base replay: cannot write %s: %s\n", out, strerror(errno));
		close_link(&ls);
		return NBV_EXIT_ERROR;
	}
	fprintf(fp,
		"# nbvmap base replay of %s\n# t_s x_m y_m theta_rad (t from the first "
		"sample)\n",
		spec);
	static struct robuter r;
	o->rc.listen_only = true;
	rc = robuter_init(&r, ls.use, &o->rc, from_log ? candump_reader_clock : NULL,
			  from_log ? ls.raw.ctx : NULL);
	if (rc) {
		fprintf(stderr, "nbvmap base replay: %s\n", r.err);
		fclose(fp);
		close_link(&ls);
		return NBV_EXIT_USAGE;
	}
	struct base b = robuter_base(&r);
	install_signals();
	struct base_odom od;
	double t0 = 0;
	unsigned long n = 0;
	/* A log ends with NBV_ECLOSED; a live bus ends after BASE_REPLAY_IDLE_MS of silence.
	 * The log's own gaps are in log time, so a long one does not end the replay. */
	uint32_t idle = from_log ? 3600u * 1000u : BASE_REPLAY_IDLE_MS;
	for (;;) {
		if (stop_requested)
			break;
		rc = base_read_odom(&b, &od, n || from_log ? idle : BASE_REPLAY_START_MS);
		if (rc)
			break;
		if (n == 0)
			t0 = od.t_s;
		fprintf(fp, "%.6f %.6f %.6f %.6f\n", od.t_s - t0, od.pose.x, od.pose.y,
			od.pose.theta);
		if (o->print_every && n % o->print_every == 0)
			printf("t %.3f  x %.4f y %.4f theta %.4f  v %.3f omega %.3f\n", od.t_s - t0,
			       od.pose.x, od.pose.y, od.pose.theta, od.v_mps, od.omega_radps);
		n++;
	}
	int exit_code = NBV_EXIT_OK;
	bool normal_end =
		rc == NBV_ECLOSED || (rc == NBV_ETIMEDOUT && !from_log && n > 0) || stop_requested;
	if (!normal_end) {
		fprintf(stderr, "nbvmap base replay: %s\n", base_last_error(&b));
		exit_code = nbv_exit_code(rc);
	}
	if (fclose(fp) != 0) {
		fprintf(stderr, "nbvmap base replay: writing %s failed\n", out);
		exit_code = NBV_EXIT_ERROR;
	}
	struct canlink_status st;
	canlink_status(&ls.use, &st);
	if (n == 0 && exit_code == NBV_EXIT_OK) {
		fprintf(stderr,
			"nbvmap base replay: no odometry sample (no TPDO1 from nodes %u and "
			"%u)\n",
			o->rc.node_left, o->rc.node_right);
		exit_code = NBV_EXIT_DEVICE;
	}
	printf("replay: %lu samples over %.3f s, frames %u (skipped %u), final pose x %.4f y %.4f "
	       "theta %.4f%s -> %s\n",
	       n, n ? od.t_s - t0 : 0.0, st.rx_frames, st.rx_dropped, r.pose.x, r.pose.y,
	       r.pose.theta, r.fault ? " (a drive reported a fault)" : "", out);
	close_link(&ls);
	return exit_code;
}

int cmd_base(int argc, char **argv)
{
	if (argc < 2) {
		usage(stderr);
		return NBV_EXIT_USAGE;
	}
	const char *sub = argv[1];
	if (strcmp(sub, "--help") == 0 || strcmp(sub, "-h") == 0 || strcmp(sub, "help") == 0) {
		usage(stdout);
		return NBV_EXIT_OK;
	}
	static struct base_opts o;
	memset(&o, 0, sizeof o);
	o.can = "socketcan:can0";
	o.print_every = 10;
	o.duration_s = 5;
	robuter_default_config(&o.rc);
	int rc = parse(&o, argc - 1, argv + 1); /* argv[1], the subcommand, as argv[0] */
	if (rc == 1)
		return NBV_EXIT_OK;
	if (rc)
		return NBV_EXIT_USAGE;
	if (strcmp(sub, "status") == 0)
		return cmd_status(&o);
	if (strcmp(sub, "drive") == 0)
		return cmd_drive(&o);
	if (strcmp(sub, "replay") == 0)
		return cmd_replay(&o);
	fprintf(stderr, "nbvmap base: unknown subcommand '%s' (status, drive, replay)\n", sub);
	usage(stderr);
	return NBV_EXIT_USAGE;
}
