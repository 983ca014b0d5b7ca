# Projected continuum torques of the truss snake (paper 000 §3-4), published every control period by
# `continuum_torques`. Topic: /snake/module_wrenches, reliable, volatile, keep-last 10, 1 kHz default.
# Cut i (0..n-1) at s = i/n (DESIGN.md): the wrench the proximal part exerts on everything distal of the cut, in the
# planar base frame, moment about the backbone point x(i/n); leg forces positive in compression, DESIGN.md numbering.
uint8 MODE_WAITING=0
uint8 MODE_ACTIVE=1
uint8 MODE_HOLD=2
uint8 MODE_SAFE=3
uint8 MODE_DISABLED=4
std_msgs/Header header
# MODE_WAITING: no setpoint or leg state yet (no command written); MODE_ACTIVE: feed-forward + PD on the setpoint;
# MODE_HOLD: setpoint stale, its last pose held (rates zero) with PD; MODE_SAFE: leg states stale, the static
# gravity load of the last pose without feedback; MODE_DISABLED: enabled = false, same command as MODE_SAFE
uint8 mode
string mode_name
uint32 module_count
# n cut forces F_i (N) and moments M_i (N m)
float64[] force_x
float64[] force_y
float64[] moment
# 3n member forces of the model (the feed-forward), N
float64[] leg_forces
# 3n desired leg lengths (m) and rates (m/s) from the setpoint
float64[] desired_lengths
float64[] desired_rates
# per cut: 0 = regular, 1 = singular truss (damped least squares), 2 = saturated, 3 = both
uint8[] cut_status
uint32 singular_cuts
uint32 saturated_cuts
# continuum | quadrature | newton_euler; feed-forward applied to the commands
string model
bool feedforward
# leg-length tracking error l_d - l over the legs this period: RMS and max |.|, m
float64 length_error_rms
float64 length_error_max
# time to compute the model and the commands this period, microseconds
float64 compute_time_us
