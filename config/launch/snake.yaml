# Launch file for the snake system: `continuum launch snake`. Format: see config/launch/shoulder.yaml.
# Today: the backbone setpoint node; the continuum torque node and the truss fake hardware join it with [torques].
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  - name: backbone_setpoints
    executable: backbone_setpoints
    args: ["--ros-args", "-r", "__node:=backbone_setpoints", "--params-file", "{config}/snake.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
