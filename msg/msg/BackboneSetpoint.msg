# Backbone setpoint of a planar continuum / hyper-redundant robot (papers 000, 001, 002), published every control
# period by `backbone_setpoints`. Topic: /snake/backbone_setpoint, reliable, volatile, keep-last 10, 1 kHz default.
# Frame (DESIGN.md): base at the origin, home direction +x, angles CCW from +x, curve parameter s in [0, 1],
# lengths in metres for a backbone of unit length; module i (1..n) spans [(i-1)/n, i/n].
# The coefficients with their exact rates and accelerations are everything the dynamics needs:
# x(s), dx/dt and d2x/dt2 follow from (coefficients, rates, accelerations) and the parametrization.
uint8 PARAM_ARC=0
uint8 PARAM_BESSEL=1
uint8 PARAM_TUNNEL=2
uint8 SOURCE_STATIC=0
uint8 SOURCE_TIP_PATH=1
uint8 SOURCE_TUNNEL=2
uint8 SOURCE_GOAL=3
uint8 STATUS_OK=0
uint8 STATUS_HOLDING=1
std_msgs/Header header
# PARAM_ARC: theta = a1 s, l = a2 (paper 000 Eq 20-21), coefficients (a1 rad, a2 unitless);
# PARAM_BESSEL: kappa = 2 pi (a1 cos 2 pi s + a2 sin 2 pi s), l = 1 (paper 002 2.1), coefficients (a1, a2) rad;
# PARAM_TUNNEL: the slithering shape of paper 001 Eq 21-25, coefficient (s1), the tunnel in tunnel_* below
uint8 parametrization
# arc | bessel | tunnel
string parametrization_name
# a (K values), exact da/dt (1/s), exact d2a/dt2 (1/s^2)
float64[] coefficients
float64[] rates
float64[] accelerations
# which source produced it; source_name: static | line | circle | waypoints | tunnel | goal
uint8 source
string source_name
# time since the current source started, s
float64 trajectory_time
# STATUS_HOLDING: the source asked for an infeasible setpoint; the last feasible one is held with zero rates and
# status_message gives the reason
uint8 status
string status_message
# control periods spent holding since start; tip goals (/snake/tip_goal) accepted and rejected since start
uint64 holding_count
uint64 goals_accepted
uint64 goals_rejected
# x(1) m, dx(1)/dt m/s, d2x(1)/dt2 m/s^2 (x, y)
float64[2] tip
float64[2] tip_velocity
float64[2] tip_acceleration
# n modules of face width w (m) fitted to the curve (paper 000 2.3.2)
uint32 module_count
float64 module_width
# module-boundary frames at s = i/n, i = 0..n (n + 1 each): position m, tangent angle rad
float64[] frame_x
float64[] frame_y
float64[] frame_theta
# 3n truss leg lengths, m, DESIGN.md numbering (legs 3i-2, 3i-1, 3i of module i at indices 3(i-1) .. 3(i-1)+2)
float64[] leg_lengths
# PARAM_TUNNEL only (else 0 / empty): entrance distance h and the centre-line pieces (arc length, signed curvature)
float64 tunnel_h
float64[] tunnel_segment_lengths
float64[] tunnel_segment_curvatures
