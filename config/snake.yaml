# Snake system (planar variable-geometry-truss snake / continuum backbone; papers 000, 001, 002): parameters of the
# setpoint node and of the fake hardware (`plant: snake`). ROS 2 parameter YAML (`--params-file`). SI units, radians;
# backbone of unit length (1 m). Leg forces positive in compression.

/**:
  ros__parameters:
    rate_hz: 1000.0

backbone_setpoints:
  ros__parameters:
    # arc (paper 000 Eq 20-21) | bessel (paper 002 §2.1) | tunnel (paper 001 §3-4, coefficient s1)
    parametrization: arc
    # static | line | circle | waypoints (tip paths: arc, bessel) | tunnel (parametrization tunnel)
    source: circle
    modules: 10
    module_width: 0.1
    static_coeffs: [1.0, 1.0]
    line_from: [0.8, 0.3]
    line_to: [0.6, -0.3]
    line_duration: 3.0
    # inside every leg's stroke (0.67 … 0.94 of the straight length; the hardware allows 0.6 … 1.4)
    circle_centre: [0.75, 0.25]
    circle_radius: 0.1
    circle_period: 1.0
    circle_phase: 0.0
    circle_ramp: 1.0
    waypoints_x: [0.8, 0.6, 0.6, 0.8]
    waypoints_y: [0.0, 0.3, -0.3, 0.0]
    waypoints_times: [0.0, 1.5, 3.5, 5.0]
    waypoints_repeat: true
    # the paper's tunnel: entrance at h = 0.4, three semicircles of length L = 0.2 (radius L/π)
    tunnel_h: 0.4
    tunnel_segment_lengths: [0.2, 0.2, 0.2]
    tunnel_segment_curvatures: [-15.707963267948966, 15.707963267948966, -15.707963267948966]
    tunnel_times: [0.0, 6.0, 8.0, 14.0]
    tunnel_s1: [1.0, 0.44, 0.44, 1.0]
    goal_speed: 0.2
    goal_min_time: 0.5
    marker_rate_hz: 30.0
    marker_samples: 101
    use_sim_time: false               # true: one setpoint per /clock step of the lock-step hardware

snake_hardware:
  ros__parameters:
    plant: snake
    snake.modules: 10                 # n modules, 3n legs leg_1..leg_30
    snake.length: 1.0                 # backbone length at stretch 1, m (modules 0.1 m)
    snake.width: 0.1                  # face width w, m
    snake.plate_mass: 0.2             # kg
    snake.plate_inertia: 0.000166667  # kg·m² (m w²/12)
    snake.gravity: [0.0, -9.81]       # m/s², in the snake's (vertical) plane
    snake.force_lag: 0.005            # s, actuator force-loop time constant
    snake.leg_damping: 20.0           # N·s/m, passive (delay-free) damping of each leg
    snake.leg_stiffness: 0.0          # N/m, passive parallel spring (none)
    snake.stroke_min: 0.6             # × straight leg length
    snake.stroke_max: 1.4
    snake.stop_stiffness: 20000.0     # N/m
    snake.stop_damping: 20.0          # N·s/m
    snake.force_limit: 1000.0         # N
    snake.length_noise: 0.00001       # m
    snake.rate_noise: 0.001           # m/s
    snake.force_noise: 0.5            # N
    snake.seed: 1
    snake.step: 0.0002                # RK4 substep, s (stability bound ≈ 0.24 ms for these values)
    snake.initial_coeffs: [0.5721028834346364, 0.8982015269923792]  # arc [a1 rad, a2]: where the default circle starts
    snake.brake_until_command: true
    command_timeout: 0.05
    simulate_disconnect: false
    lockstep: false                   # true: publish /clock, advance one period per command (others: use_sim_time)
    lockstep_timeout: 0.1             # s of wall time without the step's command before it is re-sent (counted)

continuum_torques:
  ros__parameters:
    modules: 10
    module_width: 0.1
    plate_mass: 0.2
    plate_inertia: 0.000166667
    gravity: [0.0, -9.81]
    force_limit: 1000.0
    threads: 1
    enabled: true
    # continuum feed-forward (paper 000 §4; closed form for arc) + PD on leg lengths; feedforward: false = PD alone
    feedforward: true
    model: continuum
    kp: 4000.0
    kd: 20.0
    # lead through the actuator lag: off over DDS (asynchronous setpoints make its difference spiky)
    actuator_lag: 0.0
    state_timeout: 0.02
    setpoint_timeout: 0.1
    use_sim_time: false               # true: one cycle per step, on the leg states and setpoint of that step
