"""Gamepad tuning: the `joy` driver (or joy_evdev with use_evdev:=true) and the teleop node."""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    evdev = LaunchConfiguration("use_evdev")
    return LaunchDescription([
        DeclareLaunchArgument("use_evdev", default_value="false", description="joy_evdev instead of the joy driver"),
        DeclareLaunchArgument("device", default_value="", description="joy_evdev device ('' = first gamepad)"),
        Node(package="joy", executable="joy_node", condition=UnlessCondition(evdev),
             parameters=[{"autorepeat_rate": 20.0}]),
        Node(package="ebert_control", executable="joy_evdev", condition=IfCondition(evdev),
             parameters=[{"device": LaunchConfiguration("device")}]),
        Node(package="ebert_control", executable="teleop", output="screen"),
    ])
