#!/bin/sh
# Debian packages nbvmap needs. `check` installs what is missing when run as root
# (and prints the exact apt-get command otherwise); `install` always installs.
# The build needs BUILD_PKGS; `make fuzz` and the clang CI build need FUZZ_PKGS.
BUILD_PKGS="make gcc libc6-dev pkg-config libserialport-dev libcmocka-dev zlib1g-dev libyaml-dev
	libbz2-dev liblz4-dev"
# make valgrind (CI); test_report drives report.html in headless Chromium (it skips,
# saying so, without chromium or python3)
CHECK_PKGS="valgrind chromium python3"
FUZZ_PKGS="clang libclang-rt-14-dev"
# The ROS bag tests (tests/unit/test_bag.c, tests/integration/test_rosbag.c) check against
# the real rosbag and genpy classes (/usr/bin/python3); they skip with the reason without.
ROS_PKGS="python3-rosbag python3-roslz4 python3-genpy python3-sensor-msgs python3-nav-msgs
	python3-tf2-msgs python3-visualization-msgs python3-geometry-msgs"
# Optional: tests/vcan/replay.sh uses can-utils' canplayer (it skips without it).
VCAN_PKGS="can-utils iproute2"
PKGS="$BUILD_PKGS"
[ "${NBV_DEPS_FUZZ:-0}" = 1 ] && PKGS="$PKGS $FUZZ_PKGS $CHECK_PKGS"
[ "${NBV_DEPS_ROS:-0}" = 1 ] && PKGS="$PKGS $ROS_PKGS"
[ "${NBV_DEPS_VCAN:-0}" = 1 ] && PKGS="$PKGS $VCAN_PKGS"

missing=""
for p in $PKGS; do
	dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
		missing="$missing $p"
done
[ "$1" = install ] && missing="$PKGS"
[ -z "$missing" ] && exit 0

cmd="apt-get install -y --no-install-recommends$missing"
if [ "$(id -u)" = 0 ]; then
	echo "deps: installing$missing"
	export DEBIAN_FRONTEND=noninteractive
	apt-get update -qq && $cmd -qq || { echo "deps: '$cmd' failed"; exit 1; }
else
	echo "deps: missing Debian packages:$missing"
	echo "deps: run as root: apt-get update && $cmd"
	exit 1
fi
