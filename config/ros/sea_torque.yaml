# sea_torque's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
sea_torque:
  ros__parameters:
    robot_config: ""  # robot YAML ('' = config/robot.yaml)
    max_age: 0.005    # older inputs are stale; s; [0.0001, 1]
