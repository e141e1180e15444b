"""robot_state_publisher on the installed URDF (an apt-installed Jazzy): robot_description,
/tf_static for the fixed joints and /tf for the leg joints from joint_states.

  ros2 launch ebert_description description.launch.py [namespace:=] [use_sim_time:=false]

The venv has no robot_state_publisher: there ebert_control's state_publisher does the same
(its publish_model parameter, on by default).
"""
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    urdf = Path(get_package_share_directory("ebert_description")) / "urdf" / "ebert.urdf"
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the node"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="true: follow /clock"),
        Node(package="robot_state_publisher", executable="robot_state_publisher", output="screen",
             namespace=LaunchConfiguration("namespace"),
             parameters=[{"robot_description": ParameterValue(urdf.read_text(), value_type=str),
                          "use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}]),
    ])
