# Hydraulic shoulder (paper 004): parameters of the controller and of the fake hardware.
# ROS 2 parameter YAML, usable with `--ros-args --params-file config/shoulder.yaml`.
# `/**` applies to every node; each node then has its own section. Units: SI, radians.

/**:
  ros__parameters:
    rate_hz: 1000.0
    # Geometry (papers README; paper 004 Eq 5-6): shared by the nominal model and the true plant.
    geometry.la: 0.20
    geometry.lb: 0.20
    geometry.alpha: 0.7853981633974483   # 45°
    geometry.lp: 0.10
    geometry.lh: 0.05
    geometry.platform_offset: 0.15
    gravity: [0.0, 0.0, -9.81]

shoulder_controller:
  ros__parameters:
    mode: computed_torque        # computed_torque | pd
    enabled: true
    state_timeout: 0.02          # s: older actuator states → safe command
    setpoint_timeout: 0.1        # s: older outside setpoint → hold it
    setpoint_source: auto        # auto | internal
    use_sim_time: false          # true: follow the lock-step hardware's /clock (one cycle per state, sim-time stamps)
    # nominal model M0, N0 of the controller (paper 004 Eq 16-21)
    nominal.mass: 5.0
    nominal.inertia: [0.01817, 0.01817, 0.036]

shoulder_hardware:
  ros__parameters:
    plant: shoulder
    mass_scale: 1.0              # true mass = plant.mass × mass_scale (model mismatch; tests use 1.2)
    plant.mass: 5.0
    plant.inertia: [0.01817, 0.01817, 0.036]
    command_timeout: 0.05
    simulate_disconnect: false
    lvdt_offset: [0.0, 0.0, 0.0, 0.0]
    lockstep: false              # true: publish /clock and advance one period per command (controllers: use_sim_time)
    lockstep_timeout: 0.1        # s of wall time without the step's command before the step is re-sent (counted)
