# Power terms of the series elastic actuators (1 kHz, topic `sea_power`), for the spring
# exploitation measure eta (docs/method.md section 6).

std_msgs/Header header

float64 motor_power     # [W] thetad^T tau, power the motors put into the springs
float64 link_power      # [W] qd^T tau, power the springs deliver to the links
bool stale              # computed from inputs older than the configured maximum age
