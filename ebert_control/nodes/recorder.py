"""recorder: writes the stack's topics to rosbag2 (MCAP storage) through rosbags.

Parameters: output (bag path; '' = runs/<UTC time>), topics (list; empty = every topic of
the stack, docs/interfaces.md), split_size_mb and split_duration_s (0 = no split). Messages
are taken serialised (raw subscriptions) and stamped with their receive time. SIGINT and
SIGTERM finalise the bag; a write error stops recording with the cause and leaves a
readable bag.
"""
from __future__ import annotations

import importlib
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..recording.bag import STACK_TOPICS, BagRecorder, RecordingError
from .common import StartupError, run

# Deep history: a best-effort stream is not dropped while the executor catches up.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_TOPICS = {"controller_state", "/tf_static", "/robot_description"}


def message_class(msgtype: str):
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.declare_parameter("output", "", ParameterDescriptor(description="bag path ('' = runs/<time>)"))
        self.declare_parameter("topics", [""], ParameterDescriptor(description="topics to record ([''] = all)"))
        self.declare_parameter("split_size_mb", 0.0, ParameterDescriptor(description="MB per bag, 0 = no split"))
        self.declare_parameter("split_duration_s", 0.0, ParameterDescriptor(description="s per bag, 0 = no split"))
        wanted = [t for t in self.get_parameter("topics").value if t]
        unknown = [t for t in wanted if t not in STACK_TOPICS]
        if unknown:
            raise StartupError(f"topics {unknown} are not topics of the stack ({', '.join(STACK_TOPICS)})")
        topics = {t: STACK_TOPICS[t] for t in (wanted or STACK_TOPICS)}
        out = self.get_parameter("output").value or \
            str(Path("runs") / datetime.now(timezone.utc).strftime("ebert_%Y%m%d_%H%M%S"))
        try:
            self.bag = BagRecorder(out, topics, int(self.get_parameter("split_size_mb").value * 1e6),
                                   self.get_parameter("split_duration_s").value)
        except RecordingError as exc:
            raise StartupError(str(exc)) from None
        for topic, msgtype in topics.items():
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL) if topic in LATCHED_TOPICS else RECORD_QOS
            self.create_subscription(message_class(msgtype), topic, lambda data, t=topic: self._on(t, data), qos,
                                     raw=True)
        self.get_logger().info(f"recording {len(topics)} topics to {self.bag.paths[0]}")

    def _on(self, topic: str, data: bytes) -> None:
        if self.bag.writer is None:
            return
        try:
            self.bag.write(topic, time.time_ns(), data)
        except RecordingError as exc:
            self.get_logger().error(f"recording stopped: {exc}; what was written is kept")

    def on_shutdown(self) -> None:
        self.bag.close()
        total = sum(self.bag.counts.values())
        print(f"recorder: {total} messages in {', '.join(str(p) for p in self.bag.paths)}"
              + (f" (stopped early: {self.bag.failed})" if self.bag.failed else ""), file=sys.stderr)


def main(args=None) -> int:
    return run(RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
