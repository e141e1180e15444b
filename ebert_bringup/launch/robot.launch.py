"""The robot: hardware_bridge on the real drives (transport:=can|ethercat) and every node.

  ros2 launch ebert_bringup robot.launch.py [transport:=can|ethercat|loopback] [plant:=rigid|sim]
      [profile:=hardware] [posture:=standing] [mode:=3] [composed:=false] [record:=false]
      [use_sim_time:=auto] [namespace:=] [params_file:=FILE] [robot_state_publisher:=true]

Parameters: each node's defaults from ebert_control's config/ros/<node>.yaml, then
params_file (a ros__parameters file with sections for any of the nodes), then the arguments
above. use_sim_time:=auto follows /clock when the loopback runs the sim plant (the bridge
publishes it).

composed:=true runs the graph in one process with the installed `ebert-up --composed
--no-enable` (rclpy has no component container for Python nodes; its nodes hand the 1 kHz
streams to each other directly, the only setup measured to answer every cycle within the
1 ms period), state_publisher included; the recorder stays its own process. Otherwise each
node is its own process and robot_state_publisher (robot_state_publisher:=true, ebert_description's
URDF) publishes robot_description and the leg transforms from joint_states, with
state_publisher adding odom -> base_link; robot_state_publisher:=false leaves all of it to
state_publisher. The drives stay disabled until
`ros2 service call /hardware_bridge/enable std_srvs/srv/Trigger`.

When the hardware bridge exits (no drive answers, an unrecoverable fault; composed: the
ebert-up process) the whole launch shuts down: the graph is nothing without it. The
bridge's own message is on the console (output screen), followed by one line naming the
process and its exit status.
"""
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    IncludeLaunchDescription,
    LogInfo,
    RegisterEventHandler,
)
from launch.conditions import IfCondition, UnlessCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackagePrefix, FindPackageShare

ARGUMENTS = {
    "transport": ("can", "can | ethercat | loopback"),
    "plant": ("rigid", "loopback plant: rigid | sim"),
    "profile": ("hardware", "sim | hardware"),
    "posture": ("standing", "standing | stepping"),
    "mode": ("3", "1..6"),
    "composed": ("false", "the graph in one process (ebert-up --composed)"),
    "record": ("false", "also run the recorder"),
    "use_sim_time": ("auto", "true | false | auto (true with the loopback's sim plant)"),
    "namespace": ("", "namespace of every node"),
    "params_file": ("", "ros__parameters file for the nodes ('' = the defaults alone)"),
    "robot_state_publisher": ("true", "separate processes: robot_state_publisher draws the legs"),
}


def shutdown_when_exits(action, who: str):
    """The launch ends when `action`'s process ends, whatever its status."""
    def on_exit(event, _context):
        why = f"{who} exited (status {event.returncode}): shutting the launch down"
        return [LogInfo(msg=why), EmitEvent(event=Shutdown(reason=why))]

    return RegisterEventHandler(OnProcessExit(target_action=action, on_exit=on_exit))


def generate_launch_description():
    a = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    separate = UnlessCondition(a["composed"])
    mode = PythonExpression(["int('", a["mode"], "')"])
    sim_time = PythonExpression(["'", a["use_sim_time"], "' == 'true' or ('", a["use_sim_time"], "' == 'auto' and '",
                                 a["plant"], "' == 'sim' and '", a["transport"], "' == 'loopback')"])
    rsp = PythonExpression(["'", a["composed"], "' != 'true' and '", a["robot_state_publisher"], "' == 'true'"])

    def files(node):
        """The node's defaults, then params_file when given (the later file wins)."""
        defaults = PathJoinSubstitution([FindPackageShare("ebert_control"), "config", "ros", f"{node}.yaml"])
        return [defaults, PythonExpression(["'", a["params_file"], "' or '", defaults, "'"])]

    def node(name, extra=None, **kwargs):
        return Node(package="ebert_control", executable=name, namespace=a["namespace"], condition=separate,
                    parameters=files(name) + [{"use_sim_time": sim_time, **(extra or {})}], **kwargs)

    ebert_up = PathJoinSubstitution([FindPackagePrefix("ebert_control"), "lib", "ebert_control", "ebert-up"])
    up = [ebert_up, "--composed", "--no-enable", "--transport", a["transport"], "--plant", a["plant"],
          "--profile", a["profile"], "--posture", a["posture"], "--mode", a["mode"], "--namespace", a["namespace"]]
    has_file = PythonExpression(["'", a["params_file"], "' != ''"])
    composed = [
        ExecuteProcess(cmd=up, output="screen",
                       condition=IfCondition(PythonExpression(["'", a["composed"], "' == 'true' and not ", has_file]))),
        ExecuteProcess(cmd=up + ["--params-file", a["params_file"]], output="screen",
                       condition=IfCondition(PythonExpression(["'", a["composed"], "' == 'true' and ", has_file]))),
    ]
    bridge = node("hardware_bridge", {"transport": a["transport"], "plant": a["plant"]}, output="screen")
    handlers = [shutdown_when_exits(bridge, "hardware_bridge")] + \
        [shutdown_when_exits(up_process, "ebert-up (the composed graph)") for up_process in composed]
    nodes = [
        bridge,
        node("sea_torque"),
        node("imu_fusion"),
        node("tau_z", {"mode": mode, "posture": a["posture"]}),
        node("controller", {"mode": mode, "posture": a["posture"], "profile": a["profile"]}, output="screen"),
        node("state_publisher", {"publish_model": PythonExpression(["not (", rsp, ")"])}),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare("ebert_description"), "launch",
                                                                "description.launch.py"])),
            launch_arguments={"namespace": a["namespace"], "use_sim_time": sim_time}.items(),
            condition=IfCondition(rsp)),
        Node(package="ebert_control", executable="recorder", namespace=a["namespace"],
             condition=IfCondition(a["record"]), parameters=files("recorder") + [{"use_sim_time": sim_time}]),
    ]
    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()] + handlers + composed + nodes)
