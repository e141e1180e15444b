# tau_z's parameters and their defaults (`--ros-args --params-file FILE`).
tau_z:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    modes_config: ""       # modes YAML ('' = config/modes.yaml)
    mode: 3                # active mode 1..6
    posture: standing      # standing | stepping
    follow_controller: true  # mode and posture follow controller_state
    projection: linear     # linear | nnm: tau_z along w, or along the nnm table's direction at the mode's energy
    max_age: 0.005         # s: older inputs are stale
