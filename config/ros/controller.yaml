# controller's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
# Read from config/ at start (set them here only to override):
#   theta_hat: config/controller.yaml profiles.<profile>.excitation|locomotion.<mode>.theta_hat
#   eps_tau: config/controller.yaml profiles.<profile>.excitation|locomotion.<mode>.eps_tau
#   velocity_limit: config/controller.yaml profiles.<profile>.excitation|locomotion.<mode>.velocity_limit
#   step: config/controller.yaml profiles.<profile>.locomotion.<mode>.step
#   ramp_time: config/controller.yaml common.ramp_time
#   stop_rate: config/controller.yaml common.stop_rate
#   input_timeout: config/controller.yaml common.input_timeout
#   tau_eq: config/controller.yaml common.tau_eq
#   tau_eq_settle: config/controller.yaml common.tau_eq_settle
#   deadman_required: config/controller.yaml profiles.<profile>.deadman_required
#   joy_timeout: config/controller.yaml common.joy_timeout
controller:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    controller_config: ""  # controller YAML ('' = config/controller.yaml)
    modes_config: ""       # modes YAML ('' = config/modes.yaml)
    operating_mode: hold   # what the controller does; hold | excite | step | ramp | stop
    mode: 3                # active mode; [1, 6]
    posture: standing      # posture of the mode; standing | stepping
    profile: sim           # parameter set of controller.yaml; sim | hardware
    injection: linear      # linear: push along w; nnm: along the mode's direction at its energy (modes file nnm table); linear | nnm
