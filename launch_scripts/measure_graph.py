#!/usr/bin/env python3
"""Measure the README's main job as a new user runs it: `continuum launch all`, on this machine.

Runs the launcher (built binaries in target/release, or --bin-dir) for --warmup + --duration seconds and reports,
over the measured window:
  - CPU of the launcher and every process it started (utime + stime of every thread, from /proc), in cores, per
    process and per thread (the top ones);
  - from the status lines (every 1 s): per system the lowest controller rate and lowest node rate, the largest
    tracking error (each line is the largest over the controller's last second), the safe cycles counted during
    the window, the sensor -> actuator latency p99 at the hardware (the largest p99 line).

Variants (each a temporary copy of config/launch/all.yaml, nothing in the repository changes):
  --layout container   the ten nodes in one process (all.yaml as shipped)
  --layout processes   one process per node (all.yaml without its `containers:` section)
  --container-loop per_node   in the container, a loop thread per node instead of the shared one
  --trigger on_state|timer   the controllers' `trigger` parameter (default: the config's, on_state)
  --record DIR         also record a rosbag2 bag (`launch all --record`)
  --foxglove [ADDR:]PORT   also serve the live Foxglove view (`launch all --foxglove`; no client connects)

Examples:
  python3 launch_scripts/measure_graph.py                        # 10 s warm-up, 20 s measured
  python3 launch_scripts/measure_graph.py --duration 40 --record /tmp/bag1
  python3 launch_scripts/measure_graph.py --layout processes --trigger timer --json out.json
  python3 launch_scripts/measure_graph.py --idle-node                 # the runtime's own cost per 1 kHz node
Stops everything it started, also on failure or Ctrl-C.
"""
import argparse
import collections
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HZ = os.sysconf("SC_CLK_TCK")
CONTROLLERS = ("shoulder_controller", "boundary_damper", "continuum_torques")


def tree(root):
    kids = collections.defaultdict(list)
    for p in os.listdir("/proc"):
        if p.isdigit():
            try:
                st = open(f"/proc/{p}/stat").read()
                kids[int(st.rsplit(")", 1)[1].split()[1])].append(int(p))
            except OSError:
                pass
    out, i = [root], 0
    while i < len(out):
        out += kids[out[i]]
        i += 1
    return out


def sample(root):
    d = {}
    for p in tree(root):
        try:
            pname = open(f"/proc/{p}/comm").read().strip()
            tids = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tids:
            try:
                st = open(f"/proc/{p}/task/{t}/stat").read()
                comm = st[st.index("(") + 1 : st.rindex(")")]
                f = st.rsplit(")", 1)[1].split()
                d[(p, pname, int(t), comm)] = int(f[11]) + int(f[12])
            except (OSError, ValueError):
                pass
    return d


def launch_file(layout, trigger):
    text = open(os.path.join(REPO, "config", "launch", "all.yaml")).read()
    if layout == "processes":
        text = text.split("\ncontainers:")[0] + "\n"
    if trigger:
        lines = []
        for line in text.splitlines():
            if "args:" in line and any(f"__node:={c}" in line for c in CONTROLLERS):
                line = line.replace('"]', f'", "-p", "trigger:={trigger}"]')
            lines.append(line)
        text = "\n".join(lines) + "\n"
    f = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="all_", dir=os.path.join(REPO, "config", "launch"),
                                    delete=False)
    f.write(text)
    f.close()
    return f.name


def parse_status(line):
    if not line.startswith("[status] "):
        return None
    parts = line[len("[status] "):].split()
    fields = dict(kv.split("=", 1) for kv in parts[1:] if "=" in kv)
    return parts[0], fields


def num(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0, help="measured window, s")
    ap.add_argument("--warmup", type=float, default=10.0, help="seconds before the window starts")
    ap.add_argument("--layout", choices=["container", "processes"], default="container")
    ap.add_argument("--trigger", choices=["on_state", "timer"], default=None)
    ap.add_argument("--container-loop", choices=["shared", "per_node"], default="shared",
                    help="the container's nodes on one shared loop thread (default, as shipped) or a loop thread "
                         "each (CONTINUUM_CONTAINER_LOOP=per_node)")
    ap.add_argument("--record", metavar="DIR", default=None)
    ap.add_argument("--foxglove", metavar="[ADDR:]PORT", default=None,
                    help="also start the Foxglove bridge (`launch all --foxglove ADDR:PORT`); no client connects")
    ap.add_argument("--bin-dir", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target")),
                                                       "release"))
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: random 110..130)")
    ap.add_argument("--json", metavar="FILE", default=None, help="also write the figures as JSON")
    ap.add_argument("--idle-node", action="store_true",
                    help="instead of the graph: one shoulder_controller alone (trigger timer, no hardware: it cycles "
                         "at 1 kHz on its safe command with nobody to talk to) -- the runtime's own cost per 1 kHz node")
    a = ap.parse_args()
    if a.idle_node:
        return idle_node(a)

    lf = launch_file(a.layout, a.trigger)
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(a.domain if a.domain is not None else 110 + os.getpid() % 20)
    env["CONTINUUM_CONTAINER_LOOP"] = a.container_loop
    cmd = [os.path.join(a.bin_dir, "continuum"), "launch", lf, "--status-interval", "1"]
    if a.record:
        cmd += ["--record", a.record]
    if a.foxglove:
        cmd += ["--foxglove", a.foxglove]
    lines, t_start = [], [None]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True, start_new_session=True)

    def reader():
        for l in proc.stdout:
            lines.append((time.monotonic(), l.rstrip("\n")))

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    result = {}
    try:
        time.sleep(a.warmup)
        if proc.poll() is not None:
            sys.exit(f"measure_graph: the launcher exited early ({proc.returncode})")
        s0, t0 = sample(proc.pid), time.monotonic()
        time.sleep(a.duration)
        s1, t1 = sample(proc.pid), time.monotonic()
        dt = t1 - t0
        per_proc, rows = collections.Counter(), []
        for k, v in s1.items():
            u = (v - s0.get(k, v)) / HZ / dt
            per_proc[(k[0], k[1])] += u
            rows.append((u, k[1], k[3]))
        rows.sort(reverse=True)
        total = sum(per_proc.values())
        # status lines of the window
        systems = collections.defaultdict(lambda: {"rate": [], "min_rate": [], "error": [], "safe": [],
                                                  "latency_p99_us": [], "modes": collections.Counter(), "lines": 0})
        for t, l in lines:
            if not (t0 <= t <= t1):
                continue
            ps = parse_status(l)
            if not ps:
                continue
            name, f = ps
            s = systems[name]
            s["lines"] += 1
            for key, fld in (("rate", "rate_hz"), ("min_rate", "min_rate_hz"), ("error", "error"),
                             ("safe", "safe_cycles"), ("latency_p99_us", "latency_p99_us")):
                v = num(f.get(fld))
                if v is not None:
                    s[key].append(v)
            s["modes"][f.get("mode", "-")] += 1
        result = {
            "layout": a.layout, "trigger": a.trigger or "config", "record": bool(a.record), "foxglove": a.foxglove,
            "window_s": round(dt, 2), "cpu_cores_total": round(total, 4),
            "cpu_per_process": {f"{n} ({p})": round(u, 4) for (p, n), u in per_proc.most_common()},
            "top_threads": [f"{u:.3f} {pn}/{tn}" for u, pn, tn in rows[:12] if u > 0.002],
            "systems": {},
        }
        for name, s in sorted(systems.items()):
            result["systems"][name] = {
                "status_lines": s["lines"],
                "controller_rate_min_hz": min(s["rate"], default=None),
                "node_rate_min_hz": min(s["min_rate"], default=None),
                "error_max": max(s["error"], default=None),
                "safe_cycles_in_window": (max(s["safe"]) - min(s["safe"])) if s["safe"] else None,
                "latency_p99_us_max": max(s["latency_p99_us"], default=None),
                "latency_p99_us_median": sorted(s["latency_p99_us"])[len(s["latency_p99_us"]) // 2]
                if s["latency_p99_us"] else None,
                "modes": dict(s["modes"]),
            }
    finally:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for p in tree(proc.pid)[1:]:
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
        os.unlink(lf)
    print(f"launch all ({a.layout}, trigger {result.get('trigger')}, record {bool(a.record)}, foxglove {a.foxglove}): "
          f"{result.get('cpu_cores_total', float('nan')):.3f} cores over {result.get('window_s')} s")
    for k, v in result.get("cpu_per_process", {}).items():
        print(f"  {v:6.3f}  {k}")
    print("  top threads: " + "; ".join(result.get("top_threads", [])))
    for name, s in result.get("systems", {}).items():
        print(f"  {name:9s} ctl rate min {s['controller_rate_min_hz']} Hz, node rate min {s['node_rate_min_hz']} Hz, "
              f"error max {s['error_max']}, safe cycles {s['safe_cycles_in_window']}, latency p99 "
              f"{s['latency_p99_us_median']} µs (max {s['latency_p99_us_max']}), modes {s['modes']}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)
    return 0


def idle_node(a):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(a.domain if a.domain is not None else 110 + os.getpid() % 20)
    env["CONTINUUM_CONTAINER_LOOP"] = a.container_loop
    cmd = [os.path.join(a.bin_dir, "shoulder_controller"), "--ros-args", "--params-file",
           os.path.join(REPO, "config", "shoulder.yaml"), "-p", "trigger:=timer"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        time.sleep(a.warmup)
        if proc.poll() is not None:
            sys.exit(f"measure_graph: the node exited early ({proc.returncode})")
        s0, t0 = sample(proc.pid), time.monotonic()
        time.sleep(a.duration)
        s1, t1 = sample(proc.pid), time.monotonic()
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    dt = t1 - t0
    rows = sorted((((v - s0.get(k, v)) / HZ / dt), k[3]) for k, v in s1.items())[::-1]
    total = sum(u for u, _ in rows)
    print(f"idle 1 kHz node (shoulder_controller alone, trigger timer): {total:.4f} cores over {dt:.1f} s; "
          + "; ".join(f"{u:.4f} {n}" for u, n in rows if u > 0.0005))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"idle_node_cores": round(total, 5), "window_s": round(dt, 2),
                       "threads": {n: round(u, 5) for u, n in rows}}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
