# State of the shoulder computed-torque controller (paper 004 Eq 16-21), published every control period.
# Topic: /shoulder/controller_state, reliable, volatile, keep-last 10, at the control rate (1 kHz default).
uint8 MODE_DISABLED=0
uint8 MODE_COMPUTED_TORQUE=1
uint8 MODE_PD=2
uint8 MODE_SAFE=3
std_msgs/Header header
# desired angles (ax, ay, az) of R = Rx·Ry·Rz, rad
float64[3] desired_angles
# desired angle rates, rad/s
float64[3] desired_rates
# angles estimated by forward kinematics from the four leg lengths, rad
float64[3] estimated_angles
# estimated angle rates (J⁺ · leg rates), rad/s
float64[3] estimated_rates
# tracking error desired − estimated, rad
float64[3] tracking_error
# norm of the forward-kinematics leg-length residual, m (four sensors, three DOF: large = faulty LVDT)
float64 fk_residual
# true when fk_residual exceeds the configured fault threshold
bool lvdt_fault
# commanded leg forces, N, positive in compression (legs 1..4)
float64[4] commanded_forces
# measured leg forces from the actuator states, N
float64[4] measured_forces
# one of MODE_*
uint8 mode
# human-readable mode: disabled, computed_torque, pd, safe
string mode_name
# source of the setpoint: internal or external
string setpoint_source
