# Hardware bridge settings. Units: s, rad, rad/s, N m, bit/s.
rate_hz: 1000
transport: loopback        # loopback (emulated drives on python-can's virtual bus) | can | ethercat
plant: rigid               # link side behind the loopback drives: rigid | sim

safety:
  velocity_limit: 5.0      # rad/s ceiling of the motor velocity limiter (never above 5); the controller's
                           # controller/velocity_limit, when lower, is the limit in force
  deflection_limit: 5.0    # N m, |K (theta_cmd - q)| per joint
  command_timeout: 0.02    # s without a fresh command -> hold the last safe position
  disable_timeout: 0.5     # s without a fresh command -> quick stop, then disable
  # s (and as many cycles) without a sensor-board frame or drive feedback -> safe state. USB CDC
  # and pty delivery come in bursts when the host is loaded (11 ms gaps seen on a pty): 50 ms.
  sensor_timeout: 0.05
  safe_hold_time: 0.2      # s holding the last safe position before quick stop and disable
  # Software position limits per joint type [lower, upper] rad (motor and link side).
  # Conservative defaults, not measured on the robot: confirm before hardware runs.
  position_limits:
    shoulder: [-0.5, 0.5]
    hip: [-0.6, 1.4]
    knee: [-1.4, 0.6]

can:
  interface: virtual       # python-can interface: virtual (loopback), socketcan on the robot
  bitrate: 1000000
  fd: false
  data_bitrate: 5000000    # CAN FD data phase, used only when fd is true
  max_bus_load: 0.8        # refuse a PDO map above this share of the bus
  heartbeat_timeout: 0.25  # s, the bridge's timeout for a drive's heartbeat
  heartbeat_producer_ms: 100   # written to each drive's 0x1017
  master_node_id: 127          # the bridge's node id: its heartbeat is COB-ID 0x700 + id
  master_heartbeat_ms: 10      # the bridge produces its heartbeat this often while cycling
  # written to each drive's 0x1016 for master_node_id: a drive that misses the bridge's
  # heartbeat this long applies drives.abort_connection_option (and sends EMCY 0x8130)
  consumer_heartbeat_ms: 100
  sdo_timeout: 0.3             # s per SDO request at configure
  # loopback only: the emulated drives in the bridge's process (fast, the default) or in a
  # process of their own behind pseudo-terminal buses (python-can serial interface)
  emulator: in_process
  # One bus per leg: 3 drives each at 1 kHz fits a classic 1 Mbit/s bus.
  buses:
    - {channel: can0, legs: [fr]}
    - {channel: can1, legs: [fl]}
    - {channel: can2, legs: [hr]}
    - {channel: can3, legs: [hl]}
  node_id_base: 1          # node id = base + 3 * index within the bus + joint (shoulder, hip, knee)

# What the bridge expects of every drive and writes into it at configure (CANopen over SDO;
# the EtherCAT master reads the same section). Drive-specific values live here and in the EDS.
drives:
  eds: drives/ebert_sea_servo.eds   # EDS or DCF; relative paths are relative to this directory
  identity: {vendor_id: 0x00EB0000, product_code: 0x00000402}   # 0x1018 sub 1 and 2 (revision: optional)
  abort_connection_option: 3   # 0x6007 on a lost master heartbeat: 3 = quick stop
  quick_stop_option: 2         # 0x605A: 2 = stop on the quick stop ramp, then switch on disabled

ethercat:
  ifname: eth0
  netns: ""                   # network namespace of ifname ('' = the process's own; the emulated segment sets it)
  expected_slaves: 12
  # A lost frame or a wrong working counter for this many consecutive cycles *and* this long
  # -> the safe state (a cycle of our own that was not scheduled in time is not a bus fault).
  working_counter_misses: 3
  working_counter_timeout: 0.01   # s
  receive_timeout: 0.0005     # s, waiting for the previous cycle's frame at the start of a cycle
  state_check_period: 0.01    # s between AL state reads (a slave leaving OP by itself)
  # Every slave must identify as this drive (SII and CoE 0x1018), or configuration stops.
  # Placeholder values of the emulated drive: set the real drive's from its ESI file.
  identity: {vendor_id: 0x00000EBE, product_code: 0x00402001}
  sm_watchdog: 0.1            # s, sync-manager (process data) watchdog of every slave (ESC 0x0420)
  abort_connection_option: 3  # 0x6007 on a lost master: 3 = quick stop
  quick_stop_option: 2        # 0x605A: 2 = stop on the quick stop ramp, then switch on disabled

sensor_board:
  port: /dev/ttyACM0
  baudrate: 2000000
