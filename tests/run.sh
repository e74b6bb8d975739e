#!/bin/sh
# Runs every test binary given, keeps going after a failure, and exits non-zero
# if any failed. Each binary prints cmocka's own summary. NBV_TEST_WRAPPER (e.g.
# "valgrind -q --error-exitcode=9") runs each binary under a tool.
#
# Every binary runs once: the real-time tests (the drivers against the emulators on ptys
# at line rate, the wire rig) judge timeouts on arrival times and must pass on a loaded
# machine too (tests/soak.sh runs them beside CPU hogs; .ci/run does once).
build=$1; shift
# The last line is the total over every program's cmocka summary, exactly
# "N passed, N failed, N skipped": this script runs itself with its output copied to a
# file, then counts.
if [ -z "${NBV_RUN_TOTALS:-}" ]; then
	log=$(mktemp) && rcf=$(mktemp) || exit 1
	{ NBV_RUN_TOTALS=1 sh "$0" "$build" "$@"; echo $? > "$rcf"; } 2>&1 | tee "$log"
	count() { sed -n "s/^\[  $1 *\] \([0-9]*\) test.*/\1/p" "$log" | awk '{n += $1} END {print n + 0}'; }
	echo "$(count PASSED) passed, $(count FAILED) failed, $(count SKIPPED) skipped"
	rc=$(cat "$rcf"); rm -f "$log" "$rcf"
	exit "${rc:-1}"
fi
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
