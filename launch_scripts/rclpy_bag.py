#!/usr/bin/env python3
"""Stand-in recorder in Python: record our topics of a live run to a rosbag2 MCAP bag with rclpy + rosbags.

    source launch_scripts/ros_env.sh
    python3 launch_scripts/rclpy_bag.py BAG --seconds 20 [--set-shoulder-mode pd@10]

Subscribes with rclpy (best effort, keep-last 1000: it never slows a publisher down) to the topics plot_bag.py
uses, takes each message as its raw CDR bytes (nothing decoded in Python) and writes them with rosbags' writer,
message definitions embedded (tests/rclpy/bag_util.py). `--set-shoulder-mode MODE@T` sets the shoulder
controller's `mode` parameter T s into the recording (the CT-vs-PD switch). What rclpy did not receive in time is
missing from the bag: prefer our `recorder` (`continuum launch all --record DIR`) for complete recordings; this
script made the README figures before it existed.
"""
import argparse
import sys
import time
from pathlib import Path

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "rclpy"))
from bag_util import BagWriter  # noqa: E402

TOPICS = [
    ("/shoulder/controller_state", "continuum_msgs.msg", "ShoulderControllerState"),
    ("/shoulder/actuator_states", "sensor_msgs.msg", "JointState"),
    ("/rod/controller_state", "continuum_msgs.msg", "RodControllerState"),
    ("/rod/actuator_states", "sensor_msgs.msg", "JointState"),
    ("/snake/backbone_setpoint", "continuum_msgs.msg", "BackboneSetpoint"),
    ("/snake/actuator_states", "sensor_msgs.msg", "JointState"),
    ("/snake/actuator_commands", "sensor_msgs.msg", "JointState"),
    ("/snake/module_wrenches", "continuum_msgs.msg", "ModuleWrenches"),
    ("/diagnostics", "diagnostic_msgs.msg", "DiagnosticArray"),
]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--set-shoulder-mode", default=None, help="MODE@T: set /shoulder_controller mode at T s")
    a = ap.parse_args()
    import importlib

    rclpy.init()
    node = rclpy.create_node("rclpy_bag")
    qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
    buf = []
    for topic, mod, name in TOPICS:
        cls = getattr(importlib.import_module(mod), name)
        msgtype = f"{mod.split('.')[0]}/msg/{name}"
        node.create_subscription(cls, topic, lambda raw, tp=topic, mt=msgtype: buf.append(
            (tp, mt, time.time_ns(), raw)), qos, raw=True)
    switch = None
    if a.set_shoulder_mode:
        mode, at = a.set_shoulder_mode.split("@")
        switch = (mode, float(at))
    t0 = time.monotonic()
    while time.monotonic() - t0 < a.seconds:
        rclpy.spin_once(node, timeout_sec=0.01)
        if switch and time.monotonic() - t0 >= switch[1]:
            from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
            from rcl_interfaces.srv import SetParameters

            cli = node.create_client(SetParameters, "/shoulder_controller/set_parameters")
            if cli.wait_for_service(timeout_sec=2.0):
                req = SetParameters.Request(parameters=[Parameter(name="mode", value=ParameterValue(
                    type=ParameterType.PARAMETER_STRING, string_value=switch[0]))])
                cli.call_async(req)
                print(f"rclpy_bag: set shoulder mode {switch[0]} at {time.monotonic() - t0:.1f} s", file=sys.stderr)
            switch = None
    node.destroy_node()
    rclpy.shutdown()
    with BagWriter(a.bag) as w:
        for tp, mt, t, raw in buf:
            w.write(tp, mt, t, raw)
    counts = {}
    for tp, *_ in buf:
        counts[tp] = counts.get(tp, 0) + 1
    for tp, n in sorted(counts.items()):
        print(f"{tp}: {n}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
