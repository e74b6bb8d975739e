/* Exit codes of the subcommands (cmd.h). */
#include "firmware/cmd.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>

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
