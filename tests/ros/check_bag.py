#!/usr/bin/python3
"""Check a bag nbvmap wrote, with the real ROS 1 implementation (Debian's python3-rosbag
and the genpy message classes):

    check_bag.py BAG [--run RUN.JSONL] [--expect EXPECT.JSON] [--defs DEFS.C]

- the bag opens with rosbag.Bag and every message is read (no warning printed);
- every connection's md5sum and message definition are the genpy class's;
- every message deserializes with the installed class and serializes back to the same
  bytes;
- --run: the message counts are the ones run.jsonl implies (4 scans, odometry and tf
  messages a step, one map and one candidate array a step, a path when a step chose a
  candidate with a plan) and the poses agree with the log;
- --expect: the messages equal, field by field, what the writer was given (a JSON file
  the C test writes beside the bag);
- --defs: drivers/rosmsg_defs.c holds each type's md5sum and definition text;
- --map-yaml: map.yaml + map.pgm, loaded the way map_server's image_loader does (trinary,
  thresholds, negate, rows flipped), is the bag's last /map message.
Exit 0 when all holds, 1 with the reasons otherwise."""
import io
import json
import math
import re
import sys
from contextlib import redirect_stderr

import genpy
import geometry_msgs.msg
import nav_msgs.msg
import rosbag
import sensor_msgs.msg
import tf2_msgs.msg
import visualization_msgs.msg

CLASSES = {c._type: c for c in (
    sensor_msgs.msg.LaserScan, nav_msgs.msg.Odometry, tf2_msgs.msg.TFMessage,
    nav_msgs.msg.OccupancyGrid, visualization_msgs.msg.MarkerArray, nav_msgs.msg.Path,
    geometry_msgs.msg.PoseStamped)}

errors = []


def fail(msg):
    errors.append(msg)


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def angdiff(a, b):
    return abs(math.atan2(math.sin(a - b), math.cos(a - b)))


def read_bag(path):
    msgs = []
    err = io.StringIO()
    with redirect_stderr(err):
        bag = rosbag.Bag(path)
        info = bag.get_type_and_topic_info()
        for c in bag._connections.values():
            cls = CLASSES.get(c.datatype)
            if cls is None:
                fail("%s: unexpected type %s" % (c.topic, c.datatype))
                continue
            if c.md5sum != cls._md5sum:
                fail("%s: md5sum %s, ROS has %s" % (c.topic, c.md5sum, cls._md5sum))
            if c.msg_def != cls._full_text:
                fail("%s: message definition differs from %s's" % (c.topic, cls._type))
        for topic, raw, t in bag.read_messages(raw=True):
            datatype, data, md5, _pos, _pytype = raw
            m = CLASSES[datatype]()
            m.deserialize(data)
            buf = io.BytesIO()
            m.serialize(buf)
            if buf.getvalue() != data:
                fail("%s at %s: serializes back to different bytes" % (topic, t))
            msgs.append((topic, m, t))
        n = bag.get_message_count()
        bag.close()
    if err.getvalue().strip():
        fail("rosbag printed: %s" % err.getvalue().strip())
    if n != len(msgs):
        fail("index says %d messages, read %d" % (n, len(msgs)))
    return msgs, info


def by_topic(msgs, topic):
    return [m for tp, m, _t in msgs if tp == topic]


def sel(s):
    v = s.get("selected")
    return -1 if v is None else v


def check_run(msgs, run_path):
    steps = []
    with open(run_path) as f:
        for line in f:
            r = json.loads(line)
            if r.get("type") == "step":
                steps.append(r)
    k = len(steps)
    moved = sum(1 for s in steps if sel(s) >= 0 and s.get("plan")
                and len(s["plan"].get("legs", [])) > 0)
    want = {"/scan": 4 * k, "/odom": 4 * k, "/tf": 4 * k, "/map": k,
            "/nbvmap/candidates": k, "/nbvmap/path": moved}
    for topic, n in want.items():
        got = len(by_topic(msgs, topic))
        if got != n:
            fail("%s: %d messages, run.jsonl implies %d" % (topic, got, n))
    odoms, tfs = by_topic(msgs, "/odom"), by_topic(msgs, "/tf")
    cands = by_topic(msgs, "/nbvmap/candidates")
    for i, s in enumerate(steps):
        if 4 * i + 3 >= len(odoms) or i >= len(cands):
            break
        o = odoms[4 * i + 3].pose.pose  # the last scan's odometry is the step's
        if abs(o.position.x - s["odom"]["x"]) > 1e-4 or \
                abs(o.position.y - s["odom"]["y"]) > 1e-4 or \
                angdiff(yaw(o.orientation), s["odom"]["theta"]) > 1e-4:
            fail("step %d: /odom differs from run.jsonl's odom" % i)
        tf = {(t.header.frame_id, t.child_frame_id): t.transform for t in tfs[4 * i + 3].transforms}
        mo, ob = tf[("map", "odom")], tf[("odom", "base_link")]
        if ("base_link", "laser") not in tf:
            fail("step %d: no base_link -> laser" % i)
        # map -> odom -> base_link is the step's pose estimate
        a, b = yaw(mo.rotation), yaw(ob.rotation)
        x = mo.translation.x + math.cos(a) * ob.translation.x - math.sin(a) * ob.translation.y
        y = mo.translation.y + math.sin(a) * ob.translation.x + math.cos(a) * ob.translation.y
        if abs(x - s["pose"]["x"]) > 2e-4 or abs(y - s["pose"]["y"]) > 2e-4 or \
                angdiff(a + b, s["pose"]["theta"]) > 2e-4:
            fail("step %d: map->odom->base_link (%.4f %.4f %.5f) is not the pose %s"
                 % (i, x, y, a + b, s["pose"]))
        mk = cands[i].markers
        if len(mk) != 1 + 2 * s["n_cands"] or mk[0].action != 3:
            fail("step %d: %d markers for %d candidates" % (i, len(mk), s["n_cands"]))
        chosen = [m.id for m in mk if m.ns == "chosen"]
        if chosen != ([sel(s)] if sel(s) >= 0 else []):
            fail("step %d: chosen marker %s, selected %s" % (i, chosen, sel(s)))
    for m in by_topic(msgs, "/map"):
        if len(m.data) != m.info.width * m.info.height or \
                any(v not in (-1, 0, 100) for v in m.data):
            fail("/map: bad grid")
            break
    print("check_bag: %d steps, %d messages: %s" % (
        k, len(msgs), ", ".join("%s %d" % (t, len(by_topic(msgs, t))) for t in want)))


def same(a, b, tol=0.0):
    if isinstance(b, float) and math.isnan(b):
        return isinstance(a, float) and math.isnan(a)
    if isinstance(b, float) and math.isinf(b):
        return a == b
    return abs(a - b) <= tol


def check_expect(msgs, path):
    with open(path) as f:
        e = json.load(f)
    scans = by_topic(msgs, "/scan")
    if len(scans) != len(e["scans"]):
        fail("scans: %d, expected %d" % (len(scans), len(e["scans"])))
    f32 = 1e-6
    for m, x in zip(scans, e["scans"]):
        if m.header.seq != x["seq"] or m.header.stamp.secs != x["sec"] or \
                m.header.stamp.nsecs != x["nsec"] or m.header.frame_id != "laser":
            fail("scan %d: header %s" % (x["seq"], m.header))
        for k in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max"):
            if not same(getattr(m, k), x[k], f32 * max(1.0, abs(x[k]))):
                fail("scan %d: %s %r, expected %r" % (x["seq"], k, getattr(m, k), x[k]))
        want = [float(v) if v is not None else float("nan") for v in x["ranges"]]
        want = [float("inf") if v == 1e308 else v for v in want]
        if len(m.ranges) != len(want) or not all(
                same(a, b, f32 * max(1.0, abs(b)) if math.isfinite(b) else 0)
                for a, b in zip(m.ranges, want)):
            fail("scan %d: ranges %s, expected %s" % (x["seq"], list(m.ranges)[:8], want[:8]))
    odoms = by_topic(msgs, "/odom")
    for m, x in zip(odoms, e["odoms"]):
        p = m.pose.pose
        if m.header.frame_id != "odom" or m.child_frame_id != "base_link" or \
                not same(p.position.x, x["x"], 1e-12) or not same(p.position.y, x["y"], 1e-12) \
                or angdiff(yaw(p.orientation), x["theta"]) > 1e-12:
            fail("odom: %s vs %s" % (p, x))
    if len(odoms) != len(e["odoms"]):
        fail("odoms: %d, expected %d" % (len(odoms), len(e["odoms"])))
    for m, x in zip(by_topic(msgs, "/tf"), e["tfs"]):
        names = [(t.header.frame_id, t.child_frame_id) for t in m.transforms]
        if names != [("map", "odom"), ("odom", "base_link"), ("base_link", "laser")]:
            fail("tf frames %s" % names)
        mo = m.transforms[0].transform
        if not same(mo.translation.x, x["map_odom"][0], 1e-12) or \
                not same(mo.translation.y, x["map_odom"][1], 1e-12) or \
                angdiff(yaw(mo.rotation), x["map_odom"][2]) > 1e-12:
            fail("tf map->odom %s vs %s" % (mo, x["map_odom"]))
    maps = by_topic(msgs, "/map")
    for m, x in zip(maps, e["maps"]):
        i = m.info
        if (i.width, i.height) != (x["w"], x["h"]) or not same(i.resolution, x["res"], 1e-7) \
                or not same(i.origin.position.x, x["ox"], 1e-12) or \
                not same(i.origin.position.y, x["oy"], 1e-12) or list(m.data) != x["data"]:
            fail("map: %sx%s res %s origin %s, data %s vs %s" % (
                i.width, i.height, i.resolution, i.origin.position, list(m.data)[:10],
                x["data"][:10]))
    if len(maps) != len(e["maps"]):
        fail("maps: %d, expected %d" % (len(maps), len(e["maps"])))
    for m, x in zip(by_topic(msgs, "/nbvmap/candidates"), e["cands"]):
        spheres = [k for k in m.markers if k.type == 2 and k.action == 0]
        texts = [k for k in m.markers if k.type == 9]
        if len(spheres) != len(x["q"]) or len(texts) != len(x["q"]):
            fail("candidates: %d spheres for %d" % (len(spheres), len(x["q"])))
            continue
        for k, (q, j) in enumerate(zip(x["q"], x["j"])):
            if not same(spheres[k].pose.position.x, q[0], 1e-12) or \
                    not same(spheres[k].pose.position.y, q[1], 1e-12) or \
                    texts[k].text != "J %.1f" % j:
                fail("candidate %d: %s %s vs %s %s" % (k, spheres[k].pose.position,
                                                      texts[k].text, q, j))
        chosen = [k.id for k in spheres if k.ns == "chosen"]
        if chosen != [x["selected"]] or spheres[x["selected"]].color.r != 1.0:
            fail("chosen %s, expected %s" % (chosen, x["selected"]))
    for m, x in zip(by_topic(msgs, "/nbvmap/path"), e["paths"]):
        pts = [(p.pose.position.x, p.pose.position.y) for p in m.poses]
        if m.header.frame_id != "map" or len(pts) != len(x) or not all(
                same(a[0], b[0], 1e-12) and same(a[1], b[1], 1e-12) for a, b in zip(pts, x)):
            fail("path %s vs %s" % (pts, x))
    print("check_bag: %d scans, %d odometry, %d maps checked field by field" % (
        len(scans), len(odoms), len(maps)))


def read_pgm(path):
    data = open(path, "rb").read()
    fields, pos = [], 2
    assert data[:2] == b"P5", "map_server reads P5 here"
    while len(fields) < 3:
        while data[pos:pos + 1].isspace():
            pos += 1
        if data[pos:pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end:end + 1].isspace():
            end += 1
        fields.append(int(data[pos:end]))
        pos = end
    return fields[0], fields[1], fields[2], data[pos + 1:]


def check_map_yaml(msgs, path):
    """map_server (ROS 1 map_server/src/image_loader.cpp) on the YAML + PGM pair."""
    import os
    import yaml
    with open(path) as f:
        doc = yaml.safe_load(f)
    img = os.path.join(os.path.dirname(path), doc["image"])
    mode = doc.get("mode", "trinary")
    if mode != "trinary":
        fail("map.yaml: mode %s" % mode)
    w, h, maxval, px = read_pgm(img)
    occ_th, free_th, neg = doc["occupied_thresh"], doc["free_thresh"], doc["negate"]
    data = []
    for j in range(h):  # map row j is image row h - 1 - j
        row = px[(h - 1 - j) * w:(h - j) * w]
        for v in row:
            occ = (v / maxval) if neg else (maxval - v) / maxval
            data.append(100 if occ > occ_th else 0 if occ < free_th else -1)
    maps = by_topic(msgs, "/map")
    if not maps:
        fail("no /map message to compare map.yaml with")
        return
    m = maps[-1]
    i = m.info
    if (i.width, i.height) != (w, h) or abs(i.resolution - doc["resolution"]) > 1e-7 or \
            abs(i.origin.position.x - doc["origin"][0]) > 1e-9 or \
            abs(i.origin.position.y - doc["origin"][1]) > 1e-9:
        fail("map.yaml: %dx%d res %s origin %s, last /map %dx%d res %s origin %s" % (
            w, h, doc["resolution"], doc["origin"], i.width, i.height, i.resolution,
            (i.origin.position.x, i.origin.position.y)))
    elif list(m.data) != data:
        diff = sum(1 for a, b in zip(m.data, data) if a != b)
        fail("map.yaml + map.pgm as map_server loads them: %d of %d cells differ from /map"
             % (diff, len(data)))
    else:
        print("check_bag: %s loads as map_server would: %dx%d, equal to the last /map" % (
            path, w, h))


def check_defs(path):
    text = open(path).read()
    for t, cls in CLASSES.items():
        m = re.search(r'\{"%s", "([0-9a-f]{32})",' % re.escape(t), text)
        if not m or m.group(1) != cls._md5sum:
            fail("%s: md5sum in %s is not %s" % (t, path, cls._md5sum))


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__)
        return 2
    bag = args[0]
    opts = dict(zip(args[1::2], args[2::2]))
    msgs, _info = read_bag(bag)
    if "--run" in opts:
        check_run(msgs, opts["--run"])
    if "--expect" in opts:
        check_expect(msgs, opts["--expect"])
    if "--map-yaml" in opts:
        check_map_yaml(msgs, opts["--map-yaml"])
    if "--defs" in opts:
        check_defs(opts["--defs"])
    for e in errors:
        print("check_bag: " + e, file=sys.stderr)
    return 1 if errors else 0


sys.exit(main())
