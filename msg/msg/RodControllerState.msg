# State of the tension-coupled boundary damper (paper 003 Eq 12-17), published every control period.
# Topic: /rod/controller_state, reliable, volatile, keep-last 10, at the control rate (1 kHz default).
uint8 MODE_DISABLED=0
uint8 MODE_ACTIVE=1
uint8 MODE_SAFE=3
std_msgs/Header header
# tip angle θ(L) = b·θm/(r·a) from the motor encoder, rad
float64 tip_angle
# tip rate θ̇(L), rad/s
float64 tip_rate
# setpoint θd, rad
float64 setpoint
# error θ̃(L) = θ(L) − θd, rad
float64 error
# differential cable tension F from the load cell, N
float64 tension
# commanded motor torque τm (Eq 12, saturated), N·m
float64 motor_torque
# controller gains of Eq 12: kp N·m/rad, kd N·m·s/rad, kc m
float64 kp
float64 kd
float64 kc
# effective boundary gains of Eq 14 at the tip: Kp N·m/rad, Kd N·m·s/rad, Jeff kg·m²
float64 kp_eff
float64 kd_eff
float64 jeff
# observable (lumped) part of the Lyapunov functional Eq 16: ½Kp θ̃² + ½Jeff θ̇(L)², J
float64 lyapunov_lumped
# steady-state tip angle predicted by Eq 26 for this setpoint, rad
float64 predicted_tip_angle
# one of MODE_*
uint8 mode
# disabled, active, safe
string mode_name
# internal (step sequence) or external (/rod/setpoint)
string setpoint_source
