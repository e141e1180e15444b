"""Teleop and controller as nodes (composed in this process, real rclpy graph): the deadman
the controller enforces, the atomic step request, bad Joy input, retried requests, launch-time
parameters, and the velocity limit reaching the bridge."""
import math
import subprocess
import sys
import time

import pytest
from waiting import EVENT, wait_for

pytest.importorskip("rclpy")
import rclpy
from ebert_msgs.msg import ControllerState
from rclpy.parameter import Parameter
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool

from ebert_control.bringup.graph import Graph, NodeSpec
from ebert_control.nodes.streams import LATCHED_QOS

pytestmark = pytest.mark.ros_graph

A, B, X, Y, LB = 0, 1, 2, 3, 4


def joy(buttons=(), axes=None):
    b = [0] * 11
    for i in buttons:
        b[i] = 1
    return Joy(axes=[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0] if axes is None else axes, buttons=b)


class Rig:
    """The nodes under test in one Graph (added by each test), and a probe node."""

    def __init__(self):
        rclpy.init()
        self.graph = Graph([], executor="single").build()
        self.ex = self.graph.executor
        self.probe = rclpy.create_node("teleop_probe")
        self.ex.add_node(self.probe)
        self.pub_joy = self.probe.create_publisher(Joy, "joy", 10)
        self.pub_deadman = self.probe.create_publisher(Bool, "deadman", 10)
        self.states = []
        self.deadman = []
        self.probe.create_subscription(ControllerState, "controller_state", self.states.append, LATCHED_QOS)
        self.probe.create_subscription(Bool, "deadman", lambda m: self.deadman.append(m.data), 10)

    def add(self, cls, **params):
        return self.graph.add(NodeSpec(cls.__name__, params, factory=cls))

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.005)

    def wait(self, cond, what, timeout=EVENT):
        wait_for(cond, timeout, what, step=lambda: self.ex.spin_once(timeout_sec=0.005),
                 observe=lambda: f"last controller_state: {self.states[-1] if self.states else None}")

    def close(self):
        self.ex.remove_node(self.probe)
        self.graph.close()
        self.probe.destroy_node()
        rclpy.shutdown()


@pytest.fixture
def graph():
    g = Rig()
    yield g
    g.close()


def _controller(graph, **params):
    from ebert_control.nodes.controller import ControllerNode

    return graph.add(ControllerNode, **{"profile": "hardware", **params})


def _teleop(graph, **params):
    from ebert_control.nodes.teleop import TeleopNode

    return graph.add(TeleopNode, **params)


def op(node):
    return node.get_parameter("operating_mode").value


def test_deadman_released_before_the_state_arrives_stops_the_controller(graph):
    """Press LB+A and release LB at once (before controller_state tells of the excitation):
    the controller must not be left exciting."""
    ctl = _controller(graph)
    tel = _teleop(graph)
    graph.wait(lambda: tel.client.service_is_ready(), "the controller's parameter service")
    graph.pub_joy.publish(joy([LB]))
    graph.pub_joy.publish(joy([LB, A]))
    graph.pub_joy.publish(joy([]))
    graph.wait(lambda: any(r[0] == {"operating_mode": "stop"} for r in tel.results) and not tel.pending,
               "the release's stop answered")
    graph.spin(0.1)
    assert op(ctl) in ("stop", "hold") and ctl.core.op.name in ("STOP", "HOLD")
    graph.wait(lambda: op(ctl) == "hold", "hold after the stop")
    assert ctl.deadman_required                                 # the hardware profile's default


def test_the_controller_enforces_the_deadman_whatever_sent_the_command(graph):
    ctl = _controller(graph, joy_timeout=0.3)
    # a parameter set without a held deadman is refused (ros2 param set /controller operating_mode excite)
    res = ctl.set_parameters([Parameter("operating_mode", value="excite")])[0]
    assert not res.successful and "deadman" in res.reason and op(ctl) == "hold"
    graph.pub_deadman.publish(Bool(data=True))
    graph.wait(lambda: ctl.deadman_held(), "the deadman seen")
    res = ctl.set_parameters([Parameter("operating_mode", value="excite")])[0]
    assert res.successful, res.reason
    assert ctl.core.op.name == "EXCITE"
    last_deadman = ctl._deadman_at
    # no more deadman messages: STOP once joy_timeout has passed since the last one (never before;
    # how soon after is the 10 ms check's timing, not asserted), then HOLD, shown
    graph.wait(lambda: ctl.core.op.name != "EXCITE", "the controller to stop")
    assert time.monotonic() - last_deadman >= 0.3
    assert op(ctl) in ("stop", "hold")
    graph.wait(lambda: op(ctl) == "hold" and ctl.core.op.name == "HOLD", "hold shown in the parameter")
    # an explicit release stops at once
    graph.pub_deadman.publish(Bool(data=True))
    graph.wait(lambda: ctl.deadman_held(), "the deadman seen")
    assert ctl.set_parameters([Parameter("operating_mode", value="ramp")])[0].successful
    graph.pub_deadman.publish(Bool(data=False))
    graph.wait(lambda: ctl.core.op.name in ("STOP", "HOLD"), "the stop on release", timeout=0.2)


def test_deadman_not_required_on_the_sim_profile_and_read_only(graph):
    ctl = _controller(graph, profile="sim")
    assert not ctl.deadman_required
    assert ctl.set_parameters([Parameter("operating_mode", value="excite")])[0].successful
    res = ctl.set_parameters([Parameter("deadman_required", value=True)])[0]
    assert not res.successful
    res = ctl.set_parameters([Parameter("profile", value="hardware")])[0]
    assert not res.successful and "requires the deadman" in res.reason


def test_step_button_is_one_atomic_request(graph):
    """operating_mode=step needs posture=stepping: sent one at a time, the first is refused."""
    ctl = _controller(graph)
    tel = _teleop(graph)
    graph.wait(lambda: tel.client.service_is_ready(), "the controller's parameter service")
    graph.pub_joy.publish(joy([LB]))
    graph.pub_joy.publish(joy([LB, B]))
    graph.wait(lambda: tel.results, "the answer to the step request")
    assert tel.results[-1] == ({"operating_mode": "step", "posture": "stepping"}, True, "")
    assert op(ctl) == "step" and ctl.get_parameter("posture").value == "stepping"
    assert ctl.core.op.name == "STEP"


@pytest.mark.parametrize("axes", [[math.nan] * 8, [math.inf] * 8, [0.0] * 3, None])
def test_bad_joy_is_a_release_and_the_node_lives(graph, axes):
    ctl = _controller(graph)
    tel = _teleop(graph)
    graph.wait(lambda: tel.client.service_is_ready(), "the controller's parameter service")
    graph.pub_joy.publish(joy([LB]))
    graph.wait(lambda: graph.deadman and graph.deadman[-1], "deadman held")
    bad = joy([LB, A], axes=axes) if axes is not None else Joy(axes=[0.0] * 8, buttons=[0, 0, 1])
    graph.pub_joy.publish(bad)
    graph.wait(lambda: graph.deadman and not graph.deadman[-1], "the bad Joy taken as a release")
    assert tel.mapper.bad_inputs == 1 and op(ctl) in ("stop", "hold")
    graph.pub_joy.publish(joy([LB]))                         # and the next good one works
    graph.pub_joy.publish(joy([LB, X]))
    graph.wait(lambda: op(ctl) == "ramp", "the ramp request after the bad input")


def test_requests_are_retried_until_the_controller_answers(graph):
    tel = _teleop(graph, retry_period=0.05)
    graph.pub_joy.publish(joy([LB]))
    graph.pub_joy.publish(joy([LB], axes=[0.0] * 6 + [-1.0, 0.0]))      # d-pad right: next mode
    graph.wait(lambda: tel.pending and tel.pending[0].attempts >= 2, "attempts while no controller is up")
    ctl = _controller(graph)
    graph.wait(lambda: tel.results, "the answer to the retried mode change", timeout=10)
    assert tel.results[-1] == ({"mode": 4}, True, "") and not tel.pending
    assert ctl.get_parameter("mode").value == 4


def test_joy_timeout_does_not_latch(graph):
    """No Joy: the teleop asks for hold whenever the controller moves, not only once."""
    ctl = _controller(graph, profile="sim")
    tel = _teleop(graph)
    graph.wait(lambda: tel.client.service_is_ready(), "the controller's parameter service")
    for _ in range(2):
        assert ctl.set_parameters([Parameter("operating_mode", value="excite")])[0].successful
        graph.wait(lambda: op(ctl) == "hold", "hold requested on the Joy time-out", timeout=3.0)
        graph.wait(lambda: graph.states and graph.states[-1].operating_mode == 0, "hold in controller_state")


def test_launch_time_parameters_are_validated_and_applied(graph):
    ctl = _controller(graph, profile="sim", theta_hat=0.07, stop_rate=0.3, input_timeout=0.05,
                      operating_mode="excite", tau_eq="model")
    p = ctl.core.params
    assert (p.theta_hat, p.stop_rate, p.input_timeout, p.operating_mode) == (0.07, 0.3, 0.05, "excite")
    assert ctl.core.switching.state.name == "KICK"


@pytest.mark.parametrize("param,value,needle", [
    ("velocity_limit", "9.0", "parameter velocity_limit: value 9.0 is above the maximum 5.0 rad/s"),
    ("theta_hat", "-0.1", "parameter theta_hat: value -0.1 is below the minimum 0.0 rad"),
    ("posture", "sitting", "parameter posture: value 'sitting' is not one of ['standing', 'stepping']"),
    ("operating_mode", "excite", "needs the deadman held"),
    ("tau_eq", "guess", "parameter tau_eq: value 'guess' is not one of ['model', 'measured']"),
])
def test_launch_time_refusal_exits_2_with_the_reason(param, value, needle):
    proc = subprocess.run([sys.executable, "-m", "ebert_control.nodes.controller", "--ros-args",
                           "-p", "profile:=hardware", "-p", f"{param}:={value}"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr, proc.stderr


def test_velocity_limit_reaches_the_bridge_and_the_state_reports_the_one_in_force(graph):
    from ebert_control.nodes.hardware_bridge import HardwareBridgeNode

    bridge = graph.add(HardwareBridgeNode)
    ctl = _controller(graph, profile="sim")
    limiter = bridge.bridge.limiter
    graph.wait(lambda: limiter.velocity_limit == 1.0, "the controller's 1 rad/s in the bridge")
    assert ctl.set_parameters([Parameter("velocity_limit", value=3.5)])[0].successful
    graph.wait(lambda: limiter.velocity_limit == 3.5, "3.5 rad/s in the bridge")
    graph.wait(lambda: graph.states and graph.states[-1].velocity_limit == 3.5, "3.5 in controller_state")
    # the bridge's own cap below the controller's: the cap is in force, and reported
    assert bridge.set_parameters([Parameter("velocity_limit", value=2.0)])[0].successful
    assert limiter.velocity_limit == 2.0
    graph.wait(lambda: graph.states and graph.states[-1].velocity_limit == 2.0, "2.0 in controller_state")
    # a locomotion row's 5 rad/s (the table's maximum) is in force behind a 5 rad/s cap
    assert bridge.set_parameters([Parameter("velocity_limit", value=5.0)])[0].successful
    assert ctl.set_parameters([Parameter("velocity_limit", value=5.0)])[0].successful
    graph.wait(lambda: limiter.velocity_limit == 5.0, "5 rad/s in the bridge")


def test_controller_holds_while_tau_z_projects_on_another_posture_or_w(graph):
    import json

    import numpy as np
    from ebert_msgs.msg import ModeProjection
    from std_msgs.msg import String

    from ebert_control.nodes.streams import STREAM_QOS

    ctl = _controller(graph, profile="sim")
    pub_info = graph.probe.create_publisher(String, "mode_projection/info", LATCHED_QOS)
    pub_proj = graph.probe.create_publisher(ModeProjection, "mode_projection", STREAM_QOS)
    w = np.asarray(ctl.core.w, dtype=float)

    def feed_until(cond, what):
        def feed():
            msg = ModeProjection(mode=3, tau_z=0.0, xd_b=0.0, stale=False)
            msg.header.stamp = graph.probe.get_clock().now().to_msg()
            pub_proj.publish(msg)
            graph.spin(0.003)
        wait_for(cond, EVENT, what, step=feed, observe=lambda: f"hold reason {ctl._hold_reason!r}")

    feed_until(lambda: not ctl._stale_reported, "fresh input without any info (mode checked only)")
    pub_info.publish(String(data=json.dumps({"mode": 3, "posture": "stepping", "w": w.tolist()})))
    feed_until(lambda: ctl._stale_reported and "at stepping" in ctl._hold_reason, "the posture mismatch")
    pub_info.publish(String(data=json.dumps({"mode": 3, "posture": "standing", "w": (w * 1.01).tolist()})))
    feed_until(lambda: "differs from the controller's" in ctl._hold_reason, "the w mismatch")
    pub_info.publish(String(data=json.dumps({"mode": 3, "posture": "standing", "w": w.tolist()})))
    feed_until(lambda: not ctl._stale_reported, "input accepted with the matching projection")
    # the real tau_z node announces what it projects on
    from ebert_control.nodes.tau_z import TauZNode

    graph.add(TauZNode, mode=3, posture="standing")
    feed_until(lambda: ctl._projection is not None and ctl._projection.get("posture") == "standing"
               and not ctl._projection_block, "tau_z's info to match")
