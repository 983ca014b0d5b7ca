#!/usr/bin/env python3
"""Record a demo run of the whole graph with our recorder and plot it (the README's bag figures).

    source launch_scripts/ros_env.sh
    python3 launch_scripts/record_demo.py BAG_DIR [--seconds 24] [--pd-at 12] [--plots DIR]

Starts `continuum launch all --record BAG_DIR` (the recorder first, then the shoulder, snake and rod systems),
switches the shoulder controller to PD `--pd-at` seconds in (the CT-vs-PD comparison in one bag: the
`mode` parameter through the standard parameter service), stops everything with one SIGINT after `--seconds`
(the nodes first, then the recorder, which closes the bag) and runs `plot_bag.py BAG_DIR --out PLOTS`.
Uses ROS_DOMAIN_ID from the environment (default 0).
"""
import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag", type=Path)
    ap.add_argument("--seconds", type=float, default=24.0)
    ap.add_argument("--pd-at", type=float, default=12.0)
    ap.add_argument("--plots", type=Path, default=None)
    ap.add_argument("--bin", type=Path, default=Path(os.environ.get("CONTINUUM_BIN", REPO / "target/release/continuum")))
    a = ap.parse_args()
    launch = subprocess.Popen([str(a.bin), "launch", "all", "--record", str(a.bag), "--no-status"],
                              start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("record_demo")
    t0 = time.monotonic()
    switched = False
    try:
        while time.monotonic() - t0 < a.seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
            if not switched and time.monotonic() - t0 >= a.pd_at:
                cli = node.create_client(SetParameters, "/shoulder_controller/set_parameters")
                if cli.wait_for_service(timeout_sec=2.0):
                    req = SetParameters.Request(parameters=[Parameter(name="mode", value=ParameterValue(
                        type=ParameterType.PARAMETER_STRING, string_value="pd"))])
                    fut = cli.call_async(req)
                    rclpy.spin_until_future_complete(node, fut, timeout_sec=2.0)
                    print(f"record_demo: shoulder mode pd at {time.monotonic() - t0:.1f} s", file=sys.stderr)
                switched = True
            if launch.poll() is not None:
                print("record_demo: the launch ended early", file=sys.stderr)
                return 1
    finally:
        node.destroy_node()
        rclpy.shutdown()
        if launch.poll() is None:
            launch.send_signal(signal.SIGINT)
        code = launch.wait(timeout=90)
    if code != 0:
        print(f"record_demo: launch exited with {code}", file=sys.stderr)
        return 1
    out = a.plots or a.bag.with_name(a.bag.name + "_plots")
    return subprocess.call([sys.executable, str(REPO / "launch_scripts/plot_bag.py"), str(a.bag), "--out", str(out)])


if __name__ == "__main__":
    sys.exit(main())
