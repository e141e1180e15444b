"""Recording: rosbag2 (MCAP storage) through the rosbags library, no ROS runtime needed."""
