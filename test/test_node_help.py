"""Nodes answer --help / -h with their parameters (defaults, units), topics and services and
exit 0 without creating anything (no bus opened, no bag written); the help lists what the
node, as constructed, declares; every node logs one 'up' line naming its connections;
start-up before the first input is 'starting', not a stale fault."""
import subprocess
import sys

import pytest
from waiting import START, communicate

pytest.importorskip("rclpy")

from ebert_control.bringup.graph import NODES
from ebert_control.nodes.node_help import help_text, interface, wants_help

COMMON = {"use_sim_time", "start_type_description_service", "cpu_affinity", "use_intra_process_comms"}


def node_class(name):
    import importlib

    module, cls = NODES[name]
    return getattr(importlib.import_module(module), cls)


def test_help_is_asked_before_ros_args_only():
    assert wants_help(["x", "--help"]) and wants_help(["x", "-h", "--ros-args", "-p", "a:=1"])
    assert not wants_help(["x", "--ros-args", "-p", "help:=-h"]) and not wants_help(["x"])


@pytest.mark.ros_graph                      # node processes (asked for --help only)
@pytest.mark.parametrize("name, argv", [
    ("hardware_bridge", ["--help", "--ros-args", "-p", "transport:=can"]),   # would open the CAN buses
    ("recorder", ["-h"]),                                                     # would write a bag in the cwd
])
def test_help_touches_nothing(name, argv, tmp_path):
    p = subprocess.run([sys.executable, "-m", NODES[name][0], *argv], capture_output=True, text=True, timeout=60,
                       cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert list(tmp_path.iterdir()) == []                                     # no bag, no file
    assert p.stdout.startswith(f"usage: {name} [--help] [--ros-args")
    assert "up:" not in p.stderr and "bridge up" not in p.stderr and "recording" not in p.stderr
    assert "parameters (name, default, unit and meaning):" in p.stdout


def test_help_lists_parameters_with_defaults_and_units_and_topics():
    text = help_text(node_class("sea_torque"), "sea_torque")
    assert "  max_age                  0.005    older inputs are stale; s; [0.0001, 1]" in text
    assert "  motor_states  sensor_msgs/msg/JointState  (1 kHz stream)" in text
    text = help_text(node_class("hardware_bridge"), "hardware_bridge")
    assert ("velocity_limit           (from the configuration)  motor velocity limiter (the controller's limit "
            "applies below it); rad/s; (0, 5]") in text
    assert "  ~/enable        std_srvs/srv/Trigger" in text and "/clock            rosgraph_msgs/msg/Clock" in text
    text = help_text(node_class("controller"), "controller")
    for line in ("  mode                     3                         active mode; [1, 6]",
                 "  eps_tau                  (from the configuration)  switching band on tau_z; N m; [0, 5]",
                 "  controller_config        ''                        controller YAML ('' = config/controller.yaml); "
                 "read-only"):
        assert line in text


@pytest.fixture(scope="module")
def ros():
    import rclpy

    rclpy.init()
    yield
    rclpy.shutdown()


@pytest.mark.ros_graph
@pytest.mark.parametrize("name", sorted(NODES))
def test_help_matches_the_node_as_constructed(name, ros, tmp_path):
    from rclpy.parameter import Parameter

    from ebert_control.nodes.affinity import apply_cpu_affinity
    from ebert_control.nodes.node_help import connections

    overrides = [Parameter("output", value=str(tmp_path / "bag"))] if name == "recorder" else []
    node = node_class(name)(parameter_overrides=overrides)
    try:
        apply_cpu_affinity(node)
        declared = {n for n in node._parameters if not n.startswith("qos_overrides.")} - COMMON
        info = interface(node_class(name))
        assert {p[0] for p in info.parameters} - COMMON == declared
        listed = {node.resolve_topic_name(t) for t, _, _ in info.publishes + info.subscribes if not t.startswith("<")}
        live = {e.topic_name for e in [*node.publishers, *node.subscriptions]} - {"/rosout", "/parameter_events"}
        if name != "recorder":                     # the recorder's subscriptions are its 'topics' parameter
            assert live <= listed, live - listed
        line = connections(node)
        assert all(t in line for t in live), (line, live)
    finally:
        if hasattr(node, "on_shutdown"):
            node.on_shutdown()
        node.destroy_node()


@pytest.mark.ros_graph
def test_startup_is_not_a_stale_fault(ros):
    from rclpy.node import Node

    from ebert_control.nodes.staleness import StaleReporter

    logs = []

    class Logger:
        def info(self, text):
            logs.append(("info", text))

        def warning(self, text):
            logs.append(("warning", text))

    node = Node("stale_probe")
    try:
        rep = StaleReporter(node, "probe", ("a", "b"))
        node.get_logger = lambda: Logger()
        for _ in range(50):                           # start-up: inputs not there yet
            rep.update(True, "a")
        assert logs == [("info", "starting: waiting for a")] and not rep.stale and rep.starting
        rep.update(False)
        assert logs[-1] == ("info", "inputs fresh: running") and not rep.starting
        rep.update(True, "b")                         # stale after running: a fault
        assert logs[-1][0] == "warning" and "input stale (b)" in logs[-1][1] and rep.stale
        rep2 = StaleReporter(node, "probe2", ("a",))
        rep2._started_at -= StaleReporter.STARTUP_GRACE + 1      # no input long after start: a fault too
        rep2.update(True, "a")
        rep2.update(True, "a")
        assert rep2.stale and logs[-1][0] == "warning"
    finally:
        node.destroy_node()


@pytest.mark.ros_graph
def test_a_node_process_logs_one_up_line_with_its_connections():
    import os
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", NODES["sea_torque"][0]], stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
    lines = []
    end = time.monotonic() + 60
    try:
        while time.monotonic() < end:
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            if "up:" in line:
                break
    finally:
        proc.send_signal(signal.SIGINT)
        rest = communicate(proc, START, "the node to end after SIGINT")[1]
    ups = [ln for ln in lines + rest.splitlines() if "[sea_torque]: up:" in ln]
    assert len(ups) == 1, lines
    assert ups[0].rstrip().endswith("up: subscribes /link_states, /motor_states; "
                                    "publishes /diagnostics, /joint_torques, /sea_power"), ups
    assert "stale" not in "".join(lines) + rest
