"""Type hashes (REP 2011) as an outside rclpy client sees them: every endpoint of ours announces
`typehash=RIHS01_<hex>;` in its USER_DATA, as the rmw implementations since Iron do, and rclpy's
`get_publishers_info_by_topic` / `get_subscriptions_info_by_topic` show (`topic_type_hash`) the hash of the installed
packages: `share/<pkg>/msg/<Type>.json` of the wheels, and of the colcon-built continuum_msgs for our own types.

Before the USER_DATA patches (src/vendor/rustdds/PATCHES.md 7, src/vendor/ros2-client/PATCHES.md 2) rclpy showed
an unset hash (version 0, `str` "INVALID") for every endpoint of ours, so each check here failed.

Services: the request reader of each parameter service announces the hash of `rcl_interfaces/srv/<T>_Request`, the
reply writer that of `<T>_Response`, as rmw_fastrtps does for the test node's own parameter services (checked too).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from harness import (
    CONTROLLER_NODE,
    DISCOVERY_TIMEOUT,
    HARDWARE_NODE,
    T_ACTUATOR_COMMANDS,
    T_ACTUATOR_STATES,
    T_CONTROLLER_STATE,
    T_DIAGNOSTICS,
    T_SETPOINT,
    wait_until,
)

OURS = (HARDWARE_NODE, CONTROLLER_NODE)

# topic, type, nodes of `continuum launch shoulder` publishing it, nodes subscribing to it
TOPICS = [
    (T_ACTUATOR_STATES, "sensor_msgs/msg/JointState", (HARDWARE_NODE,), (CONTROLLER_NODE,)),
    (T_ACTUATOR_COMMANDS, "sensor_msgs/msg/JointState", (CONTROLLER_NODE,), (HARDWARE_NODE,)),
    (T_SETPOINT, "continuum_msgs/msg/ShoulderSetpoint", (CONTROLLER_NODE,), (CONTROLLER_NODE,)),
    (T_CONTROLLER_STATE, "continuum_msgs/msg/ShoulderControllerState", (CONTROLLER_NODE,), ()),
    (T_DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", OURS, ()),
    # ros2-client's own endpoints
    ("/parameter_events", "rcl_interfaces/msg/ParameterEvent", OURS, ()),
    ("/rosout", "rcl_interfaces/msg/Log", OURS, ()),
]

PARAMETER_SERVICES = {
    "get_parameters": "GetParameters",
    "get_parameter_types": "GetParameterTypes",
    "set_parameters": "SetParameters",
    "set_parameters_atomically": "SetParametersAtomically",
    "list_parameters": "ListParameters",
    "describe_parameters": "DescribeParameters",
}


def installed_hash(ros_type: str) -> str:
    """The RIHS01 hash rosidl generated for `pkg/msg/Type` (or `pkg/srv/Type`, `pkg/srv/Type_Request`, ...: in
    the service's file) of the installed package."""
    pkg, kind, ty = ros_type.split("/")
    file = ty.rsplit("_", 1)[0] if kind == "srv" and ty.endswith(("_Request", "_Response", "_Event")) else ty
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(":") if p]
    prefixes.append(os.environ.get("VIRTUAL_ENV", ""))
    for prefix in prefixes:
        path = Path(prefix) / "share" / pkg / kind / f"{file}.json"
        if path.is_file():
            hashes = json.loads(path.read_text())["type_hashes"]
            return next(h["hash_string"] for h in hashes if h["type_name"] == ros_type)
    pytest.fail(f"{ros_type}: no share/{pkg}/{kind}/{file}.json in AMENT_PREFIX_PATH or the venv", pytrace=False)


def endpoints(node, topic: str, kind: str, nodes, no_mangle: bool = False):
    """The publishers (kind "pub") or subscriptions ("sub") of `nodes` on `topic`, once each of those nodes has
    one (discovery is asynchronous; the hash comes with the endpoint's discovery data, never later)."""
    get = node.get_publishers_info_by_topic if kind == "pub" else node.get_subscriptions_info_by_topic

    def found():
        infos = [e for e in get(topic, no_mangle) if e.node_name in nodes]
        return infos if {e.node_name for e in infos} >= set(nodes) else None

    return wait_until(found, DISCOVERY_TIMEOUT, f"{kind} endpoints of {sorted(nodes)} on {topic}", poll=0.05)


def test_every_topic_endpoint_announces_the_installed_type_hash(node, shoulder):
    wrong, checked = [], 0
    expected = sum(len(pubs) + len(subs) for _, _, pubs, subs in TOPICS)
    for topic, ros_type, pubs, subs in TOPICS:
        want = installed_hash(ros_type)
        for kind, nodes in (("pub", pubs), ("sub", subs)):
            if not nodes:
                continue
            for e in endpoints(node, topic, kind, nodes):
                checked += 1
                got = str(e.topic_type_hash)
                if e.topic_type != ros_type or got != want:
                    wrong.append(f"{kind} {topic} of {e.node_name}: {e.topic_type} {got}, want {ros_type} {want}")
    assert not wrong, "\n".join(wrong)
    assert checked >= expected, (checked, expected)


def test_joint_state_publisher_and_subscription_show_the_wheel_hash(node, shoulder):
    """The issue's example: `/shoulder/actuator_states` (sensor_msgs/JointState) both ways."""
    want = installed_hash("sensor_msgs/msg/JointState")
    assert want.startswith("RIHS01_") and len(want) == 7 + 64
    (pub,) = endpoints(node, T_ACTUATOR_STATES, "pub", (HARDWARE_NODE,))
    (sub,) = endpoints(node, T_ACTUATOR_STATES, "sub", (CONTROLLER_NODE,))
    assert str(pub.topic_type_hash) == want
    assert str(sub.topic_type_hash) == want
    assert pub.topic_type_hash.version == 1


def test_parameter_services_announce_their_request_and_response_type_hashes(node, shoulder):
    wrong = []
    for srv, ty in PARAMETER_SERVICES.items():
        for kind, part, suffix in (("sub", "_Request", "Request"), ("pub", "_Response", "Reply")):
            want = installed_hash(f"rcl_interfaces/srv/{ty}{part}")
            # rmw_fastrtps, for the test node's own parameter service
            topic = f"rq/{node.get_name()}/{srv}{suffix}" if kind == "sub" else f"rr/{node.get_name()}/{srv}{suffix}"
            (e,) = endpoints(node, topic, kind, (node.get_name(),), no_mangle=True)
            assert str(e.topic_type_hash) == want, f"rclpy's own {topic}: {e.topic_type_hash}, want {want}"
            for n in OURS:
                topic = f"rq/{n}/{srv}{suffix}" if kind == "sub" else f"rr/{n}/{srv}{suffix}"
                (e,) = endpoints(node, topic, kind, (n,), no_mangle=True)
                if str(e.topic_type_hash) != want:
                    wrong.append(f"{kind} {topic}: {e.topic_type_hash}, want {want}")
    assert not wrong, "\n".join(wrong)
