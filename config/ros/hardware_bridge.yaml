# hardware_bridge's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
# Read from config/ at start (set them here only to override):
#   velocity_limit: config/bridge.yaml safety.velocity_limit
hardware_bridge:
  ros__parameters:
    robot_config: ""          # robot YAML ('' = config/robot.yaml)
    bridge_config: ""         # bridge YAML ('' = config/bridge.yaml)
    transport: ""             # transport ('' = bridge.yaml's); '' | loopback | can | ethercat
    plant: ""                 # plant behind the loopback transport ('' = bridge.yaml's); '' | rigid | sim
    configure_at_start: true  # configure (open the buses, check the drives) when the node starts
    thread_priority: 0        # SCHED_FIFO priority of the thread running the 1 kHz cycle (0: normal scheduling); [0, 99]
    lock_memory: false        # mlockall the process's memory at start
