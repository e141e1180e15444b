"""hardware_bridge: the only node that touches hardware (or its loopback fake).

A ROS 2 lifecycle node (rclpy.lifecycle, as ros2_control's hardware components):
unconfigured -> configure (open the buses, check and configure the drives: they stay
disabled) -> inactive -> activate (enable the drives; refused with the reason: e-stop
latched, no valid sensor data, outside the position limits, a drive in fault) -> active ->
deactivate (hold, quick stop, disable) -> inactive -> cleanup / shutdown (disable, let the
buses go). The bridge leaving its enabled modes by itself (a fault, the e-stop) deactivates
the node. With configure_at_start (default) the node configures itself when it starts and a
start whose drives do not answer ends with status 2.

Publishes motor_states, link_states, imu/data_raw at the bridge rate while configured
(link_states and imu/data_raw only while the sensor board marks them valid) and
/diagnostics at 10 Hz; subscribes motor_commands and e_stop; serves ~/enable (activate),
~/disable (deactivate), ~/e_stop, ~/reset_e_stop, ~/reset_faults (std_srvs/Trigger) beside
the lifecycle services. An unrecoverable error (docs/safety.md) disables what it can, closes
the buses and exits with status 1. Parameters: robot_config, bridge_config (YAML paths,
'' = config/), transport and plant (override the YAML), velocity_limit (rad/s, <= 5),
configure_at_start, thread_priority (SCHED_FIFO for the cycle's thread only) and lock_memory
(mlockall), as ros2_control_node has them; refused at start where the process lacks the
permission.
The velocity limiter applies min(velocity_limit, the controller's controller/velocity_limit)
and publishes the one in force, latched, on ~/velocity_limit (std_msgs/Float64). Only the
controller node's publication counts: while another node also publishes on
controller/velocity_limit (rclpy gives a subscriber no publisher identity, so a message cannot
be told apart), a value may lower the limit in force but never raise it, and the other
publishers are named in a warning and in /diagnostics (velocity_limit_foreign).
A motor command stamped ahead of the bridge's clock, or stamped (non-zero) older than the
command timeout, is refused and counted (commands_rejected; a zero stamp is an unstamped
command, judged by its arrival only); the command watchdog runs on arrival time.
"""
from __future__ import annotations

import sys
import threading
import time

import can
import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Float64
from std_srvs.srv import Trigger

from .. import params
from ..bridge.core import Bridge, BridgeState
from ..drives.interface import DriveError
from ..drives.transports import open_board, open_transport
from ..robot import from_settings as robot_from_settings
from ..schema import ConfigError
from .configuration import StartupError, load_config
from .parameters import declare, guard
from .staleness import NowNs, StampCheck
from .startup import run
from .streams import LATCHED_QOS, release_streams, stream_publisher, stream_subscription
from .wire import WireError, joint_state_codec, raw_imu_codec

CONTROLLER_NODE = "controller"       # the one node whose controller/velocity_limit counts
# a command may be stamped this far ahead of the bridge's clock (the controller's clock, read
# a little after the bridge stamped the cycle it answers, on another clock of the same kind)
STAMP_AHEAD_TOLERANCE_NS = 5_000_000


def build_bridge(robot, settings, transport: str, plant: str) -> Bridge:
    """The Bridge on the transport table's `transport` (drives/transports.py), configured, and
    the sensor board's reader; the transport's close takes down whatever it started (a
    loopback's emulated drives)."""
    master = open_transport(transport, settings, robot, plant=plant)
    try:
        board = open_board(settings, master)
    except BaseException:
        master.close()
        raise
    return Bridge(robot, settings, master, board)


class LatencyRing:
    """The last `size` latencies (s) in a fixed array: constant memory for soak runs."""

    def __init__(self, size: int = 120_000):
        self.buf = np.zeros(size)
        self.n = 0

    def append(self, v: float) -> None:
        self.buf[self.n % len(self.buf)] = v
        self.n += 1

    def values(self) -> np.ndarray:
        return self.buf[:min(self.n, len(self.buf))].copy()

    def clear(self) -> None:
        self.n = 0


class HardwareBridgeNode(LifecycleNode):
    def __init__(self, **kwargs):
        super().__init__("hardware_bridge", **kwargs)
        self._now = NowNs(self)
        declare(self, "hardware_bridge", ("robot_config", "bridge_config", "transport", "plant", "configure_at_start"))
        robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        settings = load_config(self, "bridge", "bridge_config")
        transport = self.get_parameter("transport").value or settings.transport
        plant = self.get_parameter("plant").value or settings.plant
        # every refusal (the spec's checks of each value) before any bus is opened
        declare(self, "hardware_bridge", ("velocity_limit",),
                {"velocity_limit": float(settings.safety.velocity_limit)})
        self.velocity_limit = float(self.get_parameter("velocity_limit").value)
        self.robot, self.settings = robot, settings
        self._thread_priority = self._realtime_knobs()
        self.plant_name = plant
        self.bridge: Bridge | None = None
        # the limit in force: min(velocity_limit, the controller's), published latched
        self._controller_limit: float | None = None
        self.velocity_limit_foreign = 0          # messages on controller/velocity_limit with another publisher present
        self._foreign_reported: tuple = ()
        self.pub_velocity_limit = self.create_publisher(Float64, "~/velocity_limit", LATCHED_QOS)
        self._apply_velocity_limit()
        self.create_subscription(Float64, "controller/velocity_limit", self._on_controller_limit, LATCHED_QOS)
        self.exit_status = None                  # set on an unrecoverable error: run() exits with it
        self._refusal = ""
        self._finished = False
        guard(self, "hardware_bridge", self._on_parameters)
        self.transport_name = transport
        self.create_service(Trigger, "~/enable", self._srv_enable)

        self.pub_motor = stream_publisher(self, JointState, "motor_states")
        self.pub_link = stream_publisher(self, JointState, "link_states")
        self.pub_imu = stream_publisher(self, Imu, "imu/data_raw")
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        stream_subscription(self, JointState, "motor_commands", self._on_command)
        self.create_subscription(Bool, "e_stop", self._on_estop_topic, 10)
        self.create_service(Trigger, "~/disable", self._srv_disable)
        self.create_service(Trigger, "~/e_stop", self._srv_estop)
        self.create_service(Trigger, "~/reset_e_stop", self._srv_reset)
        self.create_service(Trigger, "~/reset_faults", self._srv_reset_faults)
        # 1 kHz topics go out and come in as serialized bytes (nodes/wire.py says why)
        self._c_motor = joint_state_codec()
        self._c_link = joint_state_codec(effort=False)
        self._c_imu = raw_imu_codec(robot.frames["imu"])
        self._c_command = joint_state_codec(velocity=False, effort=False, check_lengths=False)
        self._last_reject = ""
        # loop statistics (ebert-bench loop): cycles, cycles whose command answered the
        # previous cycle's sensor data, sensor-to-command latencies (s)
        self.loop_cycles = 0
        self.loop_fresh = 0
        self.loop_latency = LatencyRing()
        self._synced_enabled: bool | None = None     # _sync_lifecycle's last look
        self._sync_skip = 0
        self._published: dict[int, float] = {}
        self._last_stamp_ns = -1
        self._answered = False
        self.max_command_gap = 0.0
        self.command_gaps_over_5ms = 0
        self._last_command_at = None
        # With the physics plant the simulation is the time base: every cycle advances it by
        # one period, the bridge publishes /clock and stamps with it, and the other nodes run
        # with use_sim_time. Then a graph slower than real time still measures true frequencies.
        self.sim_time = plant == "sim" and transport == "loopback"
        self._sim_ns = self.get_clock().now().nanoseconds
        self._period_ns = int(round(1e9 / settings.rate_hz))
        self._command_timeout_ns = int(settings.safety.command_timeout * 1e9)
        self.command_stamps = StampCheck(STAMP_AHEAD_TOLERANCE_NS)     # motor commands' stamps, judged
        timer_clock = None
        if self.sim_time:
            from rclpy.clock import Clock, ClockType
            from rosgraph_msgs.msg import Clock as ClockMsg

            self.pub_clock = self.create_publisher(ClockMsg, "/clock", 10)
            self._clock_msg = ClockMsg()
            timer_clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(1.0 / settings.rate_hz, self._cycle, clock=timer_clock)
        self.create_timer(0.1, self._diagnostics)
        if self.get_parameter("configure_at_start").value:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise StartupError(self._refusal)
            self.get_logger().info(f"bridge up: transport {transport}, plant {plant}, drives disabled "
                                   "(call ~/enable to enable)")

    # ---- lifecycle ------------------------------------------------------------------------------
    def lifecycle_state(self) -> str:
        return self._state_machine.current_state[1]

    def on_configure(self, state) -> TransitionCallbackReturn:
        """Open the buses, check and configure the drives (they stay disabled)."""
        try:
            self.bridge = build_bridge(self.robot, self.settings, self.transport_name, self.plant_name)
            self._apply_velocity_limit()
        except (ConfigError, ValueError, OSError, DriveError, can.CanError, StartupError) as exc:
            self._refusal = f"{self.transport_name}: {exc}"
            self.get_logger().error(f"configure refused: {self._refusal}")
            self.bridge = None
            return TransitionCallbackReturn.FAILURE
        self._finished = False
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state) -> TransitionCallbackReturn:
        """Enable the drives (refused with the reason). An exception here is a refusal that
        names it, logged with its traceback; the bridge is told to disable (rclpy itself
        would turn it into an unexplained ERROR transition)."""
        b = self.bridge
        try:
            if b.state in (BridgeState.ENABLING, BridgeState.ACTIVE):
                return TransitionCallbackReturn.SUCCESS
            ok, why = b.request_enable()
        except Exception as exc:                 # noqa: BLE001 - reported as the refusal, drives told to disable
            import traceback

            why = f"activate failed: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"{why}\n{traceback.format_exc()}")
            try:
                b.request_disable(why)
            except Exception:                    # noqa: BLE001 - the cycle's own safe state still applies
                pass
            self._refusal = why
            return TransitionCallbackReturn.FAILURE
        self._refusal = "" if ok else why
        if not ok:
            self.get_logger().warning(f"activate refused: {why}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        """The stop sequence: hold, quick stop, disable (the cycle carries it out)."""
        self.bridge.request_disable("deactivate")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        self._release("cleanup")
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state=None):
        """The lifecycle shutdown transition, and the process's exit (startup.run calls it
        without a state): disable the drives, let the buses go."""
        if state is None:
            try:
                if self.lifecycle_state() in ("unconfigured", "inactive", "active"):
                    self.trigger_shutdown()
            except Exception:                    # noqa: BLE001 - the drives are disabled below anyway
                pass
            self._release("shutdown")
            return None
        self._release("shutdown")
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state) -> TransitionCallbackReturn:
        self._release("error")
        return TransitionCallbackReturn.SUCCESS

    def _release(self, why: str) -> None:
        """Disable the drives, close the buses and the board, once."""
        if self.bridge is None or self._finished:
            return
        self._finished = True
        ok = self.bridge.shutdown()
        self._drain_events()
        cause = f" ({self.bridge.fatal})" if self.bridge.fatal else ""
        which = f": {', '.join(self.bridge.not_disabled)}" if not ok and self.bridge.not_disabled else ""
        print(f"hardware_bridge: drives {'disabled' if ok else 'NOT confirmed disabled'}{which} at {why}{cause}",
              file=sys.stderr)
        self._last_bridge, self.bridge = self.bridge, None

    def _sync_lifecycle(self) -> None:
        """The node's state follows the bridge's: leaving the enabled modes by itself (a fault,
        the e-stop) deactivates; an enable made on the core directly activates."""
        enabled = self.bridge.state in (BridgeState.ENABLING, BridgeState.ACTIVE)
        if enabled is self._synced_enabled and self._sync_skip:
            self._sync_skip -= 1                 # nothing changed: the state machine is looked at every 64th cycle
            return
        self._synced_enabled, self._sync_skip = enabled, 63
        state = self.lifecycle_state()
        if state == "active" and not enabled:
            self.trigger_deactivate()
        elif state == "inactive" and enabled:
            self.trigger_activate()

    def enable(self) -> tuple[bool, str]:
        """Activate (the ~/enable alias): (accepted, reason)."""
        state = self.lifecycle_state()
        if self.bridge is None or state != "inactive":
            if state == "active":
                return False, f"already active ({self.bridge.state.value})"
            return False, f"cannot enable while {state}"
        ok = self.trigger_activate() == TransitionCallbackReturn.SUCCESS
        return ok, "enabling" if ok else self._refusal

    def destroy_node(self):
        """rclpy's LifecycleNode leaves its state machine to the garbage collector, which (with
        the heap frozen, freeze_heap) may run after the node is gone: a segfault at exit. The
        lifecycle services and the state machine go first, explicitly."""
        release_streams(self)
        for name in ("_service_change_state", "_service_get_state", "_service_get_available_states",
                     "_service_get_available_transitions", "_service_get_transition_graph"):
            srv = getattr(self, name, None)
            if srv is not None and srv in self._services:
                self.destroy_service(srv)
        self._state_machine.destroy_when_not_in_use()
        return super().destroy_node()

    def _realtime_knobs(self) -> int:
        """thread_priority and lock_memory (ros2_control_node's knobs): memory locked now, the
        priority checked now and given to the thread that runs the cycle at its first cycle."""
        from .. import realtime

        declare(self, "hardware_bridge", ("thread_priority", "lock_memory"))
        priority = int(self.get_parameter("thread_priority").value)
        try:
            if self.get_parameter("lock_memory").value:
                realtime.lock_memory()
            if priority:
                realtime.check_thread_priority(priority)
        except realtime.RealtimeError as exc:
            raise StartupError(str(exc)) from None
        return priority

    # ---- callbacks ----------------------------------------------------------------------------
    def _apply_velocity_limit(self) -> None:
        """The limiter at min(own cap, the controller's limit), and the one in force published
        (also while unconfigured: the limit the bridge will apply when configured)."""
        cap = self.velocity_limit
        v = cap if self._controller_limit is None else min(cap, self._controller_limit)
        if self.bridge is not None:
            self.bridge.set_velocity_limit(v)
        self.pub_velocity_limit.publish(Float64(data=float(v)))

    def _foreign_limit_publishers(self) -> list[str]:
        """The nodes other than the controller that publish on controller/velocity_limit."""
        ns = self.get_namespace().rstrip("/")
        topic = self.resolve_topic_name("controller/velocity_limit")
        out = []
        for info in self.get_publishers_info_by_topic(topic):
            if not (info.node_name == CONTROLLER_NODE and info.node_namespace.rstrip("/") == ns):
                out.append(f"{info.node_namespace.rstrip('/')}/{info.node_name}")
        return sorted(out)

    def _on_controller_limit(self, msg: Float64):
        v = float(msg.data)
        why = params.reason("hardware_bridge", "velocity_limit", v)       # the bridge's own range; NaN too
        if why:
            self.get_logger().warning(f"controller velocity limit refused: {why}")
            return
        foreign = self._foreign_limit_publishers()
        if foreign:
            self.velocity_limit_foreign += 1
            if tuple(foreign) != self._foreign_reported:
                self._foreign_reported = tuple(foreign)
                self.get_logger().warning(f"controller/velocity_limit has publishers other than the controller: "
                                          f"{', '.join(foreign)}; their values can only lower the limit")
            if self._controller_limit is not None and v > self._controller_limit:
                return                           # cannot be told from a foreign raise: ignored
        self._controller_limit = v
        self._apply_velocity_limit()

    def _on_parameters(self, params):
        for p in params:
            if p.name == "velocity_limit":
                try:
                    v = float(p.value)                   # in the spec's range (guard)
                    if self.bridge is not None:
                        self.bridge.set_velocity_limit(v)
                    self.velocity_limit = v
                except (ValueError, TypeError) as exc:
                    self._apply_velocity_limit()
                    return SetParametersResult(successful=False, reason=str(exc))
                self._apply_velocity_limit()
        return SetParametersResult(successful=True)

    def _on_command(self, data: bytes):
        try:
            sec, nanosec, position = self._c_command.decode(data)
            reason = None
        except WireError as exc:
            sec, nanosec, position, reason = 0, 0, None, str(exc)
        # loop statistics: a command stamped with the cycle it answers gives the
        # sensor-to-command latency; one answering the latest cycle counts as fresh
        ns = sec * 1_000_000_000 + nanosec
        sent = self._published.get(ns)
        now = time.perf_counter()
        if sent is not None:
            self.loop_latency.append(now - sent)
            if ns == self._last_stamp_ns:
                self._answered = True
        if self._last_command_at is not None:
            gap = now - self._last_command_at
            if gap > self.max_command_gap:
                self.max_command_gap = gap
            if gap > 0.005:
                self.command_gaps_over_5ms += 1
        self._last_command_at = now
        if self.bridge is None:
            return
        detail = ""
        if reason is None and ns:
            reason = self._stamp_refusal(ns)
            detail = f"{self.command_stamps.last_reason}; " if reason else ""
        reason = self.bridge.reject_command(reason) if reason else self.bridge.set_command(position)
        if reason is not None:
            if reason != self._last_reject:              # logged once per kind of refusal
                self.get_logger().warning(f"motor command rejected: {reason} ({detail}last safe command kept)")
                self._last_reject = reason

    def _stamp_refusal(self, ns: int) -> str | None:
        """Why a command stamped ns is refused (ahead of the bridge's clock, or older than the
        command timeout; counted in command_stamps), or None."""
        check = self.command_stamps
        ahead = check.ahead
        if check.accept(self._sim_ns if self.sim_time else self._now(), ns, self._command_timeout_ns):
            return None
        if check.ahead > ahead:
            return f"stamp ahead of the bridge's clock (beyond {check.tolerance_ns * 1e-6:g} ms)"
        return f"stamp too old (command_timeout {self._command_timeout_ns * 1e-6:g} ms)"

    def _on_estop_topic(self, msg: Bool):
        if msg.data and self.bridge is not None:
            self.bridge.e_stop("e-stop (topic)")
            self._sync_lifecycle()

    def _srv_enable(self, _req, resp):
        resp.success, resp.message = self.enable()
        return resp

    def _srv_disable(self, _req, resp):
        if self.bridge is None:
            resp.success, resp.message = True, f"{self.lifecycle_state()}: drives not configured"
            return resp
        if self.lifecycle_state() == "active":
            self.trigger_deactivate()
        self.bridge.request_disable()
        resp.success, resp.message = True, f"{self.bridge.state.value}: hold, quick stop, disable"
        return resp

    def _srv_estop(self, _req, resp):
        if self.bridge is not None:
            self.bridge.e_stop("e-stop (service)")
            self._sync_lifecycle()
        resp.success, resp.message = True, "e-stop latched"
        return resp

    def _srv_reset(self, _req, resp):
        resp.success, resp.message = self.bridge.reset_e_stop() if self.bridge is not None \
            else (False, "not configured")
        return resp

    def _srv_reset_faults(self, _req, resp):
        resp.success, resp.message = self.bridge.reset_faults() if self.bridge is not None \
            else (False, "not configured")
        return resp

    def _stamp(self) -> int:
        """This cycle's stamp, ns: the ROS clock, or the simulation's (then published on /clock)."""
        if not self.sim_time:
            return self._now()
        self._sim_ns += self._period_ns
        clock = self._clock_msg.clock
        clock.sec, clock.nanosec = divmod(self._sim_ns, 1_000_000_000)
        self.pub_clock.publish(self._clock_msg)
        return self._sim_ns

    def _cycle(self):
        if self.bridge is None:
            return
        if self._thread_priority:
            from .. import realtime

            realtime.set_thread_priority(self._thread_priority)      # this thread only
            self.get_logger().info(f"cycle thread {threading.get_native_id()}: SCHED_FIFO {self._thread_priority}")
            self._thread_priority = 0
        try:
            self._cycle_inner()
        except Exception as exc:                 # noqa: BLE001 - publishing must not leave a drive powered
            self.bridge.events.append(f"fault: exception in the node's cycle: {type(exc).__name__}: {exc}")
            self.bridge.request_disable(f"exception in the node's cycle: {type(exc).__name__}: {exc}")
            self._errors_in_row = getattr(self, "_errors_in_row", 0) + 1
            if self._errors_in_row >= 5:
                self.bridge.emergency_close(f"exception in the node's cycle: {type(exc).__name__}: {exc}")
        else:
            self._errors_in_row = 0
        try:
            self._sync_lifecycle()
        except Exception as exc:                 # noqa: BLE001 - reported; the cycle goes on
            self.get_logger().error(f"lifecycle transition failed: {exc}")
        if self.bridge.fatal and self.exit_status is None:
            self._drain_events()
            self.get_logger().fatal(f"unrecoverable: {self.bridge.fatal}; exiting")
            self.exit_status = 1

    def _drain_events(self):
        for event in self.bridge.events:
            if "fault" in event or "safe" in event or "fatal" in event or event.startswith("error"):
                self.get_logger().warning(event)
            else:
                self.get_logger().info(event)
        self.bridge.events.clear()

    def _cycle_inner(self):
        self.loop_cycles += 1
        if self._answered:
            self.loop_fresh += 1
        self._answered = False
        r = self.bridge.cycle()
        ns = self._stamp()
        self._published[ns] = time.perf_counter()
        self._last_stamp_ns = ns
        if len(self._published) > 64:
            self._published.pop(next(iter(self._published)))
        sec, nanosec = divmod(ns, 1_000_000_000)
        self.pub_motor.send(self._c_motor, sec, nanosec, r.theta, r.thetad, r.torque)
        # data the sensor board marked invalid is not published: its readers see it stale
        if r.link_valid:
            self.pub_link.send(self._c_link, sec, nanosec, r.q, r.qd)
        if r.imu_valid:
            g, a = r.gyro, r.accel
            self.pub_imu.send(self._c_imu, sec, nanosec, g[0], g[1], g[2], a[0], a[1], a[2])
        if self.bridge.events:
            self._drain_events()

    def _diagnostics(self):
        b = self.bridge
        status = DiagnosticStatus(name="hardware_bridge: drives", hardware_id=self.transport_name)
        if b is None:
            status.level, status.message = DiagnosticStatus.OK, f"{self.lifecycle_state()}: drives not configured"
            status.values = [KeyValue(key="lifecycle", value=self.lifecycle_state())]
            msg = DiagnosticArray(status=[status])
            msg.header.stamp = self.get_clock().now().to_msg()
            self.pub_diag.publish(msg)
            return
        st = b.status()
        if st.fatal:
            status.level, status.message = DiagnosticStatus.ERROR, f"unrecoverable: {st.fatal}"
        elif st.state is BridgeState.ACTIVE:
            status.level, status.message = DiagnosticStatus.OK, "active"
        elif st.state is BridgeState.DISABLED and not st.cause:
            status.level, status.message = DiagnosticStatus.OK, "disabled"
        elif st.state is BridgeState.ERROR:
            status.level, status.message = DiagnosticStatus.ERROR, f"error: {st.error} ({st.cause})"
        elif st.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING) or st.estop_latched:
            status.level, status.message = DiagnosticStatus.ERROR, f"{st.state.value}: {st.cause}"
        else:
            status.level, status.message = DiagnosticStatus.WARN, f"{st.state.value}: {st.cause}"
        c = st.counters
        values = {"lifecycle": self.lifecycle_state(), "mode": st.state.value, "cause": st.cause,
                  "e_stop_latched": str(st.estop_latched),
                  "cycles": str(c.cycles), "commands_accepted": str(c.commands_accepted),
                  "commands_rejected": str(c.commands_rejected), "feedback_frames_lost": str(c.feedback_frames_lost),
                  "watchdog_holds": str(c.watchdog_holds), "imu_valid": str(st.imu_valid),
                  "link_valid": str(st.link_valid), "invalid_link_samples": str(c.invalid_link_samples),
                  "invalid_imu_samples": str(c.invalid_imu_samples), "exceptions": str(c.exceptions),
                  "fatal": st.fatal, "error": st.error, "velocity_limit_foreign": str(self.velocity_limit_foreign),
                  **{f"limiter_{k}": str(v) for k, v in c.limiter.items()}}
        parser = getattr(b.board, "parser", None)
        if parser is not None:
            values.update(board_frames=str(parser.frames), board_crc_errors=str(parser.crc_errors),
                          board_lost=str(parser.lost))
        for name, state in zip(self.robot.joint_names, st.drive_states, strict=True):
            values[f"drive_{name}"] = state.value
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args=None) -> int:
    return run(HardwareBridgeNode, args)


if __name__ == "__main__":
    sys.exit(main())
