# Backbone setpoint of the spatial snake (papers 000 4, 002 2.2-2.3.2), published every control period by
# `spatial_setpoints`. Topic: /spatial/backbone_setpoint, reliable, volatile, keep-last 10, 1 kHz default.
# Frame (DESIGN.md spatial conventions): base at the origin, home direction +x (tangent e1), z up, curve parameter
# s in [0, 1], lengths in metres for a backbone of unit length at stretch 0; module i (1..n) is the 6-6 Stewart
# platform between the frames at s = (i-1)/n and i/n, legs leg_1..leg_6n (six per module, model::dynamics::spatial).
# The coefficients with their exact rates and accelerations are everything the dynamics needs.
uint8 PARAM_HELIX=0
uint8 PARAM_SPATIAL_MODAL=1
uint8 SOURCE_STATIC=0
uint8 SOURCE_TIP_PATH=1
uint8 SOURCE_GOAL=3
uint8 STATUS_OK=0
uint8 STATUS_HOLDING=1
std_msgs/Header header
# PARAM_HELIX: the constant body twist ((1 + e) e1, w), g(s) = exp(s xi^), coefficients (w1, w2, w3 rad, e);
# w in the body frame, w1 the torsion;
# PARAM_SPATIAL_MODAL: the spatial modal backbone (order-4 Magnus on SE(3)) on shifted Legendre modes P0 = 1,
# P1 = 2s - 1: coefficients (wx0, wx1, wy0, wy1, wz0, wz1, e0, e1), w(s) = sum_k w.k Pk, e(s) = e0 + e1 P1
# (the helix (w1, w2, w3, e) is (w1, 0, w2, 0, w3, 0, e, 0))
uint8 parametrization
# helix | spatial_modal
string parametrization_name
# a (4 or 8 values), exact da/dt (1/s), exact d2a/dt2 (1/s^2)
float64[] coefficients
float64[] rates
float64[] accelerations
# which source produced it; source_name: static | line | circle | waypoints | goal
uint8 source
string source_name
# time since the current source started, s
float64 trajectory_time
# STATUS_HOLDING: the source became infeasible, the last feasible setpoint is held (rates zero), status_message why
uint8 status
string status_message
uint64 holding_count
uint64 goals_accepted
uint64 goals_rejected
# x(1), its velocity and acceleration, m, m/s, m/s^2
float64[3] tip
float64[3] tip_velocity
float64[3] tip_acceleration
# n, and the Stewart module geometry: joint circle radii (m) and half-angles of a joint pair (rad)
uint32 module_count
float64 base_radius
float64 top_radius
float64 base_half_angle
float64 top_half_angle
# the n + 1 module-boundary frames g(i/n) (x axis = tangent); empty when they could not be evaluated
geometry_msgs/Pose[] frames
# the 6n leg lengths of the setpoint, m; empty when the frames are
float64[] leg_lengths
