"""The 1 kHz streams and the state topics: their QoS profiles, publishers and subscriptions,
and the in-process delivery between nodes composed in one process."""
from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# 1 kHz streams: the newest sample is what matters; a late one is worth nothing.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)

# State topics: late joiners get the last value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stream_subscription(node, msg_type, topic: str, callback, profile: QoSProfile = STREAM_QOS):
    """A raw (serialized) subscription to a 1 kHz stream with STREAM_QOS, whose history,
    depth and reliability can be overridden the standard ROS way, by read-only parameters
    `qos_overrides./<topic>.subscription.depth` etc. Depth 1 is right for the control loop
    (a late sample is worth nothing, and a backlog never drains when the loop runs near
    its CPU budget, so a deeper queue answers fewer cycles with a fresh command); a deeper
    queue (5, as sensor-data QoS) keeps every sample through bursts where there is CPU to
    spare, e.g. estimation feeding a recorder. With in-process delivery on
    (use_intra_process_comms), the callback also gets what this process's stream publishers
    send, directly and once: their DDS copies are dropped. profile: the QoS to start from
    (the recorder's is deeper: it must keep every sample)."""
    from rclpy.qos_overriding_options import QoSOverridingOptions

    # a copy: rclpy writes the overridden policies into the profile it is given
    qos = QoSProfile(history=profile.history, depth=profile.depth, reliability=profile.reliability,
                     durability=profile.durability)
    if not intra_process(node):
        return node.create_subscription(msg_type, topic, callback, qos, raw=True,
                                        qos_overriding_options=QoSOverridingOptions.with_default_policies())
    entry = _local_topic(node, node.resolve_topic_name(topic), msg_type)
    recent = entry.recent

    def dds_callback(data):
        if data not in recent:                   # not the DDS copy of a payload delivered in-process
            callback(data)

    sub = node.create_subscription(msg_type, topic, dds_callback, qos, raw=True,
                                   qos_overriding_options=QoSOverridingOptions.with_default_policies())
    entry.callbacks.append(callback)             # once the subscription exists (it can be refused)
    entry.owners[id(callback)] = node
    _REGISTERED.setdefault(id(node), []).append((entry, callback))
    return sub


# ---- in-process delivery of the 1 kHz streams ------------------------------------------------
# Nodes composed in one process hand their 1 kHz messages to each other directly, as rclcpp's
# intra-process comms does for composed C++ nodes (rclpy has none): a DDS publish plus the
# executor's take and dispatch cost tens of microseconds a message, which in the composed loop
# decides whether every cycle is answered in time (docs/performance.md).
# DDS still carries every stream that a subscriber outside the process's own stream
# subscriptions (a recorder, `ros2 topic echo`, another process) is matched to, and those
# subscriptions still take what other processes publish. Off by default; the composed
# launchers set use_intra_process_comms.

INTRA_PROCESS_PARAMETER = "use_intra_process_comms"


class _Recent:
    """The last `size` payloads also published over DDS: their DDS copies come back to the
    in-process subscribers, which drop them. 64 covers a 64 ms executor backlog at 1 kHz."""

    __slots__ = ("ring", "seen")

    def __init__(self, size: int = 64):
        import collections

        self.ring = collections.deque(maxlen=size)
        self.seen: set = set()

    def add(self, data: bytes) -> None:
        ring = self.ring
        if len(ring) == ring.maxlen:
            self.seen.discard(ring[0])
        ring.append(data)
        self.seen.add(data)

    def __contains__(self, data) -> bool:
        return data in self.seen


class _LocalTopic:
    """The in-process subscribers of one (context, topic, type) and the payloads lately also
    sent over DDS."""

    __slots__ = ("callbacks", "recent", "owners", "failures")

    def __init__(self):
        self.callbacks: list = []
        self.recent = _Recent()
        self.owners: dict = {}               # id(callback) -> the subscribing node
        self.failures: dict = {}             # id(callback) -> exceptions raised so far


def delivery_failed(entry: _LocalTopic, callback, exc: BaseException) -> None:
    """An in-process subscriber raised: the publisher's cycle goes on (the exception never
    unwinds into it). Reported once per subscriber, with its node's name, on that node's
    logger; the subscriber's own output for this message is not made, so its readers see it
    stale and hold (the controller holds on a stale input)."""
    key = id(callback)
    n = entry.failures.get(key, 0) + 1
    entry.failures[key] = n
    if n > 1:
        return
    node = entry.owners.get(key)
    name = node.get_name() if node is not None else getattr(callback, "__qualname__", "subscriber")
    text = (f"in-process subscriber of node {name!r} raised {type(exc).__name__}: {exc} "
            "(caught at delivery; its output for this message is missing: stale downstream; reported once)")
    try:
        (node.get_logger().error if node is not None else print)(text)
    except Exception:                        # noqa: BLE001 - reporting must not raise either
        print(text, file=sys.stderr)


_LOCAL: dict = {}            # (id(context), topic name, message type) -> _LocalTopic
_REGISTERED: dict = {}       # id(node) -> [(topic entry, callback)], released by release_streams


def intra_process(node) -> bool:
    """Whether the node takes part in in-process delivery (read-only parameter
    use_intra_process_comms, declared on first use)."""
    from .parameters import declare

    if not node.has_parameter(INTRA_PROCESS_PARAMETER):
        declare(node, None, (INTRA_PROCESS_PARAMETER,))          # params.COMMON
    return bool(node.get_parameter(INTRA_PROCESS_PARAMETER).value)


def _local_topic(node, topic_name: str, msg_type) -> _LocalTopic:
    key = (id(node.context), topic_name, msg_type)
    entry = _LOCAL.get(key)
    if entry is None:
        entry = _LOCAL[key] = _LocalTopic()
    return entry


def stream_callbacks(node) -> list:
    """The node's in-process stream subscriptions: (topic entry, callback) pairs (a benchmark
    wraps them to time them)."""
    return list(_REGISTERED.get(id(node), []))


def release_streams(node) -> None:
    """Take the node's in-process subscriptions off their topics (before destroy_node)."""
    for entry, callback in _REGISTERED.pop(id(node), []):
        entry.callbacks.remove(callback)
        entry.owners.pop(id(callback), None)


class StreamPublisher:
    """A 1 kHz stream's publisher. With in-process delivery on, publish() first calls the
    in-process subscribers' callbacks, in order and synchronously (so a composed chain runs
    to its end inside the callback that started it). It publishes over DDS only while a
    subscriber other than those is matched, looked up every 0.1 s: a DDS publish costs
    10-20 us even with no reader (3-4 such streams a cycle); a subscriber that joins gets the
    stream at its next message after the match event (the executor delivers it), or within
    0.1 s and 16 messages without one. (The clock is read at every 16th send only: at 1 kHz a
    look costs more than the count.)

    send(codec, *values) is publish() of codec.encode(*values) without the CDR in between: the
    in-process subscribers get a wire.LocalSample (the values; their codec's decode() returns
    them as it would from the bytes) and the bytes are made only for DDS or for a subscriber
    that asks for them (a recorder), once: rclcpp's intra-process delivery, for rclpy."""

    __slots__ = ("pub", "local", "_dds", "_check_at", "_skip")

    LOOK_EVERY = 16                              # sends between two looks at the clock

    def __init__(self, node, msg_type, topic: str):
        from rclpy.event_handler import PublisherEventCallbacks

        self._dds, self._check_at, self._skip = True, 0.0, 0
        try:                                     # a (un)matched subscriber: looked up at the next message
            self.pub = node.create_publisher(msg_type, topic, STREAM_QOS,
                                             event_callbacks=PublisherEventCallbacks(matched=self._matched))
        except Exception:                        # noqa: BLE001 - an RMW without matched events: the lookups alone
            self.pub = node.create_publisher(msg_type, topic, STREAM_QOS)
        self.local = _local_topic(node, node.resolve_topic_name(topic), msg_type) if intra_process(node) else None

    def _matched(self, _info) -> None:
        self._skip, self._check_at = 0, 0.0

    def _dds_wanted(self) -> bool:
        """Whether a subscriber other than this process's stream subscriptions is matched
        (looked up every 0.1 s; publish and send call this at every LOOK_EVERY-th message)."""
        self._skip = self.LOOK_EVERY - 1
        t = time.monotonic()
        if t >= self._check_at:
            local_readers = len(self.local.callbacks) if self.local is not None else 0
            self._dds, self._check_at = self.pub.get_subscription_count() > local_readers, t + 0.1
        return self._dds

    def publish(self, data) -> None:
        if self._skip:
            self._skip -= 1
            dds = self._dds
        else:
            dds = self._dds_wanted()
        local = self.local
        if local is not None and local.callbacks:
            if not isinstance(data, bytes):
                from rclpy.serialization import serialize_message

                data = serialize_message(data)
            if dds:
                local.recent.add(data)
            for callback in local.callbacks:
                try:                                 # free in 3.11 when nothing raises
                    callback(data)
                except Exception as exc:             # noqa: BLE001 - never unwinds the publisher's cycle
                    delivery_failed(local, callback, exc)
        if dds:
            self.pub.publish(data)

    def send(self, codec, *values) -> None:
        """publish(codec.encode(*values)), in-process without CDR."""
        skip = self._skip
        if skip:
            self._skip = skip - 1
            dds = self._dds
        else:
            dds = self._dds_wanted()
        local = self.local
        if local is None or not local.callbacks:
            if dds:
                self.pub.publish(codec.encode(*values))
            return
        sample = codec.local(*values)
        if dds:
            local.recent.add(sample.data)
        for callback in local.callbacks:
            try:                                     # free in 3.11 when nothing raises
                callback(sample)
            except Exception as exc:                 # noqa: BLE001 - never unwinds the publisher's cycle
                delivery_failed(local, callback, exc)
        if dds:
            self.pub.publish(sample.data)


class StreamNode(Node):
    """A node of the stack: on_shutdown() is what it does before it goes (run() and the
    Graph call it once, then destroy_node()); its in-process stream subscriptions go when it
    is destroyed. The bridge, a lifecycle node, has the same two methods."""

    def on_shutdown(self) -> None:
        """Finish and release what the node holds (a bag, a device); nothing by default."""

    def destroy_node(self):
        release_streams(self)
        return super().destroy_node()


def stream_publisher(node, msg_type, topic: str) -> StreamPublisher:
    """A publisher of a 1 kHz stream (STREAM_QOS), in-process delivery per the node's parameter."""
    return StreamPublisher(node, msg_type, topic)
