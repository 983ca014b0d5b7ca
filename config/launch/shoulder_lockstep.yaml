# Launch file for the shoulder system in lock-step simulation: `continuum launch shoulder_lockstep`. The same nodes
# and parameters as shoulder.yaml; the fake hardware publishes /clock and advances one period per command
# (`lockstep: true`), the controllers follow it (`use_sim_time: true`). Format: see config/launch/shoulder.yaml.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  - name: shoulder_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=shoulder_hardware", "--params-file", "{config}/shoulder.yaml", "-p", "lockstep:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: shoulder_controller
    executable: shoulder_controller
    args: ["--ros-args", "-r", "__node:=shoulder_controller", "--params-file", "{config}/shoulder.yaml", "-p", "use_sim_time:=true"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
