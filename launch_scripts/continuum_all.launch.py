"""ROS 2 launch file for the whole graph, for users with a ROS 2 install who prefer `ros2 launch`.

The same nodes, executables, node names and parameter files as `continuum launch all`
(config/launch/all.yaml): the shoulder, snake, rod and spatial systems with their fake hardware, on one domain.

    ros2 launch launch_scripts/continuum_all.launch.py
    ros2 launch launch_scripts/continuum_all.launch.py bin_dir:=/opt/continuum/bin config_dir:=/opt/continuum/config

bin_dir     where our executables are (default: $CARGO_TARGET_DIR/release, else <repo>/target/release;
            `cargo build --release --bins` puts them there, or an install path)
config_dir  our parameter files (default: <repo>/config)

Each node gets `--ros-args -r __node:=<name> --params-file <config_dir>/<system>.yaml` (launch_ros builds these
from `name=` and `parameters=`), RUST_LOG=info, and on Ctrl-C ros2 launch sends SIGINT then SIGTERM like our
supervisor. There is no live status line and no restart policy here: `continuum launch all` has both.
tests/rclpy/test_launch_file.py checks that this file parses, names existing executables and config files,
and starts exactly the node set of config/launch/all.yaml.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# (node name, executable, parameter file): config/launch/all.yaml, in its order.
NODES = [
    ("shoulder_hardware", "fake_hardware", "shoulder.yaml"),
    ("shoulder_controller", "shoulder_controller", "shoulder.yaml"),
    ("backbone_setpoints", "backbone_setpoints", "snake.yaml"),
    ("snake_hardware", "fake_hardware", "snake.yaml"),
    ("continuum_torques", "continuum_torques", "snake.yaml"),
    ("rod_hardware", "fake_hardware", "rod.yaml"),
    ("boundary_damper", "boundary_damper", "rod.yaml"),
    ("spatial_setpoints", "spatial_setpoints", "spatial.yaml"),
    ("spatial_hardware", "fake_hardware", "spatial.yaml"),
    ("spatial_torques", "spatial_torques", "spatial.yaml"),
]


def _default_bin_dir():
    target = os.environ.get("CARGO_TARGET_DIR") or os.path.join(REPO, "target")
    return os.path.join(target, "release")


def generate_launch_description():
    bin_dir = LaunchConfiguration("bin_dir")
    config_dir = LaunchConfiguration("config_dir")
    actions = [
        DeclareLaunchArgument(
            "bin_dir", default_value=_default_bin_dir(), description="directory of the continuum_control executables"
        ),
        DeclareLaunchArgument(
            "config_dir", default_value=os.path.join(REPO, "config"), description="directory of the parameter files"
        ),
    ]
    for name, executable, params in NODES:
        actions.append(
            Node(
                executable=PathJoinSubstitution([bin_dir, executable]),
                name=name,
                parameters=[PathJoinSubstitution([config_dir, params])],
                additional_env={"RUST_LOG": "info"},
                output="screen",
                sigterm_timeout="5",
                sigkill_timeout="2",
            )
        )
    return LaunchDescription(actions)
