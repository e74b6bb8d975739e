#!/bin/sh
# Loaded soak of the real-time test binaries (issue 12): runs each of them RUNS times
# in a row beside `stress-ng --cpu CPUS` (CPU hogs on every core of a 2-core machine)
# and prints "soak NAME: P/RUNS passed" per binary. Exit 1 if any run failed.
#   sh tests/soak.sh BUILD [RUNS] [CPUS]     (defaults: 1 run, 2 hogs)
# It runs from the repository root (the wire tests load tests/data/...); BUILD relative
# to it or absolute. SOAK_TESTS overrides the list of binaries.
# Each run is bounded by `timeout` (SOAK_TIMEOUT seconds, default 300) so a hang fails
# instead of stalling CI. Without stress-ng the load is missing: that is an error, the
# soak would prove nothing.
build=${1:?usage: tests/soak.sh BUILD [RUNS] [CPUS]}
runs=${2:-1}
cpus=${3:-2}
tmo=${SOAK_TIMEOUT:-300}
cd "$(dirname "$0")/.." || exit 1
REALTIME="test_lms_pty test_lms_cli test_robuter_slcan test_wire_mission test_wire_faults_lms
test_wire_faults_can test_wire_cli"
REALTIME=${SOAK_TESTS:-$REALTIME}
command -v stress-ng >/dev/null || { echo "soak: stress-ng not installed (tests/deps.sh)"; exit 1; }
for t in $REALTIME; do
	[ -x "$build/tests/integration/$t" ] || { echo "soak: $build/tests/integration/$t missing (make first)"; exit 1; }
done
stress-ng --cpu "$cpus" --quiet &
hog=$!
trap 'kill "$hog" 2>/dev/null; wait "$hog" 2>/dev/null' EXIT
trap 'exit 1' INT TERM
sleep 1
bad=0
log=$(mktemp)
for t in $REALTIME; do
	ok=0
	i=0
	while [ "$i" -lt "$runs" ]; do
		i=$((i + 1))
		if NBV_BUILD="$build" timeout "$tmo" "$build/tests/integration/$t" >"$log" 2>&1; then
			ok=$((ok + 1))
		else
			echo "soak $t: run $i failed:"
			grep -E "FAILED|ERROR|Failure|error|\[  FAILED|failed" "$log" | head -20
		fi
	done
	echo "soak $t: $ok/$runs passed"
	[ "$ok" = "$runs" ] || bad=1
done
rm -f "$log"
exit "$bad"
