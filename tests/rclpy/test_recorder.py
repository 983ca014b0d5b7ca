"""The recorder, proven with tools no one here wrote: run the whole graph (shoulder, snake, rod, spatial: 10 nodes
at 1 kHz)
with our `recorder`, then read the bag with the `rosbags` library, its types built only from the definitions
embedded in the bag, and decode every message of every topic. The recorded count per topic must equal the count
the publishers report having sent (their exit report, `CONTINUUM_SENT_COUNTS`), and header stamps must be
monotonic per topic (per publisher on /diagnostics).

Shutdown order: the recorder starts first and the nodes wait for a matched subscriber before publishing
(`CONTINUUM_WAIT_FOR_SUBSCRIBER`); at the end the nodes are stopped (SIGINT) and exit, then the recorder
(SIGINT: it drains, closes the MCAP file, writes metadata.yaml).

Knobs: CONTINUUM_RECORD_TEST_SECS (default 60: the issue's run), CONTINUUM_RECORD_JITTER_BASELINE=1 also runs the
graph as long without the recorder and reports the controllers' jitter with and without it.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import pytest

from harness import REPO, SystemUnderTest, env_float

DURATION = env_float("CONTINUUM_RECORD_TEST_SECS", 60.0)
LINGER = env_float("CONTINUUM_RECORD_TEST_LINGER", 12.0)
NODES = ("shoulder_hardware", "shoulder_controller", "backbone_setpoints", "snake_hardware",
         "continuum_torques", "rod_hardware", "boundary_damper", "spatial_setpoints", "spatial_hardware",
         "spatial_torques")
CONTROLLERS = ("/shoulder_controller", "/continuum_torques", "/boundary_damper", "/backbone_setpoints")
# topics the graph publishes by itself (the README tables minus the user inputs /rod/setpoint, /snake/tip_goal;
# /shoulder/setpoint is the controller's internal trajectory)
EXPECTED = {
    "/shoulder/actuator_states": "sensor_msgs/msg/JointState",
    "/shoulder/actuator_commands": "sensor_msgs/msg/JointState",
    "/shoulder/setpoint": "continuum_msgs/msg/ShoulderSetpoint",
    "/shoulder/controller_state": "continuum_msgs/msg/ShoulderControllerState",
    "/rod/actuator_states": "sensor_msgs/msg/JointState",
    "/rod/actuator_commands": "sensor_msgs/msg/JointState",
    "/rod/controller_state": "continuum_msgs/msg/RodControllerState",
    "/rod/shape_marker": "visualization_msgs/msg/Marker",
    "/snake/backbone_setpoint": "continuum_msgs/msg/BackboneSetpoint",
    "/snake/backbone_marker": "visualization_msgs/msg/Marker",
    "/snake/actuator_states": "sensor_msgs/msg/JointState",
    "/snake/actuator_commands": "sensor_msgs/msg/JointState",
    "/snake/module_wrenches": "continuum_msgs/msg/ModuleWrenches",
    "/snake/shape_marker": "visualization_msgs/msg/Marker",
    "/spatial/backbone_setpoint": "continuum_msgs/msg/SpatialSetpoint",
    "/spatial/backbone_marker": "visualization_msgs/msg/Marker",
    "/spatial/actuator_states": "sensor_msgs/msg/JointState",
    "/spatial/actuator_commands": "sensor_msgs/msg/JointState",
    "/spatial/module_wrenches": "continuum_msgs/msg/SpatialModuleWrenches",
    "/spatial/shape_marker": "visualization_msgs/msg/Marker",
    "/spatial/legs_marker": "visualization_msgs/msg/Marker",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
SEPARATOR = "=" * 80


def _bin(name: str) -> Path:
    return Path(os.environ.get("CONTINUUM_BIN", REPO / "target" / "release" / "continuum")).with_name(name)


def _wait_log(sut: SystemUnderTest, needles, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sut.check_alive(what)
        text = sut.log_path.read_text(errors="replace")
        if all(n in text for n in needles):
            return
        time.sleep(0.1)
    missing = [n for n in needles if n not in sut.log_path.read_text(errors="replace")]
    raise AssertionError(f"{what}: {missing} not in {sut.log_path} within {timeout} s\n{sut.log_tail()}")


def _jitter_summary(diags) -> dict:
    """diags: {node: [{key: value}] one dict per /diagnostics status (1 Hz windows)} → per node the median of the
    per-second p50 and p99 and the max of the max, µs (the first 3 s, start-up, skipped)."""
    out = {}
    for name, rows in diags.items():
        rows = rows[3:]
        if not rows:
            continue
        p50 = [float(r["period_jitter_p50_us"]) for r in rows]
        p99 = [float(r["period_jitter_p99_us"]) for r in rows]
        mx = [float(r["period_jitter_max_us"]) for r in rows]
        out[name] = {"p50_us": round(statistics.median(p50), 1), "p99_us": round(statistics.median(p99), 1),
                     "max_us": round(max(mx), 1), "windows": len(rows)}
    return out


def _launch_all(tmp_path: Path, tag: str, env: dict) -> SystemUnderTest:
    # config/launch/all.yaml with a SIGTERM timeout longer than the nodes' shutdown linger
    text = (REPO / "config" / "launch" / "all.yaml").read_text()
    (tmp_path / "all.yaml").write_text(text.replace("sigterm_timeout: 5.0", f"sigterm_timeout: {LINGER + 10}"))
    sut = SystemUnderTest([str(_bin("continuum")), "launch", str(tmp_path / "all.yaml"), "--config-dir",
                           str(REPO / "config")],
                          tmp_path / f"launch-all-{tag}.log", env=env)
    _wait_log(sut, [f"node /{n} up on ROS_DOMAIN_ID" for n in NODES], 30.0, "continuum launch all")
    return sut


def _read_bag(bag: Path):
    """Decode the whole bag with rosbags, types registered only from the bag's embedded definitions."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    own = get_typestore(Stores.EMPTY)
    counts, stamps, diags, defs = {}, {}, {}, {}
    with Reader(bag) as reader:
        for c in reader.connections:
            assert c.msgdef.data, f"{c.topic}: no embedded definition"
            defs[c.msgtype] = c.msgdef.data
            own.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        meta_counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, _t, raw in reader.messages():
            msg = own.deserialize_cdr(raw, conn.msgtype)  # every message, decoded
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            st = msg.header.stamp
            key = conn.topic
            if conn.topic == "/diagnostics":
                key = (conn.topic, msg.status[0].name)
                diags.setdefault(msg.status[0].name, []).append({kv.key: kv.value for kv in msg.status[0].values})
            stamps.setdefault(key, []).append(st.sec * 10**9 + st.nanosec)
    return own, counts, meta_counts, types, stamps, diags, defs


def test_recorded_bag_equals_what_was_sent_and_decodes_with_rosbags(tmp_path, metrics):
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "bag"
    sent_file = tmp_path / "sent.jsonl"
    # under load the recorder's DDS reader can fall seconds behind: the nodes keep their writers (and the
    # unacknowledged samples) LINGER s after their last sample, so the recorder can catch up before they leave
    env = dict(os.environ, CONTINUUM_SENT_COUNTS=str(sent_file), CONTINUUM_WAIT_FOR_SUBSCRIBER="10",
               CONTINUUM_SHUTDOWN_LINGER=str(LINGER))
    rec = SystemUnderTest([str(_bin("recorder")), "--output", str(bag), "--drain", "1.0"],
                          tmp_path / "recorder.log", env=env)
    sut = None
    try:
        _wait_log(rec, ["recording 26 topics"], 20.0, "recorder")  # every DEFAULT_TOPICS entry (spatial ones included)
        time.sleep(1.0)  # let the recorder's participant be discovered before the nodes create their writers
        sut = _launch_all(tmp_path, "rec", env)
        time.sleep(DURATION)
        sut.check_alive("during the recorded run")
        sut.stop(grace=LINGER + 20)  # SIGINT: every node sends its last command, reports, lingers, leaves
        sut = None
        assert sent_file.exists(), "no node wrote its sent counts"
        rec.check_alive("after the nodes stopped")
        rec.stop(grace=20.0)  # SIGINT: drain, close the bag
        assert rec.proc.returncode == 0, rec.log_tail()
    finally:
        if sut is not None:
            sut.stop()
        if rec.alive():
            rec.stop()

    # what the publishers say they sent
    sent: dict[str, int] = {}
    reports = [json.loads(line) for line in sent_file.read_text().splitlines() if line.strip()]
    assert {r["node"] for r in reports} >= {"/" + n for n in NODES}, reports
    assert len([r for r in reports if r["node"] != "/recorder"]) == len(NODES), "a node restarted or reported twice"
    for r in reports:
        for topic, n in r["sent"].items():
            sent[topic] = sent.get(topic, 0) + n
    rec_line = next(line for line in rec.log_path.read_text().splitlines() if line.startswith("recorded_counts "))
    rec_report = json.loads(rec_line.split(" ", 1)[1])

    # the bag, with standard tools only
    own, counts, meta_counts, types, stamps, diags, defs = _read_bag(bag)
    assert set(EXPECTED) <= set(counts), f"topics missing from the bag: {set(EXPECTED) - set(counts)}"
    for t, ty in EXPECTED.items():
        assert types[t] == ty, (t, types[t])
    table = {t: {"sent": sent.get(t, 0), "recorded": counts.get(t, 0)} for t in sorted(set(sent) | set(counts))}
    metrics["recorder_run_s"] = DURATION
    metrics["recorder_sent_vs_recorded"] = table
    metrics["recorder_dropped"] = {t: n for t, n in rec_report["dropped"].items() if n}
    metrics["recorder_sent_before_match"] = {t: n for t, n in rec_report["sent_before_match"].items() if n}
    metrics["recorder_lost_after_match"] = {t: n for t, n in rec_report["lost_after_match"].items() if n}
    assert counts == meta_counts, "metadata.yaml message counts differ from the messages in the MCAP file"
    assert not metrics["recorder_dropped"], f"recorder queue dropped messages: {metrics['recorder_dropped']}"
    assert not metrics["recorder_lost_after_match"], metrics["recorder_lost_after_match"]
    diff = {t: v for t, v in table.items() if v["sent"] != v["recorded"]}
    assert not diff, f"recorded != sent: {diff} (sent before the recorder matched: " \
                     f"{metrics['recorder_sent_before_match']})"
    # the 1 kHz topics really ran (the whole graph + recorder fill both cores of this machine: measured 74-99 % of
    # 1 kHz per topic over 60 s; the node skips missed deadlines, so that is fewer samples, never lost ones)
    rates = {}
    for t in EXPECTED:
        if t.endswith(("_states", "_commands", "_setpoint", "controller_state", "module_wrenches")):
            rates[t] = round(counts[t] / DURATION, 1)
            assert counts[t] >= 0.5 * 1000 * DURATION, f"{t}: {counts[t]} messages in {DURATION} s"
    metrics["recorder_topic_rates_hz"] = rates

    # stamps monotonic per topic (per publishing node on /diagnostics)
    for key, s in stamps.items():
        bad = [i for i in range(1, len(s)) if s[i] <= s[i - 1]]
        assert not bad, f"{key}: stamps not increasing at {len(bad)} places, first at message {bad[0]}"

    # the embedded definitions are the installed ones (ours from the colcon build of msg/), and the structure
    # rosbags builds from them equals its own bundled store for every standard type
    store = get_typestore(Stores.ROS2_KILTED)
    for msgtype, text in defs.items():
        parts = text.split("\n" + SEPARATOR + "\n")
        blocks = [(msgtype, parts[0])] + [
            ("{}/msg/{}".format(*p.split("\n", 1)[0][len("MSG: "):].split("/")), p.split("\n", 1)[1]) for p in parts[1:]]
        for name, body in blocks:
            pkg, _, ty = name.split("/")
            src = _share_file(pkg, ty, "msg")
            assert body.rstrip("\n") == src.read_text().rstrip("\n"), f"embedded {name} differs from {src}"
    for name, fields in own.fielddefs.items():
        if not name.startswith("continuum_msgs/"):
            assert fields == store.fielddefs[name], f"{name}: embedded structure differs from rosbags' store"

    # metadata.yaml: version, storage, and the type description hashes = rosidl's (share/<pkg>/msg/<T>.json)
    from ruamel.yaml import YAML

    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap" and info["version"] == 8
    assert info["message_count"] == sum(counts.values())
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        pkg, _, ty = tm["type"].split("/")
        hashes = json.loads(_share_file(pkg, ty, "json").read_text())["type_hashes"]
        want = next(h["hash_string"] for h in hashes if h["type_name"] == tm["type"])
        assert tm["type_description_hash"] == want, tm["name"]

    # loop jitter with the recorder running, from the recorded /diagnostics
    with_rec = {n: v for n, v in _jitter_summary(diags).items() if n in CONTROLLERS}
    metrics["jitter_with_recorder"] = with_rec
    assert set(with_rec) == set(CONTROLLERS), with_rec
    if os.environ.get("CONTINUUM_RECORD_JITTER_BASELINE") == "1":
        metrics["jitter_without_recorder"] = _baseline_jitter(tmp_path)


def _baseline_jitter(tmp_path: Path) -> dict:
    """The same graph for as long, without the recorder: /diagnostics read by a bare rclpy subscriber."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor

    from harness import PRODUCT_QOS

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("jitter_baseline", context=ctx)
    diags: dict = {}

    def on(msg):
        for st in msg.status:
            diags.setdefault(st.name, []).append({kv.key: kv.value for kv in st.values})

    node.create_subscription(DiagnosticArray, "/diagnostics", on, PRODUCT_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    sut = _launch_all(tmp_path, "baseline", dict(os.environ))
    try:
        end = time.monotonic() + DURATION
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
        sut.check_alive("during the baseline run")
    finally:
        sut.stop(grace=10.0)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    return {n: v for n, v in _jitter_summary(diags).items() if n in CONTROLLERS}


def _share_file(pkg: str, ty: str, ext: str) -> Path:
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(":"):
        p = Path(prefix) / "share" / pkg / "msg" / f"{ty}.{ext}"
        if p.is_file():
            return p
    venv_share = Path(os.environ.get("VIRTUAL_ENV", "")) / "share" / pkg / "msg" / f"{ty}.{ext}"
    if venv_share.is_file():
        return venv_share
    pytest.fail(f"{pkg}/msg/{ty}.{ext} not found in AMENT_PREFIX_PATH or the venv", pytrace=False)
