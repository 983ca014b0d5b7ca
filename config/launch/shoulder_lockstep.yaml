# Launch file for the shoulder system in lock-step simulation: `continuum launch shoulder_lockstep`. The same nodes
# and parameters as shoulder.yaml; the fake hardware publishes /clock and advances one period per command
# (`lockstep: true`), the controllers follow it (`use_sim_time: true`). Format: see config/launch/shoulder.yaml.
sigterm_timeout / sigkill_timeout  s from SIGINT to SIGTERM, and from SIGTERM to SIGKILL, at shutdown
#   nodes:            started in order; each node runs in its own process group
#     name            [A-Za-z0-9_]+; output lines are prefixed `[name] `, `--log-dir D` writes D/<name>.log
#     executable      bare name: next to the continuum binary first, then $PATH; with a '/': relative to {config}
#     args, env, cwd  placeholders {config} (this config dir, absolute), {name}, {exe_dir}; cwd relative to {config}
#     restart         never | on-failure | always
#     max_restarts    restarts since the last stable run before giving up
#     backoff         {initial, max, reset_after} s: delay doubles per restart up to max; a run >= reset_after resets it
#     startup_grace   s; a first run failing sooner stops the whole launch (exit 1), without restarts
#     required        true: when this node stops for good, the whole launch stops
# Shutdown (Ctrl-C, SIGTERM, SIGHUP to continuum): one SIGINT to every node, then SIGTERM, then SIGKILL.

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
