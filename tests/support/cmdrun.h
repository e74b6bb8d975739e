/*
 * Running the built programs and helper scripts from cmocka tests: a temporary
 * directory, a shell command's exit status, and the Python with the ROS 1 packages that
 * the bag tests check against.
 */
#ifndef NBV_TEST_CMDRUN_H
#define NBV_TEST_CMDRUN_H

#include <stdbool.h>
#include <stddef.h>

/* mkdtemp("/tmp/nbv_test_<name>_XXXXXX") into dir (cap bytes); 0 or -1. */
int cmdrun_tmpdir(char *dir, size_t cap, const char *name);

/* rm -rf dir; 0 or -1. */
int cmdrun_rmdir(const char *dir);

/* The exit status of `sh -c CMD` (128 when it did not exit normally). */
int cmdrun(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* NBV_BUILD/nbvmap (default build/nbvmap) into prog; true when it is executable. */
bool cmdrun_prog(char *prog, size_t cap);

/* The Python with rosbag and the message packages: $NBV_PYTHON or /usr/bin/python3. */
const char *cmdrun_python(void);

/* True when cmdrun_python() imports rosbag, genpy and the message packages; otherwise
 * false after printing the reason (the caller skips). */
bool cmdrun_have_rosbag(void);

#endif
