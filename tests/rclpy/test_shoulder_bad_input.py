"""Bad input never reaches an actuator: rclpy injects NaN / mis-sized / misnamed messages into both inputs of the
loop (the hardware's command topic and the controller's state topic); the receiving Rust node drops and counts every
one (its `inputs_dropped` diagnostic rises by exactly the number injected), keeps running, and everything it
publishes stays finite. Also the LVDT fault switch of the fake hardware: a 5 mm offset on one leg must be flagged
through the forward-kinematics residual (paper 004: four sensors for three DOF)."""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from continuum_msgs.msg import ShoulderControllerState
from harness import (
    CONTROLLER_NODE,
    DISCOVERY_TIMEOUT,
    HARDWARE_NODE,
    LEGS,
    PRODUCT_QOS,
    T_ACTUATOR_COMMANDS,
    T_ACTUATOR_STATES,
    T_CONTROLLER_STATE,
    T_DIAGNOSTICS,
    all_finite,
    diag_for,
    wait_until,
)


def joint_state(node, names, position=(), velocity=(), effort=()):
    m = JointState()
    m.header.stamp = node.get_clock().now().to_msg()
    m.name = list(names)
    m.position = [float(x) for x in position]
    m.velocity = [float(x) for x in velocity]
    m.effort = [float(x) for x in effort]
    return m


def dropped(diags, name, after=0, more_than=None, timeout=DISCOVERY_TIMEOUT):
    """The latest inputs_dropped of `name` (waiting until it exceeds `more_than`, if given)."""
    def ok(m):
        d = diag_for(m, name)
        return d is not None and (more_than is None or int(float(d["inputs_dropped"])) > more_than)
    s = diags.wait_for(ok, timeout=timeout, after=after, what=f"{name} inputs_dropped > {more_than}")
    return int(float(diag_for(s.msg, name)["inputs_dropped"])), s.seq


def inject(node, topic, msgs, diags, name):
    """Publish `msgs` once each on `topic`, after the receiving node has been seen dropping (and counting) a first
    bad message of ours, `msgs[0]` re-sent until it is: the match is proven on both sides, not assumed after a
    pause. Returns the publisher and the node's (inputs_dropped, diagnostics seq) before the counted messages."""
    pub = node.create_publisher(JointState, topic, PRODUCT_QOS)
    wait_until(lambda: pub.get_subscription_count() > 0, DISCOVERY_TIMEOUT, f"a Rust subscriber on {topic}")
    d0, seq = dropped(diags, name)
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while True:
        pub.publish(msgs[0])
        try:
            d0, seq = dropped(diags, name, after=seq, more_than=d0, timeout=1.5)
            break
        except AssertionError:
            if time.monotonic() > deadline:
                raise
    # the first diagnostics after the count rose may still be rising from a late duplicate: settle on two equal ones
    d_next, seq = dropped(diags, name, after=seq)
    while d_next != d0:
        d0, (d_next, seq) = d_next, dropped(diags, name, after=seq)
    for m in msgs:
        pub.publish(m)
        time.sleep(0.02)  # spacing: our control-path reader keeps the latest sample only (best effort, keep-last 1)
    return pub, d0, seq


def test_bad_actuator_commands_are_dropped_by_the_hardware(node, shoulder, probe, metrics):
    diags = probe(DiagnosticArray, T_DIAGNOSTICS)
    states = probe(JointState, T_ACTUATOR_STATES)
    n = len(LEGS)
    bad = [
        joint_state(node, LEGS, effort=[math.nan] + [0.0] * (n - 1)),
        joint_state(node, LEGS, effort=[0.0, math.inf, 0.0, 0.0]),
        joint_state(node, LEGS, effort=[1.0, 2.0, 3.0]),  # one effort short
        joint_state(node, ["leg1", "leg2", "leg3", "leg9"], effort=[0.0] * n),  # unknown actuator
        joint_state(node, ["leg1", "leg1", "leg3", "leg4"], effort=[0.0] * n),  # duplicate name
    ]
    after = states.seq
    pub, d0, seq = inject(node, T_ACTUATOR_COMMANDS, bad, diags, HARDWARE_NODE)
    d1, _ = dropped(diags, HARDWARE_NODE, after=seq, more_than=d0 + len(bad) - 1, timeout=5.0)
    metrics["hardware_bad_commands_injected_vs_dropped"] = f"{len(bad)} vs {d1 - d0}"
    assert d1 - d0 == len(bad), f"injected {len(bad)} bad commands, hardware dropped {d1 - d0}"
    shoulder.check_alive("after bad actuator commands")
    got = states.wait_count(200, 5.0, after=after)
    bad_states = [x.msg for x in got if not (all_finite(x.msg.position) and all_finite(x.msg.velocity)
                                             and all_finite(x.msg.effort))]
    assert not bad_states, f"{len(bad_states)} non-finite actuator states after bad commands"
    node.destroy_publisher(pub)


def test_bad_actuator_states_are_dropped_by_the_controller(node, shoulder, probe, metrics):
    diags = probe(DiagnosticArray, T_DIAGNOSTICS)
    cmds = probe(JointState, T_ACTUATOR_COMMANDS)
    cstate = probe(ShoulderControllerState, T_CONTROLLER_STATE)
    cstate.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, timeout=DISCOVERY_TIMEOUT,
                    what="computed-torque mode")
    ok = [0.2, 0.2, 0.2, 0.2]
    bad = [
        joint_state(node, LEGS, position=[math.nan, 0.2, 0.2, 0.2], velocity=[0.0] * 4, effort=[0.0] * 4),
        joint_state(node, LEGS, position=ok, velocity=[0.0, -math.inf, 0.0, 0.0], effort=[0.0] * 4),
        joint_state(node, LEGS, position=ok, velocity=[0.0] * 4, effort=[0.0] * 3),
        joint_state(node, LEGS, position=ok[:3], velocity=[0.0] * 4, effort=[0.0] * 4),
        joint_state(node, ["a", "b", "c", "d"], position=ok, velocity=[0.0] * 4, effort=[0.0] * 4),
    ]
    after = cmds.seq
    pub, d0, seq = inject(node, T_ACTUATOR_STATES, bad, diags, CONTROLLER_NODE)
    d1, _ = dropped(diags, CONTROLLER_NODE, after=seq, more_than=d0 + len(bad) - 1, timeout=5.0)
    metrics["controller_bad_states_injected_vs_dropped"] = f"{len(bad)} vs {d1 - d0}"
    assert d1 - d0 == len(bad), f"injected {len(bad)} bad states, controller dropped {d1 - d0}"
    shoulder.check_alive("after bad actuator states")
    got = cmds.wait_count(200, 5.0, after=after)
    nonfinite = [list(x.msg.effort) for x in got if not all_finite(x.msg.effort)]
    assert not nonfinite, f"{len(nonfinite)} non-finite commands after bad states, e.g. {nonfinite[:2]}"
    node.destroy_publisher(pub)


def test_lvdt_offset_is_flagged_by_the_fk_residual(node, shoulder, probe, hardware_params, metrics):
    cstate = probe(ShoulderControllerState, T_CONTROLLER_STATE)
    cstate.wait_for(lambda m: m.mode == ShoulderControllerState.MODE_COMPUTED_TORQUE, timeout=DISCOVERY_TIMEOUT,
                    what="computed-torque mode")
    healthy = cstate.wait_count(200, 5.0, after=cstate.seq)
    assert not any(x.msg.lvdt_fault for x in healthy), "LVDT fault flagged on healthy sensors"
    r0 = max(x.msg.fk_residual for x in healthy)
    after = cstate.seq
    hardware_params.set_ok(lvdt_offset=[0.005, 0.0, 0.0, 0.0])
    flagged = cstate.wait_for(lambda m: m.lvdt_fault, timeout=5.0, after=after, what="lvdt_fault after a 5 mm offset")
    metrics["fk_residual_healthy_max_vs_faulty_m"] = f"{r0:.2e} vs {flagged.msg.fk_residual:.2e}"
    assert flagged.msg.fk_residual > 10 * r0
    hardware_params.set_ok(lvdt_offset=[0.0, 0.0, 0.0, 0.0])
    cstate.wait_for(lambda m: not m.lvdt_fault, timeout=5.0, after=flagged.seq, what="fault cleared after the offset")
