# Desired orientation of the hydraulic shoulder platform (paper 004), with its exact time derivatives.
# Angles are the X-Y-Z Euler angles of R = Rx(ax)·Ry(ay)·Rz(az), rad; each limited to ±π/6.
# Topic: /shoulder/setpoint, reliable, volatile, keep-last 10, 1 kHz from the internal trajectory generator.
std_msgs/Header header
# desired angles (ax, ay, az), rad
float64[3] angles
# desired angle rates, rad/s
float64[3] rates
# desired angle accelerations, rad/s^2
float64[3] accelerations
