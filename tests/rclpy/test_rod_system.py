"""The rod system (paper 003: cable-driven spring-steel rod + tension-coupled boundary damper) as an outside rclpy
client sees it: documented topic types and rates, a step on /rod/setpoint against the paper's Eq 26 steady state
written here from the paper's testbed numbers and config/rod.yaml (not the node's own prediction), decay of the
tension oscillation after the step, NaN setpoints dropped and counted, and a stale plant → safe mode (zero torque).

The step-response test records the run (t, tip angle, setpoint, tension, motor torque from /rod/controller_state)
to target/plots/rod_recorded.json; `python launch_scripts/plot_rod.py --recorded target/plots/rod_recorded.json`
turns it into Figs 9-10-like PNGs."""

import json
import math
import os
import time
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from visualization_msgs.msg import Marker

from continuum_msgs.msg import RodControllerState
from harness import (
    DISCOVERY_TIMEOUT,
    PRODUCT_QOS,
    REPO,
    ROD_CONTROLLER_NODE,
    all_finite,
    diag_for,
    percentile,
    publication_order,
    stamp_ns,
    stamp_s,
    topic_types,
    wait_until,
)

T_STATES = "/rod/actuator_states"
T_COMMANDS = "/rod/actuator_commands"
T_CSTATE = "/rod/controller_state"
T_MARKER = "/rod/shape_marker"
T_SETPOINT = "/rod/setpoint"

# Paper 003 §VIII-IX spring-steel testbed (papers README): L, E, I, cable offset a.
L, E, I, A_OFF = 0.64, 2e11, 6.05e-13, 0.0127
# The documented drive (model::rod::DriveParams: pulley b = 1 cm, gear ratio r = 20; not in the paper).
B_PULLEY, R_GEAR = 0.01, 20.0


def rod_config():
    with open(REPO / "config" / "rod.yaml") as f:
        return yaml.safe_load(f)


def eq26_tip_angle(theta_d: float, kp: float, kc: float) -> float:
    """Paper Eq 14 Kp = a·kp/(kc + b/r), Eq 26 θ̃(L) = −θd/(1 + Kp L/EI) ⇒ θ(L) = θd·x/(1 + x), x = Kp L/EI."""
    kp_tip = A_OFF * kp / (kc + B_PULLEY / R_GEAR)
    x = kp_tip * L / (E * I)
    return theta_d * x / (1.0 + x)


def median_rate(stamps):
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    return 1.0 / percentile(steps, 50), steps


def test_rod_topics_types_and_rates(node, rod, probe, metrics):
    want = {
        T_STATES: "sensor_msgs/msg/JointState",
        T_COMMANDS: "sensor_msgs/msg/JointState",
        T_CSTATE: "continuum_msgs/msg/RodControllerState",
        T_MARKER: "visualization_msgs/msg/Marker",
    }
    for topic, type_name in want.items():
        types = wait_until(lambda: topic_types(node).get(topic), DISCOVERY_TIMEOUT, f"{topic} in the ROS graph")
        assert type_name in types, f"{topic} advertised as {types}, documented as {type_name}"
    rate_hz = float(rod_config()["/**"]["ros__parameters"]["rate_hz"])
    probes = {T_STATES: probe(JointState, T_STATES), T_COMMANDS: probe(JointState, T_COMMANDS),
              T_CSTATE: probe(RodControllerState, T_CSTATE), T_MARKER: probe(Marker, T_MARKER)}
    for p in probes.values():
        p.wait_count(10, timeout=DISCOVERY_TIMEOUT)
    after = {t: p.seq for t, p in probes.items()}
    t0 = time.monotonic()
    wait_until(lambda: time.monotonic() - t0 >= 3.0, 10.0, "3 s of rod topics")
    rod.check_alive()
    for topic, p in probes.items():
        samples, late = publication_order(p.samples(after=after[topic]))
        got = [s.msg for s in samples]
        got_t = [s.t for s in samples]
        metrics[f"rod_arrived_out_of_publication_order{topic.replace('/', '_')}"] = late
        assert len(got) > 20, f"only {len(got)} messages on {topic} in 3 s"
        stamps = [stamp_s(m.header) for m in got]
        med, steps = median_rate(stamps)
        exact = [stamp_ns(m.header) for m in got]
        back = [(i, b - a, round(got_t[i + 1] - got_t[i], 6)) for i, (a, b) in enumerate(zip(exact, exact[1:]))
                if b <= a]
        assert not back, (f"{topic}: stamps not strictly increasing in publication order at {len(back)} of "
                          f"{len(exact) - 1} steps, first (index, stamp step ns, arrival step s): {back[:5]}; "
                          f"{late} samples arrived out of publication order")
        metrics[f"rod_rate{topic.replace('/', '_')}"] = {"median_hz": round(med, 1), "n": len(got)}
        expect = 30.0 if topic == T_MARKER else rate_hz
        # the median period, not the max: tolerant of a loaded 2-core machine
        assert 0.8 * expect <= med <= 1.2 * expect, f"{topic}: median rate {med:.1f} Hz, documented {expect} Hz"
        if topic == T_STATES:
            for m in got:
                assert list(m.name) == ["motor", "cable_tension"], m.name
                assert all_finite(m.position) and all_finite(m.velocity) and all_finite(m.effort)
        elif topic == T_COMMANDS:
            for m in got:
                assert list(m.name) == ["motor"] and len(m.effort) == 1 and all_finite(m.effort), m
        elif topic == T_CSTATE:
            for m in got:
                assert m.mode_name in ("active", "disabled", "safe"), m.mode_name
                assert abs(m.motor_torque) <= 0.1 + 1e-12 and math.isfinite(m.motor_torque)
        elif topic == T_MARKER:
            m = got[-1]
            assert m.type == Marker.LINE_STRIP and len(m.points) == 51, (m.type, len(m.points))
            assert (m.points[0].x, m.points[0].y) == (0.0, 0.0)
            # every chord of the 50 elements is about L/50 long (axial strain is ~1e-5)
            chords = [math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(m.points, m.points[1:])]
            assert all(abs(c - L / 50) < 1e-3 * L / 50 for c in chords), (min(chords), max(chords))


def publish_setpoint(node, value: float, cstate, what: str):
    pub = node.create_publisher(Float64, T_SETPOINT, PRODUCT_QOS)
    wait_until(lambda: pub.get_subscription_count() > 0, DISCOVERY_TIMEOUT, f"a subscriber on {T_SETPOINT}")
    # re-sent until the controller shows it (the damper may not have matched our writer yet when we see its
    # reader): a condition, not a pause; a setpoint is a level, so a repeat changes nothing
    deadline = time.monotonic() + DISCOVERY_TIMEOUT
    while True:
        after = cstate.seq
        pub.publish(Float64(data=value))
        try:
            s = cstate.wait_for(lambda m: m.setpoint_source == "external" and abs(m.setpoint - value) < 1e-12,
                                timeout=1.0, after=after, what=what)
            return pub, s
        except AssertionError:
            if time.monotonic() > deadline:
                raise


def test_rod_step_response_eq26_and_tension_decay(node, rod, probe, metrics):
    cfg = rod_config()["boundary_damper"]["ros__parameters"]
    kp, kc = float(cfg["kp"]), float(cfg["kc"])
    cstate = probe(RodControllerState, T_CSTATE, keep=60000)
    cstate.wait_for(lambda m: m.mode == RodControllerState.MODE_ACTIVE, timeout=DISCOVERY_TIMEOUT, what="active")
    # first bring the rod to rest straight, then step to θd
    pub, _ = publish_setpoint(node, 0.0, cstate, "the external setpoint 0")
    time.sleep(4.0)
    theta_d = 0.5
    pub.publish(Float64(data=theta_d))
    s0 = cstate.wait_for(lambda m: abs(m.setpoint - theta_d) < 1e-12, timeout=5.0, what="setpoint 0.5")
    t_step = stamp_s(s0.msg.header)
    duration = 8.0
    cstate.wait_for(lambda m: stamp_s(m.header) - t_step >= duration, timeout=duration + 10.0, after=s0.seq,
                    what=f"{duration} s after the step")
    rod.check_alive()
    run = [s.msg for s in cstate.samples(after=s0.seq - 1) if stamp_s(s.msg.header) - t_step <= duration]
    rec = {
        "source": "rclpy subscriber of /rod/controller_state (continuum launch rod)",
        "gains": {"kp": kp, "kd": float(cfg["kd"]), "kc": kc},
        "t_step": 0.0,
        "samples": [{"t": stamp_s(m.header) - t_step, "tip_angle": m.tip_angle, "theta_d": m.setpoint,
                     "tension": m.tension, "motor_torque": m.motor_torque, "mode": m.mode} for m in run],
    }
    out = Path(os.environ.get("CONTINUUM_PLOT_DIR", REPO / "target" / "plots")) / "rod_recorded.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rec))
    assert all(abs(m.motor_torque) <= 0.1 + 1e-12 for m in run)
    # A loaded 2-core machine can delay the plant's states past the 20 ms watchdog: the damper then goes safe
    # (zero torque) for a few periods and the rod is kicked. Judge the steady state in the latest 1 s window
    # with the damper active throughout it and the 1.5 s before it.
    ts = [stamp_s(m.header) - t_step for m in run]
    bad_t = [t for t, m in zip(ts, run) if m.mode != RodControllerState.MODE_ACTIVE]
    metrics["rod_step_samples_not_active"] = f"{len(bad_t)} of {len(run)}"
    win = None
    for end in [duration - 0.25 * k for k in range(0, 13)]:
        if end - 1.0 < 2.5:
            break
        if not any(end - 2.5 <= t <= end for t in bad_t):
            win = (end - 1.0, end)
            break
    assert win is not None, f"no clean 1 s window (damper not active at t = {bad_t[:10]}...)"
    late = [m.tip_angle for t, m in zip(ts, run) if win[0] <= t < win[1]]
    assert len(late) > 300, f"only {len(late)} samples in the window {win}"
    mean = sum(late) / len(late)
    eq26 = eq26_tip_angle(theta_d, kp, kc)
    err = abs(mean - eq26) / abs(theta_d - eq26)
    # flexural tension: F minus the quasi-static arc tension EI θ(L)/(L a) (Eq 23-25), RMS early vs late
    qs = E * I / (L * A_OFF)
    flex = [(stamp_s(m.header) - t_step, m.tension - qs * m.tip_angle) for m in run]

    def rms(a, b):
        v = [f for t, f in flex if a <= t < b]
        return math.sqrt(sum(x * x for x in v) / len(v))

    early, late_rms = rms(0.0, 1.0), rms(*win)
    metrics["rod_step_eq26"] = (f"θd {theta_d} rad: tip {mean:.5f} rad (t in {win}) vs Eq 26 {eq26:.5f} rad, "
                                f"error {err:.3f} of the Eq 26 offset θd − θ̄")
    metrics["rod_step_tension_rms_early_late_N"] = f"{early:.3f} → {late_rms:.3f} (ratio {late_rms / early:.3f})"
    metrics["rod_recorded_run"] = str(out)
    # within 15 % of the steady-state offset θd − θ̄ (≈ θd/21): a much sharper test than 3 % of θd
    assert err < 0.15, f"tip {mean} vs Eq 26 {eq26} (θd {theta_d})"
    assert late_rms < 0.5 * early, f"tension oscillation did not decay: RMS {early:.3f} N → {late_rms:.3f} N"
    node.destroy_publisher(pub)


def test_rod_nan_setpoint_is_dropped_and_counted(node, rod, probe, metrics):
    cstate = probe(RodControllerState, T_CSTATE)
    cmds = probe(JointState, T_COMMANDS)
    diags = probe(DiagnosticArray, "/diagnostics")
    cstate.wait_for(lambda m: m.mode == RodControllerState.MODE_ACTIVE, timeout=DISCOVERY_TIMEOUT, what="active")
    pub, _ = publish_setpoint(node, 0.3, cstate, "the external setpoint 0.3")
    s = diags.wait_for(lambda m: diag_for(m, ROD_CONTROLLER_NODE) is not None, timeout=DISCOVERY_TIMEOUT,
                       what="boundary_damper diagnostics")
    d0 = int(float(diag_for(s.msg, ROD_CONTROLLER_NODE)["inputs_dropped"]))
    after_c, after_s = cmds.seq, cstate.seq
    bad = [math.nan, math.inf, -math.inf, 100.0]  # non-finite, and beyond ±π
    for v in bad:
        pub.publish(Float64(data=v))
        time.sleep(0.01)

    def dropped_now(m):
        d = diag_for(m, ROD_CONTROLLER_NODE)
        return d is not None and int(float(d["inputs_dropped"])) >= d0 + len(bad)

    s = diags.wait_for(dropped_now, timeout=5.0, after=s.seq, what=f"inputs_dropped ≥ {d0 + len(bad)}")
    d1 = int(float(diag_for(s.msg, ROD_CONTROLLER_NODE)["inputs_dropped"]))
    metrics["rod_bad_setpoints_injected_vs_dropped"] = f"{len(bad)} vs {d1 - d0}"
    assert d1 - d0 == len(bad), f"injected {len(bad)} bad setpoints, dropped {d1 - d0}"
    got = cstate.wait_count(200, 5.0, after=after_s)
    assert all(abs(x.msg.setpoint - 0.3) < 1e-12 for x in got), "a bad setpoint replaced the last good one"
    c = cmds.wait_count(200, 5.0, after=after_c)
    assert all(all_finite(x.msg.effort) for x in c), "non-finite torque after bad setpoints"
    rod.check_alive()
    node.destroy_publisher(pub)


def test_rod_stale_plant_goes_safe_with_zero_torque(node, rod, probe, rod_hardware_params, metrics):
    cstate = probe(RodControllerState, T_CSTATE)
    cmds = probe(JointState, T_COMMANDS)
    cstate.wait_for(lambda m: m.mode == RodControllerState.MODE_ACTIVE, timeout=DISCOVERY_TIMEOUT, what="active")
    # torque is non-zero while active (the staircase's first step needs ≈ 3 mN·m to hold)
    active = cstate.wait_count(100, 5.0, after=cstate.seq)
    assert any(abs(x.msg.motor_torque) > 1e-4 for x in active)
    after = cstate.seq
    t0 = time.monotonic()
    rod_hardware_params.set_ok(simulate_disconnect=True)
    safe = cstate.wait_for(lambda m: m.mode == RodControllerState.MODE_SAFE, timeout=5.0, after=after,
                           what="safe mode after the plant stopped publishing")
    metrics["rod_disconnect_to_safe_s"] = round(safe.t - t0, 3)
    assert safe.msg.motor_torque == 0.0
    later = cstate.wait_count(50, 5.0, after=safe.seq)
    assert all(x.msg.mode == RodControllerState.MODE_SAFE and x.msg.motor_torque == 0.0 for x in later)
    c = cmds.wait_count(50, 5.0, after=cmds.seq)
    assert all(x.msg.effort[0] == 0.0 for x in c), "non-zero torque commanded while the plant is stale"
    rod_hardware_params.set_ok(simulate_disconnect=False)
    cstate.wait_for(lambda m: m.mode == RodControllerState.MODE_ACTIVE, timeout=5.0, after=later[-1].seq,
                    what="active again after the plant resumed")
    rod.check_alive()
