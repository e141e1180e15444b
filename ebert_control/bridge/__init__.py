"""The hardware bridge core: drives + sensor board + safety, one cycle at a time (no ROS)."""
