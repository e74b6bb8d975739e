#include "tests/support/cmdrun.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

int cmdrun_tmpdir(char *dir, size_t cap, const char *name)
{
	int n = snprintf(dir, cap, "/tmp/nbv_test_%s_XXXXXX", name);
	return n > 0 && (size_t)n < cap && mkdtemp(dir) ? 0 : -1;
}

int cmdrun_rmdir(const char *dir)
{
	return cmdrun("rm -rf '%s'", dir) == 0 ? 0 : -1;
}

int cmdrun(const char *fmt, ...)
{
	char cmd[4096];
	va_list ap;
	va_start(ap, fmt);
	int n = vsnprintf(cmd, sizeof cmd, fmt, ap);
	va_end(ap);
	if (n < 0 || (size_t)n >= sizeof cmd)
		return 128;
	int rc = system(cmd);
	return rc != -1 && WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
}

bool cmdrun_prog(char *prog, size_t cap)
{
	const char *b = getenv("NBV_BUILD");
	snprintf(prog, cap, "%s/nbvmap", b && b[0] ? b : "build");
	return access(prog, X_OK) == 0;
}

const char *cmdrun_python(void)
{
	const char *py = getenv("NBV_PYTHON");
	return py && py[0] ? py : "/usr/bin/python3";
}

bool cmdrun_have_rosbag(void)
{
	if (cmdrun("%s -c 'import rosbag, genpy, sensor_msgs.msg, nav_msgs.msg, tf2_msgs.msg, "
		   "visualization_msgs.msg' 2>/dev/null",
		   cmdrun_python()) == 0)
		return true;
	fprintf(stderr,
		"skipped: %s cannot import rosbag and the message packages "
		"(NBV_DEPS_ROS=1 sh tests/deps.sh check installs python3-rosbag ...)\n",
		cmdrun_python());
	return false;
}
