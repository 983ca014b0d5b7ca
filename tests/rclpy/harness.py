"""Helpers for the rclpy tests: the system under test as a process group, topic probes that record what arrives
(with the time it arrived), parameter-service clients with timeouts, and diagnostics parsing.

Everything waits by polling a condition with a deadline, never by a fixed sleep, so the tests hold on a loaded
2-core machine; every timeout error says what it was waiting for.
"""

from __future__ import annotations

import atexit
import math
import os
import signal
import subprocess
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Optional

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

REPO = Path(__file__).resolve().parents[2]

# The product's documented QoS for every topic: reliable, volatile, keep-last 10.
PRODUCT_QOS = QoSProfile(
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
    history=HistoryPolicy.KEEP_LAST,
)


def env_float(name: str, default: float) -> float:
    v = os.environ.get(name)
    return float(v) if v else default


# Discovery on a loaded machine can take a while: 20 s by default.
DISCOVERY_TIMEOUT = env_float("CONTINUUM_TEST_DISCOVERY_TIMEOUT", 20.0)
SERVICE_TIMEOUT = env_float("CONTINUUM_TEST_SERVICE_TIMEOUT", 15.0)

HARDWARE_NODE = "shoulder_hardware"
CONTROLLER_NODE = "shoulder_controller"
# the rod system (paper 003): `continuum launch rod`
ROD_HARDWARE_NODE = "rod_hardware"
ROD_CONTROLLER_NODE = "boundary_damper"
LEGS = ["leg1", "leg2", "leg3", "leg4"]

T_ACTUATOR_STATES = "/shoulder/actuator_states"
T_ACTUATOR_COMMANDS = "/shoulder/actuator_commands"
T_SETPOINT = "/shoulder/setpoint"
T_CONTROLLER_STATE = "/shoulder/controller_state"
T_DIAGNOSTICS = "/diagnostics"

DIAG_KEYS = [
    "rate_hz",
    "period_jitter_p50_us",
    "period_jitter_p99_us",
    "period_jitter_max_us",
    "compute_p50_us",
    "compute_p99_us",
    "compute_max_us",
    "overruns",
    "inputs_dropped",
    "watchdog_trips",
    "mode",
]


class WaitTimeout(AssertionError):
    """A condition did not become true in time (an assertion failure, with what was awaited)."""


def wait_until(pred: Callable[[], Any], timeout: float, what: str, poll: float = 0.005) -> Any:
    """Poll pred() until it returns something truthy; return that. Raise WaitTimeout naming `what`."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise WaitTimeout(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll)


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def stamp_ns(header) -> int:
    """The exact stamp: strict order needs integers (a float of ~1.8e9 s resolves only ~0.2 us, and a command
    answering a state may be stamped 1 ns after the previous one)."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def all_finite(xs: Iterable[float]) -> bool:
    return all(math.isfinite(float(x)) for x in xs)


def percentile(xs: list[float], q: float) -> float:
    """Nearest-rank percentile, q in [0, 100]."""
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = max(0, min(len(s) - 1, int(math.ceil(q / 100.0 * len(s))) - 1))
    return s[k]


# ---------------------------------------------------------------------------------------------------------------
# Topic probe


@dataclass
class Sample:
    seq: int
    t: float  # time.monotonic() at the callback
    msg: Any
    # the writer's sequence number of the sample (rmw MessageInfo publication_sequence_number; None if unknown):
    # publication order, which a reliable reader's repair of a lost sample may deliver out of
    pub_seq: Optional[int] = None


def publication_order(samples: list[Sample]) -> tuple[list[Sample], int]:
    """`samples` in the order their writer published them (its sequence numbers, when the rmw gives them all), and
    how many arrived after a sample published later (a reliable reader delivers a repaired sample when it comes,
    behind newer ones; Fast DDS does). A check of a writer's stamps belongs to this order, not to arrival order."""
    if not samples or any(x.pub_seq is None for x in samples):
        return list(samples), 0
    late, newest = 0, None
    for x in samples:
        if newest is not None and x.pub_seq < newest:
            late += 1
        newest = x.pub_seq if newest is None else max(newest, x.pub_seq)
    return sorted(samples, key=lambda x: x.pub_seq), late


class TopicProbe:
    """Subscribes to a topic and keeps the last `keep` messages with their arrival times (thread-safe)."""

    def __init__(self, node: Node, msg_type, topic: str, qos: QoSProfile = PRODUCT_QOS, keep: int = 30000):
        self.node = node
        self.topic = topic
        self.msg_type = msg_type
        self._cond = threading.Condition()
        self._buf: deque[Sample] = deque(maxlen=keep)
        self._seq = 0
        self.sub = node.create_subscription(msg_type, topic, self._cb, qos)

    def _cb(self, msg, info) -> None:
        t = time.monotonic()
        pub_seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
        with self._cond:
            self._seq += 1
            self._buf.append(Sample(self._seq, t, msg, pub_seq))
            self._cond.notify_all()

    @property
    def seq(self) -> int:
        """Sequence number of the newest message (0 = none yet); pass it as `after` to look only at later ones."""
        with self._cond:
            return self._seq

    def samples(self, after: int = 0, since: Optional[float] = None) -> list[Sample]:
        with self._cond:
            return [s for s in self._buf if s.seq > after and (since is None or s.t >= since)]

    def last(self) -> Optional[Sample]:
        with self._cond:
            return self._buf[-1] if self._buf else None

    def wait_for(
        self,
        pred: Callable[[Any], bool] = lambda m: True,
        timeout: float = 5.0,
        after: int = 0,
        what: str = "",
    ) -> Sample:
        """First message with seq > after for which pred(msg) holds, waiting up to timeout."""
        deadline = time.monotonic() + timeout
        scanned = after
        with self._cond:
            while True:
                for s in self._buf:
                    if s.seq > scanned:
                        scanned = s.seq
                        if pred(s.msg):
                            return s
                left = deadline - time.monotonic()
                if left <= 0:
                    n = sum(1 for s in self._buf if s.seq > after)
                    raise WaitTimeout(
                        f"timed out after {timeout:.1f} s on {self.topic}: {what or 'a message'} "
                        f"({n} messages arrived in that time; last: {self._describe_last()})"
                    )
                self._cond.wait(min(left, 0.05))

    def wait_count(self, n: int, timeout: float, after: int = 0) -> list[Sample]:
        def enough():
            s = self.samples(after=after)
            return s if len(s) >= n else None

        return wait_until(enough, timeout, f"{n} messages on {self.topic}")

    def wait_silent(self, quiet: float, timeout: float) -> Optional[Sample]:
        """Wait until nothing arrived for `quiet` seconds; return the last sample before the silence."""

        def silent():
            last = self.last()
            if last is None:
                return ("none",)
            return (last,) if time.monotonic() - last.t >= quiet else None

        r = wait_until(silent, timeout, f"{self.topic} to go quiet for {quiet:.2f} s")
        return None if r[0] == "none" else r[0]

    def _describe_last(self) -> str:
        if not self._buf:
            return "none"
        m = self._buf[-1].msg
        text = repr(m)
        return text if len(text) < 400 else text[:400] + "..."

    def destroy(self) -> None:
        self.node.destroy_subscription(self.sub)


# ---------------------------------------------------------------------------------------------------------------
# Services


# service name -> how often a request had to be re-sent (reported at the end of the run)
RESENDS: dict[str, int] = {}


def call_service(node: Node, client, request, timeout: float = SERVICE_TIMEOUT, what: str = "",
                 attempt_timeout: float = 2.0):
    """Call a service and wait for the reply (the executor spins in another thread).

    Re-sends the request if no reply came within attempt_timeout: right after discovery, wait_for_service() can
    be true (our request writer matched) while the server's reply writer has not matched our reply reader yet,
    and that first reply is lost. Every call made here is idempotent (list/get/set to the same values), and
    whichever reply arrives first is taken."""
    if not client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT):
        raise WaitTimeout(f"service {client.srv_name} did not appear within {DISCOVERY_TIMEOUT:.0f} s")
    done = threading.Event()
    futs: list = []
    deadline = time.monotonic() + timeout
    while True:
        if futs:
            RESENDS[client.srv_name] = RESENDS.get(client.srv_name, 0) + 1
        fut = client.call_async(request)
        fut.add_done_callback(lambda _f: done.set())
        futs.append(fut)
        done.wait(max(0.0, min(attempt_timeout, deadline - time.monotonic())))
        finished = [f for f in futs if f.done()]
        if finished:
            for f in futs:
                if not f.done():
                    f.cancel()
            f = finished[0]
            if f.exception() is not None:
                raise f.exception()
            return f.result()
        if time.monotonic() >= deadline:
            for f in futs:
                f.cancel()
            raise WaitTimeout(
                f"no reply from {client.srv_name} within {timeout:.0f} s ({len(futs)} requests sent) to "
                f"{what or type(request).__name__} (the service exists: a reply that never arrives is a "
                "server-side bug, cf. ros2-client #24/#35)"
            )


def wait_future(fut, timeout: float, what: str):
    done = threading.Event()
    fut.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise WaitTimeout(f"timed out after {timeout:.0f} s waiting for {what}")
    if fut.exception() is not None:
        raise fut.exception()
    return fut.result()


class ParamClient:
    """The standard rcl_interfaces parameter services of one remote node, called raw."""

    def __init__(self, node: Node, target: str):
        from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters

        self.node = node
        self.target = target.lstrip("/")
        base = "/" + self.target
        self._list = node.create_client(ListParameters, base + "/list_parameters")
        self._get = node.create_client(GetParameters, base + "/get_parameters")
        self._set = node.create_client(SetParameters, base + "/set_parameters")
        self._describe = node.create_client(DescribeParameters, base + "/describe_parameters")
        self._types = (ListParameters, GetParameters, SetParameters, DescribeParameters)

    def wait_ready(self, timeout: float = DISCOVERY_TIMEOUT) -> None:
        for c in (self._list, self._get, self._set):
            if not c.wait_for_service(timeout_sec=timeout):
                raise WaitTimeout(f"parameter service {c.srv_name} did not appear within {timeout:.0f} s")

    def list(self) -> list[str]:
        req = self._types[0].Request()
        return list(call_service(self.node, self._list, req, what="list_parameters").result.names)

    def get(self, *names: str) -> dict[str, Any]:
        req = self._types[1].Request()
        req.names = list(names)
        resp = call_service(self.node, self._get, req, what=f"get_parameters {names}")
        assert len(resp.values) == len(names), (
            f"{self.target}/get_parameters returned {len(resp.values)} values for {len(names)} names {names}"
        )
        return {n: parameter_value_to_python(v) for n, v in zip(names, resp.values)}

    def get_raw(self, *names: str):
        req = self._types[1].Request()
        req.names = list(names)
        return call_service(self.node, self._get, req, what=f"get_parameters {names}").values

    def set(self, **values: Any):
        """Set parameters (one SetParameters call); returns the list of SetParametersResult, in order.

        Python types decide the ROS type: pass floats for doubles (1.0, not 1)."""
        req = self._types[2].Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        resp = call_service(self.node, self._set, req, what=f"set_parameters {values}")
        assert len(resp.results) == len(values), (
            f"{self.target}/set_parameters returned {len(resp.results)} results for {len(values)} parameters"
        )
        return list(resp.results)

    def set_ok(self, **values: Any) -> None:
        for (k, v), r in zip(values.items(), self.set(**values)):
            assert r.successful, f"{self.target}: set {k}={v!r} refused: {r.reason!r}"

    def destroy(self) -> None:
        for c in (self._list, self._get, self._set, self._describe):
            self.node.destroy_client(c)


# ---------------------------------------------------------------------------------------------------------------
# Diagnostics


def status_node(name: str) -> str:
    """'shoulder_controller', '/shoulder_controller' or 'shoulder_controller: loop' -> 'shoulder_controller'."""
    return name.split(":")[0].strip().lstrip("/").split("/")[-1]


def diag_for(msg, node_name: str) -> Optional[dict[str, str]]:
    """KeyValues of the status of node_name in a DiagnosticArray, as a dict, or None."""
    for st in msg.status:
        if status_node(st.name) == node_name:
            d = {kv.key: kv.value for kv in st.values}
            d["__level__"] = st.level
            d["__message__"] = st.message
            d["__name__"] = st.name
            return d
    return None


# ---------------------------------------------------------------------------------------------------------------
# The system under test


_LIVE_GROUPS: set[int] = set()


@atexit.register
def _kill_leftover_groups() -> None:
    """Last resort if pytest exits without running teardown (e.g. a hard timeout): no orphaned nodes."""
    for pgid in list(_LIVE_GROUPS):
        try:
            os.killpg(pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _die_with_parent() -> None:
    """In the forked child before exec: PR_SET_PDEATHSIG = SIGTERM (Linux)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 — best effort: other platforms keep the atexit cleanup only
        pass


class SystemUnderTest:
    """`continuum launch <system>` in its own process group (so teardown reaches every node it starts)."""

    def __init__(self, args: list[str], log_path: Path, env: Optional[dict] = None):
        self.args = args
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.proc = subprocess.Popen(
            args,
            cwd=str(REPO),
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env if env is not None else os.environ.copy(),
            start_new_session=True,  # own session and process group
            # if this Python process dies without its teardown (pytest-timeout on a hung C call, SIGKILL), the
            # launcher gets SIGTERM and stops its nodes (they have PR_SET_PDEATHSIG on the launcher): a leaked
            # `continuum launch` loads every later test — seen: two systems left running for an hour
            preexec_fn=_die_with_parent,
        )
        self.pgid = self.proc.pid
        _LIVE_GROUPS.add(self.pgid)
        self.started = time.monotonic()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_tail(self, n: int = 60) -> str:
        try:
            self._log.flush()
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError as e:
            return f"<cannot read {self.log_path}: {e}>"
        return "\n".join(lines[-n:]) if lines else "<empty>"

    def check_alive(self, what: str = "") -> None:
        if not self.alive():
            raise AssertionError(
                f"`{' '.join(self.args)}` exited with code {self.proc.returncode} {what}\n"
                f"--- last lines of {self.log_path} ---\n{self.log_tail()}"
            )

    def stop(self, grace: float = 5.0) -> Optional[int]:
        """SIGINT the group (like Ctrl-C), then SIGTERM, then SIGKILL. Returns the launcher's exit code."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            try:
                os.killpg(self.pgid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
            # the launcher is gone; make sure no child of the group outlives it
            if not _group_empty(self.pgid, wait):
                continue
            break
        try:
            os.killpg(self.pgid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        _LIVE_GROUPS.discard(self.pgid)
        self._log.close()
        return self.proc.returncode


def _group_empty(pgid: int, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        time.sleep(0.05)
    return False


def node_names(node: Node) -> set[str]:
    return {("/" + ns.strip("/") + "/" + n).replace("//", "/") for n, ns in node.get_node_names_and_namespaces()}


def topic_types(node: Node) -> dict[str, list[str]]:
    return {name: types for name, types in node.get_topic_names_and_types()}
