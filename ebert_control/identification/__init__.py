"""Identification of the robot's parameters from recorded runs (ROS-free but for bagio).

- springs: spring rates (and the hip-knee coupling) from quasi-static sweeps;
- modes: mode frequencies and damping ratios from free decays, the model's damped modes;
- fit: trunk mass and COM from the statics at rest, and the modal parameter fit;
- fake: the same experiments on the simulated plant with a chosen "true" description;
- bagio: recordings to and from the stack's bags.
"""
