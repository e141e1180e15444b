"""The robot: hardware_bridge on the real drives (transport:=can|ethercat) and every node.

  ros2 launch ebert_bringup robot.launch.py [transport:=can|ethercat|loopback] [plant:=...]
      [profile:=hardware] [posture:=standing] [mode:=3] [record:=false]

The drives stay disabled until `ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger`.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    a = {name: LaunchConfiguration(name) for name in ("transport", "plant", "profile", "posture", "mode", "record")}
    mode = PythonExpression(["int('", a["mode"], "')"])
    sim_time = PythonExpression(["'", a["plant"], "' == 'sim' and '", a["transport"], "' == 'loopback'"])
    nodes = [
        Node(package="ebert_control", executable="hardware_bridge", output="screen",
             parameters=[{"transport": a["transport"], "plant": a["plant"]}]),
        Node(package="ebert_control", executable="sea_torque", parameters=[{"use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="imu_fusion", parameters=[{"use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="tau_z",
             parameters=[{"mode": mode, "posture": a["posture"], "use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="controller", output="screen",
             parameters=[{"mode": mode, "posture": a["posture"], "profile": a["profile"], "use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="recorder", condition=IfCondition(a["record"]),
             parameters=[{"use_sim_time": sim_time}]),
    ]
    return LaunchDescription([
        DeclareLaunchArgument("transport", default_value="can", description="can | ethercat | loopback"),
        DeclareLaunchArgument("plant", default_value="rigid", description="loopback plant: rigid | sim"),
        DeclareLaunchArgument("profile", default_value="hardware", description="sim | hardware"),
        DeclareLaunchArgument("posture", default_value="standing", description="standing | stepping"),
        DeclareLaunchArgument("mode", default_value="3", description="1..6"),
        DeclareLaunchArgument("record", default_value="false"),
    ] + nodes)
