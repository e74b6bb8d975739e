#!/bin/sh
# Runs every test binary given, keeps going after a failure, and exits non-zero
# if any failed. Each binary prints cmocka's own summary. NBV_TEST_WRAPPER (e.g.
# "valgrind -q --error-exitcode=9") runs each binary under a tool.
build=$1; shift
failed=""
for t in "$@"; do
	echo "== $t"
	NBV_BUILD="$build" ${NBV_TEST_WRAPPER:-} "$t" || failed="$failed $(basename "$t")"
done
if [ -n "$failed" ]; then
	echo "FAILED test programs:$failed"
	exit 1
fi
