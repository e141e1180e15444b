"""Record the stack's topics to rosbag2 (MCAP) with the recorder node."""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("output", default_value="", description="bag path ('' = runs/<time>)"),
        DeclareLaunchArgument("split_size_mb", default_value="0.0"),
        Node(package="ebert_control", executable="recorder", output="screen",
             parameters=[{"output": LaunchConfiguration("output"),
                          "split_size_mb": LaunchConfiguration("split_size_mb")}]),
    ])
