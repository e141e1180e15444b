"""config/sros2/policy.xml (untested with DDS-Security here: the PyPI Fast DDS has none) is
what tools/sros2_policy.py writes from the nodes' source; only the control enclave publishes
motor_commands and serves the bridge's services; teleop may publish e_stop, deadman and cmd_vel
and set the controller's parameters; the observer only subscribes. A running graph (ebert-up
composed, with the gait node and the recorder, and teleop) uses nothing the policy does not
allow its node, and every rule of a node that runs there is used."""
import fnmatch
import importlib.util
import os
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from waiting import START, communicate, wait_for

REPO = Path(__file__).resolve().parent.parent
POLICY = REPO / "config" / "sros2" / "policy.xml"
TOOL = REPO / "tools" / "sros2_policy.py"


def _tool():
    spec = importlib.util.spec_from_file_location("sros2_policy", TOOL)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("sros2_policy", module)          # its dataclass looks its module up
    spec.loader.exec_module(module)
    return module


def _rules():
    root = ET.parse(POLICY).getroot()
    assert root.tag == "policy" and root.get("version") == "0.2.0"
    out = []                               # (enclave, node, kind, permission, name)
    for enclave in root.iter("enclave"):
        for profile in enclave.iter("profile"):
            assert profile.get("ns") == "/"
            for group in profile:
                if group.tag not in ("topics", "services"):
                    continue
                (permission, value), = group.attrib.items()
                assert value == "ALLOW"
                for item in group:
                    out.append((enclave.get("path"), profile.get("node"), group.tag, permission, item.text))
    return out


def test_the_policy_is_what_the_generator_writes():
    pytest.importorskip("rclpy")
    assert POLICY.read_text() == _tool().text(), "python tools/sros2_policy.py writes config/sros2/policy.xml"


def test_enclaves_and_what_each_may_do():
    rules = _rules()
    assert {r[0] for r in rules} == {"/ebert/control", "/ebert/teleop", "/ebert/observer"}
    assert [r[:2] for r in rules
            if r[3] == "publish" and r[4] == "motor_commands"] == [("/ebert/control", "controller")]

    def of(node, permission):
        return {r[4] for r in rules if r[1] == node and r[3] == permission}

    assert {"~/enable", "~/disable", "~/e_stop", "~/reset_e_stop", "~/reset_faults", "~/change_state",
            "~/get_state"} <= of("hardware_bridge", "reply")
    assert "controller/velocity_limit" in of("hardware_bridge", "subscribe")
    assert {"~/velocity_limit", "~/transition_event"} <= of("hardware_bridge", "publish")
    assert {"deadman", "hardware_bridge/velocity_limit", "mode_projection/info", "mode_projection"} \
        <= of("controller", "subscribe")
    servers = {(r[0], r[1]) for r in rules if r[3] == "reply" and r[4] != "~/get_type_description"}
    assert servers == {("/ebert/control", "hardware_bridge")}
    callers = {(r[0], r[1], r[4]) for r in rules if r[3] == "request"}
    assert ("/ebert/teleop", "teleop", "controller/set_parameters_atomically") in callers
    assert ("/ebert/control", "gait", "controller/set_parameters_atomically") in callers
    assert all(enclave == "/ebert/control" for enclave, _, name in callers if name.startswith("hardware_bridge/"))
    assert {name for enclave, _, name in callers if enclave == "/ebert/teleop"} == \
        {"controller/set_parameters_atomically"}
    teleop_pub = {r[4] for r in rules if r[0] == "/ebert/teleop" and r[3] == "publish"}
    assert teleop_pub == {"e_stop", "deadman", "cmd_vel", "joy", "diagnostics"}
    assert of("teleop", "subscribe") == {"joy", "controller_state"}
    observer = [r for r in rules if r[0] == "/ebert/observer"]
    assert observer and {r[3] for r in observer if r[2] == "topics"} == {"subscribe"}
    assert {r[4] for r in observer if r[2] == "services"} == {"~/get_type_description"}


def test_every_profile_includes_the_common_node_permissions():
    text = POLICY.read_text()
    profiles = text.count("<profile ")
    assert profiles == text.count('policies/common/node.xml" xpointer="xpointer(/profile/*)"/>') and profiles >= 10


# ---- the policy against a running graph ------------------------------------------------------

# profiles of nodes that do not run in the graph below, and why
NOT_RUNNING = {
    "joy_evdev": "needs a gamepad under /dev/input",
    "joy_node": "the joy package's", "game_controller_node": "the joy package's",
    "foxglove_bridge": "an observer", "rviz": "an observer", "rosbag2_recorder": "an observer",
}
# rules of running nodes that the graph below does not use, and why
NOT_USED_HERE = {
    ("ebert_up", "request", "controller/set_parameters"): "called for --excite and at Ctrl-C (operating_mode hold)",
    ("hardware_bridge", "publish", "clock"): "the physics' clock, with --plant sim only",
}
GRAPH_NODES = {"hardware_bridge", "sea_torque", "imu_fusion", "tau_z", "controller", "state_publisher", "gait",
               "recorder", "ebert_up", "teleop"}
KINDS = (("publish", "get_publisher_names_and_types_by_node"), ("subscribe", "get_subscriber_names_and_types_by_node"),
         ("reply", "get_service_names_and_types_by_node"), ("request", "get_client_names_and_types_by_node"))


def _qualified(node: str, name: str) -> str:
    """A policy name of a profile of namespace / as the graph names it."""
    if name.startswith("~/"):
        return f"/{node}/{name[2:]}"
    return name if name.startswith("/") else "/" + name


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """{node: {permission: set of fully qualified names}} of a running graph: ebert-up composed
    on the loopback fake with --cmd-vel (the gait node) and --record (the recorder), and
    teleop composed in this process (its own process on the robot, in /ebert/teleop)."""
    pytest.importorskip("rclpy")
    import rclpy
    from test_gait_node import write_map

    from ebert_control import config
    from ebert_control.bringup.graph import Graph, NodeSpec

    tmp = tmp_path_factory.mktemp("sros2_live")
    gaitmap, _ = write_map(tmp / "gaitmap.yaml")
    env = {**os.environ, config.override_variable("gaitmap"): str(gaitmap)}
    proc = subprocess.Popen([sys.executable, "-m", "ebert_control.cli.up", "--composed", "--cmd-vel", "0.02",
                             "--record", str(tmp / "bag")], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    rclpy.init()
    graph = Graph([NodeSpec("teleop")], executor="single").build()
    probe = rclpy.create_node("sros2_probe")
    graph.executor.add_node(probe)

    def nodes():
        return {n for n, ns in probe.get_node_names_and_namespaces() if ns == "/"}

    def up():
        # ebert-up publishes cmd_vel once the drives are enabled: by then every node is built
        return proc.poll() is not None or (GRAPH_NODES <= nodes() and any(
            t == "/cmd_vel" for t, _ in probe.get_publisher_names_and_types_by_node("ebert_up", "/")))

    out = {}
    try:
        wait_for(up, START, "ebert-up's nodes and its cmd_vel publisher", observe=nodes,
                 step=lambda: graph.executor.spin_once(timeout_sec=0.05))
        ended = proc.poll()
        for name, ns in [] if ended is not None else probe.get_node_names_and_namespaces():
            if name == probe.get_name() or name.startswith("_"):
                continue
            assert ns == "/", (name, ns)
            out[name] = {perm: {n for n, _ in getattr(probe, query)(name, ns)} for perm, query in KINDS}
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = communicate(proc, START, "ebert-up to end after SIGINT")
        graph.executor.remove_node(probe)
        probe.destroy_node()
        graph.close()
        rclpy.shutdown()
    # its status after Ctrl-C is the recorded run's summary (no oscillation here), not this test's
    assert ended is None, f"ebert-up ended (status {ended}): {err[-3000:]}"
    return out


@pytest.mark.ros_graph
def test_a_running_graph_uses_only_what_the_policy_allows_and_all_of_it(live):
    tool = _tool()
    rules = _rules()
    enclave_of = {r[1]: r[0] for r in rules}
    assert GRAPH_NODES <= live.keys(), GRAPH_NODES - live.keys()
    missing, unused = [], []                 # a node without a profile: everything it uses is missing
    for node, used in live.items():
        granted = {perm: [(_qualified(node, n), "include") for (_, p), names in tool.COMMON_INCLUDE.items()
                          if p == perm for n in names] for perm, _ in KINDS}
        granted["request"] += [(n, "include") for n, _ in granted["reply"]]    # parameters.xml: its own, both ways
        for _, _, _, perm, name in (r for r in rules if r[1] == node):
            granted[perm].append((_qualified(node, name), name))
        for perm, names in used.items():
            for name in sorted(names):
                if not any(fnmatch.fnmatchcase(name, pattern) for pattern, _ in granted[perm]):
                    missing.append(f"{node} {perm} {name}")
        for perm, patterns in granted.items():
            for pattern, rule in patterns:
                if rule == "include" or (node, perm, rule) in NOT_USED_HERE:
                    continue
                if not any(fnmatch.fnmatchcase(name, pattern) for name in used[perm]):
                    unused.append(f"{node} {perm} {rule}")
    assert not missing and not unused, ("used by the running graph, not allowed by the policy:\n  " +
                                        "\n  ".join(missing) + "\nallowed by the policy, not used by the "
                                        "running graph:\n  " + "\n  ".join(unused))
    assert enclave_of["teleop"] == "/ebert/teleop"
    assert {enclave_of[n] for n in GRAPH_NODES - {"teleop"}} == {"/ebert/control"}
    silent = {r[1] for r in rules} - live.keys()
    assert silent == NOT_RUNNING.keys(), silent ^ NOT_RUNNING.keys()
