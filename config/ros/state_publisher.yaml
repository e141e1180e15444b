# state_publisher's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
state_publisher:
  ros__parameters:
    robot_config: ""     # robot YAML ('' = config/robot.yaml)
    rate: 100.0          # joint_states and /tf; Hz; [1, 1000]
    publish_model: true  # robot_description, leg transforms, /tf_static (false: robot_state_publisher does)
    frame_prefix: ""     # prefix of every frame id
    max_age: 0.005       # joint_torques this far behind link_states still give the efforts; s; [0.0001, 1]
