# hardware_bridge's parameters and their defaults (`--ros-args --params-file FILE`).
# velocity_limit's default is bridge.yaml's safety.velocity_limit; set it here only to override.
hardware_bridge:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    bridge_config: ""      # bridge YAML ('' = config/bridge.yaml)
    transport: ""          # loopback | can | ethercat ('' = bridge.yaml's)
    plant: ""              # loopback plant: rigid | sim ('' = bridge.yaml's)
    thread_priority: 0     # SCHED_FIFO priority of the 1 kHz cycle's thread (1-99; 0: normal)
    lock_memory: false     # mlockall the process's memory at start
    configure_at_start: true   # configure (open the buses, check the drives) when the node starts
