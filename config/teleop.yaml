# Gamepad mapping for the teleop node: Logitech F710 in XInput mode as the Linux `joy`
# driver (and joy_evdev) report it. Button and axis numbers index sensor_msgs/Joy.
#   buttons: 0 A, 1 B, 2 X, 3 Y, 4 LB, 5 RB, 6 BACK, 7 START, 8 LOGITECH, 9 left stick, 10 right stick
#   axes:    0 left x, 1 left y, 2 LT, 3 right x, 4 right y, 5 RT, 6 d-pad x (left +1), 7 d-pad y (up +1)
joy_timeout: 0.5          # s without Joy while the deadman is required -> controller hold
require_deadman: true
deadman_button: 4         # LB held: motion commands are accepted
buttons:
  excite: 0               # A: excite the selected mode
  step: 1                 # B: excite + stepping (stepping posture)
  ramp: 2                 # X: ramp theta_hat up from 0
  stop: 3                 # Y: smooth stop back to theta0
  e_stop: 6               # BACK: e-stop, no deadman needed
  eps_modifier: 5         # RB held: the d-pad up/down changes eps_tau instead of theta_hat
  velocity_down: 9        # left stick press
  velocity_up: 10         # right stick press
axes:
  mode_select: 6          # d-pad left/right: previous / next mode
  amplitude: 7            # d-pad up/down: theta_hat (or eps_tau with eps_modifier)
drive:                    # cmd_vel for the gait node (ebert-up --extra gait): forward speed while the deadman is held
  axis: 1                 # left stick y, forward +1
  max_speed: 0.1          # m/s at full stick
  deadzone: 0.1           # |stick| below this: 0
increments:
  theta_hat: 0.01         # rad
  eps_tau: 0.01           # N m
  velocity_limit: 0.5     # rad/s
