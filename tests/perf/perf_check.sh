#!/bin/sh
# Instruction-count guard (make perf-check / make perf-baseline, issue 18).
#
#   perf_check.sh check  PERF_WORK   compare with tests/perf/perf_baseline.txt
#   perf_check.sh record PERF_WORK   (re)write tests/perf/perf_baseline.txt
#
# Every workload of tests/perf/perf_work.c runs under valgrind --tool=callgrind, counting
# only the instructions inside the function(s) of its row below (the workload's setup is
# not counted). Callgrind counts are exactly repeatable for one binary and input, unlike
# wall time on a shared machine, so any change is a change of the code (or of the
# compiler or libc: the baseline file records which it was taken with, and a mismatch is
# reported).
#
# Tolerance PERF_TOL (percent, default 3): a count more than that above its baseline
# fails. Why 3 %: the counts do not vary between runs at all, so the tolerance only has
# to absorb small, deliberate changes (an extra check, a field initialised) that nobody
# should have to re-record for, while a lost optimisation (the warm start of the beam
# walk, a cached table) or an extra pass over the points costs more than that. A count
# more than PERF_TOL below is reported (re-record to keep the guard tight), not failed.
# Exit: 0 within tolerance, 1 regression or missing baseline entry, 2 usage or tool error.
set -u
mode=${1:-}
work=${2:-}
base=tests/perf/perf_baseline.txt
tol=${PERF_TOL:-3}
if [ "$mode" != check ] && [ "$mode" != record ] || [ ! -x "$work" ]; then
	echo "usage: perf_check.sh check|record PERF_WORK (run from the repository root)" >&2
	exit 2
fi
if ! command -v valgrind >/dev/null 2>&1; then
	echo "perf_check: valgrind not installed (tests/deps.sh installs it)" >&2
	exit 2
fi

# workload  function(s) whose instructions count (callgrind --toggle-collect)
workloads='icp_scans icp_match_scans
icp_map icp_align
mapper_step mapper_step
lms_parse lms_parser_feed,lms_parser_next
candump_parse candump_parse_line
carmen_parse carmen_parse_line'

cc_id=$(${CC:-cc} --version 2>/dev/null | head -n 1)
tools="compiler: $cc_id; $(valgrind --version)"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# count NAME FUNCS: Ir collected inside FUNCS while perf_work NAME runs
count() {
	toggles=""
	for f in $(echo "$2" | tr ',' ' '); do
		toggles="$toggles --toggle-collect=$f"
	done
	# shellcheck disable=SC2086
	if ! valgrind --tool=callgrind $toggles --callgrind-out-file="$tmp/cg.$1" \
		"$work" "$1" >"$tmp/out.$1" 2>"$tmp/err.$1"; then
		echo "perf_check: $work $1 failed:" >&2
		cat "$tmp/out.$1" "$tmp/err.$1" >&2
		return 1
	fi
	sed -n 's/.*Collected : \([0-9][0-9]*\).*/\1/p' "$tmp/err.$1" | tail -n 1
}

if [ "$mode" = record ]; then
	{
		echo "# callgrind instruction counts (Ir) of the tests/perf/perf_work.c workloads,"
		echo "# written by make perf-baseline; make perf-check compares against them."
		echo "# tools: $tools"
	} >"$tmp/base"
	echo "$workloads" | while read -r name funcs; do
		n=$(count "$name" "$funcs") || exit 2
		[ -n "$n" ] || { echo "perf_check: no count for $name" >&2; exit 2; }
		printf '%-14s %12s  (%s)\n' "$name" "$n" "$(cat "$tmp/out.$name")"
		echo "$name $n" >>"$tmp/base"
	done || exit 2
	cp "$tmp/base" "$base"
	echo "perf baseline written to $base"
	exit 0
fi

if [ ! -f "$base" ]; then
	echo "perf_check: no $base; record one with make perf-baseline" >&2
	exit 1
fi
recorded=$(sed -n 's/^# tools: //p' "$base")
if [ "$recorded" != "$tools" ]; then
	echo "note: baseline recorded with '$recorded'"
	echo "      this run uses           '$tools' (counts may differ by more than the code)"
fi
printf '%-14s %12s %12s %7s  %s\n' workload baseline now ratio verdict
fail=0
echo "$workloads" >"$tmp/list"
while read -r name funcs; do
	n=$(count "$name" "$funcs") || exit 2
	b=$(awk -v w="$name" '$1 == w { print $2 }' "$base")
	if [ -z "$b" ]; then
		printf '%-14s %12s %12s %7s  %s\n' "$name" - "$n" - "FAIL: no baseline (make perf-baseline)"
		fail=1
		continue
	fi
	verdict=$(awk -v n="$n" -v b="$b" -v t="$tol" 'BEGIN {
		r = n / b
		if (r > 1 + t / 100) v = sprintf("FAIL: %.1f %% more instructions", 100 * (r - 1))
		else if (r < 1 - t / 100) v = sprintf("ok, %.1f %% fewer (re-record: make perf-baseline)", 100 * (1 - r))
		else v = "ok"
		printf "%.4f %s", r, v }')
	ratio=${verdict%% *}
	printf '%-14s %12s %12s %7s  %s\n' "$name" "$b" "$n" "$ratio" "${verdict#* }"
	case $verdict in *FAIL*) fail=1 ;; esac
done <"$tmp/list"
if [ $fail -ne 0 ]; then
	echo "perf-check: FAILED (tolerance $tol %; an intended change: make perf-baseline and commit it)"
	exit 1
fi
echo "perf-check: all workloads within $tol % of the baseline"
