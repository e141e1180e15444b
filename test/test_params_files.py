"""Standard parameter files: config/ros/<node>.yaml are the nodes' defaults, every node takes
`--ros-args --params-file FILE`, and a bad file (unknown node or key, wrong type, out of
range) is refused naming file, node, key and reason, exit 2; sections for other nodes are
skipped, as ROS nodes skip them."""
import subprocess
import sys
from pathlib import Path

import pytest

from ebert_control import params, ros_params
from ebert_control.schema import ConfigError

rclpy = pytest.importorskip("rclpy")

REPO = Path(__file__).resolve().parent.parent
DEFAULTS = REPO / "config" / "ros"
# declared, defaulting to a config file's value (the defaults file leaves them out on purpose)
FROM_CONFIG = {node: {n for n, p in ps.items() if p.from_config} for node, ps in params.NODES.items()}


def _write(tmp_path, text, name="params.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_every_node_has_a_defaults_file_that_passes_the_checks():
    assert sorted(p.stem for p in DEFAULTS.glob("*.yaml")) == sorted(ros_params.NODES)
    files = ros_params.ParameterFiles(sorted(DEFAULTS.glob("*.yaml")))
    for path in DEFAULTS.glob("*.yaml"):
        assert list(ros_params.read(path)) == [path.stem]
    assert files.files


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    yield
    rclpy.shutdown()


def _node(name, tmp_path):
    from ebert_control.bringup.graph import NodeSpec

    params = {"output": str(tmp_path / "bag")} if name == "recorder" else {}
    return NodeSpec(name, params).create()


@pytest.mark.ros_graph
@pytest.mark.parametrize("name", [n for n in ros_params.NODES if n != "joy_evdev"])   # joy_evdev needs a gamepad
def test_defaults_files_are_what_the_nodes_declare(ros, name, tmp_path):
    node = _node(name, tmp_path)
    try:
        declared = set(node.list_parameters([], 0).names)
        file_values = ros_params.defaults(name)
        for key, value in file_values.items():
            if name == "recorder" and key == "output":
                continue                                   # the test gives the recorder a path
            got = node.get_parameter(key).value
            got = list(got) if isinstance(got, (list, tuple)) or type(got).__name__ == "array" else got
            assert got == value and type(got) is type(value), f"{name}.{key}: node {got!r}, config/ros {value!r}"
        own = {k for k in declared if not k.startswith(ros_params.QOS_PREFIX)} - set(ros_params.COMMON)
        missing = own - set(file_values) - FROM_CONFIG.get(name, set())
        assert not missing, f"config/ros/{name}.yaml lacks {sorted(missing)}"
    finally:
        if hasattr(node, "on_shutdown"):
            node.on_shutdown()
        node.destroy_node()


@pytest.mark.parametrize("text,needle", [
    ("ebert:\n  controller:\n    ros__parameters:\n      mode: 9\n", "node 'ebert/controller': key 'mode'"),
    ("/ebert/*:\n  ros__parameters:\n    max_age: 2.0\n", "node '/ebert/*': key 'max_age'"),
    ("controller:\n  mode: 3\n", "node 'controller': expected exactly one key, ros__parameters"),
    ("controller:\n  ros__parameters:\n    mode: 7\n", "node 'controller': key 'mode': value 7 is above the maximum 6"),
    ("controller:\n  ros__parameters:\n    posture: sitting\n", "key 'posture': value 'sitting' is not one of"),
    ("controller:\n  ros__parameters:\n    velocity_limit: 9.0\n",
     "key 'velocity_limit': value 9.0 is above the maximum 5.0 rad/s"),
    ("imu_fusion:\n  ros__parameters:\n    kp: 2\n", "key 'kp': expected a double (the default is 2.0), got integer 2"),
    ("/**:\n  ros__parameters:\n    use_sim_time: true\ntau_z:\n  ros__parameters:\n    follow_controller: 1\n",
     "node 'tau_z': key 'follow_controller': expected a bool"),
    ("- controller\n", "expected a mapping of node names"),
    ("controller: [\n", "not valid YAML"),
])
def test_bad_files_are_refused_with_file_node_key_and_reason(tmp_path, text, needle):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        ros_params.ParameterFiles([path])
    assert str(path) in str(exc.value) and needle in str(exc.value), str(exc.value)


@pytest.mark.ros_graph
def test_a_file_applies_and_an_undeclared_key_is_refused(ros, tmp_path):
    from ebert_control.nodes.configuration import StartupError, checked_parameter_files, create_checked
    from ebert_control.nodes.sea_torque import SeaTorqueNode

    good = _write(tmp_path, "/**:\n  ros__parameters:\n    use_sim_time: false\n"
                            "sea_torque:\n  ros__parameters:\n    max_age: 0.002\n", "good.yaml")
    args = ["--ros-args", "--params-file", str(good)]
    node = create_checked(lambda: SeaTorqueNode(cli_args=args), checked_parameter_files(args))
    assert node.get_parameter("max_age").value == 0.002
    node.destroy_node()
    bad = _write(tmp_path, "sea_torque:\n  ros__parameters:\n    max_agee: 0.002\n", "bad.yaml")
    args = ["--ros-args", "--params-file", str(bad)]
    with pytest.raises(StartupError) as exc:
        create_checked(lambda: SeaTorqueNode(cli_args=args), checked_parameter_files(args))
    assert f"{bad}: node 'sea_torque': key 'max_agee': unknown parameter (declared: max_age, robot_config" \
        in str(exc.value)


def test_node_and_ebert_up_exit_2_on_a_bad_file(tmp_path):
    bad = _write(tmp_path, "state_publisher:\n  ros__parameters:\n    rate: 5000.0\n")
    proc = subprocess.run([sys.executable, "-m", "ebert_control.nodes.state_publisher", "--ros-args", "--params-file",
                           str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert f"{bad}: node 'state_publisher': key 'rate': value 5000.0 is above the maximum 1000.0 Hz" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--params-file", str(bad), "--duration", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "key 'rate'" in proc.stderr and str(bad) in proc.stderr


def test_params_files_found_only_inside_ros_args():
    assert ros_params.files_from_args(["x", "--params-file", "a", "--ros-args", "-p", "k:=1", "--params-file", "b",
                                       "--", "--params-file", "c", "--ros-args", "--params-file", "d"]) == ["b", "d"]


# a robot-wide file (params_file:=): sections for nodes not of this stack, one nested as rcl
# allows, a wildcard, and sections of ours
ROBOT_WIDE = """\
/**:
  ros__parameters:
    use_sim_time: false
robot_state_publisher:
  ros__parameters:
    publish_frequency: 50.0
    frame_prefix: ""
joy_node:
  ros__parameters:
    device_id: 0
    deadzone: 0.05
/perception:
  camera_driver:
    ros__parameters:
      fps: 30
      exposure: {auto: true}
sea_torque:
  ros__parameters:
    max_age: 0.003
"""


def test_sections_for_other_nodes_are_skipped(tmp_path):
    path = _write(tmp_path, ROBOT_WIDE)
    files = ros_params.ParameterFiles([path])
    assert sorted(s for _, s in files.ignored) == ["/perception/camera_driver", "joy_node", "robot_state_publisher"]
    assert ros_params.read(path) == {"/**": {"use_sim_time": False}, "sea_torque": {"max_age": 0.003}}
    assert [s for _, s, _ in files.sections_for("sea_torque")] == ["sea_torque"]
    nested = _write(tmp_path, "ebert:\n  controller:\n    ros__parameters:\n      mode: 4\n", "nested.yaml")
    files = ros_params.ParameterFiles([nested])
    assert [(s, p) for _, s, p in files.sections_for("controller", "/ebert")] == [("ebert/controller", {"mode": 4})]
    assert list(files.sections_for("controller", "/")) == []


@pytest.mark.ros_graph
def test_a_robot_wide_file_starts_our_node_and_its_own_unknown_key_is_refused(ros, tmp_path):
    from ebert_control.nodes.configuration import StartupError, checked_parameter_files, create_checked
    from ebert_control.nodes.sea_torque import SeaTorqueNode

    path = _write(tmp_path, ROBOT_WIDE)
    args = ["--ros-args", "--params-file", str(path)]
    node = create_checked(lambda: SeaTorqueNode(cli_args=args), checked_parameter_files(args))
    try:
        assert node.get_parameter("max_age").value == 0.003           # its own section applied by rclpy
        assert not node.has_parameter("publish_frequency")
    finally:
        node.destroy_node()
    bad = _write(tmp_path, ROBOT_WIDE + "    max_agee: 0.002\n", "bad.yaml")
    with pytest.raises(ConfigError) as exc:
        ros_params.ParameterFiles([bad])
    assert f"{bad}: node 'sea_torque': key 'max_agee': unknown parameter" in str(exc.value)
    args = ["--ros-args", "--params-file", str(bad)]
    with pytest.raises(StartupError) as exc:
        create_checked(lambda: SeaTorqueNode(cli_args=args), checked_parameter_files(args))
    assert "key 'max_agee'" in str(exc.value)


def test_ebert_up_refuses_a_robot_wide_file_only_for_its_own_sections(tmp_path):
    bad = _write(tmp_path, ROBOT_WIDE.replace("max_age: 0.003", "max_age: 5.0"))
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--params-file", str(bad), "--duration", "1"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert f"{bad}: node 'sea_torque': key 'max_age': value 5.0 is above the maximum" in proc.stderr
    assert "robot_state_publisher" not in proc.stderr and "joy_node" not in proc.stderr
