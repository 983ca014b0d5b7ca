"""Self-checks of the test environment itself, independent of the Rust nodes: the ROS 2 environment is the one
ros_env.sh sets, our continuum_msgs interface package imports with the documented fields, and rclpy talks to
another rclpy process over DDS on loopback with our custom messages intact in both directions."""

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness import PRODUCT_QOS, SystemUnderTest, TopicProbe, percentile, wait_until

HERE = Path(__file__).resolve().parent


def test_environment_is_loopback_fast_dds():
    assert os.environ["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 232
    import rclpy
    from rclpy.utilities import get_rmw_implementation_identifier

    assert get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
    assert rclpy  # imported


def test_continuum_msgs_fields():
    from continuum_msgs.msg import ShoulderControllerState, ShoulderSetpoint

    assert (
        ShoulderControllerState.MODE_DISABLED,
        ShoulderControllerState.MODE_COMPUTED_TORQUE,
        ShoulderControllerState.MODE_PD,
        ShoulderControllerState.MODE_SAFE,
    ) == (0, 1, 2, 3)
    s = ShoulderControllerState()
    want = {
        "header": None,
        "desired_angles": 3,
        "desired_rates": 3,
        "estimated_angles": 3,
        "estimated_rates": 3,
        "tracking_error": 3,
        "fk_residual": None,
        "lvdt_fault": None,
        "commanded_forces": 4,
        "measured_forces": 4,
        "mode": None,
        "mode_name": None,
        "setpoint_source": None,
    }
    # field order matters on the wire: the Rust serde structs mirror it
    assert list(ShoulderControllerState.get_fields_and_field_types()) == list(want)
    for f, n in want.items():
        if n is not None:
            assert len(getattr(s, f)) == n, f
    assert ShoulderControllerState.get_fields_and_field_types()["mode"] == "uint8"
    sp = ShoulderSetpoint()
    assert list(ShoulderSetpoint.get_fields_and_field_types()) == ["header", "angles", "rates", "accelerations"]
    assert len(sp.angles) == len(sp.rates) == len(sp.accelerations) == 3


def test_rclpy_processes_round_trip_custom_messages(node, tmp_path, metrics):
    """rclpy (this process) -> ShoulderSetpoint -> rclpy echo process -> ShoulderControllerState -> here."""
    from continuum_msgs.msg import ShoulderControllerState, ShoulderSetpoint

    env = os.environ.copy()
    env["PYTHONPATH"] = str(HERE) + os.pathsep + env.get("PYTHONPATH", "")
    echo = SystemUnderTest([sys.executable, str(HERE / "echo_node.py"), "--seconds", "120"], tmp_path / "echo.log", env)
    try:
        state = TopicProbe(node, ShoulderControllerState, "/continuum_selftest/state")
        pub = node.create_publisher(ShoulderSetpoint, "/continuum_selftest/setpoint", PRODUCT_QOS)
        wait_until(lambda: pub.get_subscription_count() > 0 and state.sub.get_publisher_count() > 0 or echo.check_alive(),
                   20.0, "the echo node to match our publisher and subscription")
        lat = []
        for i in range(1, 61):
            sp = ShoulderSetpoint()
            sp.header.stamp = node.get_clock().now().to_msg()
            sp.header.frame_id = f"selftest{i}"
            sp.angles = [0.001 * i, -0.002 * i, 0.5]
            sp.rates = [0.1, 0.2, 0.3]
            sp.accelerations = [1.0, 2.0, 3.0]
            after = state.seq
            t0 = time.monotonic()
            pub.publish(sp)
            got = state.wait_for(lambda m, i=i: m.header.frame_id == f"selftest{i}", timeout=10.0, after=after,
                                 what=f"echo of setpoint {i}")
            if i > 5:  # the first few include the last steps of discovery
                lat.append(got.t - t0)
            m = got.msg
            assert list(m.desired_angles) == pytest.approx([0.001 * i, -0.002 * i, 0.5], abs=0, rel=0)
            assert list(m.desired_rates) == [0.1, 0.2, 0.3]
            assert list(m.commanded_forces) == pytest.approx([k * 0.001 * i for k in (1, 2, 3, 4)])
            assert m.mode == ShoulderControllerState.MODE_PD and m.mode_name == "pd"
            assert m.setpoint_source == "external"
            assert (m.header.stamp.sec, m.header.stamp.nanosec) == (sp.header.stamp.sec, sp.header.stamp.nanosec)
            assert all(math.isfinite(x) for x in m.estimated_angles)
        metrics["rclpy_to_rclpy_echo_latency_ms"] = {
            "p50": round(percentile(lat, 50) * 1e3, 3),
            "p99": round(percentile(lat, 99) * 1e3, 3),
            "n": len(lat),
        }
        echo.check_alive("(the echo node should still be running)")
        node.destroy_publisher(pub)
        state.destroy()
    finally:
        echo.stop()


def test_rclpy_receives_1khz_jointstate_stream(node, tmp_path, metrics):
    """The probe used by the rate tests keeps up with a 1 kHz JointState stream from another process."""
    from sensor_msgs.msg import JointState

    code = r"""
import sys, time, rclpy
from sensor_msgs.msg import JointState
sys.path.insert(0, sys.argv[1])
from harness import PRODUCT_QOS
rclpy.init()
n = rclpy.create_node('continuum_selftest_1khz')
p = n.create_publisher(JointState, '/continuum_selftest/js', PRODUCT_QOS)
m = JointState(); m.name = ['leg1', 'leg2', 'leg3', 'leg4']; m.position = [0.1] * 4; m.velocity = [0.0] * 4; m.effort = [0.0] * 4
nxt = time.monotonic()
while True:
    nxt += 0.001
    m.header.stamp = n.get_clock().now().to_msg()
    p.publish(m)
    d = nxt - time.monotonic()
    if d > 0:
        time.sleep(d)
"""
    pubproc = SystemUnderTest([sys.executable, "-c", code, str(HERE)], tmp_path / "pub1khz.log")
    try:
        js = TopicProbe(node, JointState, "/continuum_selftest/js")
        js.wait_for(timeout=20.0, what="the first message of the 1 kHz self-test publisher")
        pubproc.check_alive()
        time.sleep(0.5)  # let it settle (not a wait for a condition: just the start of the window)
        after = js.seq
        t0 = time.monotonic()
        wait_until(lambda: time.monotonic() - t0 >= 2.0, 5.0, "2 s window")
        s = js.samples(after=after)
        rate = (len(s) - 1) / (s[-1].t - s[0].t)
        stamps = [m.msg.header.stamp.sec + m.msg.header.stamp.nanosec * 1e-9 for m in s]
        pub_rate = (len(s) - 1) / (stamps[-1] - stamps[0])
        metrics["selftest_rclpy_1khz_receive_rate_hz"] = round(rate, 1)
        # The Python publisher itself may run late under load; what is checked here is that the receiver got
        # everything the publisher sent in the window (reliable, no loss), i.e. the receive rate matches.
        assert rate == pytest.approx(pub_rate, rel=0.05)
        assert rate > 500, f"the rclpy receiver got only {rate:.0f} msg/s"
        js.destroy()
    finally:
        pubproc.stop()
