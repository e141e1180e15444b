# eBert robot description: the single source of truth read by the nodes, the modal
# analysis, the simulator and the analysis tools. Facts as in docs/method.md section 8; derived
# values (equilibrium sag, joint zero offsets) are computed, not stored.
# Units: SI (m, kg, rad, N m/rad), frames per REP 103 (x forward, y left, z up).
name: ebert

frames:
  base: base_link        # trunk frame: centre between the four shoulder axes, 0.02 m above them
  odom: odom
  imu: imu_link

# Canonical order of the 12 joints: legs x joints; names are <leg>_<joint>.
legs: [fr, fl, hr, hl]
leg_joints: [shoulder, hip, knee]

geometry:
  shoulder_x: 0.165      # |x| of the shoulder axes in the trunk frame (+ front)
  shoulder_y: 0.09       # |y| of the shoulder axes (+ left)
  shoulder_z: -0.02      # z of the shoulder axes in the trunk frame
  hip_offset: 0.03       # hip axis below the shoulder axis, radially in the leg plane
  thigh_length: 0.12     # hip axis to knee axis
  shank_length: 0.12     # knee axis to foot point
  standing_height: 0.211 # trunk origin above ground at theta0 = standing, springs relaxed, feet under hips
  max_height: 0.296
  min_height: 0.145

trunk:
  mass: 5.2688                        # kg, everything but the legs, battery included
  com: [0.0, 0.0, -0.0195]            # trunk frame
  inertia: [0.03054, 0.09743, 0.11040] # Ixx, Iyy, Izz about the trunk frame origin (kg m^2)
  sim_segment_mass: 0.0               # kg per leg segment for a simulator (<= 0.05); analysis uses 0

springs:
  shoulder: 13.0                      # N m/rad, decoupled
  hip_knee: [[13.1, -6.55], [-6.55, 6.55]]   # N m/rad in (thigh angle, shank angle) coordinates

motor:
  max_velocity: 12.0      # rad/s
  max_torque: 3.0         # N m
joint_max_torque: 5.0     # N m, enforced as a spring-deflection limit on commands

# Commanded motor positions theta0 [shoulder, hip, knee] per leg pair.
postures:
  standing:
    front: [0.0, 0.4, -0.4]
    hind: [0.0, 0.4, -0.4]
  stepping:
    front: [-0.1, 0.4, -0.4]
    hind: [-0.1, 0.4, -0.3]

gravity: 9.81

# imu_link in base_link: the IMU's axes are the trunk's (REP 103), its origin at the trunk
# frame origin. Not measured on the robot: put the measured mount here.
imu_mount:
  xyz: [0.0, 0.0, 0.0]    # m
  rpy: [0.0, 0.0, 0.0]    # rad, fixed-axis roll, pitch, yaw (URDF convention)

# Drawing sizes of the URDF's visual and collision geometry (ebert_description), in m.
visual:
  trunk_box: [0.33, 0.14, 0.06]   # x: between the shoulder axes; y: inside the legs; z about the shoulder modules
  segment_radius: 0.012           # leg segments are cylinders of this radius
  foot_radius: 0.015              # feet are spheres of this radius centred on the foot point
