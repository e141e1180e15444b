# Hardware bridge settings. Units: s, rad, rad/s, N m, bit/s.
rate_hz: 1000
transport: loopback        # loopback (emulated drives on python-can's virtual bus) | can | ethercat
plant: rigid               # link side behind the loopback drives: rigid | sim

safety:
  velocity_limit: 1.0      # rad/s motor velocity limiter; never above 5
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
  heartbeat_timeout: 0.25  # s, consumer side; drives produce every 100 ms
  # One bus per leg: 3 drives each at 1 kHz fits a classic 1 Mbit/s bus.
  buses:
    - {channel: can0, legs: [fr]}
    - {channel: can1, legs: [fl]}
    - {channel: can2, legs: [hr]}
    - {channel: can3, legs: [hl]}
  node_id_base: 1          # node id = base + 3 * index within the bus + joint (shoulder, hip, knee)

ethercat:
  ifname: eth0
  expected_slaves: 12
  working_counter_misses: 3   # consecutive misses before the safe state

sensor_board:
  port: /dev/ttyACM0
  baudrate: 2000000
