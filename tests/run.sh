#!/bin/sh
# Runs every test binary given, keeps going after a failure, and exits non-zero
# if any failed. Each binary prints cmocka's own summary. NBV_TEST_WRAPPER (e.g.
# "valgrind -q --error-exitcode=9") runs each binary under a tool.
#
# Every binary runs once: the real-time tests (the drivers against the emulators on ptys
# at line rate, the wire rig) judge timeouts on arrival times and must pass on a loaded
# machine too (tests/soak.sh runs them beside CPU hogs; .ci/run does once).
build=$1; shift
failed=""
for t in "$@"; do
	echo "== $t"
	if NBV_BUILD="$build" ${NBV_TEST_WRAPPER:-} "$t"; then
		continue
	fi
	failed="$failed $(basename "$t")"
done
if [ -n "$failed" ]; then
	echo "FAILED test programs:$failed"
	exit 1
fi
