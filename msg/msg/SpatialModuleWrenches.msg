# Projected continuum torques of the spatial snake, published every control period by `spatial_torques`.
# Topic: /spatial/module_wrenches. Convention (DESIGN.md): the cut wrench (F_i, N_i), i = 0..n-1 at s = i/n, is what
# the proximal part exerts on everything distal of the cut, N_i about the backbone point x(i/n), base frame; leg
# forces positive in compression (paper 002 2.3.2; the helix closed form of model::dynamics::helix).
uint8 MODE_WAITING=0
uint8 MODE_ACTIVE=1
uint8 MODE_HOLD=2
uint8 MODE_SAFE=3
uint8 MODE_DISABLED=4
std_msgs/Header header
# WAITING: no setpoint or leg state yet, no command; ACTIVE: feed-forward + PD; HOLD: setpoint stale, its pose held
# with PD; SAFE: leg states stale (or the model refused): the static load of the last setpoint pose, no feedback;
# DISABLED: as SAFE, enabled = false
uint8 mode
string mode_name
uint32 module_count
# F_i (N) and N_i (N m), n each
geometry_msgs/Vector3[] force
geometry_msgs/Vector3[] moment
# the model's 6n leg forces (N), the desired leg lengths (m) and rates (m/s)
float64[] leg_forces
float64[] desired_lengths
float64[] desired_rates
# per cut: bit 0 singular module (damped least squares), bit 1 saturated leg force
uint8[] cut_status
uint32 singular_cuts
uint32 saturated_cuts
# continuum | newton_euler
string model
bool feedforward
# RMS and max of the leg-length error l_d - l over the 6n legs, m
float64 length_error_rms
float64 length_error_max
# compute time of the period, us
float64 compute_time_us
