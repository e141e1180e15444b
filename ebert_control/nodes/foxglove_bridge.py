"""foxglove: the graph's topics served live over the Foxglove WebSocket protocol
(foxglove-sdk 0.30: subprotocol foxglove.sdk.v1, the current name of foxglove.websocket.v1),
for Foxglove in a browser or the app.

Parameters: host (default 127.0.0.1: this machine only; on the robot give the address a
laptop reaches, e.g. 0.0.0.0), port (default 8765, Foxglove's; 0 = any free port, logged),
stream_rate_hz (the 1 kHz streams are sent at most this often, default 30), topics (['']
= every topic of the stack, as the recorder records them).

What a client receives: one channel per topic of the stack (recording/bag.py STACK_TOPICS),
named fully qualified, schema the ROS 2 message definition (ros2msg, as rosbag2's MCAP
stores it) and the CDR bytes the nodes already make. The 1 kHz streams, /tf and
joint_states (100 Hz) are sent at stream_rate_hz, the newest sample each time; /diagnostics
and the latched topics (robot_description, /tf_static, controller_state) as they arrive,
the latched ones again to every client that subscribes later.

What the 1 kHz loop pays: composed with the graph (`ebert-up --foxglove`), this node takes
the streams in-process, and its callback inside the publisher's publish() only keeps a
reference to the newest sample (no copy, no serialization); the node's timer serializes and
sends one stream's sample per tick, in turn, and only while a client is subscribed to that
channel. The other unlatched topics (and, as its own process, the 1 kHz streams) are
subscribed over DDS only while a client is subscribed to them (checked twice a second), so
with no viewer the node receives only the latched topics. Timing: docs/performance.md.
"""
from __future__ import annotations

import sys
import time

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..params import OBSERVERS
from ..recording.bag import STACK_TOPICS, typestore
from ..schema import ConfigError
from .configuration import StartupError
from .parameters import descriptor
from .recorder import LATCHED_TOPICS, PLAIN_TOPICS, message_class
from .startup import run
from .streams import STREAM_QOS, StreamNode, intra_process, stream_subscription

NAME = "foxglove"
PARAMS = tuple(OBSERVERS[NAME].values())          # params.py: host, port, stream_rate_hz, topics
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLAIN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
# every message sent, not only the newest: each node publishes its own statuses on /diagnostics
EVERY_MESSAGE = {"/diagnostics"}
WATCH_PERIOD_S = 0.5          # as its own process: DDS subscriptions follow the clients' subscriptions


class FoxgloveNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__(NAME, **kwargs)
        for p in PARAMS:
            self.declare_parameter(p.name, p.default, descriptor(p))
            try:
                value = self.get_parameter(p.name).value
                p.check(list(value) if isinstance(value, (list, tuple)) else value, NAME)
            except ConfigError as exc:
                raise StartupError(f"parameter {exc.key or p.name}: {exc.reason}") from None
        host = self.get_parameter("host").value
        port = int(self.get_parameter("port").value)
        wanted = [t for t in self.get_parameter("topics").value if t]
        unknown = [t for t in wanted if t not in STACK_TOPICS]
        if unknown:
            raise StartupError(f"topics {unknown} are not topics of the stack ({', '.join(STACK_TOPICS)})")
        import foxglove

        self._fox_context = foxglove.Context()            # this node's channels only (not the SDK's global ones)
        store = typestore()
        self._channels: dict = {}
        self._latest: dict = {}                       # stream topic -> the newest sample (bytes or in-process)
        self._sent: dict = {}                         # stream topic -> the sample last sent
        self._latched: dict = {}                      # latched topic -> its last bytes
        self._lazy: dict = {}                         # topic -> (type, callback, QoS) subscribed only for a client
        self._subscribed: dict = {}                   # topic -> its subscription while a client watches
        self._streams: list = []                      # the 1 kHz streams, sent in turn by _tick
        self._in_process = intra_process(self)
        self._resend = False
        names = wanted or list(STACK_TOPICS)
        for name in names:
            topic = self.resolve_topic_name(name)
            msgtype = STACK_TOPICS[name]
            msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
            encoding = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
            self._channels[topic] = foxglove.Channel(
                topic, message_encoding="cdr", context=self._fox_context,
                schema=foxglove.Schema(name=msgtype, encoding=encoding, data=msgdef.encode()))
            cls = message_class(msgtype)
            if name in LATCHED_TOPICS:
                self.create_subscription(cls, topic, self._latched_callback(topic), LATCHED_QOS, raw=True)
            elif name in EVERY_MESSAGE:               # over DDS, while a client watches (_watch)
                self._lazy[topic] = (cls, self._plain_callback(topic), PLAIN_QOS)
            elif name in PLAIN_TOPICS:                # /tf, joint_states: the newest, in turn with the streams
                self._lazy[topic] = (cls, self._keep_newest(topic), PLAIN_QOS)
                self._streams.append(topic)
            elif self._in_process:
                stream_subscription(self, cls, topic, self._keep_newest(topic), STREAM_QOS)
                self._streams.append(topic)
            else:
                self._lazy[topic] = (cls, self._keep_newest(topic), STREAM_QOS)
                self._streams.append(topic)
        node = self

        class Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel):
                node._resend = True                   # the latched topics again, on the next tick

        try:
            self.server = foxglove.start_server(name="ebert", host=host, port=port, context=self._fox_context,
                                                server_listener=Listener())
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error type on a bind failure
            raise StartupError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        try:
            self.port = self.server.port
            # one stream per tick, in turn: each executor slice taken from the 1 kHz loop stays one
            # serialization and one send long (all of them in one tick took up to 0.7 ms)
            self._turn = 0
            rate = float(self.get_parameter("stream_rate_hz").value) * max(1, len(self._streams))
            self.create_timer(1.0 / rate, self._tick)
            if self._lazy:
                self.create_timer(WATCH_PERIOD_S, self._watch)
        except BaseException:
            self.server.stop()                        # its threads must not outlive a node that never was
            raise
        self.get_logger().info(f"Foxglove WebSocket on ws://{host}:{self.port} ({len(self._channels)} topics; "
                               f"open https://app.foxglove.dev and connect to it)")

    # ---- callbacks ------------------------------------------------------------------------
    def _keep_newest(self, topic: str):
        """A 1 kHz stream's callback: in-process it runs inside the publisher's publish(), so it
        only keeps the reference (the timer serializes it when a client wants it)."""
        latest = self._latest

        def on(data) -> None:
            latest[topic] = data

        return on

    def _plain_callback(self, topic: str):
        channel = self._channels[topic]

        def on(data: bytes) -> None:
            if channel.has_sinks():
                channel.log(data, log_time=time.time_ns())

        return on

    def _latched_callback(self, topic: str):
        channel, latched = self._channels[topic], self._latched

        def on(data: bytes) -> None:
            latched[topic] = data
            if channel.has_sinks():
                channel.log(data, log_time=time.time_ns())

        return on

    def _tick(self) -> None:
        """The next 1 kHz stream's newest sample, if a client watches it; the latched topics
        again after a client subscribed."""
        now = time.time_ns()
        if self._streams:
            topic = self._streams[self._turn]
            self._turn = (self._turn + 1) % len(self._streams)
            sample = self._latest.get(topic)
            if sample is not None and sample is not self._sent.get(topic):   # something newer
                channel = self._channels[topic]
                if channel.has_sinks():
                    channel.log(sample if type(sample) is bytes else sample.data, log_time=now)
                    self._sent[topic] = sample
        if self._resend:
            self._resend = False
            for topic, data in self._latched.items():
                if self._channels[topic].has_sinks():
                    self._channels[topic].log(data, log_time=now)

    def _watch(self) -> None:
        """A DDS subscription to each topic of _lazy while a client is subscribed to it."""
        for topic, (cls, callback, qos) in self._lazy.items():
            wanted, sub = self._channels[topic].has_sinks(), self._subscribed.get(topic)
            if wanted and sub is None:
                self._subscribed[topic] = self.create_subscription(cls, topic, callback, qos, raw=True)
            elif not wanted and sub is not None:
                self.destroy_subscription(self._subscribed.pop(topic))
                self._latest.pop(topic, None)

    def on_shutdown(self) -> None:
        self.server.stop()


def main(args=None) -> int:
    return run(FoxgloveNode, args)


if __name__ == "__main__":
    sys.exit(main())
