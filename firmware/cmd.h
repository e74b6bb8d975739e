/*
 * The subcommands of nbvmap and the program's exit codes. Each subcommand is
 * int cmd_NAME(int argc, char **argv) with argv[0] the subcommand name; it returns an
 * exit code below. One declaration here and one row in firmware/nbvmap.c add a command.
 */
#ifndef NBV_CMD_H
#define NBV_CMD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

enum nbv_exit {
	NBV_EXIT_OK = 0,     /* done (the mission ended normally, whatever the reason) */
	NBV_EXIT_ERROR = 1,  /* output files could not be written, internal error */
	NBV_EXIT_USAGE = 2,  /* bad usage or configuration */
	NBV_EXIT_DEVICE = 3, /* scanner or base failure (open, I/O, timeout, fault) */
	NBV_EXIT_SAFETY = 4, /* mission aborted for safety (base stopped) */
	/* stopped on request (SIGINT/SIGTERM): base stopped, outputs and checkpoint written;
	 * apart from 4 so that systemd can count an operator stop as success and a safety
	 * abort as a failure (the unit's SuccessExitStatus=5) */
	NBV_EXIT_STOPPED = 5,
};

/* Map an enum nbv_err from the device / mission layer to an exit code. */
int nbv_exit_code(int err);

/*
 * Parse option opt's value v as a number in [lo, hi] into *out: 1, or 0 after printing
 * "nbvmap CMD: OPT needs a number in [lo, hi], got 'v'" to stderr.
 */
int cmd_num_arg(const char *cmd, const char *opt, const char *v, double lo, double hi, double *out);

/* True if any of argv[1..argc) is --help or -h (every subcommand takes --help, exit 0). */
bool cmd_wants_help(int argc, char **argv);

/*
 * The one option grammar: true if arg is --name, where name is the configuration key's
 * spelling (dashes and underscores alike) or alias (the older short spelling, may be
 * NULL). "--r-max" and "--r_max_m" both match cmd_opt(arg, "r_max_m", "r_max").
 */
bool cmd_opt(const char *arg, const char *name, const char *alias);

/*
 * A subcommand's options as a table, parsed by cmd_parse(): one grammar (cmd_opt's
 * spellings), one set of messages. A flag takes no value; the others take the next
 * argument, numbers checked against [lo, hi] (cmd_num_arg).
 */
enum cmd_kind {
	CMD_SET,   /* flag: *(bool *)dst = true */
	CMD_CLEAR, /* flag: *(bool *)dst = false */
	CMD_STR,   /* *(const char **)dst = the value */
	CMD_NUM,   /* *(double *)dst = the value in [lo, hi] */
	CMD_UINT,  /* *(unsigned *)dst = the value, an integer in [lo, hi] */
	CMD_INT,   /* *(int *)dst = the value, an integer in [lo, hi] */
	CMD_U8,    /* *(uint8_t *)dst = the value, an integer in [lo, hi] within 0..255 */
	CMD_U32,   /* *(uint32_t *)dst = the value, an integer in [lo, hi] */
};
struct cmd_optdef {
	const char *name, *alias; /* cmd_opt() */
	enum cmd_kind kind;
	void *dst;
	double lo, hi;
};

/*
 * Parse argv[1..argc) against the n options of defs; with positional non-NULL one
 * argument that is not an option may stand anywhere and lands in *positional. Returns -1
 * when every argument was taken; otherwise the exit code the subcommand returns now:
 * NBV_EXIT_OK after --help / -h (usage(stdout)), NBV_EXIT_USAGE after a message (an
 * unknown option or argument, a missing or bad value; usage(stderr) for an unknown one).
 */
int cmd_parse(const char *cmd, int argc, char **argv, const struct cmd_optdef *defs, size_t n,
	      const char **positional, void (*usage)(FILE *));

int cmd_explore(int argc, char **argv);
int cmd_match(int argc, char **argv);
int cmd_export(int argc, char **argv);
int cmd_report(int argc, char **argv);
int cmd_slam(int argc, char **argv);

#endif
