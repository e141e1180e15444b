# Controller state (topic `controller_state`, published on every change and at 10 Hz).

std_msgs/Header header

# Operating mode.
uint8 HOLD = 0
uint8 EXCITE = 1
uint8 STEP = 2
uint8 RAMP = 3
uint8 STOP = 4
uint8 operating_mode

# State of the switching law.
uint8 DISARMED = 0
uint8 ARMED = 1
uint8 FIRED = 2
uint8 switch_state

uint8 mode               # active mode, 1..6
string posture           # "standing" or "stepping"
string profile           # "sim" or "hardware"
float64 theta_hat        # [rad] excitation amplitude in force now (ramps up in RAMP)
float64 theta_hat_target # [rad] configured excitation amplitude
float64 eps_tau          # [N m] arming threshold
float64 velocity_limit   # [rad/s] motor velocity limit applied to commands
bool input_stale         # inputs missing or too old: the controller holds
string hold_reason       # why the controller holds, empty when it does not
