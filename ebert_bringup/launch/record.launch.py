"""Record the stack's topics to rosbag2 (MCAP) with the recorder node.

  ros2 launch ebert_bringup record.launch.py [output:=PATH] [split_size_mb:=0.0]
      [use_sim_time:=false] [namespace:=] [params_file:=FILE]
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    a = {n: LaunchConfiguration(n) for n in ("output", "split_size_mb", "use_sim_time", "namespace", "params_file")}
    defaults = PathJoinSubstitution([FindPackageShare("ebert_control"), "config", "ros", "recorder.yaml"])
    return LaunchDescription([
        DeclareLaunchArgument("output", default_value="", description="bag path ('' = runs/<time>)"),
        DeclareLaunchArgument("split_size_mb", default_value="0.0", description="MB per bag, 0 = no split"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="true: stamps follow /clock"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        DeclareLaunchArgument("params_file", default_value="", description="ros__parameters file ('' = defaults)"),
        Node(package="ebert_control", executable="recorder", output="screen", namespace=a["namespace"],
             parameters=[defaults, PythonExpression(["'", a["params_file"], "' or '", defaults, "'"]),
                         {"output": a["output"],
                          "split_size_mb": ParameterValue(a["split_size_mb"], value_type=float),
                          "use_sim_time": ParameterValue(a["use_sim_time"], value_type=bool)}]),
    ])
