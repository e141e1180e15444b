# sea_torque's parameters and their defaults (`--ros-args --params-file FILE`).
sea_torque:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    max_age: 0.005         # s: older inputs are stale
