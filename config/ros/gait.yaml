# gait's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
gait:
  ros__parameters:
    gaitmap: ""                  # gait map YAML ('' = config/gaitmap.yaml)
    controller_node: controller  # whose set_parameters_atomically service the node calls
    rate_hz: 10.0                # selector updates per second; Hz; [0.5, 100]
    cmd_vel_timeout: 0.5         # without cmd_vel this long: a zero command; s
    switch_margin: 0.15          # another mode must be this much cheaper (relative)
    dwell_s: 3.0                 # time between two mode switches at least; s
    decay_s: 1.0                 # time at rest before the next mode is excited; s
    wind_s: 2.0                  # time in which a gait winds down before a stop; s
