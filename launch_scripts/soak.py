#!/usr/bin/env python3
"""Soak: the README's main job with recording, for a long time, as a new user runs it.

Runs `continuum launch all --record BAG` (built binaries in target/release, or --bin-dir) for --warmup + --duration
seconds (default 60 + 600) and reports, over the window after the warm-up:
  - resident memory (VmRSS) and open file descriptors of the launcher and of every process it started, sampled
    every --interval s: growth = median of the last three samples - median of the first three (goal: <= 1 MB and
    no FD growth), and the largest sample;
  - from the status lines (every 1 s): per system the lowest controller and node rate, how many 1 s status lines
    showed a node below 990 Hz, the safe cycles counted in the window, the largest tracking error;
  - after an orderly stop (SIGINT to the launcher; every node writes its last command and its exit report, then
    the recorder drains and closes the bag): recorded = sent on every topic (the nodes' exit reports,
    CONTINUUM_SENT_COUNTS, against the recorder's `recorded_counts` line), and the recorder's own drop counters.
The nodes wait for the recorder to match before they publish (CONTINUUM_WAIT_FOR_SUBSCRIBER), as in
tests/rclpy/test_recorder.py, so that "recorded = sent" holds from the first sample.

Exit status: 0 when every goal held (RSS growth <= --rss-budget-kb per process, FDs not growing, recorded = sent,
no recorder drop, no safe cycle after warm-up), 1 otherwise, 2 when the run itself failed. Stops everything it
started, also on failure or Ctrl-C; the bag is deleted unless --keep.

Examples:
  python3 launch_scripts/soak.py                           # 10 min after 1 min of warm-up
  python3 launch_scripts/soak.py --duration 60 --json /tmp/soak.json --keep
"""
import argparse
import collections
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from measure_graph import REPO, num, parse_status, tree  # noqa: E402


def proc_figures(root):
    """{(pid, comm): (rss_kb, fds)} of `root` and its descendants."""
    out = {}
    for p in tree(root):
        try:
            comm = open(f"/proc/{p}/comm").read().strip()
            rss = 0
            for line in open(f"/proc/{p}/status"):
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1])
                    break
            fds = len(os.listdir(f"/proc/{p}/fd"))
        except (OSError, ValueError):
            continue
        out[(p, comm)] = (rss, fds)
    return out


def steal_ticks():
    """Steal time of the whole machine (all CPUs) from /proc/stat, in clock ticks: time the hypervisor ran
    something else while this VM wanted its CPU."""
    with open("/proc/stat") as f:
        parts = f.readline().split()
    return int(parts[8]) if len(parts) > 8 else 0


def growth(series):
    """median of the last three minus median of the first three."""
    if len(series) < 2:
        return 0
    k = min(3, len(series) // 2) or 1
    return statistics.median(series[-k:]) - statistics.median(series[:k])


def stop(proc, grace):
    """SIGINT to the launcher's group (it stops its nodes in order), SIGKILL of whatever is left after `grace`."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
    try:
        proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        pass
    for p in tree(proc.pid)[1:] if proc.poll() is None else []:
        try:
            os.kill(p, signal.SIGKILL)
        except ProcessLookupError:
            pass
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=600.0, help="measured window after the warm-up, s")
    ap.add_argument("--warmup", type=float, default=60.0, help="seconds before the window starts")
    ap.add_argument("--interval", type=float, default=10.0, help="seconds between RSS/FD samples")
    ap.add_argument("--rss-budget-kb", type=int, default=1024, help="allowed RSS growth per process, kB")
    ap.add_argument("--bin-dir", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target")),
                                                       "release"))
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: random 110..130)")
    ap.add_argument("--keep", action="store_true", help="keep the bag and the logs (their directory is printed)")
    ap.add_argument("--json", metavar="FILE", default=None, help="also write the figures as JSON")
    a = ap.parse_args()

    tmp = tempfile.mkdtemp(prefix="continuum_soak_")
    bag, sent_file, log_path = os.path.join(tmp, "bag"), os.path.join(tmp, "sent.jsonl"), os.path.join(tmp, "launch.log")
    env = dict(os.environ, CONTINUUM_SENT_COUNTS=sent_file, CONTINUUM_WAIT_FOR_SUBSCRIBER="10",
               CONTINUUM_SHUTDOWN_LINGER="5")
    env["ROS_DOMAIN_ID"] = str(a.domain if a.domain is not None else 110 + os.getpid() % 20)
    cmd = [os.path.join(a.bin_dir, "continuum"), "launch", "all", "--config-dir", os.path.join(REPO, "config"),
           "--status-interval", "1", "--record", bag]
    lines = []
    log = open(log_path, "w")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)

    def reader():
        for line in proc.stdout:
            lines.append((time.monotonic(), line.rstrip("\n")))
            log.write(line)

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    samples = collections.defaultdict(list)  # (pid, comm) -> [(rss, fds)]
    steal = []  # (monotonic s, machine steal ticks)
    failed = None
    t0 = t1 = None

    def _interrupt(_sig, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _interrupt)
    try:
        end_warm = time.monotonic() + a.warmup
        while time.monotonic() < end_warm:
            if proc.poll() is not None:
                raise RuntimeError(f"the launcher exited during the warm-up ({proc.returncode})")
            time.sleep(0.5)
        t0 = time.monotonic()
        end = t0 + a.duration
        nxt = t0
        nxt_steal = t0
        while True:
            now = time.monotonic()
            if now >= nxt_steal:
                steal.append((now, steal_ticks()))
                nxt_steal += 0.25
            if proc.poll() is not None:
                raise RuntimeError(f"the launcher exited during the soak ({proc.returncode})")
            if now >= nxt:
                for k, v in proc_figures(proc.pid).items():
                    samples[k].append(v)
                nxt += a.interval
            if now >= end:
                break
            time.sleep(min(0.25, max(0.0, min(nxt, nxt_steal, end) - now)))
        t1 = time.monotonic()
    except (RuntimeError, KeyboardInterrupt) as e:
        failed = str(e) or type(e).__name__
    finally:
        stop(proc, grace=120.0)
        th.join(timeout=5.0)
        log.close()

    result = {"duration_s": a.duration, "warmup_s": a.warmup, "launcher_exit": proc.returncode, "tmp": tmp}
    if failed:
        result["failed"] = failed
    # memory and file descriptors, per process present from the start of the window
    mem = {}
    for (pid, comm), s in sorted(samples.items(), key=lambda kv: kv[0][1]):
        if len(s) < 2:
            continue
        rss = [r for r, _ in s]
        fds = [f for _, f in s]
        mem[f"{comm} ({pid})"] = {"rss_start_kb": rss[0], "rss_max_kb": max(rss), "rss_growth_kb": growth(rss),
                                  "fds_start": fds[0], "fds_max": max(fds), "fds_growth": growth(fds),
                                  "samples": len(s)}
    result["processes"] = mem
    # status lines of the window
    systems = collections.defaultdict(lambda: {"rate": [], "min_rate": [], "error": [], "safe": [], "lines": 0,
                                                     "low_steal": []})
    hz = os.sysconf("SC_CLK_TCK")

    def steal_before(t, span=1.0):
        """Machine steal time (s, all CPUs) in the `span` s before `t`, from the samples around it."""
        before = [v for ts, v in steal if ts <= t - span]
        after = [v for ts, v in steal if ts >= t]
        return (after[0] - before[-1]) / hz if before and after else None

    for t, line in lines:
        if t0 is None or not (t0 <= t <= (t1 or t)):
            continue
        ps = parse_status(line)
        if not ps:
            continue
        name, f = ps
        s = systems[name]
        s["lines"] += 1
        mr = num(f.get("min_rate_hz"))
        if mr is not None and mr < 990.0:
            st = steal_before(t)
            s["low_steal"].append(st if st is not None else float("nan"))
        for key, fld in (("rate", "rate_hz"), ("min_rate", "min_rate_hz"), ("error", "error"), ("safe", "safe_cycles")):
            v = num(f.get(fld))
            if v is not None:
                s[key].append(v)
    result["steal_s"] = round((steal[-1][1] - steal[0][1]) / hz, 2) if len(steal) > 1 else None
    result["systems"] = {
        name: {"status_lines": s["lines"], "controller_rate_min_hz": min(s["rate"], default=None),
               "node_rate_min_hz": min(s["min_rate"], default=None),
               "lines_below_990_hz": sum(1 for v in s["min_rate"] if v < 990.0),
               # of those, the ones whose second saw >= 50 ms of the machine's CPU taken by the hypervisor
               "lines_below_990_hz_with_steal": sum(1 for v in s["low_steal"] if v >= 0.05),
               "node_rate_median_hz": statistics.median(s["min_rate"]) if s["min_rate"] else None,
               "error_max": max(s["error"], default=None),
               "safe_cycles_in_window": (max(s["safe"]) - min(s["safe"])) if s["safe"] else None}
        for name, s in sorted(systems.items())}
    # recorded = sent
    sent = collections.Counter()
    reports = []
    if os.path.exists(sent_file):
        for line in open(sent_file):
            if line.strip():
                r = json.loads(line)
                reports.append(r["node"])
                for topic, n in r["sent"].items():
                    sent[topic] += n
    rec = next((json.loads(line.split("recorded_counts ", 1)[1]) for _, line in lines if "recorded_counts {" in line),
               None)
    if rec is not None:
        recorded = rec["recorded"]
        result["recorded_vs_sent"] = {t: {"sent": sent.get(t, 0), "recorded": recorded.get(t, 0)}
                                      for t in sorted(set(sent) | set(recorded))}
        result["recorder_dropped"] = {t: n for t, n in rec.get("dropped", {}).items() if n}
        result["recorder_lost_after_match"] = {t: n for t, n in rec.get("lost_after_match", {}).items() if n}
        result["recorder_sent_before_match"] = {t: n for t, n in rec.get("sent_before_match", {}).items() if n}
    result["exit_reports"] = reports

    # verdict
    problems = []
    if failed:
        problems.append(f"run failed: {failed}")
    for k, m in mem.items():
        if m["rss_growth_kb"] > a.rss_budget_kb:
            problems.append(f"{k}: RSS grew {m['rss_growth_kb']} kB")
        if m["fds_growth"] > 0:
            problems.append(f"{k}: open FDs grew by {m['fds_growth']}")
    if rec is None:
        problems.append("no recorded_counts line from the recorder")
    else:
        diff = {t: v for t, v in result["recorded_vs_sent"].items() if v["sent"] != v["recorded"]}
        if diff:
            problems.append(f"recorded != sent: {diff}")
        if result["recorder_dropped"] or result["recorder_lost_after_match"]:
            problems.append(f"recorder dropped {result['recorder_dropped']}, lost {result['recorder_lost_after_match']}")
    for name, s in result["systems"].items():
        if s["safe_cycles_in_window"]:
            problems.append(f"{name}: {s['safe_cycles_in_window']} safe cycles")
    result["problems"] = problems

    print(f"soak: launch all --record, {a.duration:.0f} s after {a.warmup:.0f} s warm-up, launcher exit "
          f"{proc.returncode}")
    for k, m in mem.items():
        print(f"  {k:32s} RSS {m['rss_start_kb'] / 1024:7.1f} MB, growth {m['rss_growth_kb']:+6.0f} kB "
              f"(max {m['rss_max_kb'] / 1024:.1f} MB); FDs {m['fds_start']} growth {m['fds_growth']:+.0f}")
    for name, s in result["systems"].items():
        print(f"  {name:9s} node rate min {s['node_rate_min_hz']} Hz (median {s['node_rate_median_hz']}, "
              f"{s['lines_below_990_hz']} of {s['status_lines']} lines < 990 Hz, "
              f"{s['lines_below_990_hz_with_steal']} of them with >= 50 ms steal), error max {s['error_max']}, "
              f"safe cycles {s['safe_cycles_in_window']}")
    print(f"  machine steal time over the window: {result['steal_s']} s (all CPUs)")
    if rec is not None:
        tot_s = sum(v["sent"] for v in result["recorded_vs_sent"].values())
        tot_r = sum(v["recorded"] for v in result["recorded_vs_sent"].values())
        print(f"  recorded {tot_r} of {tot_s} sent on {len(result['recorded_vs_sent'])} topics; dropped "
              f"{result['recorder_dropped']}, lost after match {result['recorder_lost_after_match']}")
    print("  " + ("goals held" if not problems else "PROBLEMS: " + "; ".join(problems)))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)
    if a.keep:
        print(f"  bag and logs kept in {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)
    return 2 if failed else (1 if problems else 0)


if __name__ == "__main__":
    sys.exit(main())
