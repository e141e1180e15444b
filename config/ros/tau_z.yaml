# tau_z's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
tau_z:
  ros__parameters:
    robot_config: ""         # robot YAML ('' = config/robot.yaml)
    modes_config: ""         # modes YAML ('' = config/modes.yaml)
    mode: 3                  # active mode; [1, 6]
    posture: standing        # posture of the mode; standing | stepping
    follow_controller: true  # mode and posture follow controller_state
    projection: linear       # tau_z along w, or along the nnm table's direction at the mode's energy; linear | nnm
    max_age: 0.005           # older inputs are stale; s; [0.0001, 1]
