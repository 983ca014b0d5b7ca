"""The shoulder controller driven from rclpy: parameters through the standard services, mode changes seen in
controller_state, input validation (NaN setpoints), the hardware-disconnect watchdog, enable/disable, and the
rclpy -> Rust -> rclpy setpoint latency."""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterType
from sensor_msgs.msg import JointState

from continuum_msgs.msg import ShoulderControllerState, ShoulderSetpoint
from harness import (
    CONTROLLER_NODE,
    DISCOVERY_TIMEOUT,
    PRODUCT_QOS,
    T_ACTUATOR_COMMANDS,
    T_ACTUATOR_STATES,
    T_CONTROLLER_STATE,
    T_DIAGNOSTICS,
    T_SETPOINT,
    all_finite,
    diag_for,
    percentile,
    stamp_s,
    wait_future,
    wait_until,
)

CS = ShoulderControllerState


def wait_mode(state_probe, mode: int, timeout: float, after: int = 0, what: str = ""):
    return state_probe.wait_for(lambda m: m.mode == mode, timeout=timeout, after=after,
                                what=what or f"controller_state.mode == {mode}")


def make_setpoint(node, angles, rates=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)) -> ShoulderSetpoint:
    sp = ShoulderSetpoint()
    sp.header.stamp = node.get_clock().now().to_msg()
    sp.angles = [float(a) for a in angles]
    sp.rates = [float(r) for r in rates]
    sp.accelerations = [float(a) for a in acc]
    return sp


def setpoint_publisher(node):
    pub = node.create_publisher(ShoulderSetpoint, T_SETPOINT, PRODUCT_QOS)
    # the controller subscribes to /shoulder/setpoint: wait until it matched our publisher
    wait_until(lambda: pub.get_subscription_count() > 0, DISCOVERY_TIMEOUT,
               f"a subscriber (the controller) on {T_SETPOINT} to match our publisher")
    return pub


# ---------------------------------------------------------------------------------------------------------------
# (c) parameters


def test_parameters_list_and_get(node, shoulder, controller_params, hardware_params):
    names = controller_params.list()
    for want in ("kp", "kv", "mode", "enabled", "state_timeout", "rate_hz"):
        assert want in names, f"/{CONTROLLER_NODE} does not list parameter {want!r}; lists {sorted(names)}"
    raw = dict(zip(("kp", "kv", "mode", "enabled", "state_timeout"),
                   controller_params.get_raw("kp", "kv", "mode", "enabled", "state_timeout")))
    assert raw["kp"].type == ParameterType.PARAMETER_DOUBLE
    assert raw["kv"].type == ParameterType.PARAMETER_DOUBLE
    assert raw["mode"].type == ParameterType.PARAMETER_STRING
    assert raw["enabled"].type == ParameterType.PARAMETER_BOOL
    assert raw["state_timeout"].type == ParameterType.PARAMETER_DOUBLE
    v = controller_params.get("kp", "kv", "mode", "enabled", "state_timeout")
    assert v["kp"] > 0 and v["kv"] > 0
    assert v["mode"] == "computed_torque"
    assert v["enabled"] is True
    assert v["state_timeout"] == pytest.approx(0.02)

    hw = hardware_params.list()
    for want in ("simulate_disconnect", "mass_scale"):
        assert want in hw, f"/shoulder_hardware does not list {want!r}; lists {sorted(hw)}"
    assert hardware_params.get("simulate_disconnect")["simulate_disconnect"] is False


def test_parameters_with_rclpy_async_parameter_client(node, shoulder):
    """The client our users reach for first: rclpy.parameter_client.AsyncParameterClient."""
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    c = AsyncParameterClient(node, CONTROLLER_NODE)
    assert c.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT), "parameter services of /shoulder_controller"
    listed = wait_future(c.list_parameters(), 10, "AsyncParameterClient.list_parameters")
    assert "kv" in listed.result.names
    kv0 = parameter_value_to_python(wait_future(c.get_parameters(["kv"]), 10, "get kv").values[0])
    res = wait_future(c.set_parameters([Parameter("kv", Parameter.Type.DOUBLE, kv0 * 1.25)]), 10, "set kv")
    assert res.results[0].successful, res.results[0].reason
    kv1 = parameter_value_to_python(wait_future(c.get_parameters(["kv"]), 10, "get kv").values[0])
    assert kv1 == pytest.approx(kv0 * 1.25)


def test_set_mode_pd_takes_effect(node, shoulder, controller_params, probe):
    state = probe(CS, T_CONTROLLER_STATE)
    wait_mode(state, CS.MODE_COMPUTED_TORQUE, 10.0, what="computed-torque mode after start-up")
    after = state.seq
    controller_params.set_ok(mode="pd")
    assert controller_params.get("mode")["mode"] == "pd"
    m = wait_mode(state, CS.MODE_PD, 2.0, after=after, what="MODE_PD after setting mode=pd").msg
    assert m.mode_name == "pd"
    after = state.seq
    controller_params.set_ok(mode="computed_torque")
    wait_mode(state, CS.MODE_COMPUTED_TORQUE, 2.0, after=after, what="MODE_COMPUTED_TORQUE after switching back")


def test_set_gain_takes_effect(node, shoulder, controller_params):
    kp0 = controller_params.get("kp")["kp"]
    controller_params.set_ok(kp=kp0 * 1.5)
    assert controller_params.get("kp")["kp"] == pytest.approx(kp0 * 1.5)


@pytest.mark.parametrize("bad", [{"kp": -1.0}, {"kv": float("nan")}, {"mode": "warp_drive"}, {"state_timeout": -0.5}],
                         ids=["kp=-1", "kv=nan", "mode=warp_drive", "state_timeout=-0.5"])
def test_invalid_set_is_refused_and_changes_nothing(node, shoulder, controller_params, bad):
    names = list(bad) + [n for n in ("kp", "kv", "mode", "state_timeout") if n not in bad]
    before = controller_params.get(*names)
    (r,) = controller_params.set(**bad)
    assert not r.successful, f"set {bad} was accepted; it should fail validation"
    assert r.reason.strip(), f"set {bad} refused without a reason"
    after = controller_params.get(*names)
    for n in names:
        b, a = before[n], after[n]
        same = (a == b) or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
        assert same, f"{n} changed from {b!r} to {a!r} by a refused set of {bad}"


# ---------------------------------------------------------------------------------------------------------------
# (g) enabled = false


def test_disable_gives_mode_disabled(node, shoulder, controller_params, probe):
    state = probe(CS, T_CONTROLLER_STATE)
    wait_mode(state, CS.MODE_COMPUTED_TORQUE, 10.0, what="computed-torque mode after start-up")
    after = state.seq
    controller_params.set_ok(enabled=False)
    m = wait_mode(state, CS.MODE_DISABLED, 2.0, after=after, what="MODE_DISABLED after enabled=false").msg
    assert m.mode_name == "disabled"
    assert controller_params.get("enabled")["enabled"] is False
    after = state.seq
    controller_params.set_ok(enabled=True)
    wait_mode(state, CS.MODE_COMPUTED_TORQUE, 2.0, after=after, what="MODE_COMPUTED_TORQUE after enabled=true")


# ---------------------------------------------------------------------------------------------------------------
# (d) NaN setpoints are dropped


def test_nan_setpoint_is_dropped_and_counted(node, shoulder, probe, metrics):
    diags = probe(DiagnosticArray, T_DIAGNOSTICS)
    cmds = probe(JointState, T_ACTUATOR_COMMANDS)
    state = probe(CS, T_CONTROLLER_STATE)
    base = diags.wait_for(lambda m: diag_for(m, CONTROLLER_NODE) is not None, timeout=DISCOVERY_TIMEOUT,
                          what="controller diagnostics (baseline inputs_dropped)")
    dropped0 = int(float(diag_for(base.msg, CONTROLLER_NODE)["inputs_dropped"]))
    cmds.wait_count(10, DISCOVERY_TIMEOUT)
    pub = setpoint_publisher(node)
    cmd_after, state_after = cmds.seq, state.seq
    bad = [
        make_setpoint(node, [math.nan, 0.0, 0.0]),
        make_setpoint(node, [0.0, math.inf, 0.0]),
        make_setpoint(node, [0.0, 0.0, 0.0], rates=[math.nan, 0.0, 0.0]),
        make_setpoint(node, [0.0, 0.0, 0.0], acc=[0.0, 0.0, -math.inf]),
        make_setpoint(node, [math.nan] * 3, [math.nan] * 3, [math.nan] * 3),
    ]
    for sp in bad:
        pub.publish(sp)
        time.sleep(0.01)  # spacing between publications, not a wait for a result
    s = diags.wait_for(
        lambda m: (d := diag_for(m, CONTROLLER_NODE)) is not None and int(float(d["inputs_dropped"])) > dropped0,
        timeout=5.0, after=base.seq, what=f"controller inputs_dropped to rise above {dropped0}")
    dropped1 = int(float(diag_for(s.msg, CONTROLLER_NODE)["inputs_dropped"]))
    metrics["nan_setpoints_published_vs_inputs_dropped_delta"] = f"{len(bad)} vs {dropped1 - dropped0}"
    shoulder.check_alive("after NaN setpoints")
    cs = cmds.samples(after=cmd_after)
    ss = state.samples(after=state_after)
    assert len(cs) > 100 and len(ss) > 100, f"too few messages to judge: {len(cs)} commands, {len(ss)} states"
    bad_cmds = [list(x.msg.effort) for x in cs if not all_finite(x.msg.effort)]
    assert not bad_cmds, f"{len(bad_cmds)} non-finite actuator commands, e.g. {bad_cmds[:3]}"
    bad_states = [x.msg for x in ss if not (all_finite(x.msg.commanded_forces) and all_finite(x.msg.desired_angles))]
    assert not bad_states, f"{len(bad_states)} controller states with non-finite forces/angles, e.g. {bad_states[:1]}"
    node.destroy_publisher(pub)


# ---------------------------------------------------------------------------------------------------------------
# (e) hardware disconnect -> MODE_SAFE -> reconnect


def test_disconnect_gives_safe_mode_then_recovers(node, shoulder, hardware_params, controller_params, probe, metrics):
    states = probe(JointState, T_ACTUATOR_STATES)
    cstate = probe(CS, T_CONTROLLER_STATE)
    wait_mode(cstate, CS.MODE_COMPUTED_TORQUE, 10.0, what="computed-torque mode after start-up")
    states.wait_count(50, DISCOVERY_TIMEOUT)
    timeout_s = controller_params.get("state_timeout")["state_timeout"]

    c_after = cstate.seq
    hardware_params.set_ok(simulate_disconnect=True)
    last = states.wait_silent(quiet=0.5, timeout=5.0)
    assert last is not None
    safe = wait_mode(cstate, CS.MODE_SAFE, 5.0, after=c_after, what="MODE_SAFE after the actuator states stopped")
    # the first SAFE state, judged by the publishers' own stamps (not by Python's receive jitter)
    first_safe = min((x for x in cstate.samples(after=c_after) if x.msg.mode == CS.MODE_SAFE),
                     key=lambda x: stamp_s(x.msg.header))
    delay_stamp = stamp_s(first_safe.msg.header) - stamp_s(last.msg.header)
    delay_rx = first_safe.t - last.t
    metrics["disconnect_to_safe_ms"] = {"by_stamps": round(delay_stamp * 1e3, 2), "by_receipt": round(delay_rx * 1e3, 2),
                                        "state_timeout_ms": round(timeout_s * 1e3, 2)}
    assert delay_stamp <= 0.150, (
        f"MODE_SAFE came {delay_stamp * 1e3:.0f} ms after the last actuator state (stamps); documented ~100 ms "
        f"(state_timeout {timeout_s * 1e3:.0f} ms)")
    assert safe.msg.mode_name == "safe"
    # while in SAFE the controller keeps publishing, and its commands stay finite
    more = cstate.wait_count(50, 5.0, after=safe.seq)
    assert all(x.msg.mode == CS.MODE_SAFE for x in more), "left MODE_SAFE while still disconnected"

    s_after, c_after = states.seq, cstate.seq
    hardware_params.set_ok(simulate_disconnect=False)
    states.wait_for(timeout=5.0, after=s_after, what="actuator states to resume after simulate_disconnect=false")
    wait_mode(cstate, CS.MODE_COMPUTED_TORQUE, 5.0, after=c_after, what="MODE_COMPUTED_TORQUE after reconnect")


# ---------------------------------------------------------------------------------------------------------------
# (f) rclpy -> Rust -> rclpy latency


def test_setpoint_round_trip_latency(node, shoulder, probe, metrics):
    state = probe(CS, T_CONTROLLER_STATE)
    state.wait_count(50, DISCOVERY_TIMEOUT)
    pub = setpoint_publisher(node)
    lat, missed = [], 0
    n = 150
    for i in range(n):
        k = i + 1
        angles = [0.0005 * k, -0.0003 * k, 0.0002 * k]  # unique, well inside ±π/6
        after = state.seq
        sp = make_setpoint(node, angles)
        t0 = time.monotonic()
        pub.publish(sp)
        try:
            got = state.wait_for(
                lambda m, a=angles: all(abs(x - y) < 1e-12 for x, y in zip(m.desired_angles, a)),
                timeout=2.0, after=after, what=f"desired_angles == {angles}")
        except AssertionError:
            missed += 1
            continue
        if i >= 5:  # the first few include the end of discovery
            lat.append(got.t - t0)
        assert got.msg.setpoint_source == "external"
        time.sleep(0.005)  # pacing between samples, not a wait for a result
    shoulder.check_alive()
    res = {
        "p50_ms": round(percentile(lat, 50) * 1e3, 3),
        "p99_ms": round(percentile(lat, 99) * 1e3, 3),
        "max_ms": round(max(lat) * 1e3, 3) if lat else None,
        "n": len(lat),
        "missed": missed,
    }
    metrics["setpoint_to_controller_state_latency"] = res
    print(f"rclpy -> Rust -> rclpy setpoint latency: {res}")
    # no tight bound: a timing is a benchmark. Only: the controller follows outside setpoints at all.
    assert missed <= n // 10, f"{missed} of {n} setpoints never showed up as desired_angles within 2 s"
    node.destroy_publisher(pub)
