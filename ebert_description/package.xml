<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ebert_description</name>
  <version>0.1.0</version>
  <description>URDF of the eBert quadruped, generated at build time from ebert_control's config/robot.yaml.</description>
  <maintainer email="ebert-dev@example.org">eBert developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <build_depend>python3-numpy</build_depend>
  <build_depend>python3-yaml</build_depend>

  <exec_depend>robot_state_publisher</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
