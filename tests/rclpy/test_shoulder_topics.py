"""The shoulder system's topics as an outside rclpy client sees them: documented types and field sizes, decoding
of our custom messages, ~1 kHz rates with monotonic stamps, and per-node diagnostics."""

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from continuum_msgs.msg import ShoulderControllerState, ShoulderSetpoint
from harness import (
    CONTROLLER_NODE,
    DIAG_KEYS,
    DISCOVERY_TIMEOUT,
    HARDWARE_NODE,
    LEGS,
    T_ACTUATOR_COMMANDS,
    T_ACTUATOR_STATES,
    T_CONTROLLER_STATE,
    T_DIAGNOSTICS,
    T_SETPOINT,
    all_finite,
    diag_for,
    percentile,
    publication_order,
    stamp_ns,
    stamp_s,
    topic_types,
    wait_until,
)

MODES = {
    ShoulderControllerState.MODE_DISABLED: "disabled",
    ShoulderControllerState.MODE_COMPUTED_TORQUE: "computed_torque",
    ShoulderControllerState.MODE_PD: "pd",
    ShoulderControllerState.MODE_SAFE: "safe",
}

TOPICS = [
    (T_ACTUATOR_STATES, JointState, "sensor_msgs/msg/JointState"),
    (T_ACTUATOR_COMMANDS, JointState, "sensor_msgs/msg/JointState"),
    (T_SETPOINT, ShoulderSetpoint, "continuum_msgs/msg/ShoulderSetpoint"),
    (T_CONTROLLER_STATE, ShoulderControllerState, "continuum_msgs/msg/ShoulderControllerState"),
    (T_DIAGNOSTICS, DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray"),
]


def check_actuator_states(m: JointState):
    assert list(m.name) == LEGS
    assert len(m.position) == len(m.velocity) == len(m.effort) == 4, m
    assert all_finite(m.position) and all_finite(m.velocity) and all_finite(m.effort), m
    assert all(0.0 < x < 10.0 for x in m.position), f"leg lengths should be positive metres: {list(m.position)}"


def check_actuator_commands(m: JointState):
    assert list(m.name) == LEGS
    assert len(m.effort) == 4, m
    assert len(m.position) == 0 and len(m.velocity) == 0, f"commands carry only effort: {m}"
    assert all_finite(m.effort), m


def check_setpoint(m: ShoulderSetpoint):
    assert len(m.angles) == len(m.rates) == len(m.accelerations) == 3
    assert all_finite(m.angles) and all_finite(m.rates) and all_finite(m.accelerations), m
    assert all(abs(a) <= 3.14159265 / 6 + 1e-9 for a in m.angles), f"angles limited to ±π/6: {list(m.angles)}"


def check_controller_state(m: ShoulderControllerState):
    for f in ("desired_angles", "desired_rates", "estimated_angles", "estimated_rates", "tracking_error"):
        assert len(getattr(m, f)) == 3, f
    assert len(m.commanded_forces) == len(m.measured_forces) == 4
    assert m.mode in MODES, m.mode
    assert m.mode_name == MODES[m.mode], (m.mode, m.mode_name)
    assert m.setpoint_source in ("internal", "external"), m.setpoint_source
    assert all_finite(m.commanded_forces) and all_finite(m.desired_angles), m


@pytest.mark.parametrize("topic,msg_type,type_name", TOPICS, ids=[t[0] for t in TOPICS])
def test_topic_type_and_fields(node, shoulder, probe, topic, msg_type, type_name):
    p = probe(msg_type, topic)
    # the graph advertises the documented type
    types = wait_until(lambda: topic_types(node).get(topic), DISCOVERY_TIMEOUT, f"{topic} in the ROS graph")
    assert type_name in types, f"{topic} advertised as {types}, documented as {type_name}"
    n = 1 if topic == T_DIAGNOSTICS else 50
    samples = p.wait_count(n, timeout=DISCOVERY_TIMEOUT)
    shoulder.check_alive()
    for s in samples:
        m = s.msg
        if topic == T_ACTUATOR_STATES:
            check_actuator_states(m)
        elif topic == T_ACTUATOR_COMMANDS:
            check_actuator_commands(m)
        elif topic == T_SETPOINT:
            check_setpoint(m)
        elif topic == T_CONTROLLER_STATE:
            check_controller_state(m)
    if topic == T_CONTROLLER_STATE:
        # the system starts enabled, in computed-torque mode, following its internal trajectory generator
        m = p.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, timeout=10.0,
                       what="mode == MODE_COMPUTED_TORQUE after start-up").msg
        assert m.setpoint_source == "internal"


def test_diagnostics_from_each_node(node, shoulder, probe):
    """/diagnostics: one status per node, named after the node, with the documented keys, about once a second."""
    p = probe(DiagnosticArray, T_DIAGNOSTICS)
    found = {}
    for name in (HARDWARE_NODE, CONTROLLER_NODE):
        s = p.wait_for(lambda m, name=name: diag_for(m, name) is not None, timeout=DISCOVERY_TIMEOUT,
                       what=f"a DiagnosticStatus named {name}")
        found[name] = diag_for(s.msg, name)
    for name, kv in found.items():
        missing = [k for k in DIAG_KEYS if k not in kv]
        assert not missing, f"{name} diagnostics lack keys {missing}; has {sorted(kv)}"
        for k in DIAG_KEYS:
            if k != "mode":
                float(kv[k])  # numeric
        assert float(kv["rate_hz"]) > 0
    # about once a second per node: over ~3.5 s expect 2..6 more statuses from the controller
    after = p.seq
    t0 = time.monotonic()
    wait_until(lambda: time.monotonic() - t0 > 3.5, 10, "3.5 s of diagnostics")
    n = sum(1 for s in p.samples(after=after) if diag_for(s.msg, CONTROLLER_NODE) is not None)
    assert 2 <= n <= 6, f"{n} controller diagnostics in 3.5 s (documented: once a second)"


@pytest.mark.parametrize("topic,msg_type", [(T_ACTUATOR_STATES, JointState), (T_CONTROLLER_STATE, ShoulderControllerState)],
                         ids=["actuator_states", "controller_state"])
def test_rate_is_1khz_with_monotonic_stamps(node, shoulder, probe, metrics, topic, msg_type):
    p = probe(msg_type, topic)
    p.wait_count(200, timeout=DISCOVERY_TIMEOUT)  # stream established
    after = p.seq
    t0 = time.monotonic()
    window = 3.0
    wait_until(lambda: time.monotonic() - t0 >= window, window + 5, f"{window} s of {topic}")
    shoulder.check_alive()
    s = p.samples(after=after)
    assert len(s) > 100, f"only {len(s)} messages on {topic} in {window} s"
    rx_rate = (len(s) - 1) / (s[-1].t - s[0].t)
    s, late = publication_order(s)
    stamps = [stamp_s(x.msg.header) for x in s]
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    exact = [stamp_ns(x.msg.header) for x in s]
    non_increasing = [(i, b - a) for i, (a, b) in enumerate(zip(exact, exact[1:])) if b <= a]
    stamp_rate = (len(s) - 1) / (stamps[-1] - stamps[0]) if stamps[-1] > stamps[0] else float("nan")
    key = topic.strip("/").replace("/", "_")
    metrics[f"rate_{key}"] = {
        "received_hz": round(rx_rate, 1),
        "by_stamps_hz": round(stamp_rate, 1),
        "stamp_step_p50_ms": round(percentile(steps, 50) * 1e3, 3),
        "stamp_step_max_ms": round(max(steps) * 1e3, 3),
        "n": len(s),
        "arrived_out_of_publication_order": late,
    }
    assert not non_increasing, (
        f"header stamps not strictly increasing in publication order at {non_increasing[:5]} (of {len(steps)} steps; "
        f"{late} samples arrived out of publication order)")
    assert 800 <= rx_rate <= 1100, f"{topic} received at {rx_rate:.0f} Hz over {window} s (documented 1 kHz)"
    assert 800 <= stamp_rate <= 1100, f"{topic} stamps advance at {stamp_rate:.0f} Hz (documented 1 kHz)"
