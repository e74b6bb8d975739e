#!/bin/sh
# Real kernel SocketCAN in a small VM (issue 17): boot Debian's own amd64 kernel under
# qemu (TCG, no KVM needed) with an initramfs made of busybox, the kernel's CAN modules
# (can, can-raw, can-dev, vcan, sch_plug), can-utils, iproute2's tc and the project's
# binaries; tests/vcan/guest.sh runs the checks inside on vcan0/vcan1/vcan2 and prints
# "vcan: N passed, N failed" and a result marker on the serial console, then powers off.
# This script reads the marker back from the serial log and exits with its code.
#
# usage: sh tests/vcan/vm.sh [BUILD_DIR]   (from the repository root; `make test-vcan`)
#
# Nothing is installed on the host except Debian packages (tests/deps.sh, NBV_DEPS_VCAN):
# the kernel packages are downloaded with `apt-get download` and unpacked with dpkg-deb
# into the cache, NBV_VCAN_CACHE (default ${XDG_CACHE_HOME:-~/.cache}/nbvmap/vcan); only
# the kernel image and the six modules are kept. Exit codes: 0 all checks passed, 1 a
# check failed or the VM did not finish within NBV_VCAN_TIMEOUT seconds (default 900),
# 2 usage, 77 skipped: this host cannot run qemu-system-x86_64 at all. For development,
# NBV_VCAN_ONLY=socketcan,replay,drive,mission runs only those checks (then it fails: a
# partial run is not a pass).
set -eu
build=${1:-build}
cache=${NBV_VCAN_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/nbvmap/vcan}
limit=${NBV_VCAN_TIMEOUT:-900}
work=$build/vcan
say() { echo "vcan-vm: $*"; }
die() { echo "vcan-vm: FAIL: $*"; exit 1; }

[ -f tests/vcan/guest.sh ] || { echo "vcan-vm: run from the repository root"; exit 2; }
for b in nbvmap tests/integration/test_vcan tests/vcan/map_error; do
	[ -x "$build/$b" ] || die "$build/$b not built (make test-vcan builds it)"
done
NBV_DEPS_VCAN=1 sh tests/deps.sh check || die "missing Debian packages (see above)"

# The one reason to skip: qemu cannot run here at all.
qemu=qemu-system-x86_64
if ! "$qemu" -accel help 2>/dev/null | grep -qx tcg; then
	echo "SKIP vcan-vm: $qemu cannot run on this host (no TCG accelerator: $("$qemu" -version 2>&1 | head -n 1))"
	exit 77
fi

# ---- the kernel: Debian's linux-image-amd64 -> the versioned image package ----------------
t0=$(date +%s)
mkdir -p "$cache"
kpkg=$(apt-cache depends linux-image-amd64 2>/dev/null |
	awk '/Depends: linux-image-[0-9]/ { print $2; exit }') || true
if [ -z "$kpkg" ]; then
	# No package index (offline): use the newest cached kernel, if any.
	kpkg=$(ls "$cache" 2>/dev/null | grep '^linux-image-' | sort -V | tail -n 1) || true
	[ -n "$kpkg" ] || die "apt-cache knows no linux-image-amd64 and nothing is cached (apt-get update)"
fi
kdir=$cache/$kpkg
if [ ! -f "$kdir/ok" ]; then
	say "downloading $kpkg into $kdir"
	rm -rf "$kdir" && mkdir -p "$kdir/dl"
	(cd "$kdir/dl" && apt-get download "$kpkg" >/dev/null 2>"../apt.err") ||
		die "apt-get download $kpkg failed: $(cat "$kdir/apt.err")"
	dpkg-deb -x "$kdir"/dl/*.deb "$kdir/x"
	mods=$(ls -d "$kdir"/x/lib/modules/* | head -n 1)
	mkdir -p "$kdir/modules"
	for m in net/can/can net/can/can-raw drivers/net/can/dev/can-dev drivers/net/can/vcan \
		net/sched/sch_plug; do
		if [ -f "$mods/kernel/$m.ko" ]; then
			cp "$mods/kernel/$m.ko" "$kdir/modules/"
		elif [ -f "$mods/kernel/$m.ko.xz" ]; then
			xz -dc "$mods/kernel/$m.ko.xz" >"$kdir/modules/$(basename "$m").ko"
		else
			die "$kpkg has no module $m"
		fi
	done
	cp "$kdir"/x/boot/vmlinuz-* "$kdir/vmlinuz"
	rm -rf "$kdir/x" "$kdir/dl" "$kdir/apt.err"
	touch "$kdir/ok"
fi
t1=$(date +%s)
say "kernel $kpkg ($((t1 - t0)) s to fetch or find in the cache)"

# ---- the initramfs -----------------------------------------------------------------------
root=$work/root
rm -rf "$root" && mkdir -p "$root/bin" "$root/lib/can" "$root/proc" "$root/sys" "$root/dev" \
	"$root/tmp" "$root/nbv/tests/vcan" "$root/nbv/tests/data" "$root/nbv/bin"
cp "$(command -v busybox)" "$root/bin/busybox"
cp "$kdir"/modules/*.ko "$root/lib/can/"
# A program and the shared libraries it loads, at their host paths.
add_prog() {
	dst=$root$2
	mkdir -p "$(dirname "$dst")" && cp "$1" "$dst"
	for lib in $(ldd "$1" 2>/dev/null | awk '/=> \// { print $3 } /^\t\// { print $1 }'); do
		[ -f "$root$lib" ] || { mkdir -p "$root$(dirname "$lib")" && cp -L "$lib" "$root$lib"; }
	done
}
for p in candump canplayer cansend cangen log2asc; do
	add_prog "$(command -v $p)" "/usr/bin/$p"
done
add_prog "$(command -v tc)" /usr/bin/tc
add_prog "$build/nbvmap" /nbv/bin/nbvmap
add_prog "$build/tests/integration/test_vcan" /nbv/bin/test_vcan
add_prog "$build/tests/vcan/map_error" /nbv/bin/map_error
cp tests/vcan/guest.sh "$root/nbv/tests/vcan/"
cp tests/data/robuter_drive.log tests/data/robuter_drive.odom tests/data/wire_room.world \
	"$root/nbv/tests/data/"
cat >"$root/init" <<'EOF'
#!/bin/busybox sh
/bin/busybox --install -s /bin
export PATH=/nbv/bin:/usr/bin:/bin
cd /nbv && sh tests/vcan/guest.sh
echo "NBV_VCAN_RESULT rc=$?"
poweroff -f
EOF
chmod +x "$root/init"
(cd "$root" && find . | cpio -o -H newc 2>/dev/null | gzip -1) >"$work/initrd.gz"
t2=$(date +%s)
say "initramfs $(du -k "$work/initrd.gz" | cut -f1) KiB ($((t2 - t1)) s)"

# ---- boot ----------------------------------------------------------------------------------
log=$work/serial.log
say "booting (TCG, limit $limit s); serial console in $log"
set +e
timeout -k 10 "$limit" "$qemu" -nographic -no-reboot -m 1024 -smp 2 -accel tcg,thread=multi \
	-kernel "$kdir/vmlinuz" -initrd "$work/initrd.gz" \
	-append "console=ttyS0 quiet panic=-1 oops=panic nbv_only=${NBV_VCAN_ONLY:-all} nbv_opts=${NBV_VCAN_OPTS:-}" </dev/null 2>&1 |
	sed -u 's/\r$//' | tee "$log" | grep --line-buffered -E '^(vcan|PASS|FAIL|SKIP|\[  (PASSED|FAILED|SKIPPED) )'
set -e
t3=$(date +%s)
rc=$(sed -n 's/^NBV_VCAN_RESULT rc=\([0-9]*\).*/\1/p' "$log" | tail -n 1)
[ -n "$rc" ] || die "the VM did not report a result within $limit s (timeout or crash): see $log"
say "VM ran $((t3 - t2)) s; guest result $rc"
[ "$rc" = 0 ] || die "checks failed inside the VM (see $log)"
echo "PASS vcan-vm: all checks passed on kernel SocketCAN ($kpkg), $((t3 - t0)) s in all"
