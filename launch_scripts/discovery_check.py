#!/usr/bin/env python3
"""Discovery check: does a user's fresh rclpy participant always get our data, with many participants around?

Starts the graph (`continuum launch all`, built binaries in target/release or --bin-dir) --starts times on one
ROS domain. In every start a *fresh* rclpy participant (a new process: the probe) subscribes to every 1 kHz topic
of ours, with the product QoS (reliable, volatile, keep-last 10) as a user's script would, and waits up to
--deadline seconds for the first sample on each. Beside the graph and the probe, --extra idle rclpy participants
(one helper process, started once, before the first start: they hold the low participant ids) keep the domain
at >= 14 participants, the case where RustDDS's localhost SPDP peers (participant ids 0-11) no longer cover
everyone.

Prints, and with --json writes: the starts with a miss (some topic without data by the deadline) and which
topics, and the time to first sample (from the probe's rclpy.init, and from the graph's start) p50/p90/p99/max,
for the slowest topic of each start and per topic.

  source launch_scripts/ros_env.sh
  python3 launch_scripts/discovery_check.py                          # 100 starts, 12 extra participants
  python3 launch_scripts/discovery_check.py --starts 30 --layout processes --capture /tmp/disc
  python3 launch_scripts/discovery_check.py --rust-log debug --keep-logs /tmp/disc-logs

--capture DIR runs tcpdump on lo (udp, this domain's ports) during each start and keeps the pcap of the starts
that missed (DIR/start-NNN.pcap; read them with launch_scripts/rtps_trace.py). CONTINUUM_FASTDDS_LOG=warning
(or info) in the environment raises the probe's Fast DDS log verbosity (kept in the probe logs with --keep-logs).
Participants on the domain: the container + the launcher's status observer
(`--layout container`, as all.yaml ships; seven node processes + observer with `--layout processes`) + the
probe + --extra. Stops everything it started, also on failure or Ctrl-C. Exit code 1 if any start missed.

Also importable (tests/rclpy/test_discovery.py): run_check(...) returns the same summary.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

REPO = Path(__file__).resolve().parents[1]

# Every topic of ours that is published at the control rate (1 kHz) by `launch all`, with its type.
TOPICS_1KHZ = {
    "/shoulder/actuator_states": "sensor_msgs/JointState",
    "/shoulder/actuator_commands": "sensor_msgs/JointState",
    "/shoulder/controller_state": "continuum_msgs/ShoulderControllerState",
    "/shoulder/setpoint": "continuum_msgs/ShoulderSetpoint",
    "/snake/backbone_setpoint": "continuum_msgs/BackboneSetpoint",
    "/snake/actuator_states": "sensor_msgs/JointState",
    "/snake/actuator_commands": "sensor_msgs/JointState",
    "/snake/module_wrenches": "continuum_msgs/ModuleWrenches",
    "/rod/actuator_states": "sensor_msgs/JointState",
    "/rod/actuator_commands": "sensor_msgs/JointState",
    "/rod/controller_state": "continuum_msgs/RodControllerState",
    # the spatial snake's lightest 1 kHz topic (120-leg JointState; its setpoint and wrenches take rclpy ~1.2 ms
    # each to deserialize, more than a 1 kHz subscription in one Python process can afford beside the others)
    "/spatial/actuator_commands": "sensor_msgs/JointState",
}


def percentile(xs: list[float], q: float) -> float:
    """Nearest-rank percentile, q in [0, 100]."""
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = max(0, min(len(s) - 1, int(math.ceil(q / 100.0 * len(s))) - 1))
    return s[k]


def udp_drops(pid: int) -> dict[int, int]:
    """Local UDP port -> datagrams the kernel dropped on that socket (receive buffer full), for the sockets of
    process `pid` (from /proc/net/udp; {} if it cannot be read)."""
    try:
        inodes = set()
        for fd in os.listdir(f"/proc/{pid}/fd"):
            try:
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
        out = {}
        with open("/proc/net/udp") as f:
            next(f)
            for line in f:
                c = line.split()
                if len(c) >= 13 and c[9] in inodes:
                    out[int(c[1].split(":")[1], 16)] = int(c[-1])
        return out
    except OSError:
        return {}


# ---------------------------------------------------------------------------------------------------------------
# Child modes: the probe (one fresh participant) and the idle participants.


def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST)


def _msg_class(type_name: str):
    import importlib

    pkg, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _fastdds_verbosity(level: Optional[str]) -> None:
    """Raise Fast DDS's log verbosity in this process (`warning` or `info`; default `error`): Fast DDS has no
    environment or XML setting for it, so call `eprosima::fastdds::dds::Log::SetVerbosity` from the RMW's
    libfastdds. Its messages go to stdout (the probe's log). Warnings such as EDP's "Received message from
    UNKNOWN RTPSParticipant, removing" are compiled in but not printed by default."""
    if not level:
        return
    import ctypes
    import glob
    kind = {"error": 0, "warning": 1, "info": 2}[level.lower()]
    # the file named as the SONAME the RMW links against (libfastdds.so.MAJOR.MINOR): pip installs the three names
    # as copies, not symlinks, and a second copy would have its own logger
    libs = [f for f in sorted(glob.glob(os.path.join(sys.prefix, "lib", "libfastdds.so.*")))
            if f.rsplit(".so.", 1)[1].count(".") == 1]
    if not libs:
        print(f"# CONTINUUM_FASTDDS_LOG: no libfastdds under {sys.prefix}/lib", file=sys.stderr)
        return
    lib = ctypes.CDLL(libs[0], mode=ctypes.RTLD_GLOBAL)
    lib._ZN8eprosima7fastdds3dds3Log12SetVerbosityENS2_4KindE(ctypes.c_int(kind))


def probe_main(topics: list[str], deadline: float, domain: int) -> int:
    """A fresh participant: subscribe to `topics`, print one JSON line with the time (monotonic, s) of the first
    sample on each (null: none within `deadline` s of the participant's creation)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    classes = {t: _msg_class(TOPICS_1KHZ[t]) for t in topics}  # imports before the clock starts
    _fastdds_verbosity(os.environ.get("CONTINUUM_FASTDDS_LOG"))
    first: dict[str, Optional[float]] = {t: None for t in topics}
    t_init = time.monotonic()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(f"discovery_probe_{os.getpid()}", context=ctx)

    def cb(topic):
        def f(_msg):
            if first[topic] is None:
                first[topic] = time.monotonic()
        return f

    subs = [node.create_subscription(classes[t], t, cb(t), _qos()) for t in topics]
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    end = t_init + deadline
    try:
        while time.monotonic() < end and any(v is None for v in first.values()):
            ex.spin_once(timeout_sec=0.02)
    finally:
        print(json.dumps({"t_init": t_init, "first": first, "udp_drops": udp_drops(os.getpid())}), flush=True)
        for s in subs:
            node.destroy_subscription(s)
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        rclpy.shutdown(context=ctx)
    return 0


def idle_main(n: int, domain: int) -> int:
    """n idle participants (one rclpy context and node each); prints 'ready' once all exist, leaves on stdin EOF
    or SIGTERM/SIGINT."""
    import rclpy

    ctxs = []
    stop = {"now": False}

    def on_signal(_s, _f):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        for i in range(n):
            ctx = rclpy.Context()
            rclpy.init(context=ctx, domain_id=domain)
            node = rclpy.create_node(f"discovery_idle_{os.getpid()}_{i}", context=ctx)
            ctxs.append((ctx, node))
        print("ready", flush=True)
        while not stop["now"]:
            r, _, _ = select.select([sys.stdin], [], [], 0.2)
            if r and not sys.stdin.readline():
                break
    finally:
        for ctx, node in ctxs:
            node.destroy_node()
            rclpy.shutdown(context=ctx)
    return 0


# ---------------------------------------------------------------------------------------------------------------
# The parent: processes it starts, always stopped.


class Group:
    """A child started in a session of its own (`start_new_session`), stopped with everything in that session.

    `continuum launch` puts every node in a process group of its own (so a terminal's Ctrl-C reaches only the
    launcher), but they all stay in the launcher's session: `stop` signals the child's process group first (the
    launcher then stops its nodes in order), and SIGKILLs whatever is left in the session at the end, so no node
    survives a launcher that hung or was killed."""

    def __init__(self, args: list[str], log: Optional[Path], env: dict, stdin=subprocess.DEVNULL,
                 stdout=None, cwd: Path = REPO):
        self.args = args
        self._log = open(log, "wb") if log is not None else subprocess.DEVNULL
        try:
            self.proc = subprocess.Popen(args, cwd=str(cwd), env=env, stdin=stdin,
                                         stdout=stdout if stdout is not None else self._log, stderr=self._log,
                                         start_new_session=True)
        except BaseException:
            if self._log is not subprocess.DEVNULL:
                self._log.close()
            raise
        self.sid = self.proc.pid  # session id == process group id == the child's pid
        self._stopped = False

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sigs=((signal.SIGINT, 8.0), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0))) -> Optional[int]:
        """Signal the child's process group with each (signal, wait) in turn until the whole session is gone,
        then SIGKILL anything left in the session. Idempotent."""
        if self._stopped:
            return self.proc.returncode
        self._stopped = True
        try:
            for sig, wait in sigs:
                if not _session_pids(self.sid, self.proc):
                    break
                try:
                    os.killpg(self.sid, sig)
                except ProcessLookupError:
                    pass
                if _wait_session_gone(self.sid, self.proc, wait):
                    break
            for _ in range(3):
                left = _session_pids(self.sid, self.proc)
                if not left:
                    break
                for pid in left:
                    try:
                        os.kill(pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass
                _wait_session_gone(self.sid, self.proc, 2.0)
            try:
                self.proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                pass
        finally:
            if self._log is not subprocess.DEVNULL:
                self._log.close()
        return self.proc.returncode


def _session_pids(sid: int, proc: Optional[subprocess.Popen] = None) -> list[int]:
    """Live (not zombie) processes of session `sid` (from /proc/PID/stat); reaps `proc` if it has exited."""
    if proc is not None:
        proc.poll()
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        # pid (comm) state ppid pgrp session ...; comm may contain spaces and parentheses
        fields = stat[stat.rindex(")") + 2:].split()
        if len(fields) >= 4 and fields[0] != "Z" and int(fields[3]) == sid:
            out.append(int(d))
    return out


def _wait_session_gone(sid: int, proc: Optional[subprocess.Popen], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while True:
        if not _session_pids(sid, proc):
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.05)


def _ports_free(domain: int) -> bool:
    """No UDP socket of this machine is bound to the domain's RTPS port range (7400 + 250·domain ... +249)."""
    lo, hi = 7400 + 250 * domain, 7400 + 250 * domain + 249
    try:
        out = subprocess.run(["ss", "-Hulna"], capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.TimeoutExpired):
        return True
    for line in out.splitlines():
        f = line.split()
        if len(f) >= 4:
            try:
                port = int(f[3].rsplit(":", 1)[1])
            except (IndexError, ValueError):
                continue
            if lo <= port <= hi:
                return False
    return True


def pick_domain() -> int:
    """A random domain in 1..101 (kept below the ephemeral port range) that nobody on this machine uses."""
    rng = random.SystemRandom()
    for _ in range(50):
        d = rng.randint(1, 101)
        if _ports_free(d):
            return d
    raise RuntimeError("no free ROS domain found in 1..101")


def _launch_file(layout: str, tmp: Path) -> Path:
    src = REPO / "config" / "launch" / "all.yaml"
    if layout == "container":
        return src
    text = src.read_text().split("\ncontainers:")[0] + "\n"
    dst = tmp / "all_processes.yaml"
    dst.write_text(text)
    return dst


def _env(domain: int, rust_log: Optional[str]) -> dict:
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_LOCALHOST_ONLY", "1")
    if rust_log:
        env["RUST_LOG"] = rust_log
    return env


def _with_rust_log(launch: Path, rust_log: str, tmp: Path) -> Path:
    """A copy of the launch file whose processes get RUST_LOG=`rust_log` (debug: RustDDS's own logs too)."""
    text = launch.read_text().replace("RUST_LOG: info", f"RUST_LOG: {json.dumps(rust_log)}")
    dst = tmp / ("rustlog_" + launch.name)
    dst.write_text(text)
    return dst


def run_check(starts: int = 100, deadline: float = 10.0, extra: int = 12, layout: str = "container",
              domain: Optional[int] = None, bin_dir: Optional[Path] = None, topics: Optional[list[str]] = None,
              capture: Optional[Path] = None, keep_logs: Optional[Path] = None, rust_log: Optional[str] = None,
              status: bool = True, verbose: bool = True, stop_on_miss: bool = False,
              keep_slow: Optional[float] = None) -> dict:
    """Run the check; returns the summary dict (see main). Stops everything it started. A start that missed, or
    (with `keep_slow`) whose slowest topic took longer than `keep_slow` s, keeps its launcher log and pcap."""
    topics = list(topics or TOPICS_1KHZ)
    bin_dir = Path(bin_dir or REPO / "target" / "release")
    exe = bin_dir / "continuum"
    if not exe.is_file():
        raise FileNotFoundError(f"{exe} is not built: cargo build --release --bins")
    if domain is None:
        domain = pick_domain()
    env = _env(domain, rust_log)
    tmp = Path(tempfile.mkdtemp(prefix="discovery_check_"))
    logs = Path(keep_logs) if keep_logs else tmp
    logs.mkdir(parents=True, exist_ok=True)
    if capture:
        Path(capture).mkdir(parents=True, exist_ok=True)
    launch = _launch_file(layout, tmp)
    if rust_log:
        launch = _with_rust_log(launch, rust_log, tmp)
    graph_participants = (1 if layout == "container" else 7) + (1 if status else 0)
    participants = graph_participants + 1 + extra
    say = print if verbose else (lambda *a, **k: None)
    say(f"# discovery_check: domain {domain}, {starts} starts, layout {layout}, {participants} participants "
        f"(graph {graph_participants}, probe 1, idle rclpy {extra}), deadline {deadline:.1f} s, "
        f"{len(topics)} topics", flush=True)

    me = [sys.executable, str(Path(__file__).resolve())]
    results = []
    idle = None
    sut = cap = None
    completed = False
    try:
        if extra > 0:
            idle = Group(me + ["--idle", str(extra), "--domain", str(domain)], None, env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE)
            ready, _, _ = select.select([idle.proc.stdout], [], [], 120.0)  # until the participants exist
            line = idle.proc.stdout.readline().decode().strip() if ready else "(nothing within 120 s)"
            if line != "ready":
                raise RuntimeError(f"the idle participants did not start (got {line!r})")
        for i in range(starts):
            pcap = Path(capture) / f"start-{i:03d}.pcap" if capture else None
            if pcap:
                lo, hi = 7400 + 250 * domain, 7400 + 250 * domain + 249
                cap = Group(["tcpdump", "-i", "lo", "-U", "-s", "0", "-w", str(pcap), "udp", "portrange",
                             f"{lo}-{hi}"], logs / "tcpdump.log", env)
                _wait_file(pcap, 5.0)
            log = logs / f"launch-{i:03d}.log"
            t_launch = time.monotonic()
            args = [str(exe), "launch", str(launch), "--config-dir", str(REPO / "config")] + (
                ["--status-interval", "5"] if status else ["--no-status"])
            sut = Group(args, log, env)
            probe_log = logs / f"probe-{i:03d}.log"
            probe = Group(me + ["--probe", "--deadline", str(deadline), "--domain", str(domain),
                                "--topics", ",".join(topics)], probe_log, env, stdout=subprocess.PIPE)
            try:
                probe_out, _ = probe.proc.communicate(timeout=deadline + 60)
            except subprocess.TimeoutExpired:
                probe_out = b""
            finally:
                probe.stop(sigs=((signal.SIGTERM, 3.0), (signal.SIGKILL, 2.0)))
            probe_out = probe_out.decode(errors="replace")
            alive = sut.alive()
            sut.stop()
            sut = None
            if cap:
                cap.stop(sigs=((signal.SIGINT, 3.0), (signal.SIGKILL, 2.0)))
                cap = None
            try:
                r = json.loads(probe_out.strip().splitlines()[-1])
            except (IndexError, json.JSONDecodeError):
                raise RuntimeError(f"the probe failed (exit {probe.proc.returncode}):\n{probe_out}")
            first = r["first"]
            missed = sorted(t for t, v in first.items() if v is None)
            res = {
                "start": i,
                "missed": missed,
                "graph_alive": alive,
                "from_probe": {t: (v - r["t_init"]) if v is not None else None for t, v in first.items()},
                "from_launch": {t: (v - t_launch) if v is not None else None for t, v in first.items()},
                "probe_after_launch": r["t_init"] - t_launch,
                "probe_udp_drops": sum(r.get("udp_drops", {}).values()),
                "probe_udp_drops_by_port": r.get("udp_drops", {}),
            }
            results.append(res)
            slowest = max((v for v in res["from_probe"].values() if v is not None), default=float("nan"))
            say(f"start {i:3d}: {'MISS ' + ','.join(missed) + ', the others' if missed else 'ok, all topics'} "
                f"within {slowest:.2f} s of the probe's init, probe's UDP drops {res['probe_udp_drops']} {res['probe_udp_drops_by_port']}"
                f"{'' if alive else ' (the graph had exited!)'}", flush=True)
            keep = bool(missed) or (keep_slow is not None and slowest > keep_slow)
            res["kept"] = keep
            if pcap and not keep:
                pcap.unlink(missing_ok=True)
            if not keep_logs and not keep:
                log.unlink(missing_ok=True)
                probe_log.unlink(missing_ok=True)
            if missed and stop_on_miss:
                break
        completed = True
    finally:
        if cap:
            cap.stop(sigs=((signal.SIGINT, 3.0), (signal.SIGKILL, 2.0)))
        if sut:
            sut.stop()
        if idle:
            try:
                idle.proc.stdin.close()
            except OSError:
                pass
            idle.stop(sigs=((signal.SIGTERM, 10.0), (signal.SIGKILL, 3.0)))
        if not completed:
            print(f"# discovery_check: stopped early; every process it started is stopped; logs in {logs}",
                  file=sys.stderr, flush=True)
        elif not keep_logs and not any(r["kept"] for r in results):
            shutil.rmtree(tmp, ignore_errors=True)
    summary = summarize(results, topics)
    summary.update(domain=domain, layout=layout, participants=participants, extra=extra, deadline=deadline,
                   logs=str(logs) if (keep_logs or any(r["kept"] for r in results)) else None)
    return summary


def _wait_file(p: Path, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not p.exists():
        time.sleep(0.01)


def summarize(results: list[dict], topics: list[str]) -> dict:
    def pct(xs):
        return {"p50": percentile(xs, 50), "p90": percentile(xs, 90), "p99": percentile(xs, 99),
                "max": max(xs) if xs else float("nan"), "n": len(xs)}

    ok = [r for r in results if not r["missed"]]
    all_probe = [max(r["from_probe"].values()) for r in ok]
    all_launch = [max(r["from_launch"].values()) for r in ok]
    per_topic = {}
    for t in topics:
        xs = [r["from_probe"][t] for r in results if r["from_probe"][t] is not None]
        per_topic[t] = {"misses": sum(1 for r in results if r["from_probe"][t] is None), **pct(xs)}
    return {
        "starts": len(results),
        "misses": sum(1 for r in results if r["missed"]),
        "missed_starts": [{"start": r["start"], "topics": r["missed"]} for r in results if r["missed"]],
        "all_topics_from_probe_init_s": pct(all_probe),
        "all_topics_from_launch_s": pct(all_launch),
        "per_topic_from_probe_init_s": per_topic,
        "results": results,
    }


def print_summary(s: dict) -> None:
    a, b = s["all_topics_from_probe_init_s"], s["all_topics_from_launch_s"]
    print(f"\n# {s['starts']} starts, {s['participants']} participants on domain {s['domain']} ({s['layout']}): "
          f"{s['misses']} missed (some 1 kHz topic without data within {s['deadline']:.0f} s)")
    for m in s["missed_starts"]:
        print(f"#   start {m['start']}: {', '.join(m['topics'])}")
    print(f"# time to first sample on every topic, from the probe's rclpy.init: p50 {a['p50']:.2f} s, "
          f"p90 {a['p90']:.2f} s, p99 {a['p99']:.2f} s, max {a['max']:.2f} s (n={a['n']})")
    print(f"#   from the graph's launch: p50 {b['p50']:.2f} s, p99 {b['p99']:.2f} s, max {b['max']:.2f} s")
    print("# per topic, time to first sample from the probe's rclpy.init:")
    print(f"#   {'topic':34s} {'misses':>6s} {'p50':>7s} {'p99':>7s} {'max':>7s}")
    for t, d in s["per_topic_from_probe_init_s"].items():
        print(f"#   {t:34s} {d['misses']:6d} {d['p50']:6.2f}s {d['p99']:6.2f}s {d['max']:6.2f}s")
    if s.get("logs"):
        print(f"# logs: {s['logs']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--starts", type=int, default=100)
    ap.add_argument("--deadline", type=float, default=10.0, help="s from the probe's init (default 10)")
    ap.add_argument("--extra", type=int, default=12, help="idle rclpy participants (default 12)")
    ap.add_argument("--layout", choices=("container", "processes"), default="container")
    ap.add_argument("--domain", type=int, help="ROS domain (default: a free random one in 1..101)")
    ap.add_argument("--bin-dir", type=Path, help="where continuum etc. are (default target/release)")
    ap.add_argument("--topics", help="comma-separated subset of the 1 kHz topics")
    ap.add_argument("--capture", type=Path, help="tcpdump lo per start; keep the pcaps of missed starts here")
    ap.add_argument("--keep-logs", type=Path, help="keep every start's launcher log here")
    ap.add_argument("--rust-log", help="RUST_LOG of our nodes (e.g. debug: RustDDS's discovery logs)")
    ap.add_argument("--no-status", action="store_true", help="launch without the status observer participant")
    ap.add_argument("--stop-on-miss", action="store_true")
    ap.add_argument("--keep-slow", type=float, metavar="S",
                    help="also keep the log (and pcap) of starts whose slowest topic took more than S s")
    ap.add_argument("--json", type=Path, help="write the summary (and every start's result) here")
    # child modes
    ap.add_argument("--probe", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--idle", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    topics = a.topics.split(",") if a.topics else list(TOPICS_1KHZ)
    if a.probe:
        return probe_main(topics, a.deadline, a.domain)
    if a.idle is not None:
        return idle_main(a.idle, a.domain)
    # SIGTERM / SIGHUP end the run like Ctrl-C: run_check's finally stops every process it started.
    def _interrupt(_sig, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGHUP, _interrupt)
    s = run_check(starts=a.starts, deadline=a.deadline, extra=a.extra, layout=a.layout, domain=a.domain,
                  bin_dir=a.bin_dir, topics=topics, capture=a.capture, keep_logs=a.keep_logs, rust_log=a.rust_log,
                  status=not a.no_status, stop_on_miss=a.stop_on_miss, keep_slow=a.keep_slow)
    print_summary(s)
    if a.json:
        a.json.write_text(json.dumps(s, indent=2, default=str))
    return 1 if s["misses"] else 0


if __name__ == "__main__":
    sys.exit(main())
