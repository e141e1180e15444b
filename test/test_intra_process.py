"""In-process delivery of the 1 kHz streams (nodes/streams.py): synchronous and once to the
process's own stream subscribers, DDS only for subscribers outside them, DDS copies dropped,
other processes' publishers still heard, and nothing left behind by a destroyed node."""
import pytest
from waiting import EVENT, START, wait_for

pytest.importorskip("rclpy")
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ebert_control.nodes.spinning import make_executor, spin_for
from ebert_control.nodes.streams import STREAM_QOS, StreamNode, stream_publisher, stream_subscription
from ebert_control.robot import N_JOINTS

pytestmark = pytest.mark.ros_graph


def payload(i: int) -> bytes:
    """A serialized JointState. Serialize once and compare that object: the CDR padding after
    a string is not cleared, so two serializations of one message may differ in those bytes."""
    m = JointState()
    m.header.stamp.sec = i
    m.position = [float(i)] * N_JOINTS
    return serialize_message(m)


class Counting:
    """Stands in for the rclpy publisher: counts what goes out over DDS."""

    def __init__(self, pub):
        self.pub, self.sent = pub, 0

    def publish(self, data):
        self.sent += 1
        self.pub.publish(data)

    def get_subscription_count(self):
        return self.pub.get_subscription_count()


@pytest.fixture
def graph():
    rclpy.init()
    ex = make_executor("events")
    made = []

    def node(name, intra=True, cls=StreamNode):
        n = cls(name, parameter_overrides=[] if intra is None else [Parameter("use_intra_process_comms", value=intra)])
        ex.add_node(n)
        made.append(n)
        return n

    yield node, ex
    for n in made:
        ex.remove_node(n)
        n.destroy_node()
    rclpy.shutdown()


def local_pair(node):
    """A stream publisher in one node, a stream subscription in another, both in-process; the
    publisher counts what it sends over DDS. (publisher, list of payloads received)."""
    a, b = node("pub_a"), node("sub_b")
    got = []
    stream_subscription(b, JointState, "js", got.append)
    pub = stream_publisher(a, JointState, "js")
    pub.pub = Counting(pub.pub)
    return pub, got


def matched(ex, what, publisher, subscriptions=None, readers=1):
    """Spin until the publisher sees `readers` DDS readers and each subscription a writer."""
    wait_for(lambda: publisher.get_subscription_count() >= readers
             and all(s.get_publisher_count() >= 1 for s in subscriptions or []), START, what,
             observe=lambda: (publisher.get_subscription_count(),
                              [s.get_publisher_count() for s in subscriptions or []]),
             step=lambda: spin_for(ex, 0.02))


def test_delivered_synchronously_and_not_over_dds_when_only_local(graph):
    node, ex = graph
    pub, got = local_pair(node)
    matched(ex, "the local subscriber's DDS reader matched (it must not count as one outside)", pub.pub)
    sent = [payload(i) for i in range(5)]
    for data in sent:
        pub.publish(data)
        assert got[-1] is data                # inside publish(), before any spinning
    spin_for(ex, 0.3)                         # a window for copies that must not come
    assert got == sent
    assert pub.pub.sent == 0                  # no reader outside the process's stream subscribers


def test_outside_subscriber_gets_dds_and_local_subscriber_gets_each_message_once(graph):
    node, ex = graph
    a, b, probe = node("pub_a"), node("sub_b"), node("probe", intra=False, cls=rclpy.node.Node)
    got, seen = [], []
    local = stream_subscription(b, JointState, "js", got.append)
    outside = probe.create_subscription(JointState, "js", seen.append, STREAM_QOS, raw=True)
    pub = stream_publisher(a, JointState, "js")
    pub.pub = Counting(pub.pub)
    matched(ex, "both DDS readers matched", pub.pub, [local, outside], readers=2)
    sent = [payload(i) for i in range(20)]
    for data in sent:
        pub.publish(data)
        spin_for(ex, 0.01)                    # the DDS copies come back between publishes
    wait_for(lambda: len(seen) >= 20, EVENT, "20 messages at the outside subscriber", observe=lambda: len(seen),
             step=lambda: spin_for(ex, 0.02))
    spin_for(ex, 0.3)                         # a window for copies that must not come
    assert pub.pub.sent == 20
    assert seen == sent
    assert got == sent                        # the DDS copies were dropped


def test_other_publishers_still_reach_an_in_process_subscriber(graph):
    node, ex = graph
    b, other = node("sub_b"), node("other", intra=False)
    got = []
    sub = stream_subscription(b, JointState, "js", got.append)
    pub = stream_publisher(other, JointState, "js")       # in-process delivery off: a DDS publisher
    matched(ex, "the subscriber matched", pub.pub, [sub])
    data = payload(7)
    pub.publish(data)
    assert got == []
    wait_for(lambda: got, EVENT, "the message over DDS", step=lambda: spin_for(ex, 0.02))
    spin_for(ex, 0.3)                         # a window for copies that must not come
    assert got == [data]


def test_off_by_default(graph):
    node, ex = graph
    a = node("pub_a")
    b = node("plain", intra=None)
    got = []
    sub = stream_subscription(b, JointState, "js", got.append)
    assert b.get_parameter("use_intra_process_comms").value is False
    pub = stream_publisher(a, JointState, "js")
    matched(ex, "the subscriber matched", pub.pub, [sub])
    data = payload(1)
    pub.publish(data)
    assert got == []                          # not in-process: it comes over DDS, as to any subscriber
    wait_for(lambda: got, EVENT, "the message over DDS", step=lambda: spin_for(ex, 0.02))
    spin_for(ex, 0.3)                         # a window for copies that must not come
    assert got == [data]


def test_a_destroyed_node_is_no_longer_called(graph):
    node, ex = graph
    a = node("pub_a")
    b = StreamNode("sub_b", parameter_overrides=[Parameter("use_intra_process_comms", value=True)])
    got = []
    stream_subscription(b, JointState, "js", got.append)
    pub = stream_publisher(a, JointState, "js")
    pub.publish(payload(1))
    assert len(got) == 1
    b.destroy_node()
    pub.publish(payload(2))
    assert len(got) == 1


def test_message_objects_reach_in_process_subscribers_serialized(graph):
    node, _ = graph
    pub, got = local_pair(node)
    m = JointState()
    m.position = [1.0] * N_JOINTS
    pub.publish(m)
    assert len(got) == 1 and isinstance(got[0], bytes)
    assert deserialize_message(got[0], JointState) == m


def test_exception_in_an_in_process_subscriber_is_caught_at_delivery_and_reported_once(graph, capfd):
    """A subscriber that raises does not unwind the publisher (the bridge's cycle runs the
    whole composed chain inside its publish); later subscribers still get the message; the
    failure is reported once with the subscribing node's name."""
    node, _ = graph
    a, bad, good = node("pub_a"), node("broken_node"), node("sub_c")
    got, calls = [], []

    def raises(data):
        calls.append(data)
        raise ZeroDivisionError("division by zero in a downstream law")

    stream_subscription(bad, JointState, "js", raises)
    stream_subscription(good, JointState, "js", got.append)
    pub = stream_publisher(a, JointState, "js")
    sent = [payload(i) for i in range(5)]
    for data in sent:
        pub.publish(data)                       # must not raise
    assert len(calls) == 5 and got == sent
    err = capfd.readouterr().err
    assert err.count("ZeroDivisionError") == 1 and "broken_node" in err, err
    assert pub.local.failures[id(raises)] == 5
