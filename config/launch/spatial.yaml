# Launch file for the spatial snake: `continuum launch spatial`. Format: see config/launch/shoulder.yaml.
# The helix setpoints (papers 000 §4, 002 §2.2), the projected spatial continuum torques (paper 002 §2.3.2, helix
# closed form) and the 6-DOF plate-chain fake hardware, all parameters in config/spatial.yaml.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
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
