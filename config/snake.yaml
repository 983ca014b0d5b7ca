# Planar variable-geometry-truss snake (paper 000 §2.3.2): parameters of the fake hardware (`plant: snake`).
# ROS 2 parameter YAML (`--params-file`). SI units, radians. Leg forces positive in compression.

/**:
  ros__parameters:
    rate_hz: 1000.0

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
    snake.leg_damping: 5.0            # N·s/m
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
    snake.step: 0.00025               # RK4 substep, s (stability bound ≈ 0.35 ms for these values)
    snake.initial_coeffs: [0.0, 1.0]  # arc [a1 rad, a2]: straight
    snake.brake_until_command: true
    command_timeout: 0.05
    simulate_disconnect: false
