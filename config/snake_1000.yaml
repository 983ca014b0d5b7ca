# A 1000-module snake on the 1 m backbone (1 mm modules), layered over config/snake.yaml:
#   --params-file config/snake.yaml --params-file config/snake_1000.yaml   (later files win)
# `continuum launch snake_1000` starts it (config/launch/snake_1000.yaml).
# Same total mass as the default 10-module snake (2 kg), lying on the floor (no gravity in its plane: a 1 m
# cantilever of 1 mm modules needs ~100 N in its base legs, whose geometric stiffness f/l on 2 g plates would ask
# for µs steps), following a slow tip circle (10 s period). Plate mass, inertia (m w²/12), passive damping, end
# stops and PD gains scale with the plate mass (1/100 of the default), so each plate sees the default dynamics per
# unit mass; the force limit is 0.75 N so that the plant's RK4 bound (its F_max/l_min term, src/sim/snake.rs)
# admits a 0.25 ms substep (4 per period; the lower stop damping helps). Sensor noise scales with leg length and force scale.

backbone_setpoints:
  ros__parameters:
    modules: 1000
    circle_period: 10.0

snake_hardware:
  ros__parameters:
    snake.modules: 1000
    snake.plate_mass: 0.002
    snake.plate_inertia: 0.00000166667
    snake.leg_damping: 0.2
    snake.stop_stiffness: 200.0
    snake.stop_damping: 0.05
    snake.step: 0.00025               # 4 RK4 substeps per period (bound 0.26 ms with these values)
    snake.force_limit: 0.75
    snake.gravity: [0.0, 0.0]
    snake.length_noise: 0.0000001
    snake.rate_noise: 0.00001
    snake.force_noise: 0.005

continuum_torques:
  ros__parameters:
    modules: 1000
    plate_mass: 0.002
    plate_inertia: 0.00000166667
    force_limit: 0.75
    gravity: [0.0, 0.0]
    kp: 40.0
    kd: 0.2
    threads: 2
