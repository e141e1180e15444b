"""Freshness of a node's inputs: the node's clock read cheaply, the judgement of a stamp
against it, the latest sample of a stream, and the reporting of stale outputs (log lines and
diagnostics).

A stamp is judged against the node's ROS clock (`NowNs`: the system clock, or /clock under
use_sim_time, so that stamps of simulation time compare with simulation time). It is taken
only within [now - timeout, now + AHEAD_TOLERANCE_NS]; one outside is rejected and counted
(`StampCheck`), never adopted. A sample taken is fresh while its stamp is within that window
and it arrived (time.monotonic) at most its timeout ago: a stamp ahead of the clock never
keeps a stream fresh longer than one that is not, and a step of the wall clock makes a
stored sample stale, never fresh for longer.
"""
from __future__ import annotations

import time

# How far ahead of the node's clock a stamp may be and still be taken (ns). On one host every
# stamp and every node clock read the same clock, so a stamp taken on arrival is not ahead of
# it; ahead are: under use_sim_time, the samples of a bridge cycle that reach a node before
# that cycle's /clock has been handled by the node's executor (the bridge publishes /clock and
# the samples together; composed, the samples are delivered first, and /clock waits in the
# executor: one 1 ms period, more when the executor is behind); across hosts (teleop's Joy
# from a laptop), the hosts' clock offset (NTP or chrony on a LAN: about a millisecond). 50 ms
# is 50 control periods above the first and far above the second, and far below any error
# worth catching (a stamp of another clock, an hour off). A stamp taken ahead still goes
# stale its timeout after it arrived (`Latest.get`).
AHEAD_TOLERANCE_NS = 50_000_000


class StampCheck:
    """Judges the stamps of one input against the node's clock, counting the rejected ones:
    `ahead` (beyond AHEAD_TOLERANCE_NS ahead of the clock), `behind` (older than the timeout)."""

    __slots__ = ("ahead", "behind", "tolerance_ns", "last_reason")

    def __init__(self, tolerance_ns: int = AHEAD_TOLERANCE_NS):
        self.ahead = 0
        self.behind = 0
        self.tolerance_ns = tolerance_ns
        self.last_reason = ""

    @property
    def rejected(self) -> int:
        return self.ahead + self.behind

    def accept(self, now_ns: int, stamp_ns: int, max_age_ns: int) -> bool:
        """Whether now_ns - max_age_ns <= stamp_ns <= now_ns + tolerance; a rejection is counted."""
        age = now_ns - stamp_ns
        if age > max_age_ns:
            self.behind += 1
            self.last_reason = f"stamp {age * 1e-9:.6g} s old (timeout {max_age_ns * 1e-9:g} s)"
            return False
        if age < -self.tolerance_ns:
            self.ahead += 1
            self.last_reason = (f"stamp {-age * 1e-9:.6g} s ahead of the clock "
                                f"(tolerance {self.tolerance_ns * 1e-9:g} s)")
            return False
        return True


class NowNs:
    """node.get_clock().now().nanoseconds without building an rclpy Time per call (several
    calls a cycle would cost a noticeable share of the composed loop). ROS time without an active /clock
    source is the system clock, CLOCK_REALTIME, which time.time_ns() reads; whether /clock
    drives the clock (use_sim_time) is looked up every 0.1 s, the monotonic clock read at
    every LOOK_EVERY-th call only (several calls a cycle)."""

    LOOK_EVERY = 16

    def __init__(self, node):
        from rclpy.clock import ClockType

        self.clock = node.get_clock()
        self._ros = self.clock.clock_type == ClockType.ROS_TIME
        self._system = self.clock.clock_type == ClockType.SYSTEM_TIME
        self._sim = True
        self._check_at = 0.0
        self._skip = 0
        self._wall = self._system           # time.time_ns() is the clock (else the rclpy clock's now())

    def __call__(self) -> int:
        skip = self._skip
        if skip:
            self._skip = skip - 1
            return time.time_ns() if self._wall else self.clock.now().nanoseconds
        return self._look()

    def _look(self) -> int:
        """Every LOOK_EVERY-th call: whether /clock drives the clock (every 0.1 s), then now."""
        self._skip = self.LOOK_EVERY - 1
        if self._ros:
            t = time.monotonic()
            if t >= self._check_at:
                self._sim, self._check_at = self.clock.ros_time_is_active, t + 0.1
            self._wall = not self._sim
        return time.time_ns() if self._wall else self.clock.now().nanoseconds


class Latest:
    """The newest sample of a stream (decoded fields) taken by `offer`: its header stamp in
    nanoseconds and its arrival (time.monotonic_ns)."""

    __slots__ = ("stamp_ns", "values", "arrived_ns", "check")

    def __init__(self):
        self.stamp_ns = 0
        self.values = None
        self.arrived_ns = 0
        self.check = StampCheck()

    def set(self, stamp_ns: int, values) -> None:
        """Take a sample without judging its stamp (it arrived now)."""
        self.stamp_ns, self.values, self.arrived_ns = stamp_ns, values, time.monotonic_ns()

    def offer(self, now_ns: int, stamp_ns: int, values, max_age_ns: int) -> bool:
        """Take the sample if its stamp is within [now - max_age, now + tolerance]; else keep
        the one before, count the rejection (`check`) and return False."""
        if not self.check.accept(now_ns, stamp_ns, max_age_ns):
            return False
        self.set(stamp_ns, values)
        return True

    def get(self, now_ns: int, max_age_ns: int):
        """The values, or None when missing, older than max_age_ns (stamp or arrival) or
        stamped beyond the tolerance ahead of now_ns."""
        if self.values is None:
            return None
        age = now_ns - self.stamp_ns
        if age > max_age_ns or age < -self.check.tolerance_ns or \
                time.monotonic_ns() - self.arrived_ns > max_age_ns:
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
