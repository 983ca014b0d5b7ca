"""The whole snake system (`continuum launch snake`: backbone setpoints → continuum torques → truss-snake fake
hardware) as an outside rclpy client sees it: /snake/module_wrenches (continuum_msgs) at the control rate with
per-cut wrenches, leg forces and compute time; the closed loop tracking the setpoint; switching the feed-forward
off through the parameter service (PD alone, the paper 000 §4 comparison) makes tracking worse by ≥ 3×; a
disconnected plant puts the controller in its safe mode."""

import math
import time

import pytest
from sensor_msgs.msg import JointState

from continuum_msgs.msg import ModuleWrenches
from conftest import launch_system
from harness import ParamClient, all_finite, percentile, stamp_s, wait_until

N = 10


@pytest.fixture
def snake(node, tmp_path):
    sut = launch_system(node, tmp_path, "snake")
    yield sut
    died = not sut.alive()
    code = sut.stop()
    if died:
        pytest.fail(f"the snake system died during the test (exit {code})\n{sut.log_tail()}", pytrace=False)


def active_rms(samples):
    xs = [s.msg.length_error_rms for s in samples if s.msg.mode == ModuleWrenches.MODE_ACTIVE]
    return math.sqrt(sum(x * x for x in xs) / len(xs)) if xs else float("nan"), len(xs), len(samples)


def test_module_wrenches_and_the_feedforward_comparison(node, probe, snake, metrics):
    mw = probe(ModuleWrenches, "/snake/module_wrenches")
    cmds = probe(JointState, "/snake/actuator_commands")
    first = mw.wait_for(lambda m: m.mode == ModuleWrenches.MODE_ACTIVE, timeout=20.0, what="MODE_ACTIVE")
    m = first.msg
    assert m.module_count == N and m.mode_name == "active" and m.model == "continuum" and m.feedforward
    assert len(m.force_x) == len(m.force_y) == len(m.moment) == len(m.cut_status) == N
    assert len(m.leg_forces) == len(m.desired_lengths) == len(m.desired_rates) == 3 * N
    assert all_finite([*m.force_x, *m.force_y, *m.moment, *m.leg_forces]) and m.compute_time_us > 0
    # the base cut carries the whole robot: |F_0| ≈ total weight 10 × 0.2 kg × 9.81 (+ inertia on the circle)
    assert 15.0 < math.hypot(m.force_x[0], m.force_y[0]) < 30.0, (m.force_x[0], m.force_y[0])
    c = cmds.wait_for(timeout=5.0, what="commands")
    assert list(c.msg.name) == [f"leg_{k}" for k in range(1, 3 * N + 1)] and all_finite(c.msg.effort)
    # with feed-forward: settle, then 3 s of tracking (the default circle: r = 0.1 m, period 1 s, tip speed 0.63 m/s)
    time.sleep(2.0)
    seq = mw.seq
    time.sleep(3.0)
    ff_samples = mw.samples(after=seq)
    ff_rms, ff_n, ff_all = active_rms(ff_samples)
    stamps = [stamp_s(s.msg.header) for s in ff_samples]
    rate = 1 / percentile([b - a for a, b in zip(stamps, stamps[1:])], 50)
    compute = percentile([s.msg.compute_time_us for s in ff_samples], 50)
    # PD alone, same gains
    params = ParamClient(node, "continuum_torques")
    params.wait_ready()
    params.set_ok(feedforward=False)
    mw.wait_for(lambda m: not m.feedforward, timeout=5.0, what="feedforward off", after=mw.seq)
    time.sleep(2.0)
    seq = mw.seq
    time.sleep(3.0)
    pd_rms, pd_n, pd_all = active_rms(mw.samples(after=seq))
    params.set_ok(feedforward=True)
    params.destroy()
    metrics["snake_dds_leg_rms_ff_vs_pd_m"] = f"{ff_rms:.3e} vs {pd_rms:.3e} ({pd_rms / ff_rms:.1f}×; active samples {ff_n}/{ff_all}, {pd_n}/{pd_all})"
    metrics["snake_module_wrenches_rate_hz"] = round(rate, 1)
    metrics["snake_torques_compute_p50_us"] = round(compute, 1)
    assert rate == pytest.approx(1000.0, rel=0.05)
    assert ff_n > 0.5 * ff_all and pd_n > 0.5 * pd_all, "the loop should be active most of the time"
    assert ff_rms < 5e-3, f"tracking RMS with feed-forward {ff_rms:.3e} m"
    assert pd_rms > 3.0 * ff_rms, f"PD alone {pd_rms:.3e} m should be ≥ 3× worse than with feed-forward {ff_rms:.3e} m"


def test_disconnected_plant_puts_the_torques_in_safe_mode(node, probe, snake):
    mw = probe(ModuleWrenches, "/snake/module_wrenches")
    mw.wait_for(lambda m: m.mode == ModuleWrenches.MODE_ACTIVE, timeout=20.0, what="MODE_ACTIVE")
    hw = ParamClient(node, "snake_hardware")
    hw.wait_ready()
    hw.set_ok(simulate_disconnect=True)
    s = mw.wait_for(lambda m: m.mode == ModuleWrenches.MODE_SAFE, timeout=5.0, what="MODE_SAFE", after=mw.seq)
    assert all_finite(s.msg.leg_forces)
    hw.set_ok(simulate_disconnect=False)
    mw.wait_for(lambda m: m.mode == ModuleWrenches.MODE_ACTIVE, timeout=5.0, what="back to MODE_ACTIVE", after=mw.seq)
    hw.destroy()
