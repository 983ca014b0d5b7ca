# Launch file for the snake system in lock-step simulation: `continuum launch snake_lockstep`. The same nodes
# and parameters as snake.yaml; the fake hardware publishes /clock and advances one period per command
# (`lockstep: true`), the controllers follow it (`use_sim_time: true`). Format: see config/launch/shoulder.yaml.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  - name: backbone_setpoints
    executable: backbone_setpoints
    args: ["--ros-args", "-r", "__node:=backbone_setpoints", "--params-file", "{config}/snake.yaml", "-p", "use_sim_time:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: snake_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=snake_hardware", "--params-file", "{config}/snake.yaml", "-p", "lockstep:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: continuum_torques
    executable: continuum_torques
    args: ["--ros-args", "-r", "__node:=continuum_torques", "--params-file", "{config}/snake.yaml", "-p", "use_sim_time:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
