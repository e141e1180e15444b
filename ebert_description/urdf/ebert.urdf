<?xml version="1.0"?>
<!-- Generated from config/robot.yaml and config/bridge.yaml by `python -m ebert_control.model.urdf`: do not edit.
     Joint angles are anatomical (the knee is the shank relative to the thigh); the robot's
     coordinates measure the shank relative to the trunk: knee_urdf = q_knee - q_hip.
     Limits: the bridge's position limits, the joint torque and motor velocity limits, in those
     coordinates. Leg segments: 0.02 kg each, as the simulator's MuJoCo model. -->
<robot name="ebert">
  <mujoco><compiler inertiafromgeom="false" discardvisual="true" angle="radian"/></mujoco>
  <material name="trunk"><color rgba="0.25 0.35 0.55 1"/></material>
  <material name="leg"><color rgba="0.75 0.75 0.75 1"/></material>
  <material name="foot"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link"/>
  <link name="trunk">
    <inertial>
      <origin xyz="0 0 -0.0195" rpy="0 0 0"/>
      <mass value="5.2688"/>
      <inertia ixx="0.0285365388" ixy="0" ixz="0" iyy="0.0954265388" iyz="0" izz="0.1104"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.33 0.14 0.06"/></geometry>
      <material name="trunk"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.33 0.14 0.06"/></geometry>
    </collision>
  </link>
  <joint name="trunk_fixed" type="fixed">
    <parent link="base_link"/>
    <child link="trunk"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="imu_link"/>
  <joint name="imu_fixed" type="fixed">
    <parent link="base_link"/>
    <child link="imu_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="fr_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="fr_shoulder_link"/>
    <origin xyz="0.165 -0.09 -0.02" rpy="0 0 0"/>
    <axis xyz="1.0 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="5.0" velocity="12.0"/>
  </joint>
  <link name="fr_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="fr_hip" type="revolute">
    <parent link="fr_shoulder_link"/>
    <child link="fr_thigh"/>
    <origin xyz="0 0 -0.03" rpy="0 0.43546442543564157 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-0.6" upper="1.4" effort="10.0" velocity="12.0"/>
  </joint>
  <link name="fr_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="fr_knee" type="revolute">
    <parent link="fr_thigh"/>
    <child link="fr_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 -0.8709288508712831 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-2.8" upper="1.2" effort="5.0" velocity="24.0"/>
  </joint>
  <link name="fr_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="fr_foot_fixed" type="fixed">
    <parent link="fr_shank"/>
    <child link="fr_foot"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
  </joint>
  <link name="fr_foot">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="fl_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="fl_shoulder_link"/>
    <origin xyz="0.165 0.09 -0.02" rpy="0 0 0"/>
    <axis xyz="-1.0 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="5.0" velocity="12.0"/>
  </joint>
  <link name="fl_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="fl_hip" type="revolute">
    <parent link="fl_shoulder_link"/>
    <child link="fl_thigh"/>
    <origin xyz="0 0 -0.03" rpy="0 0.43546442543564157 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-0.6" upper="1.4" effort="10.0" velocity="12.0"/>
  </joint>
  <link name="fl_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="fl_knee" type="revolute">
    <parent link="fl_thigh"/>
    <child link="fl_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 -0.8709288508712831 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-2.8" upper="1.2" effort="5.0" velocity="24.0"/>
  </joint>
  <link name="fl_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="fl_foot_fixed" type="fixed">
    <parent link="fl_shank"/>
    <child link="fl_foot"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
  </joint>
  <link name="fl_foot">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="hr_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="hr_shoulder_link"/>
    <origin xyz="-0.165 -0.09 -0.02" rpy="0 0 0"/>
    <axis xyz="1.0 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="5.0" velocity="12.0"/>
  </joint>
  <link name="hr_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="hr_hip" type="revolute">
    <parent link="hr_shoulder_link"/>
    <child link="hr_thigh"/>
    <origin xyz="0 0 -0.03" rpy="0 0.43546442543564157 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-0.6" upper="1.4" effort="10.0" velocity="12.0"/>
  </joint>
  <link name="hr_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="hr_knee" type="revolute">
    <parent link="hr_thigh"/>
    <child link="hr_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 -0.8709288508712831 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-2.8" upper="1.2" effort="5.0" velocity="24.0"/>
  </joint>
  <link name="hr_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="hr_foot_fixed" type="fixed">
    <parent link="hr_shank"/>
    <child link="hr_foot"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
  </joint>
  <link name="hr_foot">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="hl_shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="hl_shoulder_link"/>
    <origin xyz="-0.165 0.09 -0.02" rpy="0 0 0"/>
    <axis xyz="-1.0 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="5.0" velocity="12.0"/>
  </joint>
  <link name="hl_shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.03"/></geometry>
    </collision>
  </link>
  <joint name="hl_hip" type="revolute">
    <parent link="hl_shoulder_link"/>
    <child link="hl_thigh"/>
    <origin xyz="0 0 -0.03" rpy="0 0.43546442543564157 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-0.6" upper="1.4" effort="10.0" velocity="12.0"/>
  </joint>
  <link name="hl_thigh">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="hl_knee" type="revolute">
    <parent link="hl_thigh"/>
    <child link="hl_shank"/>
    <origin xyz="0 0 -0.12" rpy="0 -0.8709288508712831 0"/>
    <axis xyz="0 1.0 0"/>
    <limit lower="-2.8" upper="1.2" effort="5.0" velocity="24.0"/>
  </joint>
  <link name="hl_shank">
    <inertial>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2.3999999999999997e-05" ixy="0" ixz="0" iyy="2.3999999999999997e-05" iyz="0" izz="1e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
      <material name="leg"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="hl_foot_fixed" type="fixed">
    <parent link="hl_shank"/>
    <child link="hl_foot"/>
    <origin xyz="0 0 -0.12" rpy="0 0 0"/>
  </joint>
  <link name="hl_foot">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="foot"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
</robot>
