# Output of the tau_z node (1 kHz, topic `mode_projection`): the joint torques and the trunk
# velocity projected on the active mode (docs/method.md section 2).

std_msgs/Header header

# Active mode, 1..6 (numbered by ascending linear frequency).
uint8 mode

# Projected joint torque w^T (tau - tau_eq) / ||w|| [N m], relative to the static equilibrium.
float64 tau_z

# Trunk velocity along the mode's task-space direction v (unit vector, rotations scaled by the
# trunk's radius of gyration) [m/s]. Changes sign at the oscillation's turning points.
float64 xd_b

# True when an input (joint torques or trunk twist) is older than the configured maximum age.
# Consumers must not act on tau_z or xd_b while stale.
bool stale
