#include "core/nbv_err.h"

const char *nbv_strerror(int code)
{
	switch (code) {
	case NBV_OK: return "success";
	case NBV_EINVAL: return "invalid argument";
	case NBV_EIO: return "I/O error";
	case NBV_ETIMEDOUT: return "timed out";
	case NBV_EPROTO: return "protocol error";
	case NBV_EFULL: return "capacity full";
	case NBV_EUNSUP: return "not supported";
	case NBV_ESTATE: return "wrong state";
	case NBV_EDEGEN: return "degenerate input";
	case NBV_EPARSE: return "parse error";
	case NBV_ENOENT: return "not found";
	case NBV_EFAULT: return "device fault";
	case NBV_ESAFETY: return "aborted for safety";
	case NBV_ECLOSED: return "link closed";
	default: return code > 0 ? "success (count)" : "unknown error";
	}
}
