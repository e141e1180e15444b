"""Gamepad tuning: a Joy driver and the teleop node.

  ros2 launch ebert_bringup teleop.launch.py [joy_driver:=joy_node|game_controller_node|joy_evdev]
      [joy_layout:=joy_node|game_controller_node] [device:=] [namespace:=] [params_file:=FILE]

joy_driver picks the Joy publisher: Jazzy's `joy` package (joy_node: SDL joystick API;
game_controller_node: SDL game-controller API) or this stack's joy_evdev (python-evdev, for
machines without the joy package). joy_layout tells teleop and joy_evdev which layout the
Joy messages have: config/teleop/<layout>.yaml (which F710 switch position each is for is
said there); with a joy package driver it must name that driver.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    a = {n: LaunchConfiguration(n) for n in ("joy_driver", "joy_layout", "device", "namespace", "params_file")}

    def files(node):
        defaults = PathJoinSubstitution([FindPackageShare("ebert_control"), "config", "ros", f"{node}.yaml"])
        return [defaults, PythonExpression(["'", a["params_file"], "' or '", defaults, "'"])]

    def driver(name):
        return IfCondition(PythonExpression(["'", a["joy_driver"], f"' == '{name}'"]))

    return LaunchDescription([
        DeclareLaunchArgument("joy_driver", default_value="joy_node",
                              description="joy_node | game_controller_node (joy package) | joy_evdev"),
        DeclareLaunchArgument("joy_layout", default_value="joy_node",
                              description="layout of the Joy messages: joy_node | game_controller_node"),
        DeclareLaunchArgument("device", default_value="", description="joy_evdev device ('' = first gamepad)"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the nodes"),
        DeclareLaunchArgument("params_file", default_value="", description="ros__parameters file ('' = defaults)"),
        Node(package="joy", executable="joy_node", namespace=a["namespace"], condition=driver("joy_node"),
             parameters=[{"autorepeat_rate": 20.0}]),
        Node(package="joy", executable="game_controller_node", namespace=a["namespace"],
             condition=driver("game_controller_node"), parameters=[{"autorepeat_rate": 20.0}]),
        Node(package="ebert_control", executable="joy_evdev", namespace=a["namespace"], condition=driver("joy_evdev"),
             parameters=files("joy_evdev") + [{"device": a["device"], "layout": a["joy_layout"]}]),
        Node(package="ebert_control", executable="teleop", output="screen", namespace=a["namespace"],
             parameters=files("teleop") + [{"joy_layout": a["joy_layout"]}]),
    ])
