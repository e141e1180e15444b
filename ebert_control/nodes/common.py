"""What every eBert node shares: config loading that fails before anything starts, QoS,
the latest-sample holder, and a main() that spins on the EventsExecutor and shuts down cleanly."""
from __future__ import annotations

import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import config
from ..schema import ConfigError

# 1 kHz streams: the newest sample is what matters; a late one is worth nothing.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)


def freeze_heap() -> None:
    """Collect once, then move every object alive (modules, nodes, models) out of the
    collector's reach (gc.freeze), so that later collections walk only objects made since.
    A full collection over a built graph takes tens of milliseconds, which would stall the
    1 kHz loop that long, and the middle generation's pauses shrink too. Call when the graph
    is built."""
    import gc

    gc.collect()
    gc.freeze()


class NowNs:
    """node.get_clock().now().nanoseconds without building an rclpy Time per call (several
    calls a cycle would cost a noticeable share of the composed loop). ROS time without an active /clock
    source is the system clock, CLOCK_REALTIME, which time.time_ns() reads; whether /clock
    drives the clock (use_sim_time) is looked up every 0.1 s."""

    def __init__(self, node):
        from rclpy.clock import ClockType

        self.clock = node.get_clock()
        self._ros = self.clock.clock_type == ClockType.ROS_TIME
        self._system = self.clock.clock_type == ClockType.SYSTEM_TIME
        self._sim = True
        self._check_at = 0.0

    def __call__(self) -> int:
        if self._system:
            return time.time_ns()
        if self._ros:
            t = time.monotonic()
            if t >= self._check_at:
                self._sim, self._check_at = self.clock.ros_time_is_active, t + 0.1
            if not self._sim:
                return time.time_ns()
        return self.clock.now().nanoseconds


def stream_subscription(node, msg_type, topic: str, callback, profile: QoSProfile = STREAM_QOS):
    """A raw (serialized) subscription to a 1 kHz stream with STREAM_QOS, whose history,
    depth and reliability can be overridden the standard ROS way, by read-only parameters
    `qos_overrides./<topic>.subscription.depth` etc. Depth 1 is right for the control loop
    (a late sample is worth nothing, and a backlog never drains when the loop runs near
    its CPU budget, so a deeper queue answers fewer cycles with a fresh command); a deeper queue (5, as sensor-data QoS) keeps every sample through bursts where
    there is CPU to spare, e.g. estimation feeding a recorder. With in-process delivery on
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
    except Exception:                        # noqa: BLE001: reporting must not raise either
        print(text, file=sys.stderr)


_LOCAL: dict = {}            # (id(context), topic name, message type) -> _LocalTopic
_REGISTERED: dict = {}       # id(node) -> [(topic entry, callback)], released by release_streams


def intra_process(node) -> bool:
    """Whether the node takes part in in-process delivery (read-only parameter
    use_intra_process_comms, declared on first use)."""
    from rcl_interfaces.msg import ParameterDescriptor

    if not node.has_parameter(INTRA_PROCESS_PARAMETER):
        node.declare_parameter(INTRA_PROCESS_PARAMETER, False, ParameterDescriptor(
            read_only=True, description="deliver 1 kHz streams to nodes in this process directly, not over DDS"))
    return bool(node.get_parameter(INTRA_PROCESS_PARAMETER).value)


def _local_topic(node, topic_name: str, msg_type) -> _LocalTopic:
    key = (id(node.context), topic_name, msg_type)
    entry = _LOCAL.get(key)
    if entry is None:
        entry = _LOCAL[key] = _LocalTopic()
    return entry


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
    stream within 0.1 s."""

    __slots__ = ("pub", "local", "_dds", "_check_at")

    def __init__(self, node, msg_type, topic: str):
        self.pub = node.create_publisher(msg_type, topic, STREAM_QOS)
        self.local = _local_topic(node, node.resolve_topic_name(topic), msg_type) if intra_process(node) else None
        self._dds, self._check_at = True, 0.0

    def publish(self, data) -> None:
        t = time.monotonic()
        if t >= self._check_at:
            local_readers = len(self.local.callbacks) if self.local is not None else 0
            self._dds, self._check_at = self.pub.get_subscription_count() > local_readers, t + 0.1
        local = self.local
        if local is not None and local.callbacks:
            if not isinstance(data, bytes):
                from rclpy.serialization import serialize_message

                data = serialize_message(data)
            if self._dds:
                local.recent.add(data)
            for callback in local.callbacks:
                try:                                 # free in 3.11 when nothing raises
                    callback(data)
                except Exception as exc:             # noqa: BLE001: never unwinds the publisher's cycle
                    delivery_failed(local, callback, exc)
        if self._dds:
            self.pub.publish(data)


class StreamNode(Node):
    """An rclpy Node whose in-process stream subscriptions go when it is destroyed."""

    def destroy_node(self):
        release_streams(self)
        return super().destroy_node()


def stream_publisher(node, msg_type, topic: str) -> StreamPublisher:
    """A publisher of a 1 kHz stream (STREAM_QOS), in-process delivery per the node's parameter."""
    return StreamPublisher(node, msg_type, topic)


# State topics: late joiners get the last value.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class StartupError(RuntimeError):
    """A node cannot start (bad configuration); main() reports it and exits with status 2."""


def load_config(node, kind: str, parameter: str):
    """Load config `kind` from the file named by string parameter `parameter` ('' = default)."""
    path = node.get_parameter(parameter).value or None
    try:
        return config.load(kind, path)
    except ConfigError as exc:
        raise StartupError(str(exc)) from None


class Latest:
    """The newest sample of a stream (decoded fields) and its header stamp in nanoseconds."""

    __slots__ = ("stamp_ns", "values")

    def __init__(self):
        self.stamp_ns = 0
        self.values = None

    def set(self, stamp_ns: int, values) -> None:
        self.stamp_ns, self.values = stamp_ns, values

    def get(self, now_ns: int, max_age_ns: int):
        """The values, or None when missing or older than max_age_ns."""
        if self.values is None or now_ns - self.stamp_ns > max_age_ns:
            return None
        return self.values


class StaleReporter:
    """Counts stale outputs, logs transitions, publishes a 1 Hz DiagnosticStatus.

    Start-up is not a fault: until the inputs are fresh for the first time the node is
    'starting' (one info line, diagnostics OK "starting: waiting for <input>"); only an input
    that goes stale after that, or that has not come STARTUP_GRACE seconds after start, is
    reported as stale (warning, diagnostics WARN)."""

    STARTUP_GRACE = 5.0      # s without any fresh input after start before it counts as a fault

    def __init__(self, node, name: str, inputs, hardware_id: str | None = None):
        from diagnostic_msgs.msg import DiagnosticArray

        if hardware_id is None:                      # the robot, as the description names it
            from ..robot import default

            hardware_id = default().name
        self.node, self.name, self.inputs, self.hardware_id = node, name, inputs, hardware_id
        self.stale = False
        self.stale_count = 0
        self.ok_count = 0
        self.transitions = 0
        self._last_log = 0.0
        self.cause = ""
        self.starting = True
        self._started_at = time.monotonic()
        self._start_logged = False
        self.extra: dict = {}                # more key -> value pairs for the diagnostics (counters)
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        node.create_timer(1.0, self.publish)

    def update(self, stale: bool, cause: str = "") -> None:
        if stale:
            self.stale_count += 1
        else:
            self.ok_count += 1
        if self.starting:
            if not stale:
                self.starting = False
                self.node.get_logger().info("inputs fresh: running")
            elif not self._start_logged:
                self._start_logged = True
                self.node.get_logger().info(f"starting: waiting for {cause or ', '.join(self.inputs)}")
                self.cause = cause
                return
            elif time.monotonic() - self._started_at < self.STARTUP_GRACE:
                self.cause = cause
                return
            else:
                self.starting = False            # no input long after start: that is a fault
        if stale != self.stale:
            self.transitions += 1
            now = time.monotonic()
            if now - self._last_log > 1.0:           # a flapping input logs once a second, not per flip
                self._last_log = now
                if stale:
                    self.node.get_logger().warning(f"input stale ({cause}): output marked stale "
                                                   f"({self.transitions} changes so far)")
                else:
                    self.node.get_logger().info("inputs fresh again")
            self.stale, self.cause = stale, cause if stale else ""

    def publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        st = DiagnosticStatus(name=f"{self.name}: inputs", hardware_id=self.hardware_id)
        st.level = DiagnosticStatus.WARN if self.stale else DiagnosticStatus.OK
        st.message = f"stale: {self.cause}" if self.stale else \
            f"starting: waiting for {self.cause or ', '.join(self.inputs)}" if self.starting else "fresh"
        st.values = [KeyValue(key="inputs", value=", ".join(self.inputs)),
                     KeyValue(key="stale_outputs", value=str(self.stale_count)),
                     KeyValue(key="fresh_outputs", value=str(self.ok_count))]
        st.values += [KeyValue(key=k, value=str(v)) for k, v in self.extra.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)


def make_executor(kind: str = "events"):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor {kind!r} (events, single)")


class ShutdownFlag:
    """SIGINT/SIGTERM set it and wake the spin in progress.

    rclpy's own signal handling does not stop the EventsExecutor (spin() ignores SIGINT and
    shutdown() hangs), so this installs Python handlers and spins in slices; the handler also
    completes the future the current slice waits on, so a signal ends the spin at once.
    """

    def __init__(self):
        self.set = False
        self._waking: list = []                  # futures of the slices in progress
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, *_):
        self.set = True
        for future in list(self._waking):
            _complete(future)


def _complete(future) -> None:
    if not future.done():
        future.set_result(None)


def spin_slice(executor, seconds: float, flag: ShutdownFlag | None = None) -> None:
    """Spin for `seconds` at most, handling events in between; back on time (or at once on a
    signal) even when the graph is overloaded.

    spin_until_future_complete lets the executor handle every event without coming back to
    Python (spin_once would return after each event, a cost of its own at 1 kHz). Its timeout
    alone is not enough: when callbacks are due faster than they run (a 1 kHz callback taking
    over 1 ms), the EventsExecutor never looks at it and the call never returns. A timer
    thread completes the future the executor waits on instead, which it does notice."""
    from rclpy.task import Future

    wake = Future()
    timer = threading.Timer(seconds, _complete, (wake,))
    timer.daemon = True
    if flag is not None:
        flag._waking.append(wake)
    timer.start()
    try:
        if flag is None or not flag.set:
            executor.spin_until_future_complete(wake, timeout_sec=seconds)
    finally:
        timer.cancel()
        if flag is not None:
            flag._waking.remove(wake)


def spin_until_shutdown(executor, flag: ShutdownFlag, until=None, period: float = 0.05) -> None:
    """Spin until the flag (or `until()`) is set, looking every `period` seconds."""
    while not flag.set and rclpy.ok() and (until is None or not until()):
        spin_slice(executor, period, flag)


def spin_for(executor, seconds: float, flag: ShutdownFlag | None = None, step: float = 0.05) -> None:
    """Spin for `seconds` (or until the flag is set), the executor handling events in between."""
    end = time.perf_counter() + seconds
    while (left := end - time.perf_counter()) > 0 and not (flag is not None and flag.set):
        spin_slice(executor, min(step, left), flag)


def pin_process(cpus) -> set:
    """Pin every thread of this process to `cpus` (the DDS threads too; later threads inherit).

    os.sched_setaffinity(0, ...) moves only the calling thread, so each thread of
    /proc/self/task is moved. Raises ValueError naming CPUs the machine does not have or
    this process may not use."""
    want = {int(c) for c in cpus}
    present = set(range(os.cpu_count() or 1))
    if not want or not want <= present:
        raise ValueError(f"cpu_affinity {sorted(want)}: this machine has CPUs {sorted(present)}")
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), want)
        except ProcessLookupError:                   # the thread ended meanwhile
            pass
        except OSError as exc:                       # e.g. outside this container's cpuset
            raise ValueError(f"cpu_affinity {sorted(want)}: {exc.strerror}") from None
    return want


def apply_cpu_affinity(node) -> None:
    """The `cpu_affinity` parameter of a node run as its own process: CPUs to pin the process
    to (ros2_control_node has the same), none = the scheduler's choice. Measured here: with the
    bridge and the estimation process each on its own core the bridge delivered 996.7 Hz,
    unpinned 963 Hz."""
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import ParameterUninitializedException
    from rclpy.parameter import Parameter

    node.declare_parameter("cpu_affinity", Parameter.Type.INTEGER_ARRAY,
                           ParameterDescriptor(description="CPUs to pin this process to (empty: any)", read_only=True))
    try:
        cpus = list(node.get_parameter("cpu_affinity").value)
    except ParameterUninitializedException:
        return
    if cpus:
        try:
            pinned = pin_process(cpus)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        node.get_logger().info(f"pinned to CPUs {sorted(pinned)}")


def checked_parameter_files(args=None):
    """The --ros-args --params-file files of this process, read and checked (ros_params.py:
    structure, nodes, types, ranges) before rclpy sees them; StartupError names file, node,
    key and reason."""
    from .. import ros_params

    try:
        return ros_params.ParameterFiles(ros_params.files_from_args(sys.argv if args is None else args))
    except ConfigError as exc:
        raise StartupError(str(exc)) from None


def create_checked(node_factory, files):
    """node_factory() with rclpy's refusals of a parameter file's values (type, descriptor
    range) reported by file, node and key; then every key the files address to this node by
    name must be one it declared."""
    from rclpy.exceptions import ParameterException

    try:
        node = node_factory()
    except ParameterException as exc:
        text = str(exc)
        key = text.rsplit(": ", 1)[-1]
        raise StartupError(f"{files.source_of(key) or 'parameters'}: key '{key}': {text.rsplit(': ', 1)[0]}") from None
    try:
        files.check_declared(node.get_name(), node.get_namespace(), node.list_parameters([], 0).names)
    except ConfigError as exc:
        node.destroy_node()
        raise StartupError(str(exc)) from None
    return node


def log_up(node) -> None:
    """The node's one 'up' line: what it is connected to."""
    from .node_help import connections

    node.get_logger().info(f"up: {connections(node)}")


def run(node_factory, args=None, executor: str = "events") -> int:
    """Create the node, spin until Ctrl-C / SIGTERM, call node.on_shutdown(), exit status.
    --help / -h (before --ros-args) prints the node's parameters, topics and services and
    returns 0 without creating anything (nodes/node_help.py). Parameter files given with
    --ros-args --params-file are checked first (exit 2)."""
    argv = sys.argv if args is None else list(args)
    if isinstance(node_factory, type):
        from .node_help import print_help, wants_help

        if wants_help(argv):
            return print_help(node_factory, argv)
    try:
        files = checked_parameter_files(args)
    except StartupError as exc:
        print(f"{getattr(node_factory, '__name__', 'node')}: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    flag = ShutdownFlag()
    node = None
    status = 0
    try:
        node = create_checked(node_factory, files)
        apply_cpu_affinity(node)
        log_up(node)
        ex = make_executor(executor)
        ex.add_node(node)
        freeze_heap()
        spin_until_shutdown(ex, flag, until=lambda: getattr(node, "exit_status", None) is not None)
        status = getattr(node, "exit_status", None) or 0
    except StartupError as exc:
        print(f"{getattr(node_factory, '__name__', 'node')}: {exc}", file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            shutdown = getattr(node, "on_shutdown", None)
            if shutdown is not None:
                shutdown()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status
