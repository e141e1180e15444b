# joy_evdev's parameters and their defaults (`--ros-args --params-file FILE`).
joy_evdev:
  ros__parameters:
    device: ""             # /dev/input/eventN ('' = the first gamepad found)
    rate: 50.0             # Hz: Joy republished at least this often
    deadzone: 0.05         # axis deadzone, 0..1
    layout: joy_node       # Joy layout to publish: joy_node | game_controller_node (config/teleop/)
