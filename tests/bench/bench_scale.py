#!/usr/bin/env python3
"""Scale benchmark (issue 18 item 3; `make bench-scale`).

Runs the program users run, `nbvmap explore`, on generated worlds and prints what a mission
uses as it grows: map points, known free area, coverage, the known raster box against the
raster's extent, map error, the mapper's time per step (partial + localize + fuse + score,
motion excluded) and the process's peak resident memory (VmHWM, sampled from /proc while
it runs: the static maps count only as far as their pages have been touched),
plus the summary's end reason and capacity record (summary.json "capacity").

Cases (NBV_SCALE_CASES, comma-separated; default all):
  floor         tests/bench/gen_floor.sh 100 5: a 100 x 100 m floor, the defaults
  floor_oracle  the same with exact odometry and --icp false: localization taken out, so
                what is left are the capacities and the navigation
  floor_window  floor_oracle with --plan_cell_m 0.2: the planner's 512-cell window
                covers 102 m (the whole floor) instead of 25.6 m (far frontiers)
  route         tests/bench/gen_route.sh 10 100 2: a 1 km serpentine corridor, defaults
Each mission stops at NBV_SCALE_STEPS steps (default 400), so the time is bounded (about
1-2 s a step on a loaded 2-core machine). Cases run NBV_SCALE_JOBS at a time (default 2).

  python3 tests/bench/bench_scale.py [BUILD_DIR]
"""
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ORACLE = ["--icp", "false", "--sim_odom_scale_dist", "0", "--sim_odom_scale_turn", "0",
          "--sim_odom_bias_radpm", "0", "--sim_odom_sigma_dist", "0",
          "--sim_odom_sigma_turn_rad", "0", "--sim_odom_sigma_turn_m", "0"]
CASES = {
    "floor": ("floor", []),
    "floor_oracle": ("floor", ORACLE),
    "floor_window": ("floor", ORACLE + ["--plan_cell_m", "0.2"]),
    "route": ("route", []),
}
WORLDS = {
    "floor": ["sh", os.path.join(ROOT, "tests/bench/gen_floor.sh"), "100", "5"],
    "route": ["sh", os.path.join(ROOT, "tests/bench/gen_route.sh"), "10", "100", "2"],
}


def rss_kib(pid):
    """(VmRSS, VmHWM) of a running process in KiB, or None."""
    try:
        with open("/proc/%d/status" % pid) as f:
            v = {}
            for line in f:
                k, _, rest = line.partition(":")
                if k in ("VmRSS", "VmHWM"):
                    v[k] = int(rest.split()[0])
            return v.get("VmRSS"), v.get("VmHWM")
    except OSError:
        return None


def count_steps(path, state):
    """Step records appended to run.jsonl since the last call (reads only the new bytes)."""
    try:
        with open(path, "rb") as f:
            f.seek(state["off"])
            data = f.read()
    except OSError:
        return state["steps"]
    cut = data.rfind(b"\n") + 1
    state["off"] += cut
    state["steps"] += data[:cut].count(b'"type":"step"')
    return state["steps"]


def run_case(name, build, tmp, steps, results):
    world, extra = CASES[name]
    out = os.path.join(tmp, "out_" + name)
    cmd = [os.path.join(build, "nbvmap"), "explore", "--world", os.path.join(tmp, world + ".world"),
           "--step_limit", str(steps), "--out", out, "--overwrite", "--quiet",
           "--snapshot_every", "0"] + extra
    t0 = time.time()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mem = []  # (steps done, VmHWM KiB: the peak so far)
    state = {"off": 0, "steps": 0}
    hwm = 0
    while p.poll() is None:
        r = rss_kib(p.pid)
        if r and r[1]:
            hwm = max(hwm, r[1])
            mem.append((count_steps(os.path.join(out, "run.jsonl"), state), hwm))
        time.sleep(0.5)
    err = p.stderr.read().decode(errors="replace")
    results[name] = {"cmd": cmd, "rc": p.returncode, "wall_s": time.time() - t0, "mem": mem,
                     "hwm": hwm, "out": out, "stderr": err}


def pct(v, q):
    if not v:
        return float("nan")
    s = sorted(v)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))]


def report(name, r):
    cmd = " ".join(os.path.relpath(c, ROOT) if c.startswith(ROOT) else c for c in r["cmd"])
    print("\n### %s\n\n    %s\n" % (name, cmd))
    try:
        with open(os.path.join(r["out"], "summary.json")) as f:
            summ = json.load(f)
    except (OSError, ValueError) as e:
        print("no summary.json (exit %d): %s\n%s" % (r["rc"], e, r["stderr"][-2000:]))
        return False
    steps, traces = [], {}
    with open(os.path.join(r["out"], "run.jsonl")) as f:
        for line in f:
            if '"type":"step"' in line[:40]:
                steps.append(json.loads(line))
            elif '"type":"trace"' in line[:40]:
                t = json.loads(line)
                traces[t["step"]] = t
    if not steps:
        print("no steps recorded (exit %d)\n%s" % (r["rc"], r["stderr"][-2000:]))
        return False
    mem = r["mem"]

    def rss_at(k):  # the peak up to the last sample taken while step k was the newest
        v = [m for s, m in mem if s <= k]
        return v[-1] if v else (mem[0][1] if mem else 0)

    def step_ms(s):
        t = s.get("times_ms", {})
        return sum(t.get(k, 0.0) for k in ("partial", "localize", "fuse", "score"))

    cap = summ.get("capacity", {})
    cell = cap.get("raster_cell_m", 0.1)
    print("| step | distance m | map points | free area m2 | coverage | known box m | "
          "map err rms mm | pose err m | step ms (median since the last row) | peak RSS MiB |")
    print("|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|")
    n = len(steps)
    marks = sorted(set([max(1, n * k // 8) for k in range(1, 9)]))
    prev = 0
    for k in marks:
        s = steps[k - 1]
        t = traces.get(s["step"] + 1) or traces.get(s["step"]) or {}
        ras = t.get("raster") or {}
        rows = ras.get("rows") or []
        box = "-"
        if rows:  # rows of free runs: [cy, cx, len, ...]
            ys = [q[0] for q in rows]
            xs = [q[i] for q in rows for i in range(1, len(q), 2)]
            xe = [q[i] + q[i + 1] for q in rows for i in range(1, len(q), 2)]
            box = "%.0f x %.0f" % ((max(xe) - min(xs)) * cell, (max(ys) - min(ys) + 1) * cell)
        ms = [step_ms(q) for q in steps[prev:k]]
        prev = k
        print("| %d | %.0f | %d | %.0f | %.3f | %s | %.0f | %.2f | %.1f | %.1f |" % (
            s["step"] + 1, t.get("distance_m", float("nan")), s["map_points"],
            s["free_area_m2"], s.get("coverage", float("nan")), box,
            1000.0 * t.get("map_err_rms_m", float("nan")), s.get("pose_err_m", float("nan")),
            pct(ms, 0.5), rss_at(k) / 1024.0))
    ms = [step_ms(q) for q in steps]
    tr = summ.get("truth") or {}
    print("\nend %s (exit %d): %s; %d steps, %.0f m, coverage %.3f, map error rms %.1f mm "
          "(max %.0f mm), pose error at worst %.2f m; wall %.0f s" % (
              summ["end"], r["rc"], summ["message"], summ["steps"], tr.get("distance_m", 0),
              tr.get("coverage", 0), 1000 * tr.get("map_err_rms_m", 0),
              1000 * tr.get("map_err_max_m", 0), tr.get("max_pose_err_m", 0), r["wall_s"]))
    print("step time (mapper phases, ms): median %.1f, p95 %.1f, max %.1f; peak RSS %.1f MiB" % (
        pct(ms, 0.5), pct(ms, 0.95), max(ms), r["hwm"] / 1024.0))
    ext = cap.get("raster_extent_m", [0, 0, 0, 0])
    print("capacity: %d of %d map points (%d dropped); raster %d x %d cells of %.2f m, extent "
          "x %.1f..%.1f y %.1f..%.1f, known %s, %d writes beyond it" % (
              cap.get("map_points", 0), cap.get("map_capacity", 0), cap.get("points_dropped", 0),
              cap.get("raster_dim", 0), cap.get("raster_dim", 0), cell, ext[0], ext[2], ext[1],
              ext[3], cap.get("raster_known_m"), cap.get("raster_dropped", 0)))
    fr = summ.get("frontiers") or {}
    verdicts = {}
    for c in fr.get("largest", []):
        verdicts[c["verdict"]] = verdicts.get(c["verdict"], 0) + 1
    print("frontiers left: %d cells in %d clusters; the largest %d by verdict: %s" % (
        fr.get("cells", 0), fr.get("clusters", 0), len(fr.get("largest", [])),
        ", ".join("%s %d" % kv for kv in sorted(verdicts.items())) or "-"))
    return True


def main():
    build = sys.argv[1] if len(sys.argv) > 1 else "build"
    build = os.path.abspath(build)
    steps = int(os.environ.get("NBV_SCALE_STEPS", "400"))
    jobs = max(1, int(os.environ.get("NBV_SCALE_JOBS", "2")))
    names = [c for c in os.environ.get("NBV_SCALE_CASES", ",".join(CASES)).split(",") if c]
    for c in names:
        if c not in CASES:
            print("bench_scale: unknown case %s (one of %s)" % (c, ", ".join(CASES)))
            return 2
    tmp = tempfile.mkdtemp(prefix="nbv_scale_")
    for w in set(CASES[c][0] for c in names):
        with open(os.path.join(tmp, w + ".world"), "w") as f:
            subprocess.run(WORLDS[w], stdout=f, check=True)
    print("## Scale: %s, at most %d steps each (outputs in %s)" % (", ".join(names), steps, tmp))
    results = {}
    pending = list(names)
    running = []
    while pending or running:
        while pending and len(running) < jobs:
            c = pending.pop(0)
            th = threading.Thread(target=run_case, args=(c, build, tmp, steps, results))
            th.start()
            running.append(th)
        running[0].join()
        running = [t for t in running if t.is_alive()]
    ok = True
    for c in names:
        ok = report(c, results[c]) and ok
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
