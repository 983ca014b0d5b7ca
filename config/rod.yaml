# Planar continuum backbone with the tension-coupled boundary damper (paper 003): parameters of the controller and
# of the fake hardware (`plant: rod`). ROS 2 parameter YAML (`--params-file`). SI units, radians.

/**:
  ros__parameters:
    rate_hz: 1000.0

boundary_damper:
  ros__parameters:
    enabled: true
    # Eq 12 gains. Defaults = the coupled run of the §IX reproduction: kd = 0.025 N·m·s/rad at the tip (÷ g = 25.4),
    # kc·r/b = 2 (the paper's 6 is unstable when sampled at 1 kHz), 5 Hz tension low-pass. Uncoupled: kc: 0.0, kd: 0.0
    kp: 0.15
    kd: 0.000984252
    kc: 0.001
    torque_limit: 0.1
    tension_filter_hz: 5.0
    state_timeout: 0.02
    step_hold: 5.0
    use_sim_time: false    # true: follow the lock-step hardware (one cycle per state, sim-time stamps)

rod_hardware:
  ros__parameters:
    plant: rod
    rod.elements: 50
    rod.step: 0.00025      # implicit-midpoint step, s: 4 per 1 kHz period (must divide 1/rate_hz)
    rod.structural_damping: 0.0
    command_timeout: 0.05
    simulate_disconnect: false
    lockstep: false        # true: publish /clock and advance one period per command (the damper: use_sim_time)
    lockstep_timeout: 0.1  # s of wall time without the step's command before the step is re-sent (counted)
