"""Identification of the robot's parameters from recorded runs (ROS-free but for bagio).

- springs: spring rates (and the hip-knee coupling) from quasi-static sweeps;
- modes: mode frequencies and damping ratios from free decays, the model's damped modes;
- fit: trunk mass and COM from the statics at rest, and the modal parameter fit;
- bagio: the recording (what the robot's topics carry) to and from the stack's bags;
- rigs: what the commissioning steps drive (the node over ROS, the bridge core in-process).

The same experiments on the simulated plant (a chosen "true" description) are
ebert_emulation.identification.fake.
"""
