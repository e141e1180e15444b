# joy_evdev's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
joy_evdev:
  ros__parameters:
    device: ""        # /dev/input/eventN ('' = the first gamepad found)
    rate: 50.0        # Joy republished at least this often; Hz; [1, 1000]
    deadzone: 0.05    # axis deadzone; [0, 0.99]
    layout: joy_node  # Joy layout to publish (config/teleop/); joy_node | game_controller_node
