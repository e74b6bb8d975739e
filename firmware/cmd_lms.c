/* nbvmap lms: decode captures; probe, describe and stream a real or emulated LMS; emulate one. */
#include "firmware/cmd_lms.h"

#include <errno.h>
#include <signal.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"
#include "core/scan.h"
#include "drivers/lms.h"
#include "drivers/lms_capture.h"
#include "drivers/serlink.h"
#include "firmware/cmd.h"
#include "firmware/devices.h"
#include "sim/lms_emu.h"
#include "sim/sim.h"
#include "sim/world.h"

#define HEX_LINE_MAX 4096u /* longest capture line accepted */

static void lms_usage(FILE *fp)
{
	fprintf(fp,
		"usage: nbvmap lms decode [--mode HEX] [FILE|-]\n"
		"       nbvmap lms probe|info|stream --lms PATH [options]\n"
		"  decode   read a hex dump of captured bytes (whitespace-separated hex, '#'\n"
		"           comments; both directions may be mixed) and print each telegram\n"
		"           with its CRC verdict, lone ACK/NAK bytes and stray bytes\n"
		"  probe    find the device's baud rate (9600, 38400, 19200, 500000) and type;\n"
		"           changes nothing on the device\n"
		"  info     bring the device up as configured below, print what it reports\n"
		"  stream   bring it up streaming and print one line per scan\n"
		"  --lms PATH            serial port or pty (libserialport, else POSIX\n"
		"                        termios); alias --dev\n"
		"  --lms_baud N          session rate: 9600, 19200, 38400 (default), 500000;\n"
		"                        alias --baud\n"
		"  --lms_fov_deg DEG     100 or 180 (default 180); alias --fov\n"
		"  --lms_res_deg DEG     1 (default), 0.5, 0.25 (needs 100 deg); alias --res\n"
		"  --lms_unit mm|cm      range unit (default mm: 8.18 m; cm: 81.8 m); alias "
		"--unit\n"
		"  --lms_interbyte_ms N  silence that cuts a partial telegram (default 40 ms:\n"
		"                        USB-serial adapters deliver in 16 ms bursts)\n"
		"  --mode HEX      measuring mode, config D (default 00)\n"
		"  --poll          stream: poll each scan (30 01) instead of streaming (20 24)\n"
		"  --count N       stream: stop after N scans (default 10, 0 = until Ctrl-C)\n"
		"  --power-wait MS wait this long for the power-on telegram first (default 0)\n"
		"  --keep          leave the device at the session rate (default: back to 9600)\n"
		"\n"
		"       nbvmap lms emulate [--world NAME|FILE] [--dev-baud N] [--speedup X]\n"
		"                          [--corrupt P] [--burst_ms MS] [--seconds S]\n"
		"  emulate  serve an emulated LMS 200 on a new pseudo-terminal (its path is\n"
		"           printed) until Ctrl-C: scans from the simulator at the world's start\n"
		"           (default: a round room of radius 3 m); --dev-baud is the rate the\n"
		"           device starts at (default 9600), --burst_ms delivers the bytes in\n"
		"           bursts as a USB-serial adapter does (FTDI: 16), --corrupt a per-byte "
		"corruption\n"
		"           probability for fault tests\n");
}

/* ---- decode ----------------------------------------------------------------------------- */

static void emit_line(void *ctx, const char *line)
{
	fprintf((FILE *)ctx, "%s\n", line);
}

int cmd_lms_decode_stream(FILE *in, FILE *out, FILE *err, uint8_t meas_mode)
{
	static struct lms_capture cap; /* parser buffers: static, not on the stack */
	static char line[HEX_LINE_MAX];
	static uint8_t bytes[HEX_LINE_MAX / 2];
	lms_capture_init(&cap, meas_mode, emit_line, out);
	unsigned long lineno = 0;
	/* One line per pass; fgets ends at EOF, so the file bounds the loop. */
	while (fgets(line, sizeof(line), in)) {
		lineno++;
		size_t len = strlen(line);
		if (len == sizeof(line) - 1 && line[len - 1] != '\n') {
			fprintf(err, "line %lu: longer than %u characters\n", lineno, HEX_LINE_MAX);
			return NBV_EPARSE;
		}
		size_t col = 0;
		int n = lms_hex_parse_line(line, bytes, sizeof(bytes), &col);
		if (n < 0) {
			fprintf(err, "line %lu, column %zu: not a hex byte\n", lineno, col);
			return NBV_EPARSE;
		}
		lms_capture_bytes(&cap, bytes, (size_t)n);
	}
	lms_capture_finish(&cap);
	const struct lms_capture_stats *s = &cap.stats;
	fprintf(out,
		"# %llu bytes: %u telegrams with good CRC, %u bad CRC, %u incomplete, %u ACK, "
		"%u NAK, %llu stray bytes\n",
		(unsigned long long)s->bytes, s->frames, s->bad_crc, s->incomplete, s->acks,
		s->naks, (unsigned long long)s->stray);
	return NBV_OK;
}

static int parse_mode(const char *v, uint8_t *out)
{
	char *end = NULL;
	errno = 0;
	unsigned long m = strtoul(v, &end, 16);
	struct lms_mode_info mi;
	if (end == v || *end || errno || m > 0xFF || lms_mode_info((uint8_t)m, &mi) != NBV_OK) {
		fprintf(stderr,
			"nbvmap lms: --mode is a measuring mode in hex (00-06, 0F, 3F), "
			"got '%s'\n",
			v);
		return 0;
	}
	*out = (uint8_t)m;
	return 1;
}

static int do_decode(int argc, char **argv)
{
	uint8_t mode = 0;
	const char *path = NULL;
	for (int i = 2; i < argc; i++) {
		if (strcmp(argv[i], "--mode") == 0 && i + 1 < argc) {
			if (!parse_mode(argv[++i], &mode))
				return NBV_EXIT_USAGE;
		} else if (argv[i][0] == '-' && argv[i][1] != 0) {
			fprintf(stderr, "nbvmap lms decode: unknown option '%s'\n", argv[i]);
			return NBV_EXIT_USAGE;
		} else if (!path) {
			path = argv[i];
		} else {
			fprintf(stderr, "nbvmap lms decode: one input only\n");
			return NBV_EXIT_USAGE;
		}
	}
	FILE *in = stdin;
	if (path && strcmp(path, "-") != 0) {
		in = fopen(path, "r");
		if (!in) {
			fprintf(stderr, "nbvmap lms decode: %s: %s\n", path, strerror(errno));
			return NBV_EXIT_USAGE;
		}
	}
	int rc = cmd_lms_decode_stream(in, stdout, stderr, mode);
	if (in != stdin)
		fclose(in);
	return rc == NBV_OK ? NBV_EXIT_OK : NBV_EXIT_USAGE;
}

/* ---- device commands -------------------------------------------------------------------- */

static volatile sig_atomic_t stop_flag;

static void on_signal(int sig)
{
	(void)sig;
	stop_flag = 1;
}

static void log_stderr(void *ctx, const char *line)
{
	(void)ctx;
	fprintf(stderr, "%s\n", line);
}

struct dev_opts {
	const char *dev;
	struct lms_params p;
	long count;
	int keep;
};

static int parse_dev_opts(int argc, char **argv, struct dev_opts *o)
{
	lms_params_default(&o->p);
	o->count = 10;
	for (int i = 2; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (cmd_opt(a, "poll", NULL)) {
			o->p.streaming = 0;
			continue;
		}
		if (cmd_opt(a, "keep", NULL)) {
			o->keep = 1;
			continue;
		}
		if (!v) {
			fprintf(stderr, "nbvmap lms: %s needs a value (or is unknown)\n", a);
			return 0;
		}
		i++;
		char *end = NULL;
		errno = 0;
		if (cmd_opt(a, "lms", "dev")) {
			o->dev = v;
		} else if (cmd_opt(a, "lms_baud", "baud")) {
			unsigned long b = strtoul(v, &end, 10);
			if (*end || errno || lms_baud_mode((unsigned)b) < 0) {
				fprintf(stderr,
					"nbvmap lms: --lms_baud is 9600, 19200, 38400 or 500000\n");
				return 0;
			}
			o->p.baud = (unsigned)b;
		} else if (cmd_opt(a, "lms_fov_deg", "fov")) {
			unsigned long f = strtoul(v, &end, 10);
			if (*end || (f != 100 && f != 180)) {
				fprintf(stderr, "nbvmap lms: --lms_fov_deg is 100 or 180\n");
				return 0;
			}
			o->p.fov_deg = (unsigned)f;
		} else if (cmd_opt(a, "lms_res_deg", "res")) {
			double r = strtod(v, &end);
			if (*end || (r != 1.0 && r != 0.5 && r != 0.25)) {
				fprintf(stderr, "nbvmap lms: --lms_res_deg is 1, 0.5 or 0.25\n");
				return 0;
			}
			o->p.res_deg = r;
		} else if (cmd_opt(a, "lms_unit", "unit")) {
			if (strcmp(v, "mm") == 0)
				o->p.unit = LMS_UNIT_MM;
			else if (strcmp(v, "cm") == 0)
				o->p.unit = LMS_UNIT_CM;
			else {
				fprintf(stderr, "nbvmap lms: --lms_unit is mm or cm\n");
				return 0;
			}
		} else if (strcmp(a, "--mode") == 0) {
			if (!parse_mode(v, &o->p.meas_mode))
				return 0;
		} else if (cmd_opt(a, "count", NULL)) {
			long c = strtol(v, &end, 10);
			if (*end || errno || c < 0) {
				fprintf(stderr, "nbvmap lms: --count is a number >= 0\n");
				return 0;
			}
			o->count = c;
		} else if (cmd_opt(a, "lms_interbyte_ms", NULL)) {
			unsigned long g = strtoul(v, &end, 10);
			if (*end || errno || g < 1 || g > LMS_INTERBYTE_MAX_MS) {
				fprintf(stderr, "nbvmap lms: --lms_interbyte_ms is 1..%u ms\n",
					LMS_INTERBYTE_MAX_MS);
				return 0;
			}
			o->p.interbyte_ms = (uint32_t)g;
		} else if (cmd_opt(a, "power_wait", NULL)) {
			unsigned long w = strtoul(v, &end, 10);
			if (*end || errno || w > 120000) {
				fprintf(stderr, "nbvmap lms: --power-wait is 0..120000 ms\n");
				return 0;
			}
			o->p.power_on_wait_ms = (uint32_t)w;
		} else {
			fprintf(stderr, "nbvmap lms: unknown option '%s'\n", a);
			return 0;
		}
	}
	if (!o->dev) {
		fprintf(stderr, "nbvmap lms: --lms PATH is required\n");
		return 0;
	}
	if (o->p.fov_deg == 180 && o->p.res_deg == 0.25) {
		fprintf(stderr,
			"nbvmap lms: 0.25 deg needs --lms_fov_deg 100 (401 beams at most)\n");
		return 0;
	}
	return 1;
}

static struct lms_dev dev; /* ~10 kB of buffers: static */
static struct serlink_port port;
static struct scan scan;

static int fail(const char *what, int rc)
{
	fprintf(stderr, "nbvmap lms: %s: %s: %s\n", what, nbv_strerror(rc), lms_last_error(&dev));
	return nbv_exit_code(rc);
}

static void print_status(void)
{
	const struct lms_status_info *s = &dev.status;
	printf("type      %s\n", dev.type);
	printf("firmware  %.7s\n", s->version);
	printf("baud      %u (device reports %u)\n", dev.baud, s->baud);
	printf("variant   %u deg / %.2f deg\n", s->angle_deg, (double)s->res_cdeg / 100.0);
	printf("op mode   %02X, measuring mode %02X, unit %s\n", s->op_mode, s->meas_mode,
	       s->unit ? "mm" : "cm");
}

static int do_device(int argc, char **argv, const char *what)
{
	struct dev_opts o;
	memset(&o, 0, sizeof(o));
	if (!parse_dev_opts(argc, argv, &o))
		return NBV_EXIT_USAGE;
	int rc = serlink_open(&port, o.dev, 9600, log_stderr, NULL);
	if (rc != NBV_OK) {
		fprintf(stderr, "nbvmap lms: %s: %s\n", o.dev, port.err);
		return NBV_EXIT_DEVICE;
	}
	if (strcmp(what, "probe") == 0 || strcmp(what, "info") == 0)
		o.p.streaming = 0;
	if ((rc = lms_init(&dev, port.link, &o.p, log_stderr, NULL)) != NBV_OK) {
		serlink_close(&port.link);
		return NBV_EXIT_USAGE;
	}
	int exit_code = NBV_EXIT_OK;
	if (strcmp(what, "probe") == 0) {
		rc = lms_detect_baud(&dev);
		if (rc < 0) {
			exit_code = fail("probe", rc);
		} else {
			printf("baud      %d\n", rc);
			rc = lms_command(&dev, LMS_CMD_TYPE, NULL, 0, 0xBA, LMS_REPLY_MS);
			if (rc == NBV_OK)
				printf("type      %.*s\n", (int)dev.rsp.data_len,
				       (const char *)dev.rsp.data);
			else
				exit_code = fail("type", rc);
		}
		serlink_close(&port.link);
		return exit_code;
	}
	if ((rc = lms_bringup(&dev)) != NBV_OK) {
		exit_code = fail("bring-up", rc);
		serlink_close(&port.link);
		return exit_code;
	}
	struct scanner sc = lms_scanner(&dev);
	struct scanner_info info;
	scanner_info(&sc, &info);
	if (strcmp(what, "info") == 0) {
		print_status();
		printf("beams     %u, unit %.3f m, r_max %.2f m, up to %.1f scans/s at this rate\n",
		       info.n_beams, info.unit_m, info.r_max_m, info.scan_rate_hz);
	} else {
		signal(SIGINT, on_signal);
		signal(SIGTERM, on_signal);
		printf("# %s, %u Bd, %u beams, %s\n", info.model, info.baud, info.n_beams,
		       o.p.streaming ? "streaming" : "polled");
		printf("# n t_s valid min_m max_m mid_m\n");
		double t0 = 0.0;
		long n = 0;
		for (long i = 0; !stop_flag && (o.count == 0 || n < o.count); i++) {
			rc = lms_read_scan(&dev, &scan, 2000);
			if (rc == NBV_ETIMEDOUT) {
				fprintf(stderr, "nbvmap lms: %s\n", lms_last_error(&dev));
				continue;
			}
			if (rc != NBV_OK) {
				exit_code = fail("scan", rc);
				break;
			}
			if (n == 0)
				t0 = scan.t_s;
			double lo = 1e9, hi = 0.0;
			for (unsigned b = 0; b < scan.n_beams; b++) {
				if (!scan_beam_valid(&scan, b))
					continue;
				lo = scan.range_m[b] < lo ? scan.range_m[b] : lo;
				hi = scan.range_m[b] > hi ? scan.range_m[b] : hi;
			}
			unsigned mid = scan.n_beams / 2;
			printf("%ld %.3f %u %.3f %.3f %.3f\n", n, scan.t_s - t0,
			       scan_valid_count(&scan), hi > 0.0 ? lo : 0.0, hi,
			       scan_beam_valid(&scan, mid) ? scan.range_m[mid] : 0.0);
			fflush(stdout);
			n++;
		}
		const struct lms_stats *s = &dev.stats;
		printf("# %u scans, %u bad, %u retries, %u NAK, %u CRC errors, %u resets\n",
		       s->scans, s->bad_scans, s->retries, s->naks, dev.parser.stats.crc_errors,
		       s->resets);
	}
	if (!o.keep) {
		rc = lms_shutdown(&dev);
		if (rc != NBV_OK && exit_code == NBV_EXIT_OK)
			exit_code = fail("shutdown", rc);
	}
	serlink_close(&port.link);
	return exit_code;
}

/* ---- emulate ----------------------------------------------------------------------------- */

static uint32_t round_k;
static int round_read(void *ctx, struct scan *out, uint32_t timeout_ms)
{
	(void)ctx;
	(void)timeout_ms;
	scan_init_lms(out, 180, 0.5, 80.0);
	round_k++;
	for (unsigned i = 0; i < out->n_beams; i++) {
		out->range_m[i] = 3.0 + 0.002 * (double)((round_k + i) % 5u); /* a little noise */
		out->status[i] = SCAN_BEAM_OK;
	}
	return NBV_OK;
}
static const struct scanner_ops round_ops = {.read = round_read};

static struct lms_emu emu; /* ~230 kB: static */

static int do_emulate(int argc, char **argv)
{
	const char *world = NULL;
	double speedup = 1.0, corrupt = 0.0, seconds = 0.0;
	unsigned dev_baud = 9600;
	unsigned long burst_ms = 0;
	for (int i = 2; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		char *end = NULL;
		if (!v) {
			fprintf(stderr, "nbvmap lms emulate: %s needs a value (or is unknown)\n",
				a);
			return NBV_EXIT_USAGE;
		}
		i++;
		if (cmd_opt(a, "world", NULL)) {
			world = v;
		} else if (cmd_opt(a, "dev_baud", NULL)) {
			dev_baud = (unsigned)strtoul(v, &end, 10);
			if (*end || lms_baud_mode(dev_baud) < 0) {
				fprintf(stderr,
					"nbvmap lms emulate: --dev-baud is 9600, 19200, 38400 "
					"or 500000\n");
				return NBV_EXIT_USAGE;
			}
		} else if (cmd_opt(a, "speedup", NULL)) {
			speedup = strtod(v, &end);
			if (*end || !(speedup >= 0.1 && speedup <= 100.0)) {
				fprintf(stderr, "nbvmap lms emulate: --speedup is 0.1 .. 100\n");
				return NBV_EXIT_USAGE;
			}
		} else if (cmd_opt(a, "corrupt", NULL)) {
			corrupt = strtod(v, &end);
			if (*end || !(corrupt >= 0.0 && corrupt <= 1.0)) {
				fprintf(stderr, "nbvmap lms emulate: --corrupt is 0 .. 1\n");
				return NBV_EXIT_USAGE;
			}
		} else if (cmd_opt(a, "burst_ms", NULL)) {
			burst_ms = strtoul(v, &end, 10);
			if (*end || burst_ms > 1000) {
				fprintf(stderr, "nbvmap lms emulate: --burst_ms is 0 .. 1000\n");
				return NBV_EXIT_USAGE;
			}
		} else if (cmd_opt(a, "seconds", NULL)) {
			seconds = strtod(v, &end);
			if (*end || !(seconds >= 0.0)) {
				fprintf(stderr, "nbvmap lms emulate: --seconds is >= 0\n");
				return NBV_EXIT_USAGE;
			}
		} else {
			fprintf(stderr, "nbvmap lms emulate: unknown option '%s'\n", a);
			return NBV_EXIT_USAGE;
		}
	}
	struct sim_world *w = NULL;
	struct sim *sim = NULL;
	int exit_code = NBV_EXIT_OK;
	struct serlink_pty pty = {-1, -1, ""};
	struct lms_emu_params ep;
	lms_emu_params_default(&ep);
	ep.initial_baud = dev_baud;
	ep.speedup = speedup;
	ep.faults.tx_corrupt = corrupt;
	ep.faults.rx_corrupt = corrupt;
	ep.faults.burst_ms = (uint32_t)burst_ms;
	ep.source.ops = &round_ops;
	if (world) {
		struct sim_diag diag;
		char msg[300], path[DEV_PATH_MAX];
		if (dev_resolve_world(world, path, sizeof path, msg, sizeof msg) != NBV_OK) {
			fprintf(stderr, "nbvmap lms emulate: %s\n", msg);
			return NBV_EXIT_USAGE;
		}
		if (sim_world_load(path, &w, &diag) != NBV_OK) {
			fprintf(stderr, "nbvmap lms emulate: %s\n",
				sim_diag_format(&diag, msg, sizeof(msg)));
			return NBV_EXIT_USAGE;
		}
		struct sim_config sc;
		sim_config_default(&sc);
		sc.lms.res_deg = 0.5; /* resampled by the emulator to the host's variant */
		if (sim_create(w, &sc, &sim) != NBV_OK) {
			fprintf(stderr, "nbvmap lms emulate: cannot start the simulator on %s\n",
				world);
			sim_world_free(w);
			return NBV_EXIT_USAGE;
		}
		ep.source = sim_scanner(sim);
		if (scanner_start(&ep.source) != NBV_OK) {
			fprintf(stderr, "nbvmap lms emulate: simulator scanner: %s\n",
				scanner_last_error(&ep.source));
			exit_code = NBV_EXIT_ERROR;
			goto out;
		}
	}
	if (serlink_pty_open(&pty) != NBV_OK || lms_emu_start(&emu, pty.master_fd, &ep) != NBV_OK) {
		fprintf(stderr, "nbvmap lms emulate: cannot create the pseudo-terminal\n");
		exit_code = NBV_EXIT_ERROR;
		goto out;
	}
	printf("emulated LMS200 on %s (device at %u Bd, speedup %g); Ctrl-C to stop\n", pty.path,
	       dev_baud, speedup);
	fflush(stdout);
	signal(SIGINT, on_signal);
	signal(SIGTERM, on_signal);
	struct timespec tick = {0, 100000000L};
	for (unsigned long t = 0; !stop_flag && (seconds == 0.0 || (double)t < seconds * 10.0); t++)
		nanosleep(&tick, NULL);
	lms_emu_stop(&emu);
	struct lms_emu_stats st;
	lms_emu_get_stats(&emu, &st);
	printf("# %u requests, %u scans sent, %u rotations skipped, %u config writes, %u baud "
	       "switches, %u NAK sent\n",
	       st.requests, st.scans_sent, st.scans_skipped, st.config_writes, st.baud_switches,
	       st.naks_sent);
out:
	serlink_pty_close(&pty);
	if (sim)
		sim_destroy(sim);
	if (w)
		sim_world_free(w);
	return exit_code;
}

int cmd_lms(int argc, char **argv)
{
	if (argc < 2 || cmd_wants_help(argc, argv)) { /* also `lms probe --help` */
		lms_usage(argc < 2 ? stderr : stdout);
		return argc < 2 ? NBV_EXIT_USAGE : NBV_EXIT_OK;
	}
	const char *sub = argv[1];
	if (strcmp(sub, "decode") == 0)
		return do_decode(argc, argv);
	if (strcmp(sub, "emulate") == 0)
		return do_emulate(argc, argv);
	if (strcmp(sub, "probe") == 0 || strcmp(sub, "info") == 0 || strcmp(sub, "stream") == 0)
		return do_device(argc, argv, sub);
	fprintf(stderr, "nbvmap lms: unknown subcommand '%s'\n", sub);
	lms_usage(stderr);
	return NBV_EXIT_USAGE;
}
