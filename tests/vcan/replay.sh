#!/bin/sh
# vcan replay: where the kernel has vcan, create vcan0, replay the recorded drive
# (tests/data/robuter_drive.log) onto it with can-utils canplayer while
# `nbvmap base replay --can socketcan:vcan0` listens through SocketCAN, and compare the
# reconstructed odometry with tests/data/robuter_drive.odom. Where the kernel lacks CAN
# (or vcan, or the tools, or the rights to create the interface) it prints a SKIP line
# with the reason and exits 77; it never reports a pass it did not check.
#
# usage: sh tests/vcan/replay.sh [BUILD_DIR]     (from the repository root)
set -u
build=${1:-build}
log=tests/data/robuter_drive.log
ref=tests/data/robuter_drive.odom
iface=vcan0

skip() { echo "SKIP vcan replay: $*"; exit 77; }
fail() { echo "FAIL vcan replay: $*"; exit 1; }

[ -f "$log" ] && [ -f "$ref" ] || fail "run from the repository root ($log missing)"
[ -x "$build/nbvmap" ] || fail "$build/nbvmap not built (make)"
command -v canplayer >/dev/null 2>&1 || skip "canplayer not found (apt-get install can-utils)"
command -v ip >/dev/null 2>&1 || skip "ip (iproute2) not found"

if ! ip link show "$iface" >/dev/null 2>&1; then
	modprobe vcan >/dev/null 2>&1 || true
	err=$(ip link add dev "$iface" type vcan 2>&1) ||
		skip "cannot create $iface: ${err:-unknown error} (kernel without vcan, or not root)"
	created=1
else
	created=0
fi
ip link set up "$iface" 2>/dev/null || skip "cannot bring $iface up"
cleanup() { [ "$created" = 1 ] && ip link del dev "$iface" 2>/dev/null; rm -f "$out" "$msg"; }
out=$(mktemp) msg=$(mktemp)
trap cleanup EXIT

# The listener ends 1 s after the last cycle; give it a moment to bind first.
"$build/nbvmap" base replay --can "socketcan:$iface" --out "$out" --print-every 0 >"$msg" 2>&1 &
pid=$!
sleep 0.5
if ! kill -0 "$pid" 2>/dev/null; then
	wait "$pid"
	grep -q EAFNOSUPPORT "$msg" && skip "kernel has no CAN: $(cat "$msg")"
	fail "listener died: $(cat "$msg")"
fi
canplayer -I "$log" "$iface=can0" 2>"$msg.cp" || {
	kill "$pid" 2>/dev/null
	e=$(cat "$msg.cp"); rm -f "$msg.cp"
	case "$e" in *"not supported"*) skip "canplayer: $e" ;; esac
	fail "canplayer failed: $e"
}
rm -f "$msg.cp"
wait "$pid" || fail "nbvmap base replay failed: $(cat "$msg")"

# Same samples, same poses (times differ: canplayer replays in real time).
awk 'FNR == 1 { f++ } /^#/ { next }
     f == 1 { n1++; x1[n1] = $2; y1[n1] = $3; h1[n1] = $4 }
     f == 2 { n2++; x2[n2] = $2; y2[n2] = $3; h2[n2] = $4 }
     END {
	if (n1 != n2) { printf "samples %d, expected %d\n", n2, n1; exit 1 }
	for (i = 1; i <= n1; i++) {
		d = x1[i] - x2[i]; if (d < 0) d = -d; if (d > 1e-5) bad++
		d = y1[i] - y2[i]; if (d < 0) d = -d; if (d > 1e-5) bad++
		d = h1[i] - h2[i]; if (d < 0) d = -d; if (d > 1e-5) bad++
	}
	if (bad) { printf "%d coordinates differ by more than 1e-5\n", bad; exit 1 }
	printf "%d samples, final pose %s %s %s\n", n1, x1[n1], y1[n1], h1[n1]
     }' "$ref" "$out" >"$msg" 2>&1 || fail "odometry differs: $(cat "$msg")"
echo "PASS vcan replay: $(cat "$msg")"
