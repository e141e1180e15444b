"""Every custom message survives a publish/subscribe round trip through rclpy."""
import pytest
from waiting import START, wait_for

pytest.importorskip("rclpy")
import rclpy
from ebert_msgs.msg import ControllerState, ControlSignal, ModeProjection, SeaPower

pytestmark = pytest.mark.ros_graph


def _samples():
    cs = ControlSignal(mode=3, tau_z=-0.125, xd_b=0.031, armed=True, fired=False, theta_z=-0.05,
                       step_bits=[True, False, False, True])
    cs.header.stamp.sec, cs.header.stamp.nanosec, cs.header.frame_id = 12, 345, "base_link"
    st = ControllerState(operating_mode=ControllerState.RAMP, switch_state=ControllerState.ARMED, mode=6,
                         posture="stepping", profile="hardware", theta_hat=0.02, theta_hat_target=0.1,
                         eps_tau=0.05, velocity_limit=5.0, input_stale=True, hold_reason="tau_z stale")
    mp = ModeProjection(mode=2, tau_z=0.5, xd_b=-0.25, stale=True)
    sp = SeaPower(motor_power=1.5, link_power=-2.25, stale=False)
    return [cs, st, mp, sp]


def _fields(msg):
    return {name: getattr(msg, name) for name in msg.get_fields_and_field_types()}


def test_custom_messages_round_trip():
    rclpy.init()
    try:
        node = rclpy.create_node("msg_round_trip")
        received = {}
        pubs = []
        for msg in _samples():
            topic = "rt_" + type(msg).__name__.lower()
            node.create_subscription(type(msg), topic, lambda m, t=topic: received.setdefault(t, m), 10)
            pubs.append((node.create_publisher(type(msg), topic, 10), msg, topic))

        def publish_and_spin():
            for pub, msg, _ in pubs:
                pub.publish(msg)
            rclpy.spin_once(node, timeout_sec=0.05)

        wait_for(lambda: len(received) == len(pubs), START, "a message on every topic",
                 observe=lambda: sorted(received), step=publish_and_spin)
        for _, msg, topic in pubs:
            got = received[topic]
            assert _fields(got) == _fields(msg)
        assert received["rt_controlsignal"].step_bits == [True, False, False, True]
        assert received["rt_controllerstate"].operating_mode == 3
        node.destroy_node()
    finally:
        rclpy.shutdown()
