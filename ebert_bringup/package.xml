<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ebert_bringup</name>
  <version>0.1.0</version>
  <description>Launch files of the eBert stack (robot, fake hardware, teleop, recording) for an apt-installed ROS 2 Jazzy.</description>
  <maintainer email="ebert-dev@example.org">eBert developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ebert_control</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ebert_description</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>joy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
