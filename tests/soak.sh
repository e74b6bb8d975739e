#!/bin/sh
# Loaded soak of the real-time test binaries (issue 12): runs each of them RUNS times
# in a row beside `stress-ng --cpu CPUS` (CPU hogs on every core of a 2-core machine)
# and prints "soak NAME: P/RUNS passed" per binary. Exit 1 if any run failed.
#   sh tests/soak.sh BUILD [RUNS] [CPUS]     (defaults: 1 run, 2 hogs)
#   sh tests/soak.sh --list                  the binaries it runs (paths under BUILD/)
# It runs from the repository root (the wire tests load tests/data/...); BUILD relative
# to it or absolute. SOAK_TESTS overrides the list of binaries (names under
# BUILD/tests/, e.g. "integration/test_lms_pty unit/test_slcan").
# Each run is bounded by `timeout` (SOAK_TIMEOUT seconds, default 300) so a hang fails
# instead of stalling CI. Without stress-ng the load is missing: that is an error, the
# soak would prove nothing. The whole output of a failed run is kept in SOAK_LOGDIR
# (default: a new directory under TMPDIR, named on stdout); the load average is printed
# at the start and after each binary (the soak's load besides the hogs).
build=${1:?usage: tests/soak.sh BUILD [RUNS] [CPUS]}
runs=${2:-1}
cpus=${3:-2}
tmo=${SOAK_TIMEOUT:-300}
cd "$(dirname "$0")/.." || exit 1
# Every test binary with wall-clock threads: the emulators on ptys / socketpairs, the
# drivers' reader threads, the wire rig (test_vcan needs a VM: make test-vcan).
REALTIME="integration/test_lms_pty integration/test_lms_cli integration/test_robuter_slcan
integration/test_wire_mission integration/test_wire_faults_lms integration/test_wire_faults_can
integration/test_wire_cli integration/test_robuter_emu unit/test_slcan unit/test_canbus
unit/test_socketcan"
REALTIME=${SOAK_TESTS:-$REALTIME}
if [ "$build" = --list ]; then
	# what to build first: make $(sh tests/soak.sh --list | sed 's|^|build/|')
	for t in $REALTIME; do echo "tests/$t"; done
	exit 0
fi
command -v stress-ng >/dev/null || { echo "soak: stress-ng not installed (tests/deps.sh)"; exit 1; }
for t in $REALTIME; do
	[ -x "$build/tests/$t" ] || { echo "soak: $build/tests/$t missing (make first)"; exit 1; }
done
logdir=${SOAK_LOGDIR:-$(mktemp -d "${TMPDIR:-/tmp}/nbv_soak.XXXXXX")}
mkdir -p "$logdir" || exit 1
load() { cut -d' ' -f1-3 /proc/loadavg 2>/dev/null; }
stress-ng --cpu "$cpus" --quiet &
hog=$!
trap 'kill "$hog" 2>/dev/null; wait "$hog" 2>/dev/null' EXIT
done_rounds=0 # complete rounds (a stopped soak may have run some binaries once more)
# The tally per binary, also when the soak is stopped (INT/TERM: after the run under way).
tally() {
	for t in $REALTIME; do
		name=$(basename "$t")
		ok=$(grep -cx "$name" "$logdir/passed" 2>/dev/null)
		ran=$(grep -cx "$name" "$logdir/ran" 2>/dev/null)
		echo "soak $name: ${ok:-0}/${ran:-0} passed"
	done
	rm -f "$logdir/passed" "$logdir/ran"
}
trap 'echo "soak: stopped during round $((done_rounds + 1))"; tally; exit 1' INT TERM
sleep 1
echo "soak: $runs run(s) each beside stress-ng --cpu $cpus; load average $(load); logs of failed runs in $logdir"
# Round-robin: round i runs every binary once, so an interrupted soak still has the
# same number of runs of each; a line per failed run, the tally per binary at the end.
bad=0
i=0
while [ "$i" -lt "$runs" ]; do
	i=$((i + 1))
	for t in $REALTIME; do
		name=$(basename "$t")
		log="$logdir/$name.$i.log"
		if NBV_BUILD="$build" timeout "$tmo" "$build/tests/$t" >"$log" 2>&1; then
			echo "$name" >>"$logdir/ran"
			echo "$name" >>"$logdir/passed"
			rm -f "$log"
		else
			rc=$?
			echo "$name" >>"$logdir/ran"
			echo "soak $name: run $i failed (exit $rc, $log):"
			grep -E "FAILED|ERROR|Failure|error|\[  FAILED|failed" "$log" | head -20
			bad=1
		fi
	done
	done_rounds=$i
	echo "soak: round $i of $runs done at $(date -u +%H:%M:%S) (load average $(load))"
done
tally
[ -n "$SOAK_LOGDIR" ] || [ "$bad" = 1 ] || rmdir "$logdir" 2>/dev/null
exit "$bad"
