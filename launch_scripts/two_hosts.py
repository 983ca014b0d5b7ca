#!/usr/bin/env python3
"""Two hosts on one machine: the shoulder system split over two network namespaces, with packet loss.

`shoulder_controller` runs in one network namespace ("host" ctl), `shoulder_hardware` (fake_hardware, plant
shoulder) in another (host hw), joined by a veth pair and nothing else: addresses from the benchmarking range
198.18.0.0/15 (198.18.0.1/30 and .2/30), no default route, no link to the machine's own namespace, so nothing is
routed out. The only routes are the /30 on the veth and the multicast range 224.0.0.0/4 on the veth (SPDP
discovery multicast needs a route; it reaches only the other namespace). Discovery:
`ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`. An rclpy observer (Fast DDS) runs next to the controller, in its
namespace. UDP loss is an nftables random drop on the input hook of each namespace's veth, each way, of the
packets from the other host:

    table inet loss { chain input { type filter hook input priority 0;
        iifname VETH ip saddr PEER meta l4proto udp counter
        iifname VETH ip saddr PEER meta l4proto udp numgen random mod 100 < P counter drop } }

(the two counters give the UDP packets that arrived and those dropped: the measured loss). `ip saddr PEER`: a
host's own multicast (RustDDS sends user data to the readers' multicast locator) is looped back to it with the
veth as its input interface; those copies are neither counted nor dropped. The baseline is the same three
processes in one namespace on loopback (`ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`), measured in the same run before
and after the two hosts (`loopback`, `loopback after`). Every figure of a window comes from stamps and counters,
not from wall-clock timing:
  - controller rate: the controller's own `cycles` counter in its `/diagnostics`, over the diagnostics' stamps (one
    `/shoulder/controller_state` per cycle; `sent:/shoulder/controller_state` is the same count as sent over DDS);
  - SAFE: the controller's `safe_cycles` and `watchdog_trips` counters, and the observed controller_state samples
    with `mode == MODE_SAFE`;
  - tracking error |θd − θ̂| (norm of `tracking_error`, rad) p50 / p99 / max over the observed samples;
  - the hardware's state rate (`sent:/shoulder/actuator_states` over its diagnostics' stamps), its
    sensor → actuator latency p99 (`latency_p99_us`) and the longest its loop thread was held past its period
    (`period_jitter_max_us`; a host stall: see `host_stall`, `--redo-stalls`);
  - CPU of each process (utime + stime from /proc) over the window, in cores; UDP packets per second into each
    namespace and the measured loss from the nftables counters.

Usage (as root, with the ROS environment: `source launch_scripts/ros_env.sh`; binaries from
`cargo build --release --bins`):
  python3 launch_scripts/two_hosts.py                      # loopback, two hosts at 0, 2, 10 % loss, loopback; 10 s each
  python3 launch_scripts/two_hosts.py --loss 0,1,2,5,10 --span 20 --json out.json
  python3 launch_scripts/two_hosts.py --redo-stalls 2       # a window the host stalled in is measured again (the test)
  python3 launch_scripts/two_hosts.py --trigger timer      # the controller on its timer instead of on_state
Needs iproute2 (`ip netns`) and nftables (`apt-get install -y nftables`). Stops every process it started (process
groups; anything left in its namespaces is killed) and deletes its namespaces, also on failure or Ctrl-C.

`tests/rclpy/test_two_hosts.py` runs the same measurement and asserts the issue's targets on it.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
import queue
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Callable, Optional

REPO = Path(__file__).resolve().parents[1]
HZ = os.sysconf("SC_CLK_TCK")

# RFC 2544 benchmarking range (198.18.0.0/15): never routed on the internet; and nothing here routes out anyway.
ADDR_CTL = "198.18.0.1"
ADDR_HW = "198.18.0.2"
PREFIX = 30
NS_PREFIX = "c2h"

CONTROLLER = "shoulder_controller"
HARDWARE = "shoulder_hardware"
OBSERVER = "observer"
MODE_SAFE = 3  # ShoulderControllerState.MODE_SAFE


class SetupError(RuntimeError):
    """The namespaces or the loss rules could not be made (no root, no netns, no nft): the message says which."""


def run(*args: str, check: bool = True, input: Optional[str] = None) -> subprocess.CompletedProcess:
    p = subprocess.run(list(args), input=input, text=True, capture_output=True)
    if check and p.returncode != 0:
        raise SetupError(f"`{' '.join(args)}` failed ({p.returncode}): {p.stderr.strip() or p.stdout.strip()}")
    return p


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def list_netns() -> list[str]:
    p = run("ip", "netns", "list", check=False)
    return [line.split()[0] for line in p.stdout.splitlines() if line.strip()]


# ---------------------------------------------------------------------------------------------------------------
# The two hosts


class TwoHosts:
    """Two network namespaces `c2h_<tag>_ctl` and `c2h_<tag>_hw` joined by a veth pair (see the module doc)."""

    def __init__(self, tag: Optional[str] = None):
        self.tag = tag or str(os.getpid())
        self.ctl = f"{NS_PREFIX}_{self.tag}_ctl"
        self.hw = f"{NS_PREFIX}_{self.tag}_hw"
        # interface names: at most 15 characters
        self.if_ctl = f"{NS_PREFIX}{self.tag}c"[-15:]
        self.if_hw = f"{NS_PREFIX}{self.tag}h"[-15:]
        self.created: list[str] = []
        self.loss = 0

    @staticmethod
    def remove_stale() -> list[str]:
        """Deletes namespaces of earlier runs whose process is gone (a run killed before its clean-up)."""
        gone = []
        for ns in list_netns():
            m = re.fullmatch(rf"{NS_PREFIX}_(\d+)_(ctl|hw)", ns)
            if m and not pid_alive(int(m.group(1))):
                _kill_ns_pids(ns)
                run("ip", "netns", "del", ns, check=False)
                gone.append(ns)
        return gone

    def create(self) -> None:
        if os.geteuid() != 0:
            raise SetupError("network namespaces need root (ip netns add)")
        for tool in ("ip", "nft"):
            if shutil.which(tool) is None:
                raise SetupError(f"`{tool}` not found: apt-get install -y {'iproute2' if tool == 'ip' else 'nftables'}")
        self.remove_stale()
        for ns in (self.ctl, self.hw):
            run("ip", "netns", "add", ns)
            self.created.append(ns)
        run("ip", "link", "add", "name", self.if_ctl, "netns", self.ctl, "type", "veth",
            "peer", "name", self.if_hw, "netns", self.hw)
        for ns, ifn, addr in ((self.ctl, self.if_ctl, ADDR_CTL), (self.hw, self.if_hw, ADDR_HW)):
            run("ip", "-n", ns, "link", "set", "lo", "up")
            run("ip", "-n", ns, "addr", "add", f"{addr}/{PREFIX}", "dev", ifn)
            run("ip", "-n", ns, "link", "set", ifn, "up")
            # SPDP multicast (239.255.0.1) needs a route; this one only reaches the other namespace
            run("ip", "-n", ns, "route", "add", "224.0.0.0/4", "dev", ifn)
        self.set_loss(0)

    def routes(self, ns: str) -> list[str]:
        return [r.strip() for r in run("ip", "-n", ns, "route", "show", "table", "all").stdout.splitlines()
                if r.strip()]

    def links(self, ns: str) -> list[str]:
        out = run("ip", "-n", ns, "-o", "link", "show").stdout
        return [line.split(":")[1].strip().split("@")[0] for line in out.splitlines() if ":" in line]

    def isolated(self) -> list[str]:
        """What would let traffic out of the two hosts (a default route, another interface); empty = isolated."""
        bad = []
        for ns, ifn in ((self.ctl, self.if_ctl), (self.hw, self.if_hw)):
            extra = [link for link in self.links(ns) if link not in ("lo", ifn)]
            if extra:
                bad.append(f"{ns}: other interfaces {extra}")
            for r in self.routes(ns):
                if r.startswith("default") or " via " in r:
                    bad.append(f"{ns}: route `{r}`")
        return bad

    def set_loss(self, percent: int) -> None:
        """Random drop of `percent` % of the UDP packets from the other host, on the input of each namespace's veth
        (0: counters only)."""
        if not 0 <= percent <= 100:
            raise ValueError(f"loss {percent} % outside [0, 100]")
        for ns, ifn, peer in ((self.ctl, self.if_ctl, ADDR_HW), (self.hw, self.if_hw, ADDR_CTL)):
            match = f'iifname "{ifn}" ip saddr {peer} meta l4proto udp'
            drop = f"    {match} numgen random mod 100 < {percent} counter drop\n" if percent > 0 else ""
            script = (
                "table inet loss\n"
                "delete table inet loss\n"
                "table inet loss {\n"
                "  chain input {\n"
                "    type filter hook input priority 0; policy accept;\n"
                f"    {match} counter\n"
                f"{drop}"
                "  }\n"
                "}\n"
            )
            run("ip", "netns", "exec", ns, "nft", "-f", "-", input=script)
        self.loss = percent

    def counters(self) -> dict[str, dict[str, int]]:
        """Per namespace: UDP packets that arrived on its veth (`udp_in`) and those dropped (`dropped`)."""
        out = {}
        for name, ns in (("ctl", self.ctl), ("hw", self.hw)):
            text = run("ip", "netns", "exec", ns, "nft", "list", "table", "inet", "loss").stdout
            c = {"udp_in": 0, "dropped": 0}
            for line in text.splitlines():
                m = re.search(r"counter packets (\d+) bytes (\d+)", line)
                if m:
                    c["dropped" if "drop" in line else "udp_in"] = int(m.group(1))
            out[name] = c
        return out

    def destroy(self) -> None:
        for ns in reversed(self.created):
            _kill_ns_pids(ns)
            run("ip", "netns", "del", ns, check=False)
        self.created.clear()

    def gone(self) -> bool:
        names = list_netns()
        return self.ctl not in names and self.hw not in names


def _kill_ns_pids(ns: str) -> None:
    """SIGKILL whatever is still running in namespace `ns` (ours: the namespace is made by this script)."""
    for _ in range(50):
        pids = [int(p) for p in run("ip", "netns", "pids", ns, check=False).stdout.split() if p.isdigit()]
        if not pids:
            return
        for p in pids:
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
        time.sleep(0.05)


# ---------------------------------------------------------------------------------------------------------------
# Processes in the namespaces


def proc_cpu_s(pid: int) -> Optional[float]:
    """utime + stime of process `pid` (all its threads), s; None if it is gone."""
    try:
        st = open(f"/proc/{pid}/stat").read()
    except OSError:
        return None
    f = st.rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / HZ


class Proc:
    """`ip netns exec NS argv...` in its own process group (ip execs the command: the pid is the program's)."""

    def __init__(self, name: str, ns: str, argv: list[str], env: dict, log: Path, pipes: bool = False):
        self.name = name
        self.log_path = log
        self._log = open(log, "wb")
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, *argv], cwd=str(REPO), env=env,
            stdin=subprocess.PIPE if pipes else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipes else self._log, stderr=self._log,
            start_new_session=True, text=pipes, bufsize=1 if pipes else -1,
        )
        self.pid = self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_s(self) -> Optional[float]:
        return proc_cpu_s(self.pid)

    def tail(self, n: int = 30) -> str:
        try:
            self._log.flush()
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError as e:
            return f"<cannot read {self.log_path}: {e}>"
        return "\n".join(lines[-n:]) if lines else "<empty>"

    def stop(self, grace: float = 5.0) -> Optional[int]:
        """SIGINT the group (the nodes' orderly exit: safe command, linger), then SIGTERM, then SIGKILL."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            try:
                os.killpg(self.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
                break
            except subprocess.TimeoutExpired:
                continue
        try:
            os.killpg(self.pid, signal.SIGKILL)  # anything of the group that outlived its leader
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        for f in (self.proc.stdin, self.proc.stdout):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass
        self._log.close()
        return self.proc.returncode


class Graph:
    """The shoulder system plus the observer, placed on the two hosts or all on one (loopback)."""

    def __init__(self, hosts: TwoHosts, layout: str, bin_dir: Path, log_dir: Path, domain: int,
                 trigger: Optional[str] = None, config: Optional[Path] = None, prefix: tuple = (),
                 tag: Optional[str] = None):
        assert layout in ("loopback", "two_hosts"), layout
        self.hosts, self.layout = hosts, layout
        self.tag = tag or layout  # names its log files
        self.bin_dir, self.log_dir, self.domain = Path(bin_dir), Path(log_dir), domain
        self.trigger = trigger
        self.prefix = list(prefix)
        self.config = Path(config or REPO / "config" / "shoulder.yaml")
        self.procs: dict[str, Proc] = {}
        self._events: queue.Queue = queue.Queue()

    def env(self) -> dict:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(self.domain)
        if self.layout == "two_hosts":
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
            env["ROS_LOCALHOST_ONLY"] = "0"
        else:
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
            env["ROS_LOCALHOST_ONLY"] = "1"
        env.pop("ROS_STATIC_PEERS", None)
        env.setdefault("RUST_LOG", "info")
        return env

    def start(self) -> None:
        missing = [str(self.bin_dir / e) for e in ("fake_hardware", "shoulder_controller")
                   if not (self.bin_dir / e).is_file()]
        if missing:
            raise SetupError(f"not built: {', '.join(missing)} (cargo build --release --bins)")
        env = self.env()
        hw_ns = self.hosts.hw if self.layout == "two_hosts" else self.hosts.ctl
        tag = self.tag
        self.procs[OBSERVER] = Proc(
            OBSERVER, self.hosts.ctl,
            [sys.executable, str(Path(__file__).resolve()), "observe", "--domain", str(self.domain)],
            env, self.log_dir / f"{tag}-observer.log", pipes=True)
        threading.Thread(target=self._read_events, args=(self.procs[OBSERVER],), daemon=True).start()
        self.expect("started", 60)
        self.procs[HARDWARE] = Proc(
            HARDWARE, hw_ns,
            [*self.prefix, str(self.bin_dir / "fake_hardware"), "--ros-args", "-r", f"__node:={HARDWARE}",
             "--params-file", str(self.config)],
            env, self.log_dir / f"{tag}-{HARDWARE}.log")
        ctl_args = [*self.prefix, str(self.bin_dir / "shoulder_controller"), "--ros-args",
                    "-r", f"__node:={CONTROLLER}", "--params-file", str(self.config)]
        if self.trigger:
            ctl_args += ["-p", f"trigger:={self.trigger}"]
        self.procs[CONTROLLER] = Proc(CONTROLLER, self.hosts.ctl, ctl_args, env,
                                      self.log_dir / f"{tag}-{CONTROLLER}.log")

    def _read_events(self, p: Proc) -> None:
        for line in p.proc.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                self._events.put(json.loads(line))
            except ValueError:
                self._events.put({"event": "text", "text": line})
        self._events.put({"event": "eof"})

    def send(self, **cmd) -> None:
        obs = self.procs[OBSERVER]
        obs.proc.stdin.write(json.dumps(cmd) + "\n")
        obs.proc.stdin.flush()

    def check_alive(self) -> None:
        for name, p in self.procs.items():
            if not p.alive():
                raise RuntimeError(f"{name} ({self.layout}) exited with code {p.proc.returncode}\n"
                                   f"--- last lines of {p.log_path} ---\n{p.tail()}")

    def expect(self, event: str, timeout: float) -> dict:
        """The observer's next event named `event` (others in between are skipped); fails on its error or exit."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.check_alive()
                raise TimeoutError(f"no `{event}` from the observer within {timeout:.0f} s ({self.layout})\n"
                                   f"--- observer log ---\n{self.procs[OBSERVER].tail()}")
            try:
                e = self._events.get(timeout=min(left, 0.5))
            except queue.Empty:
                self.check_alive()
                continue
            if e.get("event") == event:
                return e
            if e.get("event") in ("error", "eof"):
                self.check_alive()
                raise RuntimeError(f"observer ({self.layout}): {e}\n--- observer log ---\n"
                                   f"{self.procs[OBSERVER].tail()}")

    def ready(self, timeout: float = 60.0) -> dict:
        """Waits until the observer sees the controller in control (states arrive) and both nodes' diagnostics."""
        self.send(cmd="ready", timeout=timeout)
        return self.expect("ready", timeout + 10)

    def cpu(self) -> dict[str, Optional[float]]:
        return {n: p.cpu_s() for n, p in self.procs.items()}

    def window(self, name: str, settle: float, span: float, timeout: float = 60.0) -> dict:
        """One measured window: `settle` s of stamps skipped, then `span` s of stamps (see the module doc)."""
        self.send(cmd="window", name=name, settle=settle, span=span, timeout=timeout)
        self.expect("window_start", settle + timeout)
        c0, t0, n0 = self.cpu(), time.monotonic(), self.hosts.counters()
        w = self.expect("window", span + timeout)
        c1, t1, n1 = self.cpu(), time.monotonic(), self.hosts.counters()
        self.check_alive()
        dt = t1 - t0
        w["layout"] = self.layout
        w["loss_set_percent"] = self.hosts.loss if self.layout == "two_hosts" else None
        w["cpu_cores"] = {n: round((c1[n] - c0[n]) / dt, 4) if c0[n] is not None and c1[n] is not None else None
                          for n in c0}
        w["cpu_window_s"] = round(dt, 2)
        udp = {}
        for side in ("ctl", "hw"):
            seen = n1[side]["udp_in"] - n0[side]["udp_in"]
            dropped = n1[side]["dropped"] - n0[side]["dropped"]
            udp[side] = {"udp_in_per_s": round(seen / dt, 1), "dropped": dropped,
                         "loss_percent": round(100.0 * dropped / seen, 2) if seen else None}
        w["udp"] = udp
        return w

    def stop(self) -> dict[str, Optional[int]]:
        """Stops the nodes, then the observer (every process group); returns their exit codes."""
        codes = {}
        for name in (CONTROLLER, HARDWARE):
            if name in self.procs:
                codes[name] = self.procs[name].stop()
        if OBSERVER in self.procs:
            obs = self.procs[OBSERVER]
            try:
                if obs.alive():
                    self.send(cmd="quit")
                    obs.proc.wait(timeout=5)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass
            codes[OBSERVER] = obs.stop()
        return codes


# ---------------------------------------------------------------------------------------------------------------
# The whole measurement


# A hardware loop held this long (half the controller's 20 ms state timeout) is a host stall, and a hardware that
# publishes less than this did not get its loop run on time (see host_stall).
STALL_MS = 10.0
MIN_PLANT_HZ = 990.0


def _terminated(signum, frame) -> None:
    raise SystemExit(128 + signum)


def host_stall(w: dict) -> Optional[str]:
    """Why window `w` saw the machine hold a loop thread (None if it did not): the hardware's loop went
    `STALL_MS` or more past its period (the plant itself sent no state for that long) or sent fewer than
    `MIN_PLANT_HZ` states a second, or the controller's guard excused a late wake-up of its own. All are the loop
    threads' own timing, outside the network path between the hosts: on this kind of VM a lone SCHED_FIFO thread is
    sometimes stopped 10-30 ms, long enough for a SAFE cycle that says nothing about the loss or the QoS."""
    c, h = w["diag"].get(CONTROLLER, {}), w["diag"].get(HARDWARE, {})
    why = []
    if (h.get("jitter_max_ms") or 0) >= STALL_MS:
        why.append(f"the hardware's loop was held {h['jitter_max_ms']} ms")
    if (h.get("states_hz") or 0) < MIN_PLANT_HZ:
        why.append(f"the hardware published {h.get('states_hz')} Hz (its loop did not keep 1 kHz)")
    if c.get("stalls_excused"):
        why.append(f"controller woke late {c['stalls_excused']}x")
    return ", ".join(why) or None


def measure(bin_dir: Path, log_dir: Path, domain: int, losses=(0, 2, 10), span: float = 10.0,
            warmup: float = 2.0, settle: float = 1.0, trigger: Optional[str] = None,
            progress: Callable[[str], None] = lambda s: None, layouts=("loopback", "two_hosts"),
            prefix: tuple = (), redo: Callable[[dict], Optional[str]] = lambda w: None,
            max_redo: int = 0) -> dict:
    """Loopback baseline, then two hosts at each loss level (the same processes, loss changed between windows).
    A window for which `redo` gives a reason is measured again, at most `max_redo` times (the earlier attempts go
    to "redone" with the reason). Returns {"windows": [...], "redone": [...], "exit_codes": {...},
    "isolation": [...], "namespaces_removed": bool}."""
    hosts = TwoHosts()
    out: dict = {"windows": [], "redone": [], "exit_codes": {}, "trigger": trigger or "config", "span_s": span}
    graph: Optional[Graph] = None
    # SIGTERM (a CI timeout, `kill`) unwinds through the clean-up below like Ctrl-C, instead of leaving the
    # processes and namespaces behind
    main_thread = threading.current_thread() is threading.main_thread()
    prev_term = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        hosts.create()
        out["isolation"] = hosts.isolated()
        out["addresses"] = {hosts.ctl: f"{ADDR_CTL}/{PREFIX}", hosts.hw: f"{ADDR_HW}/{PREFIX}"}
        out["routes"] = {ns: hosts.routes(ns) for ns in (hosts.ctl, hosts.hw)}
        for n_layout, layout in enumerate(layouts):
            graph = Graph(hosts, layout, bin_dir, log_dir, domain, trigger, prefix=prefix,
                          tag=layout if layout not in layouts[:n_layout] else f"{layout}-{n_layout + 1}")
            progress(f"{layout}: starting")
            graph.start()
            r = graph.ready()
            progress(f"{layout}: ready ({r.get('waited_s')} s)")
            levels = [None] if layout == "loopback" else list(losses)
            for i, p in enumerate(levels):
                if p is not None:
                    hosts.set_loss(p)
                name = f"two hosts {p} %" if p is not None else (
                    "loopback after" if "loopback" in layouts[:n_layout] else "loopback")
                w = graph.window(name, warmup if i == 0 else settle, span)
                progress(f"{name}: {row_text(w)}")
                for _ in range(max_redo):
                    why = redo(w)
                    if not why:
                        break
                    progress(f"{name}: measured again ({why})")
                    out["redone"].append(dict(w, redo_reason=why))
                    w = graph.window(name, settle, span)
                    progress(f"{name}: {row_text(w)}")
                out["windows"].append(w)
            out["exit_codes"][f"{layout} ({n_layout + 1})"] = graph.stop()
            graph = None
    finally:
        if graph is not None:
            graph.stop()
        hosts.destroy()
        out["namespaces_removed"] = hosts.gone()
        if main_thread:
            signal.signal(signal.SIGTERM, prev_term if prev_term is not None else signal.SIG_DFL)
    return out


def row_text(w: dict) -> str:
    c, h = w["diag"].get(CONTROLLER, {}), w["diag"].get(HARDWARE, {})
    e = w["error"]
    return (f"controller {c.get('cycles_hz')} Hz, SAFE cycles {c.get('safe_cycles')} (samples {w['safe_samples']}), "
            f"error p50/p99/max {e['p50']:.2e}/{e['p99']:.2e}/{e['max']:.2e} rad, states {h.get('states_hz')} Hz, "
            f"CPU ctl {w['cpu_cores'].get(CONTROLLER)} hw {w['cpu_cores'].get(HARDWARE)} cores")


def table(result: dict) -> str:
    """The figure table (Markdown) of a measurement."""
    head = ("| run | UDP loss measured into ctl / hw | controller_state Hz (cycles) | observed Hz | SAFE cycles "
            "(samples) | watchdog trips | error p50 / p99 / max rad | states Hz | latency p99 µs | hardware held "
            "max ms | CPU controller / hardware / observer, cores | UDP in ctl / hw, pkt/s |")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for w in result["windows"]:
        c, h = w["diag"].get(CONTROLLER, {}), w["diag"].get(HARDWARE, {})
        e, u, cpu = w["error"], w["udp"], w["cpu_cores"]
        loss = ("-" if w["layout"] == "loopback" else
                f"{u['ctl']['loss_percent']} % / {u['hw']['loss_percent']} %")
        rows.append(
            f"| {w['name']} | {loss} | {c.get('cycles_hz')} | {w['observed_hz']} | {c.get('safe_cycles')} "
            f"({w['safe_samples']}) | {c.get('watchdog_trips')} | {e['p50']:.2e} / {e['p99']:.2e} / {e['max']:.2e} | "
            f"{h.get('states_hz')} | {h.get('latency_p99_us')} | {h.get('jitter_max_ms')} | "
            f"{cpu.get(CONTROLLER)} / {cpu.get(HARDWARE)} / "
            f"{cpu.get(OBSERVER)} | {u['ctl']['udp_in_per_s']} / {u['hw']['udp_in_per_s']} |")
    return "\n".join(rows)


# ---------------------------------------------------------------------------------------------------------------
# The observer (runs inside the controller's namespace: `two_hosts.py observe`)


def _percentile(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = max(0, min(len(s) - 1, int(math.ceil(q / 100.0 * len(s))) - 1))
    return s[k]


def _num(v) -> Optional[float]:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def cs_fields(raw: bytes) -> tuple[int, int, float]:
    """(stamp ns, mode, |tracking_error|) of a serialized ShoulderControllerState (CDR, little or big endian).

    Layout after the 4-byte encapsulation header (offsets from its end; float64 aligned to 8): header.stamp (int32
    sec, uint32 nanosec), header.frame_id (uint32 length with the NUL, then the bytes), five float64[3] (desired
    angles and rates, estimated angles and rates, tracking_error), fk_residual float64, lvdt_fault bool, two
    float64[4] (commanded and measured forces), mode uint8."""
    end = "<" if raw[1] == 1 else ">"
    b = memoryview(raw)[4:]
    sec, nsec, n = struct.unpack_from(end + "iII", b, 0)
    pos = (12 + n + 7) & ~7
    ex, ey, ez = struct.unpack_from(end + "3d", b, pos + 96)
    pos = (pos + 120 + 8 + 1 + 7) & ~7
    mode = b[pos + 64]
    return sec * 1_000_000_000 + nsec, mode, math.sqrt(ex * ex + ey * ey + ez * ez)


def check_cs_fields(raw: bytes, msg_type) -> str:
    """'' if cs_fields(raw) agrees with the full deserialization of raw, else what differs."""
    from rclpy.serialization import deserialize_message

    m = deserialize_message(raw, msg_type)
    e = m.tracking_error
    want = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, m.mode,
            math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]))
    got = cs_fields(raw)
    return "" if got[:2] == want[:2] and abs(got[2] - want[2]) <= 1e-15 else f"raw {got} vs message {want}"


def observe(domain: int, events: bool = True) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from continuum_msgs.msg import ShoulderControllerState
    from diagnostic_msgs.msg import DiagnosticArray

    def emit(**e) -> None:
        sys.stdout.write(json.dumps(e) + "\n")
        sys.stdout.flush()

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("two_hosts_observer", context=ctx)
    # the product's QoS (reliable, volatile), deeper reader histories so a slow Python callback loses nothing
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                     history=HistoryPolicy.KEEP_LAST)
    cs: list[tuple[int, int, float]] = []  # (stamp ns, mode, |tracking error|)
    diags: dict[str, list[tuple[int, dict]]] = {CONTROLLER: [], HARDWARE: []}

    # controller_state arrives 1000 times a second: taken raw (serialized CDR) and read at its fixed offsets, not
    # deserialized into a Python message (the observer would otherwise need most of a core on this machine)
    checked = []

    def on_cs(raw: bytes) -> None:
        stamp, mode, err = cs_fields(raw)
        if not checked:
            checked.append(check_cs_fields(raw, ShoulderControllerState))
            if checked[0]:
                emit(event="error", what=f"raw controller_state offsets disagree with the message: {checked[0]}")
        cs.append((stamp, mode, err))

    def on_diag(m) -> None:
        t = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        for st in m.status:
            n = st.name.split(":")[0].strip().lstrip("/").split("/")[-1]
            if n in diags:
                diags[n].append((t, {kv.key: kv.value for kv in st.values}))

    node.create_subscription(ShoulderControllerState, "/shoulder/controller_state", on_cs, qos, raw=True)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, QoSProfile(depth=100))
    executor = EventsExecutor(context=ctx) if events else SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set() and ctx.ok():
            executor.spin_once(timeout_sec=0.05)

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    emit(event="started")

    def wait(pred, timeout: float, what: str) -> bool:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                emit(event="error", what=f"timed out after {timeout:.0f} s waiting for {what}",
                     controller_state_samples=len(cs), last_mode=cs[-1][1] if cs else None,
                     diagnostics={n: len(v) for n, v in diags.items()})
                return False
            time.sleep(0.01)
        return True

    try:
        for line in sys.stdin:
            cmd = json.loads(line)
            if cmd["cmd"] == "quit":
                break
            if cmd["cmd"] == "ready":
                t0 = time.monotonic()
                ok = wait(lambda: cs and cs[-1][1] in (1, 2) and all(diags.values()), cmd["timeout"],
                          "the controller in control (mode computed_torque or pd) and diagnostics of both nodes")
                if ok:
                    emit(event="ready", waited_s=round(time.monotonic() - t0, 2))
            elif cmd["cmd"] == "window":
                emit_window(cmd, cs, diags, wait, emit)
    finally:
        stop.set()
        th.join(timeout=2)
        executor.shutdown(timeout_sec=1)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return 0


def emit_window(cmd: dict, cs: list, diags: dict, wait, emit) -> None:
    name, settle, span, timeout = cmd["name"], cmd["settle"], cmd["span"], cmd["timeout"]
    if not wait(lambda: cs, timeout, "a first controller_state"):
        return
    t0 = cs[-1][0] + int(settle * 1e9)
    t1 = t0 + int(span * 1e9)
    if not wait(lambda: cs[-1][0] >= t0, settle + timeout, f"controller_state stamps past the {settle} s settle"):
        return
    emit(event="window_start", name=name)
    ok = wait(lambda: cs[-1][0] >= t1 and all(v and v[-1][0] >= t1 for v in diags.values()), span + timeout,
              f"{span} s of controller_state stamps and the diagnostics of both nodes after them")
    if not ok:
        return
    samples = [s for s in list(cs) if t0 <= s[0] <= t1]
    dump = os.environ.get("CONTINUUM_TWO_HOSTS_DUMP")
    if dump:
        Path(dump, re.sub(r"\W+", "_", name) + ".json").write_text(json.dumps(samples))
    stamps = [s[0] for s in samples]
    errs = [s[2] for s in samples]
    gaps = [(b - a) * 1e-6 for a, b in zip(stamps, stamps[1:])]
    modes = collections.Counter(s[1] for s in samples)
    w = {
        "name": name,
        "window_stamps_s": round((t1 - t0) * 1e-9, 3),
        "observed_samples": len(samples),
        "observed_hz": round((len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9), 1) if len(stamps) > 1 else None,
        "observed_max_gap_ms": round(max(gaps), 2) if gaps else None,
        "observed_gaps_over_20ms": sum(1 for g in gaps if g > 20.0),
        "modes": {str(k): v for k, v in sorted(modes.items())},
        "safe_samples": modes.get(MODE_SAFE, 0),
        "error": {"p50": _percentile(errs, 50), "p99": _percentile(errs, 99), "max": max(errs, default=float("nan")),
                  "n": len(errs)},
        "diag": {},
    }
    for n, v in diags.items():
        v = list(v)
        before = [d for d in v if d[0] <= t0]
        a = before[-1] if before else v[0]
        b = next(d for d in v if d[0] >= t1)
        dt = (b[0] - a[0]) * 1e-9

        def delta(key):
            x, y = _num(a[1].get(key)), _num(b[1].get(key))
            return None if x is None or y is None else y - x

        d = {"span_s": round(dt, 3)}
        cyc = delta("cycles")
        d["cycles_hz"] = round(cyc / dt, 1) if cyc is not None and dt > 0 else None
        for key in ("safe_cycles", "watchdog_trips", "stalls_excused", "overruns", "publish_failures",
                    "inputs_dropped", "inputs_undecodable"):
            x = delta(key)
            d[key] = int(x) if x is not None else None
        for key in b[1]:
            if key.startswith("sent:"):
                x = delta(key)
                d[key + "_hz"] = round(x / dt, 1) if x is not None and dt > 0 else None
        d["states_hz"] = d.get("sent:/shoulder/actuator_states_hz")
        # the longest the loop thread went between two cycles in the window, over |measured period - nominal|
        # (each /diagnostics gives its max over the cycles since the previous one)
        jit = [_num(x[1].get("period_jitter_max_us")) for x in v if a[0] < x[0] <= b[0]]
        jit = [j for j in jit if j is not None]
        d["jitter_max_ms"] = round(max(jit) * 1e-3, 2) if jit else None
        for key in ("latency_p50_us", "latency_p99_us", "latency_max_us", "mode", "rate_hz", "trigger"):
            if key in b[1]:
                d[key] = b[1][key]
        w["diag"][n] = d
    emit(event="window", **w)


# ---------------------------------------------------------------------------------------------------------------


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what")
    o = sub.add_parser("observe", help="(internal) the rclpy observer, run inside the controller's namespace")
    o.add_argument("--domain", type=int, required=True)
    ap.add_argument("--loss", default="0,2,10", help="loss levels, percent each way, comma-separated")
    ap.add_argument("--span", type=float, default=10.0, help="seconds of stamps per measured window")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds of stamps skipped after a start")
    ap.add_argument("--settle", type=float, default=1.0, help="seconds of stamps skipped after a loss change")
    ap.add_argument("--trigger", choices=["on_state", "timer"], default=None, help="the controller's trigger")
    ap.add_argument("--bin-dir", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", str(REPO / "target")),
                                                       "release"))
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: 1 + pid %% 100)")
    ap.add_argument("--prefix", default="", help="command prefix for the nodes (e.g. 'chrt -f 20')")
    ap.add_argument("--layouts", default="loopback,two_hosts,loopback",
                    help="which graphs to measure, in order (a second loopback: the baseline again, `loopback after`)")
    ap.add_argument("--json", metavar="FILE", default=None, help="also write the figures as JSON")
    ap.add_argument("--redo-stalls", type=int, default=0, metavar="N",
                    help="measure a window again (at most N times) when the host held a loop thread in it")
    ap.add_argument("--log-dir", default=None, help="keep the nodes' logs here (default: a temporary directory)")
    a = ap.parse_args()
    if a.what == "observe":
        return observe(a.domain)
    losses = [int(x) for x in a.loss.split(",") if x.strip()]
    log_dir = Path(a.log_dir) if a.log_dir else Path(tempfile.mkdtemp(prefix="two_hosts_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    domain = a.domain if a.domain is not None else 1 + os.getpid() % 100
    try:
        result = measure(Path(a.bin_dir), log_dir, domain, losses, a.span, a.warmup, a.settle, a.trigger,
                         progress=lambda s: print(f"[two_hosts] {s}", file=sys.stderr, flush=True),
                         layouts=[x for x in a.layouts.split(",") if x], prefix=tuple(a.prefix.split()),
                         redo=host_stall, max_redo=a.redo_stalls)
    except SetupError as e:
        print(f"two_hosts: {e}", file=sys.stderr)
        return 2
    print(f"two hosts on one machine: {ADDR_CTL}/{PREFIX} (controller + observer) <-veth-> {ADDR_HW}/{PREFIX} "
          f"(hardware), trigger {result['trigger']}, {a.span:.0f} s of stamps per window; logs in {log_dir}")
    print(table(result))
    for w in result["redone"]:
        print(f"(measured again: {w['name']}, {w['redo_reason']}: {row_text(w)})")
    print(f"exit codes: {result['exit_codes']}; namespaces removed: {result['namespaces_removed']}")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
