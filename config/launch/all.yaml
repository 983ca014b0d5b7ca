# Launch file for the whole graph: `continuum launch all` (the README's `launch_scripts/run.sh`).
# Every node of the shoulder, snake, rod and spatial systems with their fake hardware, on one DDS domain: the union
# of config/launch/{shoulder,snake,rod,spatial}.yaml (same executables, parameter files and node names). Their
# topics do not collide (shoulder/, snake/, rod/, spatial/ prefixes; /diagnostics is shared, one status per node
# name) and the four fake_hardware instances have distinct node names (shoulder_hardware, snake_hardware,
# rod_hardware, spatial_hardware). The ten nodes run in one container process (`containers:` below).
# `continuum launch all --record DIR` also starts the rosbag2 recorder (first, and stopped last).
# Format: see config/launch/shoulder.yaml. tests/launch_all.rs checks this file is that union.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  # --- shoulder (config/launch/shoulder.yaml) ---
  - name: shoulder_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=shoulder_hardware", "--params-file", "{config}/shoulder.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: shoulder_controller
    executable: shoulder_controller
    args: ["--ros-args", "-r", "__node:=shoulder_controller", "--params-file", "{config}/shoulder.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  # --- snake (config/launch/snake.yaml) ---
  - name: backbone_setpoints
    executable: backbone_setpoints
    args: ["--ros-args", "-r", "__node:=backbone_setpoints", "--params-file", "{config}/snake.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: snake_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=snake_hardware", "--params-file", "{config}/snake.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: continuum_torques
    executable: continuum_torques
    args: ["--ros-args", "-r", "__node:=continuum_torques", "--params-file", "{config}/snake.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  # --- rod (config/launch/rod.yaml) ---
  - name: rod_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=rod_hardware", "--params-file", "{config}/rod.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: boundary_damper
    executable: boundary_damper
    args: ["--ros-args", "-r", "__node:=boundary_damper", "--params-file", "{config}/rod.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

# All seven nodes in one process (`continuum_container`): one DDS participant, each node still its own ROS node
# (name, parameters, /diagnostics) with its own loop thread; traffic between them is delivered in process (no DDS
# unless a subscriber outside the process listens). Supervised as one process: a crash restarts all seven.
# Chosen by measurement (README "Measured"): see the CPU and rate figures of `launch all` with and without it.

  # --- spatial (config/launch/spatial.yaml) ---
  - name: spatial_setpoints
    executable: spatial_setpoints
    args: ["--ros-args", "-r", "__node:=spatial_setpoints", "--params-file", "{config}/spatial.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: spatial_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=spatial_hardware", "--params-file", "{config}/spatial.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: spatial_torques
    executable: spatial_torques
    args: ["--ros-args", "-r", "__node:=spatial_torques", "--params-file", "{config}/spatial.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

containers:
  - name: container
    nodes: [shoulder_hardware, shoulder_controller, backbone_setpoints, snake_hardware, continuum_torques,
            rod_hardware, boundary_damper, spatial_setpoints, spatial_hardware, spatial_torques]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
