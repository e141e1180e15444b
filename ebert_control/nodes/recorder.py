"""recorder: writes the stack's topics to rosbag2 (MCAP storage), recording/bag.py.

Parameters: output (bag path; '' = runs/<UTC time>), topics (list; empty = every topic of
the stack, docs/interfaces.md), split_size_mb and split_duration_s (0 = no split),
flush_period_s (a chunk reaches the disk at least this often, default 0.5 s), fsync (each
chunk and metadata.yaml fsynced, default true). metadata.yaml's custom_data names the
calibration file the robot description merged (robot.py) and its SHA-256. Messages are taken
serialised and stamped with their receive time: the wall clock, or with use_sim_time the
simulation's (the newest /clock received, as `ros2 bag record --use-sim-time` logs; /clock is
then recorded too, and what arrives before the first /clock is logged at its time). Topics
are stored fully qualified (`/motor_states`), each with the QoS its publishers offer
(recording/bag.py OFFERED_QOS), so that `ros2 bag play` republishes robot_description and
/tf_static transient local.

Composed with the chain (use_intra_process_comms, `ebert-up --composed --record`), it takes the
1 kHz streams' serialized messages from the stream publishers directly (nodes/streams.py,
in-process delivery), so recording adds no DDS traffic; as its own process it subscribes
over DDS. SIGINT and SIGTERM finalise the bag; a write error stops recording with the cause
and leaves a readable bag; a recorder killed outright leaves a bag that `ebert-bag reindex`
repairs, missing at most the last flush period.
"""
from __future__ import annotations

import importlib
import struct
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording.bag import CLOCK_TOPIC, CLOCK_TYPE, OFFERED_QOS, STACK_TOPICS, BagRecorder, RecordingError
from .configuration import StartupError
from .parameters import declare, guard
from .startup import run
from .streams import StreamNode, stream_subscription

# Deep history: a best-effort stream is not dropped while the executor catches up.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
# builtin_interfaces/Time in a rosgraph_msgs/Clock's CDR: int32 sec, uint32 nanosec (little endian)
CLOCK_CDR, CLOCK_CDR_BE = struct.Struct("<iI"), struct.Struct(">iI")
PENDING_LIMIT = 100_000                # messages kept until the first /clock (then dropped)
LATCHED_TOPICS = {"controller_state", "/tf_static", "robot_description"}
# Not 1 kHz streams (no stream publisher): plain subscriptions.
PLAIN_TOPICS = LATCHED_TOPICS | {"/diagnostics", "/tf", "joint_states"}


def message_class(msgtype: str):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        declare(self, "recorder")
        guard(self, "recorder")
        wanted = [t for t in self.get_parameter("topics").value if t]
        unknown = [t for t in wanted if t not in STACK_TOPICS]
        if unknown:
            raise StartupError(f"topics {unknown} are not topics of the stack ({', '.join(STACK_TOPICS)})")
        flush = float(self.get_parameter("flush_period_s").value)
        names = list(wanted or STACK_TOPICS)
        # with use_sim_time: log simulation time, and record /clock
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        if self.sim_time:
            names.append(CLOCK_TOPIC)
        types = {**STACK_TOPICS, CLOCK_TOPIC: CLOCK_TYPE}
        topics = {self.resolve_topic_name(t): types[t] for t in names}
        qos = {self.resolve_topic_name(t): OFFERED_QOS[t] for t in names}
        out = self.get_parameter("output").value or \
            str(Path("runs") / datetime.now(UTC).strftime("ebert_%Y%m%d_%H%M%S"))
        from .. import robot as robot_description

        try:
            # metadata.yaml's custom_data: which calibration the description merged (robot.py)
            custom = robot_description.calibration_record(robot_description.default())
            self.bag = BagRecorder(out, topics, int(self.get_parameter("split_size_mb").value * 1e6),
                                   self.get_parameter("split_duration_s").value, flush_period=flush,
                                   fsync=bool(self.get_parameter("fsync").value), custom_data=custom, qos=qos)
        except RecordingError as exc:
            raise StartupError(str(exc)) from None
        self._sim_ns: int | None = None                    # the newest /clock, ns
        self._before_clock: list = []                      # (topic, bytes) received before the first /clock
        for name in names:
            topic = self.resolve_topic_name(name)
            cls = message_class(types[name])
            callback = self._writer(topic)
            if name == CLOCK_TOPIC:
                self.create_subscription(cls, topic, self._clock_writer(topic), 10, raw=True)
            elif name in LATCHED_TOPICS:
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
                self.create_subscription(cls, topic, callback, qos, raw=True)
            elif name in PLAIN_TOPICS:
                self.create_subscription(cls, topic, callback, RECORD_QOS, raw=True)
            else:
                # in-process: straight from the stream publishers of this process (no DDS);
                # what other processes publish still arrives over DDS
                stream_subscription(self, cls, topic, callback, RECORD_QOS)
        # a quiet topic's chunk still reaches the disk within the flush period
        self.create_timer(min(0.1, flush / 4), self._poll)
        self.get_logger().info(f"recording {len(topics)} topics to {self.bag.paths[0]}")

    def _writer(self, topic: str):
        """The callback of one topic: stamp with the receive time and record. In-process it
        runs inside the publisher's publish(), so it only appends to the chunk in memory."""
        write, now, logger = self.bag.write, time.time_ns, self.get_logger()
        if self.sim_time:
            return self._sim_writer(topic)

        def on(data) -> None:
            try:
                # an in-process sample is made bytes here, once (shared with its DDS publish)
                write(topic, now(), data if type(data) is bytes else data.data)
            except RecordingError as exc:
                logger.error(f"recording stopped: {exc}; what was written is kept")

        return on

    def _sim_writer(self, topic: str):
        """As _writer, logged at the newest /clock (kept aside until the first one arrives)."""
        write, logger, pending = self.bag.write, self.get_logger(), self._before_clock

        def on(data) -> None:
            raw = data if type(data) is bytes else data.data
            t = self._sim_ns
            if t is None:
                if len(pending) < PENDING_LIMIT:
                    pending.append((topic, raw))
                return
            try:
                write(topic, t, raw)
            except RecordingError as exc:
                logger.error(f"recording stopped: {exc}; what was written is kept")

        return on

    def _clock_writer(self, topic: str):
        """/clock: the simulation time every message is logged at, and recorded itself."""
        write, logger, unpack = self.bag.write, self.get_logger(), CLOCK_CDR.unpack_from

        def on(data: bytes) -> None:
            # after the 4-byte CDR encapsulation header (its second byte: 1 little endian)
            sec, nsec = unpack(data, 4) if data[1] == 1 else CLOCK_CDR_BE.unpack_from(data, 4)
            t = self._sim_ns = sec * 1_000_000_000 + nsec
            try:
                if self._before_clock:
                    for name, raw in self._before_clock:
                        write(name, t, raw)
                    self._before_clock.clear()
                write(topic, t, data)
            except RecordingError as exc:
                logger.error(f"recording stopped: {exc}; what was written is kept")

        return on

    def _poll(self) -> None:
        if self.bag.writer is None:
            return
        try:
            self.bag.poll()
        except RecordingError as exc:
            self.get_logger().error(f"recording stopped: {exc}; what was written is kept")

    def on_shutdown(self) -> None:
        if self._before_clock:                             # no /clock ever came: logged at the wall clock
            self.get_logger().warning(f"use_sim_time but no {CLOCK_TOPIC} received: "
                                      f"{len(self._before_clock)} messages logged at the wall clock")
            try:
                for name, raw in self._before_clock:
                    self.bag.write(name, time.time_ns(), raw)
            except RecordingError:
                pass
            self._before_clock.clear()
        self.bag.close()
        total = sum(self.bag.counts.values())
        print(f"recorder: {total} messages in {', '.join(str(p) for p in self.bag.paths)}"
              + (f" (stopped early: {self.bag.failed})" if self.bag.failed else ""), file=sys.stderr)


def main(args=None) -> int:
    return run(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
