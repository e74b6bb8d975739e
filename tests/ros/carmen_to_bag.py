#!/usr/bin/python3
"""Convert a CARMEN log (FLASER / ODOM lines, plain or gzip) into a ROS bag with Python's
rosbag (Debian python3-rosbag), as a ROS user would: the peer nbvmap's bag reader is
tested against.

    carmen_to_bag.py LOG[.gz] BAG [--compression none|bz2|lz4] [--limit N] [--odom tf]

Topics, in the log's order, record time = the logger timestamp:
  /odom                   nav_msgs/Odometry per ODOM line (odom -> base_link); with
                          --odom tf instead a tf2_msgs/TFMessage odom -> base_link on /tf
  /base_pose_ground_truth nav_msgs/Odometry per FLASER: the log's laser pose (in the
                          "corrected" Radish logs the SLAM pose, the reference), written
                          just before its scan
  /scan                   sensor_msgs/LaserScan per FLASER, the fan of CARMEN's
                          convention (drivers/carmen.h: 180/360 beams from -90 degrees in
                          1 or 0.5 degree steps, 181/361 over 180 degrees, 101/201/401 over
                          100 degrees), range_max 81.83 m (the LMS's), ranges as logged
  /tf_static              tf2_msgs/TFMessage base_link -> laser from PARAM
                          robot_frontlaser_offset (once, before the first scan)"""
import gzip
import math
import sys

import genpy
import rosbag
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import LaserScan
from tf2_msgs.msg import TFMessage


def beam_angles(n):
    if n in (180, 360):
        return -math.pi / 2, math.pi / (n if n == 180 else 360)
    if n in (101, 201, 401):
        return -math.radians(50), math.radians(100.0 / (n - 1))
    return -math.pi / 2, math.pi / (n - 1)


def stamp(t):
    return genpy.Time.from_sec(t)


def odom_msg(t, x, y, th, frame, child):
    m = Odometry()
    m.header.stamp = stamp(t)
    m.header.frame_id = frame
    m.child_frame_id = child
    m.pose.pose.position.x = x
    m.pose.pose.position.y = y
    m.pose.pose.orientation.z = math.sin(th / 2)
    m.pose.pose.orientation.w = math.cos(th / 2)
    return m


def main():
    args = sys.argv[1:]
    if len(args) < 2:
        print(__doc__)
        return 2
    src, dst = args[0], args[1]
    opts = dict(zip(args[2::2], args[3::2]))
    comp = opts.get("--compression", "none")
    limit = int(opts.get("--limit", "0"))
    odom_tf = opts.get("--odom", "odom") == "tf"
    opener = gzip.open if src.endswith(".gz") else open
    n_scans = n_odom = 0
    offset = 0.0
    tf_done = False
    with opener(src, "rt") as f, rosbag.Bag(dst, "w", compression=comp) as bag:
        for line in f:
            tok = line.split()
            if not tok:
                continue
            if tok[0] == "PARAM" and len(tok) >= 3 and tok[1] == "robot_frontlaser_offset":
                offset = float(tok[2])
            elif tok[0] == "ODOM" and len(tok) >= 9:
                x, y, th = map(float, tok[1:4])
                t = float(tok[-1])
                if odom_tf:
                    tr = TransformStamped()
                    tr.header.stamp = stamp(t)
                    tr.header.frame_id = "odom"
                    tr.child_frame_id = "base_link"
                    tr.transform.translation.x = x
                    tr.transform.translation.y = y
                    tr.transform.rotation.z = math.sin(th / 2)
                    tr.transform.rotation.w = math.cos(th / 2)
                    bag.write("/tf", TFMessage(transforms=[tr]), stamp(t))
                else:
                    bag.write("/odom", odom_msg(t, x, y, th, "odom", "base_link"), stamp(t))
                n_odom += 1
            elif tok[0] == "FLASER":
                n = int(tok[1])
                ranges = [float(v) for v in tok[2:2 + n]]
                x, y, th = map(float, tok[2 + n:5 + n])
                t = float(tok[-1])
                if not tf_done:
                    tr = TransformStamped()
                    tr.header.stamp = stamp(t)
                    tr.header.frame_id = "base_link"
                    tr.child_frame_id = "laser"
                    tr.transform.translation.x = offset
                    tr.transform.rotation.w = 1.0
                    bag.write("/tf_static", TFMessage(transforms=[tr]), stamp(t))
                    tf_done = True
                bag.write("/base_pose_ground_truth",
                          odom_msg(t, x, y, th, "map", "laser"), stamp(t))
                s = LaserScan()
                s.header.seq = n_scans
                s.header.stamp = stamp(t)
                s.header.frame_id = "laser"
                a0, da = beam_angles(n)
                s.angle_min = a0
                s.angle_increment = da
                s.angle_max = a0 + da * (n - 1)
                s.range_min = 0.0
                s.range_max = 81.83
                s.ranges = ranges
                bag.write("/scan", s, stamp(t))
                n_scans += 1
                if limit and n_scans >= limit:
                    break
    print("%s: %d scans, %d odometry messages, compression %s" % (dst, n_scans, n_odom, comp))
    return 0


sys.exit(main())
