/*
 * The subcommands of nbvmap and the program's exit codes. Each subcommand is
 * int cmd_NAME(int argc, char **argv) with argv[0] the subcommand name; it returns an
 * exit code below. One declaration here and one row in firmware/nbvmap.c add a command.
 */
#ifndef NBV_CMD_H
#define NBV_CMD_H

enum nbv_exit {
	NBV_EXIT_OK = 0,     /* done (the mission ended normally, whatever the reason) */
	NBV_EXIT_ERROR = 1,  /* output files could not be written, internal error */
	NBV_EXIT_USAGE = 2,  /* bad usage or configuration */
	NBV_EXIT_DEVICE = 3, /* scanner or base failure (open, I/O, timeout, fault) */
	NBV_EXIT_SAFETY = 4, /* mission aborted for safety (base stopped) */
};

/* Map an enum nbv_err from the device / mission layer to an exit code. */
int nbv_exit_code(int err);

/*
 * Parse option opt's value v as a number in [lo, hi] into *out: 1, or 0 after printing
 * "nbvmap CMD: OPT needs a number in [lo, hi], got 'v'" to stderr.
 */
int cmd_num_arg(const char *cmd, const char *opt, const char *v, double lo, double hi, double *out);

int cmd_explore(int argc, char **argv);
int cmd_match(int argc, char **argv);
int cmd_slam(int argc, char **argv);

#endif
