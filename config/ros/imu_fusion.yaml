# imu_fusion's parameters and their defaults (`--ros-args --params-file FILE`).
imu_fusion:
  ros__parameters:
    robot_config: ""       # robot YAML ('' = config/robot.yaml)
    max_age: 0.005         # s: older inputs are stale
    kp: 2.0                # Mahony proportional gain, 1/s
    ki: 1.0                # Mahony integral gain, 1/s^2
    tilt_stddev: 0.01      # rad, roll/pitch (orientation covariance)
    yaw_stddev: 1.0        # rad: yaw is not observed
    gyro_stddev: 0.01      # rad/s
    accel_stddev: 0.1      # m/s^2
