<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 access control for the eBert stack (ros2 security, docs/security.md), written by
     tools/sros2_policy.py from what the nodes declare in their source (nodes/node_help.py, as
     their -help and docs/interfaces.md): edit the nodes, not this file, and run
     `python tools/sros2_policy.py` (a test checks it, and compares it with a running graph).
     Three enclaves, one per kind of process:
       /ebert/control  the control chain (ebert-up composed, or each chain node as a process):
                       the only one that may publish motor_commands and serve the bridge's
                       enable / reset / lifecycle services
       /ebert/teleop   teleop and the Joy drivers: e_stop, deadman, cmd_vel, joy, and the
                       controller's set_parameters_atomically
       /ebert/observer a laptop, Foxglove, RViz, a recorder: may subscribe, nothing else
     Topic and service names are relative to the root namespace; ~/ is the node's own.
     Every profile includes sros2's common node permissions (rosout, parameter events, its own
     parameter services, /clock; node.xml below comes from the sros2 package of an apt-installed
     Jazzy) and names ~/get_type_description, which every Jazzy node serves. Untested here: the
     PyPI Fast DDS has no security. -->
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
    <enclave path="/ebert/control">
      <profiles>
        <!-- ebert_control.nodes.hardware_bridge.HardwareBridgeNode -->
        <profile ns="/" node="hardware_bridge">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>~/velocity_limit</topic>
            <topic>motor_states</topic>
            <topic>link_states</topic>
            <topic>imu/data_raw</topic>
            <topic>diagnostics</topic>
            <topic>clock</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>controller/velocity_limit</topic>
            <topic>motor_commands</topic>
            <topic>e_stop</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/enable</service>
            <service>~/disable</service>
            <service>~/e_stop</service>
            <service>~/reset_e_stop</service>
            <service>~/reset_faults</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.sea_torque.SeaTorqueNode -->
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
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.imu_fusion.ImuFusionNode -->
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
            <topic>control_signal</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.tau_z.TauZNode -->
        <profile ns="/" node="tau_z">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>mode_projection/info</topic>
            <topic>mode_projection</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joint_torques</topic>
            <topic>trunk/twist</topic>
            <topic>controller_state</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.controller.ControllerNode -->
        <profile ns="/" node="controller">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>motor_commands</topic>
            <topic>control_signal</topic>
            <topic>controller_state</topic>
            <topic>~/velocity_limit</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>mode_projection</topic>
            <topic>deadman</topic>
            <topic>hardware_bridge/velocity_limit</topic>
            <topic>mode_projection/info</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.recorder.RecorderNode -->
        <profile ns="/" node="recorder">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>motor_states</topic>
            <topic>link_states</topic>
            <topic>motor_commands</topic>
            <topic>joint_torques</topic>
            <topic>imu/data_raw</topic>
            <topic>imu/data</topic>
            <topic>trunk/twist</topic>
            <topic>trunk/pose</topic>
            <topic>sea_power</topic>
            <topic>mode_projection</topic>
            <topic>control_signal</topic>
            <topic>controller_state</topic>
            <topic>diagnostics</topic>
            <topic>tf</topic>
            <topic>tf_static</topic>
            <topic>robot_description</topic>
            <topic>joint_states</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.state_publisher.StatePublisherNode -->
        <profile ns="/" node="state_publisher">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joint_states</topic>
            <topic>tf</topic>
            <topic>robot_description</topic>
            <topic>tf_static</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>link_states</topic>
            <topic>joint_torques</topic>
            <topic>trunk/pose</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.gait.GaitNode -->
        <profile ns="/" node="gait">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>cmd_vel</topic>
            <topic>controller_state</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
          <services request="ALLOW">
            <service>controller/set_parameters_atomically</service>
          </services>
        </profile>
        <!-- ebert_control.cli.up (the client node of ebert-up) -->
        <profile ns="/" node="ebert_up">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>cmd_vel</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>diagnostics</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
          <services request="ALLOW">
            <service>hardware_bridge/enable</service>
            <service>controller/set_parameters</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/ebert/teleop">
      <profiles>
        <!-- ebert_control.nodes.teleop.TeleopNode -->
        <profile ns="/" node="teleop">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>e_stop</topic>
            <topic>deadman</topic>
            <topic>cmd_vel</topic>
            <topic>diagnostics</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy</topic>
            <topic>controller_state</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
          <services request="ALLOW">
            <service>controller/set_parameters_atomically</service>
          </services>
        </profile>
        <!-- ebert_control.nodes.joy_evdev.JoyEvdevNode -->
        <profile ns="/" node="joy_evdev">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- the joy package's driver -->
        <profile ns="/" node="joy_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy/set_feedback</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- the joy package's SDL game-controller driver -->
        <profile ns="/" node="game_controller_node">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW">
            <topic>joy</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>joy/set_feedback</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/ebert/observer">
      <profiles>
        <!-- a laptop: subscribes, publishes and calls nothing -->
        <profile ns="/" node="foxglove_bridge">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- a laptop: subscribes, publishes and calls nothing -->
        <profile ns="/" node="rviz">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
        <!-- ros2 bag record on a laptop: subscribes only -->
        <profile ns="/" node="rosbag2_recorder">
          <xi:include href="/opt/ros/jazzy/share/sros2/policies/common/node.xml" xpointer="xpointer(/profile/*)"/>
          <topics subscribe="ALLOW">
            <topic>*</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
