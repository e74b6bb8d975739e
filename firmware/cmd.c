/* Exit codes of the subcommands (cmd.h). */
#include "firmware/cmd.h"

#include "core/nbv_err.h"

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
