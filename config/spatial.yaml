# Spatial snake (n Stewart-platform modules on a 3-D continuum backbone; papers 000 §3-4, 002 §2.2-2.3.2): parameters
# of the setpoint node, the torque node and the fake hardware (`plant: spatial`). ROS 2 parameter YAML
# (`--params-file`). SI units, radians; backbone of unit length (1 m at stretch 0), base at the origin pointing +x,
# z up (gravity −z: a horizontal cantilever). Leg forces positive in compression. `stewart.*` is the module
# geometry every spatial node must agree on (the torque node drops setpoints of another geometry).

/**:
  ros__parameters:
    rate_hz: 1000.0
    stewart.base_radius: 0.08         # joint circle radii, m (0.04 buckles under PD: see sim::spatial)
    stewart.top_radius: 0.08
    stewart.base_half_angle: 0.2617993877991494   # 15°: half the angle between a joint pair, rad
    stewart.top_half_angle: 0.2617993877991494

spatial_setpoints:
  ros__parameters:
    # static | line | circle | waypoints (3-D tip paths; the torsion ω1 is fixed, the tip map of (ω2, ω3, ε) square)
    source: circle
    modules: 20
    torsion: 0.0                      # rad per unit s (0: constant-curvature arcs in a turning plane)
    stretch_min: -0.3                 # ε range a setpoint may use (the hardware's stroke is 0.5 … 1.8)
    stretch_max: 0.3
    static_coeffs: [0.0, 0.3, -0.6, 0.0]
    line_from: [0.9, 0.2, 0.2]
    line_to: [0.85, -0.2, -0.25]
    line_duration: 3.0
    # the tip circles the +x axis (the backbone bends ~0.55 rad, its bending plane turns once per period)
    circle_centre: [0.9, 0.0, 0.0]
    circle_radius: 0.25
    circle_normal: [1.0, 0.0, 0.0]
    circle_period: 2.0
    circle_phase: 0.0
    circle_ramp: 1.0
    waypoints_x: [0.9, 0.8, 0.8, 0.9]
    waypoints_y: [0.0, 0.3, -0.2, 0.0]
    waypoints_z: [0.0, 0.2, -0.3, 0.0]
    waypoints_times: [0.0, 1.5, 3.5, 5.0]
    waypoints_repeat: true
    goal_speed: 0.2
    goal_min_time: 0.5
    marker_rate_hz: 30.0
    marker_samples: 101
    use_sim_time: false               # true: one setpoint per /clock step of the lock-step hardware

spatial_hardware:
  ros__parameters:
    plant: spatial
    spatial.modules: 20               # n modules (50 mm each), 6n legs leg_1..leg_120
    spatial.plate_mass: 0.05          # kg (1 kg of plates)
    spatial.plate_inertia: [0.000180625, 0.0000903125]  # kg·m² [axial, transverse]: an 85 mm disc
    spatial.gravity: [0.0, 0.0, -9.81]
    spatial.force_lag: 0.002          # s, actuator force-loop time constant
    spatial.leg_damping: 15.0         # N·s/m, passive (delay-free) damping of each leg
    spatial.leg_stiffness: 0.0        # N/m, passive parallel spring (none)
    spatial.stroke_min: 0.5           # × straight leg length
    spatial.stroke_max: 1.8
    spatial.stop_stiffness: 5000.0    # N/m
    spatial.stop_damping: 5.0         # N·s/m
    spatial.force_limit: 1000.0       # N
    spatial.length_noise: 0.000001    # m
    spatial.rate_noise: 0.0001        # m/s
    spatial.force_noise: 0.01         # N
    spatial.seed: 1
    spatial.step: 0.0002              # RK4 substep, s (5 per period; start-up check: <= 210 µs)
    spatial.initial_coeffs: [0.0, 0.0, -0.541893700677366, -0.05439549231901167]  # helix [ω1, ω2, ω3 rad, ε]: where the default circle starts
    spatial.brake_until_command: true
    command_timeout: 0.05
    simulate_disconnect: false
    lockstep: false                   # true: publish /clock, advance one period per command (others: use_sim_time)
    lockstep_timeout: 0.1             # s of wall time without the step's command before it is re-sent (counted)

spatial_torques:
  ros__parameters:
    modules: 20
    plate_mass: 0.05
    payload_mass: 0.0
    gravity: [0.0, 0.0, -9.81]
    force_limit: 1000.0
    enabled: true
    # continuum feed-forward (helix closed form) + PD on the 6n leg lengths; feedforward: false = PD alone
    feedforward: true
    model: continuum
    kp: 2000.0
    kd: 15.0
    state_timeout: 0.02
    setpoint_timeout: 0.1
    use_sim_time: false               # true: one cycle per step, on the leg states and setpoint of that step
