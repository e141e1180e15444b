"""Control laws of docs/method.md sections 3-4 and the controller state machine (no ROS)."""
