"""The gait node in a real rclpy graph with the controller node: cmd_vel -> selector -> the
controller's parameters (one atomic request), unsupported Twist fields reported, a missing
cmd_vel winds the gait down to a stop, and a stale map is refused at start."""
import time
from pathlib import Path

import pytest
import yaml
from waiting import EVENT, wait_for

pytest.importorskip("rclpy")
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from rclpy.parameter import Parameter

from ebert_control import config
from ebert_control.nodes.configuration import StartupError
from ebert_control.nodes.spinning import make_executor
from ebert_control.sim import gaitmap as gm
from ebert_control.sim.optimise import code_version, model_hash

pytestmark = pytest.mark.ros_graph

REPO = Path(__file__).resolve().parent.parent
OPTIMISED = REPO / "config" / "controller_optimised.yaml"


def write_map(path, speeds=(0.02, 0.06)):
    """A gait map file of mode 3 with two points (inputs of this test, not measurements)."""
    with config.use_file("controller", OPTIMISED):
        row, mh = gm.base_row(3), model_hash()
    data = {"source": {"generated_utc": "2026-01-01T00:00:00Z", "code_version": code_version(), "model_hash": mh,
                       "controller_config": "config/controller_optimised.yaml", "profile": "sim",
                       "excite_seconds": 0.3, "step_seconds": 1.0, "theta_hat_factors": [0.5, 1.0],
                       "step_scales": [1.0], "feet": "free", "ground": "test", "study": "test",
                       "cost_of_transport": "not measured"},
            "modes": {3: {"base": row, "points": [
                {"theta_hat": f * row["theta_hat"], "theta_hat_factor": f, "step_scale": 1.0, "velocity_mps": v,
                 "lateral_mps": 0.0, "yaw_rate_rps": 0.0, "upright": True}
                for f, v in zip((0.5, 1.0), speeds, strict=True)]}}}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, row


@pytest.fixture
def graph(tmp_path):
    from ebert_control.bringup.graph import Graph, NodeSpec

    path, row = write_map(tmp_path / "gaitmap.yaml")
    rclpy.init()
    graph = Graph([NodeSpec("controller", {"profile": "sim"}),
                   NodeSpec("gait", {"gaitmap": str(path), "cmd_vel_timeout": 0.3, "wind_s": 0.3, "decay_s": 0.2})],
                  executor="single").build()
    ex, ctl = graph.executor, graph.node("controller")
    probe = rclpy.create_node("gait_probe")
    diags = []
    probe.create_subscription(DiagnosticArray, "/diagnostics",
                              lambda m: diags.extend(s for s in m.status if s.name == "gait: selector"), 10)
    pub = probe.create_publisher(Twist, "cmd_vel", 10)
    ex.add_node(probe)
    yield ex, ctl, pub, diags, row
    ex.remove_node(probe)
    probe.destroy_node()
    graph.close()
    rclpy.shutdown()


def test_cmd_vel_drives_the_controller_through_the_selector(graph):
    ex, ctl, pub, diags, row = graph
    def p(name):
        return ctl.get_parameter(name).value
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.04, 0.2
    last = [0.0]

    def step():
        if time.monotonic() - last[0] > 0.05:
            pub.publish(twist)
            last[0] = time.monotonic()
        ex.spin_once(timeout_sec=0.005)

    wait_for(lambda: p("operating_mode") == "excite", EVENT, "the controller excited by the gait node", step=step,
             observe=lambda: (p("operating_mode"), p("mode"), diags[-1].message if diags else None))
    # 0.04 m/s is half-way between the two points: theta_hat half-way between theta_hat / 2 and theta_hat
    assert (p("mode"), p("posture")) == (3, "stepping")
    assert p("theta_hat") == pytest.approx(0.75 * row["theta_hat"], rel=1e-6)
    assert tuple(p("step")) == pytest.approx(tuple(v for pair in row["step"] for v in pair))
    wait_for(lambda: p("operating_mode") == "step", EVENT, "stepping after the map's 0.3 s of excitation", step=step,
             observe=lambda: p("operating_mode"))
    wait_for(lambda: diags and diags[-1].values[0].value == "stepping", EVENT, "the diagnostics saying stepping",
             step=step, observe=lambda: diags[-1].message if diags else None)
    d = {kv.key: kv.value for kv in diags[-1].values}
    assert d["unsupported"] == "angular.z" and "unsupported angular.z" in diags[-1].message
    assert float(d["expected_mps"]) == pytest.approx(0.04) and d["phase"] == "stepping"
    # no more cmd_vel: after cmd_vel_timeout the gait winds down (0.3 s) and the controller stops
    wait_for(lambda: p("operating_mode") in ("stop", "hold"), EVENT, "the controller stopped without cmd_vel",
             step=lambda: ex.spin_once(timeout_sec=0.005), observe=lambda: (p("operating_mode"), diags[-1].message))
    phases = [next(kv.value for kv in s.values if kv.key == "phase") for s in diags]
    assert "winding" in phases[phases.index("stepping"):]


def test_a_map_of_other_rows_is_refused_at_start(tmp_path):
    from ebert_control.nodes.gait import GaitNode

    path, _ = write_map(tmp_path / "gaitmap.yaml")
    data = yaml.safe_load(path.read_text())
    data["source"]["model_hash"] = "0000000000000000"
    path.write_text(yaml.safe_dump(data))
    rclpy.init()
    try:
        with pytest.raises(StartupError, match="regenerate it"):
            GaitNode(parameter_overrides=[Parameter("gaitmap", value=str(path))])
    finally:
        rclpy.shutdown()


def test_up_refuses_cmd_vel_without_a_current_map(tmp_path):
    import os
    import subprocess
    import sys

    path, _ = write_map(tmp_path / "gaitmap.yaml")
    data = yaml.safe_load(path.read_text())
    data["source"]["model_hash"] = "0000000000000000"
    path.write_text(yaml.safe_dump(data))
    env = {**os.environ, config.override_variable("gaitmap"): str(path)}
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--cmd-vel", "0.05", "--duration", "1"],
                       capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2 and "source.model_hash" in p.stderr and "regenerate it" in p.stderr, p.stderr[-2000:]
    assert "drives enabled" not in p.stderr
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--cmd-vel", "0.05", "--excite", "3"],
                       capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 2 and "--cmd-vel and --excite" in p.stderr, p.stderr[-2000:]


def test_teleop_left_stick_is_cmd_vel_while_the_deadman_is_held():
    from sensor_msgs.msg import Joy

    from ebert_control.nodes.teleop import TeleopNode

    def joy(lb, left_y):
        return Joy(axes=[0.0, left_y, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0], buttons=[0, 0, 0, 0, int(lb), 0, 0, 0, 0, 0, 0])

    rclpy.init()
    try:
        ex = make_executor("single")
        teleop = TeleopNode()
        probe = rclpy.create_node("teleop_cmd_vel_probe")
        got = []
        probe.create_subscription(Twist, "cmd_vel", lambda m: got.append(m), 10)
        pub = probe.create_publisher(Joy, "joy", 10)
        for n in (teleop, probe):
            ex.add_node(n)
        drive = teleop.mapping.drive
        cases = [(True, 1.0, drive.max_speed), (True, 0.55, drive.max_speed * (0.55 - drive.deadzone)
                                                        / (1 - drive.deadzone)),
                 (True, 0.05, 0.0), (False, 1.0, 0.0), (True, -1.0, -drive.max_speed)]
        for lb, y, want in cases:
            n0 = len(got)
            pub.publish(joy(lb, y))
            wait_for(lambda n0=n0: len(got) > n0, EVENT, f"cmd_vel for LB={lb} stick={y}",
                     step=lambda: ex.spin_once(timeout_sec=0.005))
            m = got[-1]
            assert m.linear.x == pytest.approx(want) and (m.linear.y, m.angular.z) == (0.0, 0.0), (lb, y)
        for n in (teleop, probe):
            ex.remove_node(n)
            n.destroy_node()
    finally:
        rclpy.shutdown()
