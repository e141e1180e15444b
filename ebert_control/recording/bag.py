"""rosbag2 writer for the stack's topics (MCAP storage via rosbags), with splitting and
failure handling that never corrupts what was already written.

Splitting writes consecutive complete bags <base>_0, <base>_1, ... (each opens on its own
in `ros2 bag`, rosbags and Foxglove). A write error (full disk, vanished directory) closes
the current bag cleanly and stops recording with the cause.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

# The stack's topics and their types (docs/interfaces.md).
STACK_TOPICS = {
    "motor_states": "sensor_msgs/msg/JointState",
    "link_states": "sensor_msgs/msg/JointState",
    "motor_commands": "sensor_msgs/msg/JointState",
    "joint_torques": "sensor_msgs/msg/JointState",
    "imu/data_raw": "sensor_msgs/msg/Imu",
    "imu/data": "sensor_msgs/msg/Imu",
    "trunk/twist": "geometry_msgs/msg/TwistStamped",
    "trunk/pose": "geometry_msgs/msg/PoseStamped",
    "sea_power": "ebert_msgs/msg/SeaPower",
    "mode_projection": "ebert_msgs/msg/ModeProjection",
    "control_signal": "ebert_msgs/msg/ControlSignal",
    "controller_state": "ebert_msgs/msg/ControllerState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    # the robot for Foxglove and RViz (state_publisher)
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
    "/joint_states": "sensor_msgs/msg/JointState",
}


class RecordingError(RuntimeError):
    pass


def ebert_msgs_dir() -> Path:
    here = Path(__file__).resolve().parents[2] / "ebert_msgs" / "msg"
    if here.is_dir():
        return here
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        d = Path(prefix) / "share" / "ebert_msgs" / "msg"
        if d.is_dir():
            return d
    raise RecordingError("cannot find the ebert_msgs message definitions")


def typestore():
    """ROS 2 Jazzy types plus ebert_msgs, for writing and reading bags."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted(ebert_msgs_dir().glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"ebert_msgs/msg/{f.stem}"))
    store.register(types)
    return store


class BagRecorder:
    def __init__(self, base: str | os.PathLike, topics: dict[str, str], split_bytes: int = 0,
                 split_seconds: float = 0.0, store=None):
        self.base = Path(base)
        self.topics = dict(topics)
        self.split_bytes = split_bytes
        self.split_seconds = split_seconds
        self.store = store or typestore()
        for t, msgtype in self.topics.items():
            if msgtype not in self.store.types:
                raise RecordingError(f"topic {t}: unknown message type {msgtype}")
        self.part = 0
        self.paths: list[Path] = []
        self.counts = {t: 0 for t in self.topics}
        self.bytes_written = 0
        self.failed: str = ""
        self.writer: Writer | None = None
        self._conns = {}
        self._opened_at = 0.0
        self._part_bytes = 0
        parent = self.base.parent
        if not parent.exists():
            try:
                parent.mkdir(parents=True)
            except OSError as exc:
                raise RecordingError(f"cannot create {parent}: {exc.strerror}") from None
        if not os.access(parent, os.W_OK):
            raise RecordingError(f"{parent} is not writable")
        self._open()

    def _path(self) -> Path:
        return self.base if not (self.split_bytes or self.split_seconds) else \
            self.base.with_name(f"{self.base.name}_{self.part}")

    def _open(self) -> None:
        path = self._path()
        if path.exists():
            raise RecordingError(f"{path} exists: refusing to overwrite a recording")
        try:
            w = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
            w.open()
            self._conns = {t: w.add_connection(t, mt, typestore=self.store) for t, mt in self.topics.items()}
        except OSError as exc:
            raise RecordingError(f"cannot open bag {path}: {exc.strerror or exc}") from None
        self.writer = w
        self.paths.append(path)
        self._opened_at = time.monotonic()
        self._part_bytes = 0

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        if self.writer is None:
            return
        try:
            self.writer.write(self._conns[topic], t_ns, data)
        except OSError as exc:
            self.failed = f"write to {self.paths[-1]} failed: {exc.strerror or exc}"
            self._close_quietly()
            raise RecordingError(self.failed) from None
        self.counts[topic] += 1
        self.bytes_written += len(data)
        self._part_bytes += len(data)
        if (self.split_bytes and self._part_bytes >= self.split_bytes) or \
                (self.split_seconds and time.monotonic() - self._opened_at >= self.split_seconds):
            self.writer.close()
            self.part += 1
            self._open()

    def _close_quietly(self) -> None:
        w, self.writer = self.writer, None
        if w is not None:
            try:
                w.close()
            except OSError:
                pass

    def close(self) -> None:
        w, self.writer = self.writer, None
        if w is not None:
            w.close()
