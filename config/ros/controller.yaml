# controller's parameters and their defaults (`--ros-args --params-file FILE`).
# theta_hat, eps_tau, velocity_limit and step default to controller.yaml's table row for the
# profile and mode; ramp_time, stop_rate, input_timeout, tau_eq, tau_eq_settle and
# joy_timeout to its common section, deadman_required (read-only) to the profile's. Set them
# here only to override.
controller:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    controller_config: ""  # controller YAML ('' = config/controller.yaml)
    modes_config: ""       # modes YAML ('' = config/modes.yaml)
    operating_mode: hold   # hold | excite | step | ramp | stop
    mode: 3                # 1..6
    posture: standing      # standing | stepping
    profile: sim           # sim | hardware
    injection: linear      # linear (push along w) | nnm (the mode's direction at its energy: modes file nnm table)
