# Launch file for the 1000-module snake: `continuum launch snake_1000` (config/snake_1000.yaml over config/snake.yaml). Format: see config/launch/shoulder.yaml.
# The backbone setpoints (papers 000-002), the projected continuum torques (paper 000 §3-4) and the truss-snake
# fake hardware, all parameters in config/snake.yaml.
sigterm_timeout: 5.0
sigkill_timeout: 2.0

nodes:
  - name: backbone_setpoints
    executable: backbone_setpoints
    args: ["--ros-args", "-r", "__node:=backbone_setpoints", "--params-file", "{config}/snake.yaml", "--params-file", "{config}/snake_1000.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: snake_hardware
    executable: fake_hardware
    args: ["--ros-args", "-r", "__node:=snake_hardware", "--params-file", "{config}/snake.yaml", "--params-file", "{config}/snake_1000.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true

  - name: continuum_torques
    executable: continuum_torques
    args: ["--ros-args", "-r", "__node:=continuum_torques", "--params-file", "{config}/snake.yaml", "--params-file", "{config}/snake_1000.yaml"]
    env: {RUST_LOG: info}
    restart: on-failure
    max_restarts: 10
    backoff: {initial: 0.5, max: 10.0, reset_after: 30.0}
    startup_grace: 2.0
    required: true
