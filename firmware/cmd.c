/* Exit codes of the subcommands (cmd.h). */
#include "firmware/cmd.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/nbv_err.h"

int cmd_num_arg(const char *cmd, const char *opt, const char *v, double lo, double hi, double *out)
{
	char *end = NULL;
	errno = 0;
	double d = v ? strtod(v, &end) : 0.0;
	if (!v || end == v || *end != '\0' || errno != 0 || !(d >= lo && d <= hi)) {
		fprintf(stderr, "nbvmap %s: %s needs a number in [%g, %g], got '%s'\n", cmd, opt,
			lo, hi, v ? v : "");
		return 0;
	}
	*out = d;
	return 1;
}

int nbv_exit_code(int err)
{
	switch (err) {
	case NBV_OK: return NBV_EXIT_OK;
	case NBV_ESAFETY: return NBV_EXIT_SAFETY;
	case NBV_EIO:
	case NBV_ETIMEDOUT:
	case NBV_EPROTO:
	case NBV_EFAULT:
	case NBV_ECLOSED:
	case NBV_EUNSUP:
	case NBV_ESTATE: return NBV_EXIT_DEVICE;
	case NBV_EPARSE: return NBV_EXIT_USAGE;
	default: return err > 0 ? NBV_EXIT_OK : NBV_EXIT_ERROR;
	}
}

bool cmd_wants_help(int argc, char **argv)
{
	for (int i = 1; i < argc && argv; i++)
		if (argv[i] && (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0))
			return true;
	return false;
}

/* name == s with '-' and '_' the same character. */
static bool same_name(const char *s, const char *name)
{
	size_t i = 0;
	for (; name[i] && s[i]; i++) {
		char a = s[i] == '-' ? '_' : s[i], b = name[i] == '-' ? '_' : name[i];
		if (a != b)
			return false;
	}
	return name[i] == '\0' && s[i] == '\0';
}

bool cmd_opt(const char *arg, const char *name, const char *alias)
{
	if (!arg || strncmp(arg, "--", 2) != 0)
		return false;
	return same_name(arg + 2, name) || (alias && same_name(arg + 2, alias));
}

int cmd_parse(const char *cmd, int argc, char **argv, const struct cmd_optdef *defs, size_t n,
	      const char **positional, void (*usage)(FILE *))
{
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
			usage(stdout);
			return NBV_EXIT_OK;
		}
		const struct cmd_optdef *d = NULL;
		for (size_t k = 0; k < n && !d; k++)
			if (cmd_opt(a, defs[k].name, defs[k].alias))
				d = &defs[k];
		if (!d && positional && !*positional && a[0] != '-') {
			*positional = a;
			continue;
		}
		if (!d) {
			fprintf(stderr, "nbvmap %s: unknown %s '%s'\n", cmd,
				a[0] == '-' ? "option" : "argument", a);
			usage(stderr);
			return NBV_EXIT_USAGE;
		}
		if (d->kind == CMD_SET || d->kind == CMD_CLEAR) {
			*(bool *)d->dst = d->kind == CMD_SET;
			continue;
		}
		if (!v) {
			fprintf(stderr, "nbvmap %s: %s needs a value\n", cmd, a);
			return NBV_EXIT_USAGE;
		}
		i++;
		double x;
		if (d->kind == CMD_STR) {
			*(const char **)d->dst = v;
			continue;
		}
		if (!cmd_num_arg(cmd, a, v, d->lo, d->hi, &x))
			return NBV_EXIT_USAGE;
		if (d->kind != CMD_NUM && x != floor(x)) {
			fprintf(stderr, "nbvmap %s: %s needs an integer in [%g, %g], got '%s'\n",
				cmd, a, d->lo, d->hi, v);
			return NBV_EXIT_USAGE;
		}
		switch (d->kind) {
		case CMD_NUM: *(double *)d->dst = x; break;
		case CMD_UINT: *(unsigned *)d->dst = (unsigned)x; break;
		case CMD_INT: *(int *)d->dst = (int)x; break;
		case CMD_U8: *(uint8_t *)d->dst = (uint8_t)x; break;
		case CMD_U32: *(uint32_t *)d->dst = (uint32_t)x; break;
		default: break;
		}
	}
	return -1;
}
