"""A plain rclpy process used by test_00_env.py: it echoes each continuum_msgs/ShoulderSetpoint it receives on
/continuum_selftest/setpoint as a continuum_msgs/ShoulderControllerState on /continuum_selftest/state
(desired_angles = angles, desired_rates = rates, mode = MODE_PD, mode_name = 'pd', setpoint_source = 'external',
commanded_forces = [1, 2, 3, 4] · angles[0], header copied). Runs until killed or --seconds pass."""

import argparse
import time

import rclpy
from rclpy.executors import ExternalShutdownException

from continuum_msgs.msg import ShoulderControllerState, ShoulderSetpoint
from harness import PRODUCT_QOS


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=120.0)
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node("continuum_selftest_echo")
    pub = node.create_publisher(ShoulderControllerState, "/continuum_selftest/state", PRODUCT_QOS)

    def on_sp(sp: ShoulderSetpoint):
        out = ShoulderControllerState()
        out.header = sp.header
        out.desired_angles = sp.angles
        out.desired_rates = sp.rates
        out.commanded_forces = [float(k) * sp.angles[0] for k in (1, 2, 3, 4)]
        out.mode = ShoulderControllerState.MODE_PD
        out.mode_name = "pd"
        out.setpoint_source = "external"
        pub.publish(out)

    node.create_subscription(ShoulderSetpoint, "/continuum_selftest/setpoint", on_sp, PRODUCT_QOS)
    end = time.monotonic() + a.seconds
    try:
        while rclpy.ok() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
