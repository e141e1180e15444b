# diagnostic_aggregator (apt: ros-jazzy-diagnostic-aggregator) for the eBert stack:
#   ros2 run diagnostic_aggregator aggregator_node --ros-args --params-file config/diagnostics_aggregator.yaml
# groups /diagnostics into /diagnostics_agg by the status names the nodes publish
# ("<node>: <what>", hardware_id the robot or the drive transport). A node silent for
# `timeout` s turns its group stale.
analyzers:
  ros__parameters:
    path: eBert
    drives:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Drives
      startswith: ["hardware_bridge"]
      timeout: 1.0
    estimation:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Estimation
      startswith: ["sea_torque", "imu_fusion", "tau_z"]
      timeout: 3.0
    control:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Control
      startswith: ["controller", "teleop"]
      timeout: 3.0
    recording:
      type: diagnostic_aggregator/GenericAnalyzer
      path: Recording
      startswith: ["recorder"]
      timeout: 3.0
