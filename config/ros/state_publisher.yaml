# state_publisher's parameters and their defaults (`--ros-args --params-file FILE`).
state_publisher:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    rate: 100.0            # Hz: joint_states and /tf
    publish_model: true    # robot_description, leg transforms, /tf_static (false: robot_state_publisher does)
    frame_prefix: ""       # prefix of every frame id
    max_age: 0.005         # s: joint_torques this far behind link_states still give the efforts
