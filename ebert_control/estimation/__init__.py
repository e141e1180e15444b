"""Estimation (no ROS): SEA torques and power, the tau_z projection, attitude, trunk velocity."""
