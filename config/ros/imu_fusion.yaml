# imu_fusion's parameters and their defaults (`--ros-args --params-file FILE`).
# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal.
imu_fusion:
  ros__parameters:
    robot_config: ""   # robot YAML ('' = config/robot.yaml)
    max_age: 0.005     # older inputs are stale; s; [0.0001, 1]
    kp: 2.0            # Mahony proportional gain; 1/s; [0, 100]
    ki: 1.0            # Mahony integral gain; 1/s^2; [0, 100]
    tilt_stddev: 0.01  # roll/pitch 1-sigma (orientation covariance); rad; [0, 3.2]
    yaw_stddev: 1.0    # yaw 1-sigma (yaw is not observed); rad; [0, 10]
    gyro_stddev: 0.01  # angular velocity 1-sigma; rad/s; [0, 10]
    accel_stddev: 0.1  # linear acceleration 1-sigma; m/s^2; [0, 100]
