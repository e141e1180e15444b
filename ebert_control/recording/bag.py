"""rosbag2 bags (MCAP storage) of the stack's topics, written so that nothing already written is
lost when the recording is cut off: killed, out of power, out of disk.

- Messages go into an MCAP chunk built in memory on the caller's thread (a few microseconds a
  message, no I/O); the chunk is closed every `flush_period` seconds (0.5 by default) or at
  `chunk_bytes`, and a writer thread appends it to the file with one write, fsyncs it
  (`fsync`, default on) and then refreshes metadata.yaml (written at open, replaced
  atomically) with what is on disk. A cut at any instant loses at most the last
  `flush_period` seconds plus what the writer thread had not yet written.
- A file cut off before its summary is rebuilt by `ebert-bag reindex` (recording/reindex.py).
- A write error (full disk, vanished directory) truncates the file back to its last complete
  chunk, closes the bag (summary, metadata.yaml) with what was written, and stops recording
  with the cause (`failed`).
- Splitting writes consecutive complete bags <base>_0, <base>_1, ... (each opens on its own
  in `ros2 bag`, rosbags and Foxglove).

Topic names are stored fully qualified, as rosbag2 stores them (`motor_states` ->
`/motor_states`); `write()` takes the names as given to the constructor.
"""
from __future__ import annotations

import os
import queue
import threading
import time
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from . import mcap

# The stack's topics and their types (docs/interfaces.md), as the nodes name them.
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
    "robot_description": "std_msgs/msg/String",
    "joint_states": "sensor_msgs/msg/JointState",
}

# What the stack's publishers offer on each topic (nodes/streams.py STREAM_QOS and
# LATCHED_QOS, state_publisher's TF_QOS, rclpy's depth-10 default), as (history, depth,
# reliability, durability) with rmw's enum values: history 1 keep_last; reliability 1
# reliable, 2 best_effort; durability 1 transient_local, 2 volatile. A test holds the table
# to the QoS the running graph's publishers report.
_STREAM, _LATCHED, _DEFAULT = (1, 1, 2, 2), (1, 1, 1, 1), (1, 10, 1, 2)
OFFERED_QOS = {
    **{t: _STREAM for t in ("motor_states", "link_states", "motor_commands", "joint_torques", "imu/data_raw",
                            "imu/data", "trunk/twist", "trunk/pose", "sea_power", "mode_projection",
                            "control_signal")},
    "controller_state": _LATCHED, "/diagnostics": _DEFAULT, "/tf": (1, 100, 1, 2), "/tf_static": _LATCHED,
    "robot_description": _LATCHED, "joint_states": _DEFAULT,
    "/clock": _DEFAULT,                                   # the bridge's, with the physics plant
}
CLOCK_TOPIC, CLOCK_TYPE = "/clock", "rosgraph_msgs/msg/Clock"
# rmw's RMW_DURATION_INFINITE as Jazzy's rmw implementations report it for deadline,
# lifespan and liveliness lease (none is set by the stack's publishers)
_INFINITE = (9223372036, 854775807)

LIBRARY = "ebert_control recorder"


class RecordingError(RuntimeError):
    pass


def qualified(topic: str) -> str:
    """A topic name as rosbag2 stores it: absolute (`imu/data` -> `/imu/data`)."""
    return topic if topic.startswith("/") else "/" + topic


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


def _q(s: str) -> str:
    return "'" + s.replace("'", "''") + "'"


def offered_qos_yaml(profile: tuple[int, int, int, int]) -> str:
    """rosbag2's offered_qos_profiles string for one publisher offering `profile` (history,
    depth, reliability, durability): a YAML list of one QoS mapping with rmw's enum values,
    the form metadata.yaml version 8 stores and `ros2 bag play` decodes for it (version 9
    spells the enums as names)."""
    history, depth, reliability, durability = profile
    sec, nsec = _INFINITE
    inf = [f"    sec: {sec}", f"    nsec: {nsec}"]
    return "\n".join([f"- history: {history}", f"  depth: {depth}", f"  reliability: {reliability}",
                      f"  durability: {durability}", "  deadline:", *inf, "  lifespan:", *inf, "  liveliness: 1",
                      "  liveliness_lease_duration:", *inf, "  avoid_ros_namespace_conventions: false"])


def _dq(s: str) -> str:
    """A YAML double-quoted scalar (a JSON string is one): newlines kept, as yaml-cpp writes them."""
    import json

    return json.dumps(s)


def metadata_yaml(file_name: str, topics: list[dict], start_ns: int, end_ns: int,
                  custom_data: dict | None = None) -> str:
    """rosbag2's metadata.yaml (version 8, one MCAP file). topics: dicts with name, type,
    serialization_format, offered_qos_profiles, type_description_hash, message_count;
    custom_data: string keys and values (rosbag2's custom_data map), e.g. the calibration used.
    Formatted directly (it is rewritten every flush, off the recording thread but under
    the same interpreter lock: a YAML library took milliseconds)."""
    count = sum(t["message_count"] for t in topics)
    start = start_ns if count else 0
    duration = max(0, end_ns - start_ns) if count else 0
    lines = ["rosbag2_bagfile_information:", "  version: 8", "  storage_identifier: mcap",
             "  duration:", f"    nanoseconds: {duration}", "  starting_time:",
             f"    nanoseconds_since_epoch: {start}", f"  message_count: {count}", "  topics_with_message_count:"]
    for t in topics:
        lines += ["  - topic_metadata:", f"      name: {_q(t['name'])}", f"      type: {_q(t['type'])}",
                  f"      serialization_format: {_q(t['serialization_format'])}",
                  f"      offered_qos_profiles: {_dq(t['offered_qos_profiles'])}",
                  f"      type_description_hash: {_q(t['type_description_hash'])}",
                  f"    message_count: {t['message_count']}"]
    if not topics:
        lines[-1] += " []"
    lines += ["  compression_format: ''", "  compression_mode: ''", "  relative_file_paths:", f"  - {_q(file_name)}",
              "  files:", f"  - path: {_q(file_name)}", "    starting_time:", f"      nanoseconds_since_epoch: {start}",
              "    duration:", f"      nanoseconds: {duration}", f"    message_count: {count}",
              *(["  custom_data:"] + [f"    {k}: {_q(str(v))}" for k, v in custom_data.items()]
                if custom_data else ["  custom_data: null"]), "  ros_distro: jazzy", ""]
    return "\n".join(lines)


def write_atomically(path: Path, data: bytes, fsync: bool = True) -> None:
    """Replace `path` by `data`: a temporary file beside it, fsynced, renamed over it, the
    directory fsynced. A cut at any instant leaves the old file or the new one."""
    tmp = path.with_name(f".{path.name}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        _write_all(fd, data)
        if fsync:
            os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    if fsync:
        fsync_dir(path.parent)


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_all(fd: int, data) -> None:
    """Write a buffer, or a list of buffers (one writev), until everything is written (a
    short write is resumed; an error raises)."""
    views = [memoryview(b).cast("B") for b in (data if isinstance(data, list) else [data])]
    views = [v for v in views if len(v)]
    while views:
        n = os.writev(fd, views)
        while n:
            if n >= len(views[0]):
                n -= len(views.pop(0))
            else:
                views[0], n = views[0][n:], 0


class McapBagFile:
    """One bag directory with one MCAP file, being written.

    add() builds the current chunk (caller's thread); flush() hands it to the writer thread,
    which writes it, fsyncs, and refreshes metadata.yaml with the counts now on disk.
    `error` is set (and the file truncated to its last complete chunk) when a write fails."""

    def __init__(self, path: Path, connections: list[tuple[str, str, str, str, str]], flush_period: float,
                 chunk_bytes: int, fsync: bool, custom_data: dict | None = None):
        self.path = path
        self.custom_data = dict(custom_data or {})
        self.flush_period = flush_period
        self.chunk_bytes = chunk_bytes
        self.fsync = fsync
        self.error = ""
        self.topics = [{"name": topic, "type": msgtype, "serialization_format": "cdr", "offered_qos_profiles": qos,
                        "type_description_hash": digest, "message_count": 0}
                       for topic, msgtype, _msgdef, digest, qos in connections]
        try:
            path.mkdir(mode=0o755)
        except FileExistsError:
            raise RecordingError(f"{path} exists: refusing to overwrite a recording") from None
        except OSError as exc:
            raise RecordingError(f"cannot create bag {path}: {exc.strerror}") from None
        self.file_name = f"{path.name}.mcap"
        self.mcap_path = path / self.file_name
        schemas, self._schema_records, self._channel_records = {}, [], []
        for cid, (topic, msgtype, msgdef, digest, qos) in enumerate(connections, start=1):
            if msgtype not in schemas:
                schemas[msgtype] = len(schemas) + 1
                enc = "ros2idl" if msgdef.startswith("=" * 80 + "\nIDL: ") else "ros2msg"
                self._schema_records.append(mcap.schema_record(schemas[msgtype], msgtype, enc, msgdef.encode()))
            # the channel's metadata as rosbag2's MCAP storage writes it
            self._channel_records.append(mcap.channel_record(cid, schemas[msgtype], topic, "cdr",
                                                             {"offered_qos_profiles": qos, "topic_type_hash": digest}))
        self._start, self._end = mcap.MAX_TIME, 0            # of what is on disk
        self._chunks: list[mcap.ChunkInfo] = []
        self._disk_counts = [0] * len(connections)
        try:
            self.fd = os.open(self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            head = mcap.MAGIC + mcap.header_record(LIBRARY) + b"".join(self._schema_records + self._channel_records)
            _write_all(self.fd, head)
            self._offset = len(head)
            self._good = self._offset
            if fsync:
                os.fsync(self.fd)
            self._write_metadata()
        except OSError as exc:
            raise RecordingError(f"cannot open bag {path}: {exc.strerror or exc}") from None
        self.counts = [0] * len(connections)                  # messages added (on disk or not yet)
        self._seq = [0] * len(connections)
        self._new_chunk()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=f"bag writer {path.name}", daemon=True)
        self._thread.start()
        self.closed = False

    # ---- caller's thread --------------------------------------------------------------------
    def _new_chunk(self) -> None:
        self._buf = bytearray()                           # the chunk's records
        self._index: dict = {}
        self._cstart, self._cend = mcap.MAX_TIME, 0
        self._ccounts = [0] * len(self.counts)
        self._opened = time.monotonic()

    def add(self, cid: int, t_ns: int, data: bytes) -> None:
        """Append one message (channel id from 1, log time in ns, serialized CDR payload)."""
        buf = self._buf
        pos = len(buf)
        k = cid - 1
        seq = self._seq[k] = self._seq[k] + 1
        buf += mcap.MESSAGE_HEADER.pack(mcap.OP_MESSAGE, 22 + len(data), cid, seq & 0xFFFFFFFF, t_ns, t_ns)
        buf += data
        ix = self._index.get(cid)
        if ix is None:
            ix = self._index[cid] = bytearray()
        ix += mcap.INDEX_ENTRY.pack(t_ns, pos)
        self._ccounts[k] += 1
        self.counts[k] += 1
        if t_ns < self._cstart:
            self._cstart = t_ns
        if t_ns > self._cend:
            self._cend = t_ns
        if len(buf) >= self.chunk_bytes or time.monotonic() - self._opened >= self.flush_period:
            self.flush()

    def due(self) -> bool:
        """Whether the current chunk holds messages older than the flush period."""
        return bool(self._buf) and time.monotonic() - self._opened >= self.flush_period

    def flush(self) -> None:
        """Hand the current chunk to the writer thread (nothing to do when empty)."""
        if self._buf:
            self._queue.put((self._buf, self._cstart, self._cend, self._index, self._ccounts))
            self._new_chunk()
        else:
            self._opened = time.monotonic()

    def close(self, wait: bool = True) -> None:
        """Flush, then the writer thread writes the summary and the final metadata.yaml and
        ends. wait: join it (False: let it finish on its own, e.g. on a split)."""
        if not self.closed:
            self.closed = True
            self.flush()
            self._queue.put(None)
        if wait:
            self._thread.join()

    # ---- writer thread ----------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                break
            if self.error:
                continue                                     # a failed file takes nothing more
            records, start, end, index, counts = item
            try:
                head, tail = mcap.chunk_parts(start, end, records, index)
                _write_all(self.fd, [head, records, tail])
                if self.fsync:
                    os.fsync(self.fd)
            except OSError as exc:
                self._fail(exc)
                continue
            self._chunks.append(mcap.ChunkInfo(self._offset, len(head) + len(records), start, end, len(records), "",
                                               len(records), index))
            self._offset += len(head) + len(records) + len(tail)
            self._good = self._offset
            for k, n in enumerate(counts):
                self._disk_counts[k] += n
            self._start, self._end = min(self._start, start), max(self._end, end)
            try:
                self._write_metadata()
            except OSError as exc:
                self._fail(exc)
        self._finish()

    def _fail(self, exc: OSError) -> None:
        self.error = f"write to {self.mcap_path} failed: {exc.strerror or exc}"
        try:
            os.ftruncate(self.fd, self._good)                # drop a partly written chunk
            os.lseek(self.fd, self._good, os.SEEK_SET)
        except OSError:
            pass

    def _write_metadata(self) -> None:
        for t, n in zip(self.topics, self._disk_counts, strict=True):
            t["message_count"] = n
        text = metadata_yaml(self.file_name, self.topics, self._start, self._end, self.custom_data)
        write_atomically(self.path / "metadata.yaml", text.encode(), self.fsync)

    def _finish(self) -> None:
        """The summary and footer after the last complete chunk, and the final metadata.yaml.
        If even that cannot be written, the file ends after its last complete chunk (what
        `ebert-bag reindex` repairs) and metadata.yaml keeps its last refresh."""
        counts = {cid: n for cid, n in enumerate(self._disk_counts, start=1) if n}
        try:
            tail = mcap.summary(self._good, self._schema_records, self._channel_records, self._chunks, [], counts)
            _write_all(self.fd, tail)
            os.fsync(self.fd)
            self._offset = self._good + len(tail)
        except OSError as exc:
            if not self.error:
                self.error = f"closing {self.mcap_path} failed: {exc.strerror or exc}"
            try:
                os.ftruncate(self.fd, self._good)
            except OSError:
                pass
        finally:
            os.close(self.fd)
        try:
            self._write_metadata()
        except OSError as exc:
            if not self.error:
                self.error = f"writing {self.path / 'metadata.yaml'} failed: {exc.strerror or exc}"

    @property
    def bytes_on_disk(self) -> int:
        return self._offset


class BagRecorder:
    """Bags of the given topics (name -> message type), split or not; see the module's text."""

    def __init__(self, base: str | os.PathLike, topics: dict[str, str], split_bytes: int = 0,
                 split_seconds: float = 0.0, store=None, flush_period: float = 0.5, fsync: bool = True,
                 chunk_bytes: int = 4 << 20, custom_data: dict | None = None,
                 qos: dict[str, tuple[int, int, int, int]] | None = None):
        """qos: the offered QoS (history, depth, reliability, durability) of topics (names as
        in `topics`), written to metadata.yaml and the MCAP channels; a topic without one is
        stored with none (a player then offers its default)."""
        self.base = Path(base)
        self.custom_data = dict(custom_data or {})     # metadata.yaml custom_data of every part
        self.topics = dict(topics)
        self.split_bytes = split_bytes
        self.split_seconds = split_seconds
        if not flush_period > 0:
            raise RecordingError(f"flush period {flush_period} s: must be above 0")
        self.flush_period = flush_period
        self.fsync = fsync
        self.chunk_bytes = chunk_bytes
        self.store = store or typestore()
        self._cids = {t: k for k, t in enumerate(self.topics, start=1)}
        self._connections = []
        for t, msgtype in self.topics.items():
            if msgtype not in self.store.types:
                raise RecordingError(f"topic {t}: unknown message type {msgtype}")
            msgdef, _ = self.store.generate_msgdef(msgtype, ros_version=2)
            offered = offered_qos_yaml(qos[t]) if qos and t in qos else ""
            self._connections.append((qualified(t), msgtype, msgdef, self.store.hash_rihs01(msgtype), offered))
        self.part = 0
        self.paths: list[Path] = []
        self.counts = {t: 0 for t in self.topics}
        self._splitting = bool(split_bytes or split_seconds)
        self.failed: str = ""
        self.writer: McapBagFile | None = None
        self._files: list[McapBagFile] = []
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
        self.writer = McapBagFile(path, self._connections, self.flush_period, self.chunk_bytes, self.fsync,
                                  self.custom_data)
        self._files.append(self.writer)
        self.paths.append(path)
        self._opened_at = time.monotonic()
        self._part_bytes = 0

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        """Record one serialized message (topic as given to the constructor, log time in ns).
        Raises RecordingError once when the bag has failed; later calls do nothing."""
        w = self.writer
        if w is None:
            return
        if w.error:
            self._stop(w.error)
        w.add(self._cids[topic], t_ns, data)
        self.counts[topic] += 1
        if not self._splitting:
            return
        self._part_bytes += len(data)
        if (self.split_bytes and self._part_bytes >= self.split_bytes) or \
                (self.split_seconds and time.monotonic() - self._opened_at >= self.split_seconds):
            w.close(wait=False)
            self.part += 1
            self._open()

    def poll(self) -> None:
        """Flush a chunk older than the flush period (call a few times a period: a topic that
        goes quiet still reaches the disk in time); raises RecordingError as write() does."""
        w = self.writer
        if w is None:
            return
        if w.error:
            self._stop(w.error)
        if w.due():
            w.flush()

    def _stop(self, why: str) -> None:
        self.failed = why
        self._close_quietly()
        raise RecordingError(why)

    def _close_quietly(self) -> None:
        w, self.writer = self.writer, None
        if w is not None:
            w.close(wait=False)

    def close(self) -> None:
        """Finish every file (summary, metadata.yaml), waiting for the writer threads."""
        self.writer = None
        for f in self._files:
            f.close(wait=True)
        if not self.failed:
            self.failed = next((f.error for f in self._files if f.error), "")
        # what reached the disk, per topic
        for t, k in self._cids.items():
            self.counts[t] = sum(f._disk_counts[k - 1] for f in self._files)
