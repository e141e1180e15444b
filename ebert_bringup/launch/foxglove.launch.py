"""The live view: the graph's topics served to Foxglove over its WebSocket protocol by the
foxglove node (ebert_control/nodes/foxglove_bridge.py, the foxglove-sdk package).

  ros2 launch ebert_bringup foxglove.launch.py [host:=127.0.0.1] [port:=8765]
      [stream_rate_hz:=30.0] [use_sim_time:=false] [namespace:=]

host 127.0.0.1 serves this machine only; on the robot give the address the laptop reaches
(or 0.0.0.0), then connect Foxglove to ws://<robot>:8765 and open config/foxglove/ebert.json.
As its own process it subscribes to a 1 kHz stream only while a client watches it.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    a = {n: LaunchConfiguration(n) for n in ("host", "port", "stream_rate_hz", "use_sim_time", "namespace")}
    return LaunchDescription([
        DeclareLaunchArgument("host", default_value="127.0.0.1", description="address the server binds"),
        DeclareLaunchArgument("port", default_value="8765", description="WebSocket port (0: any free)"),
        DeclareLaunchArgument("stream_rate_hz", default_value="30.0", description="rate of the 1 kHz streams, Hz"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="true: stamps follow /clock"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        Node(package="ebert_control", executable="foxglove", output="screen", namespace=a["namespace"],
             parameters=[{"host": a["host"], "port": ParameterValue(a["port"], value_type=int),
                          "stream_rate_hz": ParameterValue(a["stream_rate_hz"], value_type=float),
                          "use_sim_time": ParameterValue(a["use_sim_time"], value_type=bool)}]),
    ])
