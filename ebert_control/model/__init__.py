"""Robot models: leg kinematics, the conservative pinned-feet model, URDF generation."""
