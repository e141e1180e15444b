"""Control laws of METHOD.md sections 3-4 and the controller state machine (no ROS)."""
