"""hardware_bridge as a lifecycle node on the loopback fake, in this process:
unconfigured -> configure (buses open, drives configured and disabled) -> inactive ->
activate (refused with the reason while the e-stop is latched) -> active -> deactivate
(the stop sequence) -> inactive -> cleanup (buses let go) -> unconfigured; a fault in the
bridge deactivates the node; the ~/enable alias is the activate transition."""
import pytest
from waiting import EVENT, wait_for

pytest.importorskip("rclpy")
import rclpy
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from ebert_control.bridge.core import BridgeState
from ebert_control.drives.cia402 import State
from ebert_control.nodes.spinning import make_executor

pytestmark = pytest.mark.ros_graph

SUCCESS = TransitionCallbackReturn.SUCCESS


@pytest.fixture
def node():
    from ebert_control.nodes.hardware_bridge import HardwareBridgeNode

    rclpy.init()
    n = HardwareBridgeNode(parameter_overrides=[Parameter("configure_at_start", value=False)])
    ex = make_executor("single")
    ex.add_node(n)
    n.ex = ex
    yield n
    n.on_shutdown()
    ex.remove_node(n)
    n.destroy_node()
    rclpy.shutdown()


def spin_until(node, cond, what):
    def seen():
        b = node.bridge
        return (f"lifecycle {node.lifecycle_state()}, bridge {b.state.value if b else None}, "
                f"cause {b.cause if b else ''!r}")
    wait_for(cond, EVENT, what, observe=seen, step=lambda: node.ex.spin_once(timeout_sec=0.005))


def test_lifecycle_transitions_drive_the_bridge(node):
    assert node.lifecycle_state() == "unconfigured" and node.bridge is None
    assert node.enable() == (False, "cannot enable while unconfigured")
    assert node.trigger_configure() == SUCCESS
    assert node.lifecycle_state() == "inactive" and node.bridge.state is BridgeState.DISABLED
    spin_until(node, lambda: node.bridge.sensors.have_sample and node.bridge.sensors.link_valid, "first sensor sample")
    assert all(s is State.SWITCH_ON_DISABLED for s in node.bridge.transport.states())
    node.bridge.e_stop("e-stop (test)")
    assert node.trigger_activate() != SUCCESS                    # refused, with the reason
    assert node.lifecycle_state() == "inactive" and "e-stop latched" in node._refusal
    ok, why = node.enable()
    assert not ok and "e-stop latched" in why
    assert node.bridge.reset_e_stop()[0]
    assert node.trigger_activate() == SUCCESS
    spin_until(node, lambda: node.bridge.state is BridgeState.ACTIVE, "drives enabled")
    assert node.lifecycle_state() == "active"
    assert node.trigger_deactivate() == SUCCESS
    spin_until(node, lambda: node.bridge.state is BridgeState.DISABLED, "stop sequence")
    assert all(s is State.SWITCH_ON_DISABLED for s in node.bridge.transport.states())
    transport = node.bridge.transport
    assert node.trigger_cleanup() == SUCCESS
    assert node.lifecycle_state() == "unconfigured" and node.bridge is None
    assert node._last_bridge._closed and all(getattr(b, "_closed", True) for b in transport.buses)
    assert node.trigger_configure() == SUCCESS                   # configurable again
    assert node.lifecycle_state() == "inactive"


def test_a_fault_in_the_bridge_deactivates_the_node(node):
    assert node.trigger_configure() == SUCCESS
    spin_until(node, lambda: node.bridge.sensors.have_sample and node.bridge.sensors.link_valid, "first sensor sample")
    assert node.enable()[0]
    spin_until(node, lambda: node.bridge.state is BridgeState.ACTIVE, "drives enabled")
    node.bridge.transport.emulator.inject_fault(4, 0x2310)
    spin_until(node, lambda: node.lifecycle_state() == "inactive", "deactivated by the fault")
    assert "fl_hip" in node.bridge.cause
    spin_until(node, lambda: node.bridge.state is BridgeState.DISABLED, "stop sequence")
    ok, why = node.enable()
    assert not ok and "fl_hip" in why and "reset_faults" in why


def test_lifecycle_and_alias_services_answer(node):
    assert node.trigger_configure() == SUCCESS
    client = rclpy.create_node("lifecycle_client")
    node.ex.add_node(client)
    try:
        def call(srv_type, name, req):
            cli = client.create_client(srv_type, name)
            assert cli.wait_for_service(timeout_sec=10), name
            fut = cli.call_async(req)
            spin_until(node, fut.done, f"{name} answer")
            return fut.result()

        assert call(GetState, "hardware_bridge/get_state", GetState.Request()).current_state.label == "inactive"
        spin_until(node, lambda: node.bridge.sensors.have_sample and node.bridge.sensors.link_valid,
                   "first sensor sample")
        assert call(Trigger, "hardware_bridge/enable", Trigger.Request()).success
        assert node.lifecycle_state() == "active"
        req = ChangeState.Request()
        req.transition.label = "deactivate"
        assert call(ChangeState, "hardware_bridge/change_state", req).success
        assert node.lifecycle_state() == "inactive"
        r = call(Trigger, "hardware_bridge/reset_faults", Trigger.Request())
        assert r.message                                          # answers (refused while stopping, or no fault)
    finally:
        node.ex.remove_node(client)
        client.destroy_node()


def test_an_exception_in_activate_is_a_refusal_that_names_it(node, monkeypatch):
    assert node.trigger_configure() == SUCCESS
    spin_until(node, lambda: node.bridge.sensors.have_sample and node.bridge.sensors.link_valid, "first sensor sample")

    def broken():
        raise ZeroDivisionError("an enable check divided by zero")
    monkeypatch.setattr(node.bridge, "request_enable", broken)
    ok, why = node.enable()
    assert not ok and "ZeroDivisionError" in why and "divided by zero" in why, why
    assert node.lifecycle_state() == "inactive"                 # configured still, nothing enabled
    assert node.bridge.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in node.bridge.transport.states())


def _commands(node, stamp_ns, n=30):
    """n motor commands at the standing posture, stamped stamp_ns(k) (0: unstamped)."""
    import numpy as np
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    theta0 = node.robot.theta0("standing")
    for k in range(n):
        ns = stamp_ns(k)
        msg = JointState(position=(np.asarray(theta0) + 0.001).tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        node._on_command(serialize_message(msg))


def test_commands_stamped_ahead_of_the_clock_or_stale_are_refused_and_counted(node):
    assert node.trigger_configure() == SUCCESS
    c = node.bridge.counters
    now = node._now()
    _commands(node, lambda k: now + 3600 * 1_000_000_000)          # an hour ahead
    assert c.commands_rejected == 30 and c.commands_accepted == 0
    assert "ahead of the bridge's clock" in node._last_reject
    _commands(node, lambda k: node._now() - 10 * 1_000_000_000)    # ten seconds old
    assert c.commands_rejected == 60 and c.commands_accepted == 0
    assert "old (command_timeout" in node._last_reject
    _commands(node, lambda k: node._now())                          # this cycle's
    _commands(node, lambda k: 0)                                    # unstamped
    assert c.commands_accepted == 60 and c.commands_rejected == 60


def test_only_the_controllers_velocity_limit_counts(node):
    """A second publisher on controller/velocity_limit cannot raise the limit in force."""
    from std_msgs.msg import Float64

    from ebert_control.nodes.streams import LATCHED_QOS

    assert node.trigger_configure() == SUCCESS
    controller = rclpy.create_node("controller")
    other = rclpy.create_node("some_tool")
    in_force = []
    probe = rclpy.create_node("limit_probe")
    probe.create_subscription(Float64, "hardware_bridge/velocity_limit", lambda m: in_force.append(m.data),
                              LATCHED_QOS)
    for n in (controller, other, probe):
        node.ex.add_node(n)
    try:
        pub_c = controller.create_publisher(Float64, "controller/velocity_limit", LATCHED_QOS)
        pub_c.publish(Float64(data=0.5))
        spin_until(node, lambda: node.bridge.limiter.velocity_limit == 0.5, "the controller's limit in force")
        pub_o = other.create_publisher(Float64, "controller/velocity_limit", LATCHED_QOS)
        spin_until(node, lambda: node.count_publishers("/controller/velocity_limit") == 2,
                   "the other publisher in the graph")
        pub_o.publish(Float64(data=5.0))
        spin_until(node, lambda: getattr(node, "velocity_limit_foreign", 0) >= 1
                   or node.bridge.limiter.velocity_limit != 0.5, "the other publisher's value")
        for _ in range(50):
            node.ex.spin_once(timeout_sec=0.002)
        assert node.bridge.limiter.velocity_limit == 0.5 and in_force[-1] == 0.5, in_force
        assert node._foreign_limit_publishers() == ["/some_tool"]
        pub_o.publish(Float64(data=0.2))                            # lowering is always taken
        spin_until(node, lambda: node.bridge.limiter.velocity_limit == 0.2, "the lower limit in force")
    finally:
        for n in (controller, other, probe):
            node.ex.remove_node(n)
            n.destroy_node()


def test_refused_command_stamps_are_logged_once_per_kind_not_once_per_command(node, monkeypatch):
    assert node.trigger_configure() == SUCCESS
    warnings = []
    logger = node.get_logger()
    monkeypatch.setattr(node, "get_logger", lambda: type("L", (), {
        "warning": lambda self, text: warnings.append(text), "info": logger.info, "error": logger.error})())
    now = node._now()
    _commands(node, lambda k: now + 3600 * 1_000_000_000 + k * 1_000_000)    # each an hour and k ms ahead
    _commands(node, lambda k: node._now() - 10 * 1_000_000_000 - k * 1_000_000)
    refusals = [w for w in warnings if "motor command rejected" in w]
    assert len(refusals) == 2, refusals
    assert node.command_stamps.ahead == 30 and node.command_stamps.behind == 30
