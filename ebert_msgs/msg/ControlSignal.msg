# The 1-D control signal of the state-switching and stepping controller, one per control
# cycle (1 kHz, topic `control_signal`): its inputs and what it commanded (docs/method.md sections 3-4).

std_msgs/Header header

uint8 mode              # active mode, 1..6
float64 tau_z           # [N m] projected torque the controller acted on
float64 xd_b            # [m/s] trunk velocity along the mode
bool armed              # the trigger is armed (|tau_z| left the band, firing awaits a turning point)
bool fired              # an excitation push is being held this cycle
float64 theta_z         # [rad] 1-D excitation command (-theta_hat, 0, +theta_hat)
bool[4] step_bits       # latched s_feet, legs in order [FR, FL, HR, HL]
