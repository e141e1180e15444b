# teleop's parameters and their defaults (`--ros-args --params-file FILE`).
teleop:
  ros__parameters:
    teleop_config: ""          # teleop YAML ('' = config/teleop.yaml)
    controller_node: controller  # whose set_parameters service teleop calls
    joy_layout: joy_node       # Joy layout: joy_node | game_controller_node (config/teleop/)
    request_timeout: 0.5       # s: a request without an answer is sent again
    retry_period: 0.1          # s between attempts
