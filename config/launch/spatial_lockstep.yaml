# Launch file for the spatial snake in lock-step simulation: `continuum launch spatial_lockstep`. The same nodes
# and parameters as spatial.yaml; the fake hardware publishes /clock and advances one period per command
# (`lockstep: true`), the controllers follow it (`use_sim_time: true`). Format: see config/launch/shoulder.yaml.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  - name: spatial_setpoints
    executable: spatial_setpoints
    args: ["--ros-args", "-r", "__node:=spatial_setpoints", "--params-file", "{config}/spatial.yaml", "-p", "use_sim_time:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: spatial_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=spatial_hardware", "--params-file", "{config}/spatial.yaml", "-p", "lockstep:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: spatial_torques
    executable: spatial_torques
    args: ["--ros-args", "-r", "__node:=spatial_torques", "--params-file", "{config}/spatial.yaml", "-p", "use_sim_time:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
