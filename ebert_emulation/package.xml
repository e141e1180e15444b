<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ebert_emulation</name>
  <version>0.1.0</version>
  <description>What stands in for eBert's hardware and what drives experiments on it: emulated CiA 402 drives (CANopen and EtherCAT), the sensor-board emulator, loopback and pty CAN buses, link-side plants, the loopback transport, commissioning rigs, simulated identification recordings and the benchmark harness (ebert-bench).</description>
  <maintainer email="ebert-dev@example.org">eBert developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ebert_control</exec_depend>
  <exec_depend>ebert_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
