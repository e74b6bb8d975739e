#!/bin/sh
# Inside the VM of tests/vcan/vm.sh (busybox sh as /init's child, cwd = the copied tree
# with bin/ in PATH): load the CAN modules, create vcan0 (the bus), vcan1 (a second
# interface, for interface filtering and the interface-down checks) and vcan2 (its
# transmit queue a plugged qdisc, so sends fill it: ENOBUFS), then run the checks of
# issue 17 and print "vcan: N passed, N failed". Exit 0 only if every check passed; a
# skipped cmocka test counts as failed (this VM exists so that nothing skips).
set -u
pass=0
fail=0
ok() { pass=$((pass + 1)); echo "PASS $1: $2"; }
ko() { fail=$((fail + 1)); echo "FAIL $1: $2"; }
up() { cut -d' ' -f1 /proc/uptime; }
since() { awk -v a="$1" -v b="$(up)" 'BEGIN { printf "%.1f s", b - a }'; }
show() { sed 's/^/    /' "$1" | tail -n "${2:-20}"; }
# Raw sockets bound to vcan0 (the kernel's receive lists), to start a peer only once the
# listener is there (the live replay gives up after 1 s without traffic).
nrx() { grep -E '^ +vcan0 +[0-9A-Fa-f]+ ' /proc/net/can/rcvlist_all | wc -l; }
wait_rx() { # count before: wait (at most 30 s) for one more
	for i in $(seq 300); do
		[ "$(nrx)" -gt "$1" ] && return 0
		sleep 0.1
	done
	return 1
}

mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mkdir -p /dev/pts && mount -t devpts -o ptmxmode=666 devpts /dev/pts
[ -e /dev/ptmx ] || ln -s pts/ptmx /dev/ptmx
mount -t tmpfs tmp /tmp
# nbv_only=LIST on the kernel command line (NBV_VCAN_ONLY of vm.sh): run only those checks.
only=$(sed -n 's/.*nbv_only=\([^ ]*\).*/\1/p' /proc/cmdline)
want() { case ",${only:-all}," in *,all,* | *,"$1",*) return 0 ;; esac; skipped=$((skipped + 1)); return 1; }
skipped=0
echo "vcan: kernel $(uname -r), booted in $(up) s, $(grep -c ^processor /proc/cpuinfo) CPUs"

setup() {
	for m in can can-raw can-dev vcan sch_plug; do
		insmod /lib/can/$m.ko || return 1
	done
	for i in vcan0 vcan1 vcan2; do
		ip link add dev $i type vcan && ip link set up $i || return 1
	done
	# Frames stay in the plugged queue (64 bytes = 4 CAN_MTU skbs); the next is dropped.
	# iproute2's tc (busybox sh runs its own applets first, and busybox tc has no plug).
	/usr/bin/tc qdisc add dev vcan2 root plug limit 64
}
if setup >/tmp/setup.err 2>&1; then
	ok setup "can, can-raw, can-dev, vcan, sch_plug loaded; vcan0 vcan1 vcan2 up"
else
	ko setup "$(cat /tmp/setup.err)"
	echo "vcan: $pass passed, $fail failed"
	exit 1
fi

# ---- 1. the SocketCAN backend and the Robuter driver on kernel CAN (cmocka) ------------
if want socketcan; then
t=$(up)
NBV_VCAN_FULL_IFACE=vcan2 NBV_VCAN_IFACE2=vcan1 timeout 300 test_vcan >/tmp/t1.out 2>&1
rc=$?
n_ok=$(sed -n 's/^\[  PASSED  \] \([0-9]*\) test.*/\1/p' /tmp/t1.out)
n_bad=$(sed -n 's/^\[  \(FAILED\|SKIPPED\)  \] \([0-9]*\) test.*/\2/p' /tmp/t1.out |
	awk '{ n += $1 } END { print n + 0 }')
grep -E '^\[ *(OK|FAILED|SKIPPED|ERROR) *\]|vcan probe|timestamp|ENOBUFS|interface|bus-off' \
	/tmp/t1.out | grep -v '^\[  \(PASSED\|FAILED\|SKIPPED\)  \] [0-9]' | sed 's/^/    /'
if [ "$rc" = 0 ] && [ "${n_ok:-0}" -gt 0 ] && [ "$n_bad" = 0 ]; then
	ok socketcan "test_vcan: ${n_ok} cmocka tests passed, none skipped ($(since "$t"))"
else
	ko socketcan "test_vcan exit $rc, ${n_ok:-0} passed, $n_bad failed or skipped ($(since "$t"))"
	show /tmp/t1.out 40
fi

fi

# ---- 2. canplayer replays the recorded log onto vcan0; nbvmap listens on SocketCAN ------
if want replay; then
t=$(up)
log=tests/data/robuter_drive.log
nbvmap base replay --candump "$log" --out /tmp/off.odom --print-every 0 >/tmp/off.txt 2>&1
rc_off=$?
n0=$(nrx)
nbvmap base replay --can socketcan:vcan0 --out /tmp/live.odom --print-every 0 \
	>/tmp/live.txt 2>&1 &
pid=$!
wait_rx "$n0" || { echo "    (no receiver on vcan0 after 30 s)"; sed "s/^/    /" /proc/net/can/rcvlist_all; }
# The log was recorded on can0; canplayer maps it onto vcan0.
timeout 120 canplayer -I "$log" vcan0=can0 >/tmp/cp.txt 2>&1
rc_cp=$?
wait $pid
rc_live=$?
grep -v '^#' /tmp/off.odom | cut -d' ' -f2- >/tmp/off.xyt
grep -v '^#' /tmp/live.odom | cut -d' ' -f2- >/tmp/live.xyt
n_off=$(wc -l </tmp/off.xyt)
if [ "$rc_off" = 0 ] && [ "$rc_cp" = 0 ] && [ "$rc_live" = 0 ] && [ "$n_off" -gt 100 ] &&
	cmp -s /tmp/off.xyt /tmp/live.xyt; then
	ok replay "canplayer -> vcan0 -> nbvmap base replay: $n_off samples, x y theta identical to the offline replay; $(sed 's/.*final pose/final pose/; s/ ->.*//' /tmp/live.txt) ($(since "$t"))"
else
	ko replay "offline exit $rc_off, canplayer exit $rc_cp, live exit $rc_live; $n_off offline vs $(wc -l </tmp/live.xyt) live samples ($(since "$t"))"
	cat /tmp/cp.txt /tmp/off.txt /tmp/live.txt | sed 's/^/    /'
	diff /tmp/off.xyt /tmp/live.xyt | head -n 6 | sed 's/^/    /'
fi

fi

# ---- 3. the Robuter driver against the CiA 402 emulator (another process) on vcan0 ------
# The CANopen timeouts at ten times their defaults: under TCG on a busy host a process may
# not run for a few hundred ms (measured: SDO answers later than 100 ms, heartbeat gaps
# over 300 ms with 8 busy processes per host core); the behaviours are under test here,
# the defaults' timing on simulated clocks in test_robuter_emu.
SLACK="--can_sdo_timeout_ms 1000 --can_hb_timeout_ms 3000 --can_drive_hb_timeout_ms 2500"
printf '[can]\ncan_sdo_timeout_ms = 1000\ncan_hb_timeout_ms = 3000\ncan_drive_hb_timeout_ms = 2500\ncan_stale_cycles = 50\n' >/tmp/slack.conf
if want drive; then
t=$(up)
mkdir -p /tmp/cd && rm -f /tmp/cd/*
nbvmap sim --world tests/data/wire_room.world --can_serve socketcan:vcan0 --duration 120 \
	>/tmp/sim3.out 2>/tmp/sim3.err &
sim=$!
(cd /tmp/cd && exec candump -l vcan0) &
dump=$!
sleep 2
timeout 120 nbvmap base drive --config /tmp/slack.conf --can socketcan:vcan0 --v 0.3 \
	--omega 0.4 --duration 3 --record /tmp/drv.log >/tmp/drive.txt 2>&1
rc_drive=$?
sleep 1
kill -INT $dump
kill -TERM $sim
wait $dump
wait $sim
rc_sim=$?
cd_log=$(ls /tmp/cd/candump-*.log 2>/dev/null | head -n 1)
check3() {
	[ "$rc_drive" = 0 ] || { echo "nbvmap base drive exit $rc_drive"; return 1; }
	[ "$rc_sim" = 0 ] || { echo "nbvmap sim exit $rc_sim"; return 1; }
	[ -s "$cd_log" ] || { echo "candump -l wrote nothing"; return 1; }
	# can-utils' own decoder reads both recordings, every frame of them.
	for f in "$cd_log" /tmp/drv.log; do
		n_in=$(grep -c '^(' "$f")
		ifs=$(awk '{ print $2 }' "$f" | sort -u | tr '\n' ' ')
		log2asc -I "$f" -O /tmp/asc $ifs || { echo "log2asc rejected $f"; return 1; }
		n_asc=$(grep -cE '^ *[0-9]+\.[0-9]+ +[0-9]+ ' /tmp/asc)
		[ "$n_asc" = "$n_in" ] ||
			{ echo "log2asc decoded $n_asc of $n_in frames of $f"; return 1; }
		echo "log2asc: $n_asc frames of $(basename "$f")"
	done
	nbvmap base replay --candump "$cd_log" --out /tmp/cd.odom --print-every 0 \
		>/tmp/cdrep.txt 2>&1 || { cat /tmp/cdrep.txt; return 1; }
	nbvmap base replay --candump /tmp/drv.log --out /tmp/drv.odom --print-every 0 \
		>/tmp/drvrep.txt 2>&1 || { cat /tmp/drvrep.txt; return 1; }
	# The bus as candump saw it replays to the same trajectory as the driver's own record:
	# the driver's samples first, then at most 25 more (0.5 s of TPDOs that came after
	# the driver had closed its record), all at the driver's last pose (at rest). Both
	# end where the driver said it ended: heading to print precision (it depends only on
	# the last wheel positions), x y within 5 mm: a replay completes a sample at every
	# pair of TPDO1s, while a live driver that was not scheduled for a while integrates
	# the wheel steps it finds queued together (measured: identical to 3 decimals at a
	# host load of 7, 2.3 mm apart at a load of 12).
	grep -v '^#' /tmp/cd.odom | cut -d' ' -f2- >/tmp/cd.xyt
	grep -v '^#' /tmp/drv.odom | cut -d' ' -f2- >/tmp/drv.xyt
	n_drv=$(grep -c . /tmp/drv.xyt)
	n_cd=$(grep -c . /tmp/cd.xyt)
	last=$(tail -n 1 /tmp/drv.xyt)
	n_rest=$(tail -n +$((n_drv + 1)) /tmp/cd.xyt | grep -vxF "$last" | wc -l)
	head -n "$n_drv" /tmp/cd.xyt | cmp -s - /tmp/drv.xyt && [ "$n_rest" = 0 ] &&
		[ "$n_cd" -le $((n_drv + 25)) ] ||
		{ echo "replays differ ($n_cd vs $n_drv samples)"; diff /tmp/cd.xyt /tmp/drv.xyt | head; return 1; }
	awk '/^final pose/ { x = $4; y = $6; th = $8 } END { print x, y, th }' /tmp/drive.txt >/tmp/fin.drv
	near() { # two "x y theta" lines agree: 5 mm, 0.0006 rad (3-decimal printing)
		awk 'NR == FNR { for (i = 1; i <= 3; i++) a[i] = $i; next }
		     { for (i = 1; i <= 3; i++) { d = a[i] - $i; if (d < 0) d = -d
			if (d > (i < 3 ? 0.005 : 0.0006)) bad = 1 } }
		     END { exit bad }' "$1" "$2"
	}
	tail -n 1 /tmp/drv.xyt >/tmp/fin.rep
	tail -n 1 /tmp/cd.xyt >/tmp/fin.cd
	near /tmp/fin.drv /tmp/fin.rep && near /tmp/fin.drv /tmp/fin.cd ||
		{ echo "driver final pose $(cat /tmp/fin.drv), replays $(cat /tmp/fin.rep) / $(cat /tmp/fin.cd)"; return 1; }
	echo "replays $n_drv / $n_cd samples, final pose $(cat /tmp/fin.cd) (driver: $(cat /tmp/fin.drv))"
}
if check3 >/tmp/c3.txt 2>&1; then
	ok drive "base drive on socketcan:vcan0 vs nbvmap sim --can_serve: $(tr '\n' ';' </tmp/c3.txt) ($(since "$t"))"
else
	ko drive "$(tr '\n' ';' </tmp/c3.txt) ($(since "$t"))"
	cat /tmp/drive.txt /tmp/sim3.err | sed 's/^/    /' | tail -n 30
fi

fi

# ---- 4. the whole wire-level mission, base on socketcan:vcan0 vs slcan -------------------
WORLD=tests/data/wire_room.world
# tests/support/wire_rig.h WIRE_OPTS (a short mission with fast motion), but the LMS at
# 19200 Bd instead of 500000: about 5 scans/s instead of 75, so that the scan watchdog
# (4 scan periods: 780 ms instead of 150 ms) tolerates an emulated CPU on a busy host
# (measured with 6-10 runnable processes per host core: scan gaps of 155-204 ms at
# 500000 Bd, 410 ms at 38400 Bd); the CAN timeouts with the slack of check 3 (stale
# feedback 50 cycles, odometry 1.5 s), and 200 ms of silence inside an LMS telegram
# before the driver takes it as cut (lms_interbyte_ms, default 40): the emulator thread
# may not run for that long.
OPTS="--r_max_m 4 --step_limit 2 --v_max_mps 1.0 --omega_max_radps 3 --acc_max_mps2 2
	--alpha_max_radps2 6 --heading_tol_rad 0.02 --pos_tol_m 0.02 --lms_baud 19200
	--can_stale_cycles 50 --odom_timeout_ms 1500 --seed 1 --quiet $SLACK --lms_interbyte_ms 200
	$(sed -n 's/.*nbv_opts=\([^ ]*\).*/\1/p' /proc/cmdline | tr , ' ')"
mission() { # name [--can_serve SPEC]: nbvmap sim + nbvmap explore; writes /tmp/m/NAME.*
	name=$1
	shift
	rm -f /tmp/m/$name.fifo && mkfifo /tmp/m/$name.fifo
	nbvmap sim --world $WORLD --seed 1 --r_max_m 4 "$@" </tmp/m/$name.fifo \
		>/tmp/m/$name.sim 2>/tmp/m/$name.simerr &
	spid=$!
	exec 3>/tmp/m/$name.fifo # the simulator runs until this closes
	for i in $(seq 300); do
		[ "$(grep -c '^lms \|^can ' /tmp/m/$name.sim)" = 2 ] && break
		sleep 0.1
	done
	lms=$(awk '$1 == "lms" { print $2 }' /tmp/m/$name.sim)
	can=$(awk '$1 == "can" { print $2 }' /tmp/m/$name.sim)
	# shellcheck disable=SC2086
	timeout 600 nbvmap explore --lms "$lms" --can "$can" --out /tmp/m/$name $OPTS \
		>/tmp/m/$name.out 2>&1
	echo $? >/tmp/m/$name.rc
	exec 3>&-
	wait $spid
	map_error $WORLD /tmp/m/$name/map.txt >/tmp/m/$name.err 2>&1
	# "stopped (...): true pose ..., coverage 86.8 % ..." from the simulator
	sed -n 's/.*stopped.*coverage \([0-9.]*\) %.*/\1/p' /tmp/m/$name.simerr >/tmp/m/$name.cov
	sed -n 's/.*stopped.*, \([0-9]*\) collisions.*/\1/p' /tmp/m/$name.simerr >/tmp/m/$name.col
}
jnum() { sed -n "s/.*\"$2\": *\([-0-9.e]*\).*/\1/p" "$1" | head -n 1; }
if want mission; then
mkdir -p /tmp/m
t=$(up)
mission slcan
t_sl=$(since "$t")
t=$(up)
mission vcan --can_serve socketcan:vcan0
t_vc=$(since "$t")
check4() {
	for n in slcan vcan; do
		rc=$(cat /tmp/m/$n.rc)
		[ "$rc" = 0 ] || { echo "$n: explore exit $rc: $(tail -n 3 /tmp/m/$n.out)"; return 1; }
		[ "$(jnum /tmp/m/$n/summary.json steps)" = 2 ] || { echo "$n: not 2 steps"; return 1; }
		[ -s /tmp/m/$n.err ] && grep -q '^rms_m ' /tmp/m/$n.err ||
			{ echo "$n: map error: $(cat /tmp/m/$n.err)"; return 1; }
	done
	# Tolerances (see README "Kernel SocketCAN in a VM"): the two runs differ in control
	# timing, so in scans and in the second position chosen.
	awk -v ps="$(jnum /tmp/m/slcan/summary.json map_points)" \
	    -v pv="$(jnum /tmp/m/vcan/summary.json map_points)" \
	    -v rs="$(awk '$1 == "rms_m" { print $2 }' /tmp/m/slcan.err)" \
	    -v rv="$(awk '$1 == "rms_m" { print $2 }' /tmp/m/vcan.err)" \
	    -v cs="$(head -n 1 /tmp/m/slcan.cov)" -v cv="$(head -n 1 /tmp/m/vcan.cov)" \
	    -v ks="$(cat /tmp/m/slcan.col)" -v kv="$(cat /tmp/m/vcan.col)" '
	BEGIN {
		printf "map points %d (slcan %d), map error rms %.1f mm (slcan %.1f), coverage %.1f %% (slcan %.1f), collisions %d %d\n",
			pv, ps, 1e3 * rv, 1e3 * rs, cv, cs, kv, ks
		bad = 0
		if (ps <= 0 || pv <= 0 || cs == "" || cv == "" || ks == "" || kv == "") bad = 1
		if (rv > 0.020 || rs > 0.020) bad = 1                  # RMS_MAX_M of test_wire_mission
		d = rv - rs; if (d < 0) d = -d; if (d > 0.012) bad = 1 # RMS_EXTRA_M
		d = pv - ps; if (d < 0) d = -d; if (d > 0.35 * ps) bad = 1
		d = cv - cs; if (d < 0) d = -d; if (d > 15) bad = 1
		if (kv != 0 || ks != 0) bad = 1
		exit bad
	}'
}
if check4 >/tmp/c4.txt 2>&1; then
	ok mission "explore with the base on socketcan:vcan0 vs slcan, seed 1: $(cat /tmp/c4.txt) (slcan run $t_sl, vcan run $t_vc)"
else
	ko mission "$(tr '\n' ';' </tmp/c4.txt) (slcan run $t_sl, vcan run $t_vc)"
	for n in slcan vcan; do
		echo "    -- $n"
		cat /tmp/m/$n.out /tmp/m/$n.simerr | sed 's/^/    /' | tail -n 12
	done
fi

fi

[ "$skipped" = 0 ] || ko partial "$skipped checks not run (nbv_only=$only)"
echo "vcan: $pass passed, $fail failed"
[ "$fail" = 0 ]
