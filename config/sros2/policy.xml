<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 access control for the eBert stack (ros2 security, docs/security.md).
     Three enclaves, one per kind of process:
       /ebert/control  the control chain (ebert-up composed, or each chain node as a process):
                       the only one that may publish motor_commands and serve the bridge's
                       enable / lifecycle services
       /ebert/teleop   teleop and the Joy driver: may publish e_stop and joy and call the
                       controller's set_parameters
       /ebert/observer a laptop, Foxglove, RViz, a recorder: may subscribe, nothing else
     Topic and service names are relative to the root namespace; ~/ is the node's own.
     Every node also gets sros2's common node permissions (rosout, parameter events, its own
     parameter and type-description services, /clock): node.xml below comes from the sros2
     package of an apt-installed Jazzy. Untested here: the PyPI Fast DDS has no security. -->
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
    <enclave path="/ebert/control">
      <profiles>
        <profile ns="/" node="hardware_bridge">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>motor_states</topic>
            <topic>link_states</topic>
            <topic>imu/data_raw</topic>
            <topic>diagnostics</topic>
            <topic>clock</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>motor_commands</topic>
            <topic>e_stop</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/enable</service>
            <service>~/disable</service>
            <service>~/e_stop</service>
            <service>~/reset_e_stop</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
          </services>
        </profile>
        <profile ns="/" node="sea_torque">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joint_torques</topic>
            <topic>sea_power</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>motor_states</topic>
            <topic>link_states</topic>
          </topics>
        </profile>
        <profile ns="/" node="imu_fusion">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>imu/data</topic>
            <topic>trunk/twist</topic>
            <topic>trunk/pose</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>imu/data_raw</topic>
            <topic>link_states</topic>
          </topics>
        </profile>
        <profile ns="/" node="tau_z">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>mode_projection</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_torques</topic>
            <topic>trunk/twist</topic>
            <topic>controller_state</topic>
          </topics>
        </profile>
        <profile ns="/" node="controller">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>motor_commands</topic>
            <topic>control_signal</topic>
            <topic>controller_state</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>mode_projection</topic>
          </topics>
        </profile>
        <profile ns="/" node="state_publisher">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>robot_description</topic>
            <topic>joint_states</topic>
            <topic>tf</topic>
            <topic>tf_static</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>link_states</topic>
            <topic>joint_torques</topic>
            <topic>trunk/pose</topic>
          </topics>
        </profile>
        <profile ns="/" node="ebert_up">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>diagnostics</topic>
          </topics>
          <services request="ALLOW">
            <service>hardware_bridge/enable</service>
            <service>hardware_bridge/disable</service>
            <service>hardware_bridge/change_state</service>
            <service>hardware_bridge/get_state</service>
            <service>controller/set_parameters</service>
          </services>
        </profile>
        <profile ns="/" node="recorder">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/ebert/teleop">
      <profiles>
        <profile ns="/" node="teleop">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>e_stop</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy</topic>
            <topic>controller_state</topic>
          </topics>
          <services request="ALLOW">
            <service>controller/set_parameters</service>
          </services>
        </profile>
        <profile ns="/" node="joy_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy/set_feedback</topic>
          </topics>
        </profile>
        <profile ns="/" node="game_controller_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy/set_feedback</topic>
          </topics>
        </profile>
        <profile ns="/" node="joy_evdev">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/ebert/observer">
      <profiles>
        <profile ns="/" node="foxglove_bridge">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
        </profile>
        <profile ns="/" node="rviz">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
        </profile>
        <profile ns="/" node="rosbag2_recorder">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
