#!/bin/sh
# Runs every test binary given, keeps going after a failure, and exits non-zero
# if any failed. Each binary prints cmocka's own summary. NBV_TEST_WRAPPER (e.g.
# "valgrind -q --error-exitcode=9") runs each binary under a tool.
#
# The real-time tests (the drivers against the emulators on ptys at line rate, the wire
# rig) depend on thread scheduling: on a loaded 2-core machine an emulator thread can
# stall for 100-150 ms, which the safety timeouts rightly treat as lost feedback. They
# get one rerun after a failure, announced on a RETRY line; failing twice fails.
REALTIME="test_lms_pty test_lms_cli test_robuter_slcan test_wire_mission test_wire_faults_lms
test_wire_faults_can test_wire_cli"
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
	name=$(basename "$t")
	case " $(echo $REALTIME) " in
	*" $name "*)
		echo "RETRY $name: failed once (real-time test; scheduling on a loaded machine?), running it again"
		NBV_BUILD="$build" ${NBV_TEST_WRAPPER:-} "$t" && continue ;;
	esac
	failed="$failed $name"
done
if [ -n "$failed" ]; then
	echo "FAILED test programs:$failed"
	exit 1
fi
