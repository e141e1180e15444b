"""The stack on the loopback fake: hardware_bridge (emulated drives + plant) and every node.

  ros2 launch ebert_bringup fake.launch.py [plant:=rigid|sim] [profile:=sim|hardware]
      [posture:=standing|stepping] [mode:=1..6] [composed:=false] [record:=false]
      [use_sim_time:=auto] [namespace:=] [params_file:=FILE] [robot_state_publisher:=true]

robot.launch.py with transport:=loopback: the same nodes, parameters and arguments.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {
    "plant": ("rigid", "rigid | sim"),
    "profile": ("sim", "sim | hardware"),
    "posture": ("standing", "standing | stepping"),
    "mode": ("3", "1..6"),
    "composed": ("false", "the graph in one process (ebert-up --composed)"),
    "record": ("false", "also run the recorder"),
    "use_sim_time": ("auto", "true | false | auto (true with the sim plant)"),
    "namespace": ("", "namespace of every node"),
    "params_file": ("", "ros__parameters file for the nodes ('' = the defaults alone)"),
    "robot_state_publisher": ("true", "separate processes: robot_state_publisher draws the legs"),
}


def generate_launch_description():
    robot = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare("ebert_bringup"), "launch",
                                                            "robot.launch.py"])),
        launch_arguments={"transport": "loopback", **{name: LaunchConfiguration(name) for name in ARGUMENTS}}.items())
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()] + [robot])
