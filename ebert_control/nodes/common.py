"""What every eBert node shares: config loading that fails before anything starts, QoS,
the latest-sample holder, and a main() that spins on the EventsExecutor and shuts down cleanly."""
from __future__ import annotations

import signal
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .. import config
from ..schema import ConfigError

# 1 kHz streams: the newest sample is what matters; a late one is worth nothing.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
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
    """Counts stale outputs, logs transitions, publishes a 1 Hz DiagnosticStatus."""

    def __init__(self, node, name: str, inputs):
        from diagnostic_msgs.msg import DiagnosticArray

        self.node, self.name, self.inputs = node, name, inputs
        self.stale = False
        self.stale_count = 0
        self.ok_count = 0
        self.transitions = 0
        self._last_log = 0.0
        self.cause = ""
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        node.create_timer(1.0, self.publish)

    def update(self, stale: bool, cause: str = "") -> None:
        if stale:
            self.stale_count += 1
        else:
            self.ok_count += 1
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

        st = DiagnosticStatus(name=f"{self.name}: inputs", hardware_id="")
        st.level = DiagnosticStatus.WARN if self.stale else DiagnosticStatus.OK
        st.message = f"stale: {self.cause}" if self.stale else "fresh"
        st.values = [KeyValue(key="inputs", value=", ".join(self.inputs)),
                     KeyValue(key="stale_outputs", value=str(self.stale_count)),
                     KeyValue(key="fresh_outputs", value=str(self.ok_count))]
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
    """SIGINT/SIGTERM set it; the spin loop checks it between callbacks.

    rclpy's own signal handling does not stop the EventsExecutor here (measured: spin()
    ignores SIGINT and shutdown() hangs), so we install Python handlers and spin_once.
    """

    def __init__(self):
        self.set = False
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, *_):
        self.set = True


def spin_until_shutdown(executor, flag: ShutdownFlag, until=None, period: float = 0.05) -> None:
    """Spin until the flag (or `until()`) is set, looking every `period` seconds.

    spin_until_future_complete on a future that never completes, with a timeout, lets the
    executor handle every event in between without coming back to Python: spin_once would
    return after each event (measured: about 10 us of Python per event at 10 events/ms)."""
    from rclpy.task import Future

    never = Future()
    while not flag.set and rclpy.ok() and (until is None or not until()):
        executor.spin_until_future_complete(never, timeout_sec=period)


def spin_for(executor, seconds: float, flag: ShutdownFlag | None = None, step: float = 0.05) -> None:
    """Spin for `seconds` (or until the flag is set), the executor handling events in between."""
    from rclpy.task import Future

    never = Future()
    end = time.perf_counter() + seconds
    while (left := end - time.perf_counter()) > 0 and not (flag is not None and flag.set):
        executor.spin_until_future_complete(never, timeout_sec=min(step, left))


def run(node_factory, args=None, executor: str = "events") -> int:
    """Create the node, spin until Ctrl-C / SIGTERM, call node.on_shutdown(), exit status."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    flag = ShutdownFlag()
    node = None
    status = 0
    try:
        node = node_factory()
        ex = make_executor(executor)
        ex.add_node(node)
        spin_until_shutdown(ex, flag)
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
