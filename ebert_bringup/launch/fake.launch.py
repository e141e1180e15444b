"""The stack on the loopback fake: hardware_bridge (emulated drives + plant) and every node.

  ros2 launch ebert_bringup fake.launch.py [plant:=rigid|sim] [profile:=sim|hardware]
      [posture:=standing|stepping] [mode:=1..6] [composed:=false] [record:=false]

composed:=true runs the same graph in one process with `ebert-up` (rclpy has no component
container for Python nodes). Parameters come from ebert_control's config/ YAML; the
arguments override the few that select a run.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, IncludeLaunchDescription
from launch.conditions import IfCondition, UnlessCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    args = [DeclareLaunchArgument("plant", default_value="rigid", description="rigid | sim"),
            DeclareLaunchArgument("profile", default_value="sim"),
            DeclareLaunchArgument("posture", default_value="standing"),
            DeclareLaunchArgument("mode", default_value="3"),
            DeclareLaunchArgument("composed", default_value="false"),
            DeclareLaunchArgument("record", default_value="false")]
    robot = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare("ebert_bringup"), "launch",
                                                            "robot.launch.py"])),
        launch_arguments={"transport": "loopback", "plant": LaunchConfiguration("plant"),
                          "profile": LaunchConfiguration("profile"), "posture": LaunchConfiguration("posture"),
                          "mode": LaunchConfiguration("mode"), "record": LaunchConfiguration("record")}.items(),
        condition=UnlessCondition(LaunchConfiguration("composed")))
    composed = ExecuteProcess(
        cmd=["ebert-up", "--composed", "--plant", LaunchConfiguration("plant"), "--profile",
             LaunchConfiguration("profile"), "--posture", LaunchConfiguration("posture"), "--mode",
             LaunchConfiguration("mode")],
        output="screen", condition=IfCondition(LaunchConfiguration("composed")))
    return LaunchDescription(args + [robot, composed])
