# teleop's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
teleop:
  ros__parameters:
    teleop_config: ""            # teleop YAML ('' = config/teleop.yaml)
    controller_node: controller  # whose set_parameters service teleop calls
    joy_layout: joy_node         # layout of the Joy messages (config/teleop/); joy_node | game_controller_node
    request_timeout: 0.5         # a request without an answer is sent again; s; [0.01, 10]
    retry_period: 0.1            # time between attempts; s; [0.001, 10]
