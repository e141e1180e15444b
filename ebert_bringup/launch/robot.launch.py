"""The robot: hardware_bridge on the real drives (transport:=can|ethercat) and every node.

  ros2 launch ebert_bringup robot.launch.py [transport:=can|ethercat|loopback] [plant:=...]
      [profile:=hardware] [posture:=standing] [mode:=3] [composed:=false] [record:=false]

composed:=true runs the control chain in one process with `ebert-up --composed`, whose nodes
hand the 1 kHz streams to each other directly (the only setup measured to answer every cycle
within the 1 ms period; the README's performance section); the recorder stays its own process.
The drives stay disabled until `ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger`.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description():
    a = {name: LaunchConfiguration(name)
         for name in ("transport", "plant", "profile", "posture", "mode", "composed", "record")}
    separate = UnlessCondition(a["composed"])
    mode = PythonExpression(["int('", a["mode"], "')"])
    sim_time = PythonExpression(["'", a["plant"], "' == 'sim' and '", a["transport"], "' == 'loopback'"])
    nodes = [
        Node(package="ebert_control", executable="hardware_bridge", output="screen", condition=separate,
             parameters=[{"transport": a["transport"], "plant": a["plant"]}]),
        Node(package="ebert_control", executable="sea_torque", condition=separate,
             parameters=[{"use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="imu_fusion", condition=separate,
             parameters=[{"use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="tau_z", condition=separate,
             parameters=[{"mode": mode, "posture": a["posture"], "use_sim_time": sim_time}]),
        Node(package="ebert_control", executable="controller", output="screen", condition=separate,
             parameters=[{"mode": mode, "posture": a["posture"], "profile": a["profile"], "use_sim_time": sim_time}]),
        ExecuteProcess(cmd=["ebert-up", "--composed", "--no-enable", "--transport", a["transport"],
                            "--plant", a["plant"], "--profile", a["profile"], "--posture", a["posture"],
                            "--mode", a["mode"]],
                       output="screen", condition=IfCondition(a["composed"])),
        Node(package="ebert_control", executable="recorder", condition=IfCondition(a["record"]),
             parameters=[{"use_sim_time": sim_time}]),
    ]
    return LaunchDescription([
        DeclareLaunchArgument("transport", default_value="can", description="can | ethercat | loopback"),
        DeclareLaunchArgument("plant", default_value="rigid", description="loopback plant: rigid | sim"),
        DeclareLaunchArgument("profile", default_value="hardware", description="sim | hardware"),
        DeclareLaunchArgument("posture", default_value="standing", description="standing | stepping"),
        DeclareLaunchArgument("mode", default_value="3", description="1..6"),
        DeclareLaunchArgument("composed", default_value="false", description="the chain in one process (ebert-up)"),
        DeclareLaunchArgument("record", default_value="false"),
    ] + nodes)
