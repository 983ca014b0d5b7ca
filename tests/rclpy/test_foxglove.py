"""The live Foxglove view (`continuum launch shoulder --foxglove`), checked from the outside with a Foxglove WebSocket
client (foxglove_client.py: protocol `foxglove.sdk.v1` on the standard library) and rclpy's own deserializer.

- the channels: encoding `cdr`, schema encoding `ros2msg`, schema = the type's `.msg` with its dependencies;
- the data: JointState and continuum_msgs/ShoulderControllerState decode (rclpy `deserialize_message`) to real
  values (leg names, 4 positions, finite controller fields, increasing stamps);
- lazy: a topic's DDS reader exists only while a client subscribes (seen in the ROS graph from rclpy);
- a slow client (subscribed to everything, never reads, tiny receive buffer) loses samples, while a second
  client keeps receiving and the publisher keeps its own loop rate (its /diagnostics, relative to before);
- bad client input (garbage frames, unknown ops and channels) is ignored: the bridge keeps serving;
- the default bind is 127.0.0.1:8765 (`--foxglove` without a value), and the live server listens on loopback only.

Each test starts the system with `--foxglove 0` (any free port: parallel runs on one machine do not collide) and
reads the port from the bridge's `foxglove_listening` line.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import time

import pytest

from conftest import _bin_path, launch_system
from foxglove_client import FoxgloveClient, MessageData, ProtocolError
from harness import REPO, WaitTimeout, diag_for, stamp_ns, wait_until

T_STATES = "/shoulder/actuator_states"
T_COMMANDS = "/shoulder/actuator_commands"
T_CSTATE = "/shoulder/controller_state"
T_SETPOINT = "/shoulder/setpoint"
T_DIAG = "/diagnostics"
SEPARATOR = "=" * 80
LEGS = ["leg1", "leg2", "leg3", "leg4"]


def _msg_class(type_name: str):
    import importlib

    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _decode(payload: bytes, type_name: str):
    from rclpy.serialization import deserialize_message

    return deserialize_message(payload, _msg_class(type_name))


@pytest.fixture
def live(node, tmp_path):
    """`continuum launch shoulder --foxglove 0`; yields (sut, port); stopped at teardown."""
    sut = launch_system(node, tmp_path, "shoulder", extra_args=("--foxglove", "0"))
    try:
        line = wait_until(
            lambda: re.search(r"\[foxglove\] foxglove_listening (\{.*\})", sut.log_path.read_text(errors="replace")),
            30.0, "the bridge's foxglove_listening line")
        info = json.loads(line.group(1))
        yield sut, info
    finally:
        died = not sut.alive() and not getattr(sut, "stopped_by_test", False)
        code = sut.stop()
    if died:
        pytest.fail(f"the system died during the test (exit code {code})\n{sut.log_tail()}", pytrace=False)


def _connect(info, **kw) -> FoxgloveClient:
    return FoxgloveClient("127.0.0.1", info["port"], **kw)


def _collect(client: FoxgloveClient, subs: dict[int, int], until, timeout: float, what: str):
    """Read messageData into {channel id: [MessageData]} until until(got) or timeout (WaitTimeout)."""
    by_sub = {s: c for c, s in subs.items()}
    got: dict[int, list[MessageData]] = {c: [] for c in subs}
    deadline = time.monotonic() + timeout
    while not until(got):
        left = deadline - time.monotonic()
        if left <= 0:
            raise WaitTimeout(f"{what}: not within {timeout} s; got {({c: len(v) for c, v in got.items()})}")
        ev = client.recv_event(min(left, 1.0))
        if isinstance(ev, MessageData) and ev.subscription in by_sub:
            got[by_sub[ev.subscription]].append(ev)
    return got


def test_channels_and_decoded_values(live, metrics):
    sut, info = live
    assert info["url"] == f"ws://127.0.0.1:{info['port']}", info
    c = _connect(info)
    try:
        assert c.subprotocol == "foxglove.sdk.v1"
        adv = c.wait_advertised([T_STATES, T_CSTATE, T_COMMANDS, T_DIAG], 15.0)
        for t, ch in adv.items():
            assert ch["encoding"] == "cdr", ch
            assert ch["schemaEncoding"] == "ros2msg", ch
        assert adv[T_STATES]["schemaName"] == "sensor_msgs/msg/JointState"
        assert adv[T_CSTATE]["schemaName"] == "continuum_msgs/msg/ShoulderControllerState"
        # the schema is the type's .msg followed by its dependencies (rosbag2's MCAP convention)
        js_schema = adv[T_STATES]["schema"]
        assert "string[] name" in js_schema and "float64[] position" in js_schema
        assert f"{SEPARATOR}\nMSG: std_msgs/Header\n" in js_schema
        assert f"{SEPARATOR}\nMSG: builtin_interfaces/Time\n" in js_schema
        own = (REPO / "msg" / "msg" / "ShoulderControllerState.msg").read_text()
        assert adv[T_CSTATE]["schema"].startswith(own.rstrip("\n") + "\n")

        subs = c.subscribe([adv[T_STATES]["id"], adv[T_CSTATE]["id"]])
        t0 = time.monotonic()
        n = 500
        got = _collect(c, subs, lambda g: all(len(v) >= n for v in g.values()), 60.0,
                       f"{n} samples on each of {T_STATES}, {T_CSTATE}")
        dt = time.monotonic() - t0
        states = [_decode(m.payload, "sensor_msgs/msg/JointState") for m in got[adv[T_STATES]["id"]]]
        cstates = [_decode(m.payload, "continuum_msgs/msg/ShoulderControllerState")
                   for m in got[adv[T_CSTATE]["id"]]]
    finally:
        c.close()
    for js in states:
        assert list(js.name) == LEGS, js.name
        assert len(js.position) == 4 and all(math.isfinite(x) for x in js.position), js.position
        assert len(js.velocity) == 4 and len(js.effort) == 4
    stamps = [stamp_ns(js.header) for js in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:])), "JointState stamps not increasing"
    assert len({tuple(js.position) for js in states}) > 1, "the positions never change"
    for cs in cstates:
        assert cs.header.frame_id == "shoulder_base"
        assert len(cs.desired_angles) == 3 and len(cs.estimated_angles) == 3 and len(cs.tracking_error) == 3
        assert len(cs.commanded_forces) == 4 and len(cs.measured_forces) == 4
        assert all(math.isfinite(x) for x in (*cs.desired_angles, *cs.commanded_forces, cs.fk_residual))
        assert cs.mode_name, cs
    # log times (the bridge's receive time) are increasing per channel
    for msgs in got.values():
        assert all(b.log_time_ns >= a.log_time_ns for a, b in zip(msgs, msgs[1:]))
    metrics["foxglove_actuator_states_per_s"] = round(len(states) / dt, 1)


def _sent_counts(log: str, node: str) -> dict[str, int]:
    m = re.findall(r"\[" + node + r"\] sent_counts (\{.*\})", log)
    assert m, f"no sent_counts line of {node} in the log"
    return json.loads(m[-1])["sent"]


def test_readers_exist_only_while_subscribed(live):
    """The controller sends /shoulder/setpoint over DDS only while an outside reader is matched (its exit report
    `sent_counts` counts those sends), and nothing else in the shoulder system reads it: so what it sent is what
    the bridge's reader existed for. Before the subscription (the start-up, 2000 JointStates) and after the
    unsubscription (3000 more) the count must not grow: the reader was created on subscribe and deleted on
    unsubscribe. (The ROS graph as rclpy sees it is not used: Fast DDS keeps listing an endpoint RustDDS has
    deleted until the participant goes.)"""
    sut, info = live
    c = _connect(info)
    try:
        adv = c.wait_advertised([T_STATES, T_SETPOINT], 15.0)
        states_id, sp_id = adv[T_STATES]["id"], adv[T_SETPOINT]["id"]
        subs = c.subscribe([states_id])
        _collect(c, subs, lambda g: len(g[states_id]) >= 2000, 60.0, "2000 JointStates before /shoulder/setpoint")
        sp_subs = c.subscribe([sp_id])
        got = _collect(c, {**subs, **sp_subs}, lambda g: len(g[sp_id]) >= 500, 60.0, "500 setpoints")
        received = len(got[sp_id])
        sp = _decode(got[sp_id][-1].payload, "continuum_msgs/msg/ShoulderSetpoint")
        assert all(math.isfinite(x) for x in sp.angles), sp
        c.unsubscribe(sp_subs.values())
        _collect(c, subs, lambda g: len(g[states_id]) >= 3000, 60.0, "3000 JointStates after unsubscribing")
    finally:
        c.close()
    sut.stop()
    sut.stopped_by_test = True
    log = sut.log_path.read_text(errors="replace")
    assert "/shoulder/setpoint: first client subscribed, reading" in log
    assert "/shoulder/setpoint: last client gone, reader dropped" in log
    sent = _sent_counts(log, "shoulder_controller")["/shoulder/setpoint"]
    # what the client received, plus what was in flight around the (un)subscription: far less than the 5000
    # control periods the system ran without a subscription
    assert received <= sent <= received + 1500, (received, sent)


def _hardware_rate(diags) -> list[float]:
    out = []
    for m in diags:
        d = diag_for(_decode(m.payload, "diagnostic_msgs/msg/DiagnosticArray"), "shoulder_hardware")
        if d and "rate_hz" in d:
            out.append(float(d["rate_hz"]))
    return out


def test_slow_client_loses_samples_publisher_unaffected(live, metrics):
    sut, info = live
    good = _connect(info)
    stalled = None
    try:
        adv = good.wait_advertised([T_STATES, T_COMMANDS, T_CSTATE, T_SETPOINT, T_DIAG], 15.0)
        gsubs = good.subscribe([adv[T_STATES]["id"], adv[T_DIAG]["id"]])
        # before: the publisher's own loop rate, from its /diagnostics
        before = _collect(good, gsubs, lambda g: len(_hardware_rate(g[adv[T_DIAG]["id"]])) >= 2, 60.0,
                          "two shoulder_hardware diagnostics before the stall")
        rate_before = _hardware_rate(before[adv[T_DIAG]["id"]])[-1]

        # the stalled client: 4 kB receive buffer, subscribed to every shoulder channel, reads nothing from now on
        stalled = _connect(info, rcvbuf=4096)
        stalled.wait_advertised([T_STATES], 15.0)
        ssubs = stalled.subscribe([adv[t]["id"] for t in (T_STATES, T_COMMANDS, T_CSTATE, T_SETPOINT, T_DIAG)])
        s_states_sub = ssubs[adv[T_STATES]["id"]]
        t_stall = time.time_ns()
        # meanwhile the good client keeps reading: 8000 JointStates (several MB sent to the stalled client, more
        # than its socket buffers and its outbox hold) and the diagnostics that come with them
        n_window = 10000
        during = _collect(good, gsubs, lambda g: len(g[adv[T_STATES]["id"]]) >= n_window, 120.0,
                          f"{n_window} JointStates on the good client while the other one stalls")
        t_end = during[adv[T_STATES]["id"]][-1].log_time_ns
        good_in_window = [m for m in during[adv[T_STATES]["id"]] if t_stall <= m.log_time_ns <= t_end]
        rates_during = _hardware_rate(during[adv[T_DIAG]["id"]])

        # now the stalled client reads what reached it, until it is live again (a sample logged after t_end)
        s_window = []
        deadline = time.monotonic() + 60.0
        while True:
            assert time.monotonic() < deadline, "the stalled client never caught up"
            ev = stalled.recv_event(5.0)
            if isinstance(ev, MessageData) and ev.subscription == s_states_sub:
                if ev.log_time_ns > t_end:
                    break
                if ev.log_time_ns >= t_stall:
                    s_window.append(ev)
    finally:
        good.close()
        if stalled is not None:
            stalled.close()
    sut.check_alive("after the slow client")
    # the good client was not held up by the stalled one: it got most of what was published in the window
    # (published in the window: the span of the publisher's header stamps times its own reported rate)
    stamps = [stamp_ns(_decode(m.payload, "sensor_msgs/msg/JointState").header) for m in good_in_window]
    published = (stamps[-1] - stamps[0]) * 1e-9 * rate_before + 1
    assert len(good_in_window) >= 0.8 * published, (len(good_in_window), published)
    # the stalled client lost samples (dropped for it, not buffered without bound): a thousand or more fewer
    # than the good client, in one or more holes of its stamps (the server drops the oldest of a full outbox)
    s_stamps = [stamp_ns(_decode(m.payload, "sensor_msgs/msg/JointState").header) for m in s_window]
    assert len(s_window) <= len(good_in_window) - 1000, (len(s_window), len(good_in_window))
    gap = max((b - a for a, b in zip(s_stamps, s_stamps[1:])), default=0) * 1e-9
    assert gap >= 0.5, f"no hole of 0.5 s in the stalled client's stamps (largest {gap:.3f} s)"
    # the publisher kept its own loop rate (relative to itself before the stall)
    assert rates_during, "no shoulder_hardware diagnostics during the stall"
    assert min(rates_during) >= 0.9 * rate_before, (rate_before, rates_during)
    metrics["foxglove_slow_client_window"] = {
        "good_client": len(good_in_window), "stalled_client": len(s_window), "stalled_hole_s": round(gap, 2), "published": round(published),
        "hardware_rate_hz_before": rate_before, "hardware_rate_hz_during_min": min(rates_during)}


def test_bad_client_input_is_ignored(live):
    sut, info = live
    bad = _connect(info)
    try:
        adv = bad.wait_advertised([T_STATES], 15.0)
        for text in ("not json", "{}", '{"op": "nope"}', '{"op": "subscribe"}',
                     '{"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 999999}]}',
                     '{"op": "subscribe", "subscriptions": [{"id": "x", "channelId": -1}]}',
                     '{"op": "unsubscribe", "subscriptionIds": [42]}'):
            bad.send_raw_text(text)
        bad.send_raw_binary(b"\xff\x00\x01")
        bad.send_raw_binary(b"")
    except (ProtocolError, OSError):
        pass  # the server may close a connection that misbehaves; it must not stop serving
    finally:
        bad.close()
    c = _connect(info)
    try:
        adv = c.wait_advertised([T_STATES], 15.0)
        subs = c.subscribe([adv[T_STATES]["id"]])
        got = _collect(c, subs, lambda g: len(g[adv[T_STATES]["id"]]) >= 50, 30.0, "JointStates after bad input")
        js = _decode(got[adv[T_STATES]["id"]][-1].payload, "sensor_msgs/msg/JointState")
        assert list(js.name) == LEGS
    finally:
        c.close()
    sut.check_alive("after bad client input")
    log = sut.log_path.read_text(errors="replace")
    assert "node 'foxglove' exited" not in log, sut.log_tail()


def _listening_addrs(port: int) -> list[str]:
    """Local addresses of the LISTEN sockets on `port` (from /proc/net/tcp and tcp6)."""
    out = []
    for f, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        try:
            lines = open(f).read().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            addr, p = parts[1].split(":")
            if int(p, 16) != port or parts[3] != "0A":
                continue
            raw = bytes.fromhex(addr)
            if v6:
                words = [raw[i:i + 4][::-1] for i in range(0, 16, 4)]
                out.append(":".join(b"".join(words)[i:i + 2].hex() for i in range(0, 16, 2)))
            else:
                out.append(".".join(str(b) for b in raw[::-1]))
    return out


def test_default_bind_is_localhost(live):
    sut, info = live
    # the live server (port chosen by the OS) listens on 127.0.0.1 only
    assert _listening_addrs(info["port"]) == ["127.0.0.1"], _listening_addrs(info["port"])
    # `--foxglove` without a value: 127.0.0.1:8765 (the plan, without starting anything)
    out = subprocess.run([str(_bin_path()), "--json", "launch", "shoulder", "--dry-run", "--foxglove"],
                         cwd=str(REPO), capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    fox = [n for n in plan["nodes"] if n["name"] == "foxglove"]
    assert len(fox) == 1, plan["nodes"]
    assert fox[0]["args"][:2] == ["--listen", "127.0.0.1:8765"], fox[0]["args"]
    # a bad address is a usage error naming the flag and the allowed range
    bad = subprocess.run([str(_bin_path()), "launch", "shoulder", "--dry-run", "--foxglove", "localhost:70000"],
                         cwd=str(REPO), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2, (bad.returncode, bad.stderr)
    assert "--foxglove" in bad.stderr and "[0, 65535]" in bad.stderr, bad.stderr


def test_layout_file_names_real_topics_and_fields():
    """config/foxglove_layout.json: every topic it shows is one the bridge advertises (of the four systems), and
    every plotted message path names a field of that topic's type (checked against rclpy's message classes)."""
    from test_recorder import EXPECTED

    layout = json.loads((REPO / "config" / "foxglove_layout.json").read_text())
    tabs = [c for k, c in layout["configById"].items() if k.startswith("Tab!")]
    assert [t["title"] for t in tabs[0]["tabs"]][:4] == ["Shoulder", "Rod", "Snake", "Spatial"]
    paths, topics = [], set()
    for pid, c in layout["configById"].items():
        if pid.startswith("Plot!"):
            paths += [p["value"] for p in c["paths"]]
        elif pid.startswith("RawMessages!"):
            topics.add(c["topicPath"])
        elif pid.startswith("3D!"):
            topics |= set(c["topics"])
    assert paths
    for p in paths:
        topic, _, field = p.partition(".")
        topics.add(topic)
        cls = _msg_class(EXPECTED[topic])
        name = re.sub(r"\[\d+\]$", "", field)
        assert name in cls.get_fields_and_field_types(), f"{p}: {EXPECTED[topic]} has no field {name}"
    unknown = topics - set(EXPECTED)
    assert not unknown, unknown
    for system in ("shoulder", "rod", "snake", "spatial"):
        assert any(t.startswith(f"/{system}/") for t in topics), system
