"""teleop: sensor_msgs/Joy -> the controller's parameters (validated there), the deadman and the e-stop.

Subscribes joy and controller_state; publishes deadman (std_msgs/Bool, with every Joy:
whether the deadman button is held; the controller moves only while it is), e_stop
(std_msgs/Bool) and cmd_vel (geometry_msgs/Twist, with every Joy: linear.x from the drive
stick, teleop.yaml's drive section, while the deadman is held, else 0; the gait node serves
it); calls <controller>/set_parameters_atomically
(rcl_interfaces/SetParametersAtomically), so that a change of several parameters (the step
button: operating_mode and posture) is validated and applied as one.

A request that gets no answer (service not up, no reply within request_timeout) is sent
again every retry_period until answered; a newer request for the same parameter replaces
it, and a motion request is dropped once the deadman is released. One the controller
refuses is not repeated (the reason is logged). A Joy message that cannot be used (short
arrays, NaN or inf, values out of range) is a release; no input stops the node. No Joy for
joy_timeout: deadman released, and while the controller moves, hold is requested again
every joy_timeout until it holds or Joy is back. joy_layout (joy_node | game_controller_node)
says which joy driver's layout the Joy messages have (config/teleop/<layout>.yaml); a message
of other lengths is a release too, with an error.

Stamps: a Joy is judged by its header stamp against the node's ROS clock (simulation time
under use_sim_time: the Joy publisher must then run on /clock too, as joy_evdev in the graph
does): one older than joy_timeout, or ahead of the clock by more than
staleness.AHEAD_TOLERANCE_NS, is ignored (not acted on, not taken as a Joy: the time-out goes
on) and counted (`joy_rejected`, `joy_ahead`, `joy_behind`, in /diagnostics). A Joy with a
zero stamp carries no time (ROS's unset stamp): it is judged by its arrival only, like the
deadman and cmd_vel, and counted (`joy_unstamped`).
"""
from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ebert_msgs.msg import ControllerState
from geometry_msgs.msg import Twist
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from sensor_msgs.msg import Joy
from std_msgs.msg import Bool

from ..control import joy_layouts
from ..control.teleop import MOVING, Current, TeleopMapper
from ..schema import ConfigError
from .configuration import StartupError, load_config
from .parameters import declare, guard
from .staleness import NowNs, StampCheck
from .startup import run
from .streams import LATCHED_QOS, StreamNode

OP_NAMES = {0: "hold", 1: "excite", 2: "step", 3: "ramp", 4: "stop"}


class _Pending:
    __slots__ = ("params", "why", "attempts", "next_at", "future", "sent_at")

    def __init__(self, params: dict, why: str):
        self.params, self.why = params, why
        self.attempts = 0
        self.next_at = 0.0
        self.future = None
        self.sent_at = 0.0


class TeleopNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("teleop", **kwargs)
        declare(self, "teleop")
        guard(self, "teleop")
        self.mapping = load_config(self, "teleop", "teleop_config")
        try:
            self.layout = joy_layouts.load(self.get_parameter("joy_layout").value)
        except ConfigError as exc:
            raise StartupError(str(exc)) from None
        self._layout_warned = 0.0
        self.mapper = TeleopMapper(self.mapping)
        self.current = Current()
        target = self.get_parameter("controller_node").value
        self.request_timeout = float(self.get_parameter("request_timeout").value)
        self.retry_period = float(self.get_parameter("retry_period").value)
        self.client = self.create_client(SetParametersAtomically, f"{target}/set_parameters_atomically")
        self.pub_estop = self.create_publisher(Bool, "e_stop", 10)
        self.pub_deadman = self.create_publisher(Bool, "deadman", 10)
        self.pub_cmd_vel = self.create_publisher(Twist, "cmd_vel", 10)
        self.create_subscription(Joy, "joy", self._on_joy, 10)
        self.create_subscription(ControllerState, "controller_state", self._on_state, LATCHED_QOS)
        self._last_joy = time.monotonic()
        self._timed_out = False
        self._last_timeout_request = -1e9
        self._held = False
        self._last_bad_log = -1e9
        self.pending: list[_Pending] = []
        self.results: list[tuple[dict, bool, str]] = []       # (request, accepted, reason), newest last
        self._now = NowNs(self)
        self._joy_check = StampCheck()
        self._joy_timeout_ns = int(float(self.mapping.joy_timeout) * 1e9)
        self.joy_unstamped = 0
        self._last_reject_log = -1e9
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(0.05, self._check_timeout)
        self.create_timer(0.02, self._service_requests)
        self.create_timer(1.0, self._publish_diagnostics)

    @property
    def joy_rejected(self) -> int:
        """Joy messages ignored for their stamp (older than joy_timeout or ahead of the clock)."""
        return self._joy_check.rejected

    @property
    def joy_ahead(self) -> int:
        return self._joy_check.ahead

    @property
    def joy_behind(self) -> int:
        return self._joy_check.behind

    def joy_acceptable(self, msg: Joy) -> bool:
        """Whether a Joy's stamp lets it be acted on (counted when not)."""
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp == 0:
            self.joy_unstamped += 1
            return True
        if self._joy_check.accept(self._now(), stamp, self._joy_timeout_ns):
            return True
        now = time.monotonic()
        if now - self._last_reject_log >= 1.0:
            self._last_reject_log = now
            self.get_logger().warning(f"Joy ignored: {self._joy_check.last_reason} "
                                      f"({self.joy_rejected} so far)")
        return False

    def _publish_diagnostics(self) -> None:
        from ..robot import default

        st = DiagnosticStatus(name="teleop: joy", hardware_id=default().name)
        st.level = DiagnosticStatus.WARN if self._timed_out else DiagnosticStatus.OK
        st.message = "no Joy: deadman released" if self._timed_out else "ok"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("joy_rejected", self.joy_rejected), ("joy_ahead", self.joy_ahead), ("joy_behind", self.joy_behind),
            ("joy_unstamped", self.joy_unstamped), ("joy_bad_inputs", self.mapper.bad_inputs),
            ("deadman_held", self._held))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)

    def _on_state(self, msg: ControllerState):
        self.current = Current(OP_NAMES.get(msg.operating_mode, "hold"), msg.mode, msg.theta_hat_target,
                               msg.eps_tau, msg.velocity_limit)

    def _on_joy(self, msg: Joy):
        if not self.joy_acceptable(msg):
            return
        self._last_joy = time.monotonic()
        if self._timed_out:
            self.get_logger().info("joy back")
            self._timed_out = False
        try:
            wrong = self.layout.check(msg.axes, msg.buttons)
            if wrong:                    # another layout's buttons would mean other commands: a release
                if time.monotonic() - self._layout_warned > 5.0:
                    self._layout_warned = time.monotonic()
                    self.get_logger().error(f"{wrong}: Joy taken as a release")
                axes, buttons = [], []
            else:
                axes, buttons = self.layout.to_canonical(msg.axes, msg.buttons)
            bad = self.mapper.bad_inputs
            actions = self.mapper.update(axes, buttons, self.current)
            axes, buttons = self.mapper._axes, self.mapper._buttons
            held = bool(buttons) and self.mapper.deadman(buttons) and bool(axes)
            if self.mapper.bad_inputs != bad:
                self._log_bad(self.mapper.bad_reason)
        except Exception as exc:  # noqa: BLE001 - bad input never stops the node: it is a release
            self._log_bad(f"{type(exc).__name__}: {exc}")
            actions, held = [], False
        self._set_held(held)
        for action in actions:
            if action.kind == "e_stop":
                self.pub_estop.publish(Bool(data=True))
                self.get_logger().warning("e-stop from the gamepad")
                self.request({"operating_mode": "hold"}, "e-stop")
            else:
                self.request(action.params, action.why)

    def _log_bad(self, reason: str) -> None:
        now = time.monotonic()
        if now - self._last_bad_log >= 1.0:
            self._last_bad_log = now
            self.get_logger().warning(f"unusable Joy taken as a release: {reason} "
                                      f"({self.mapper.bad_inputs} so far)")

    def _set_held(self, held: bool) -> None:
        self.pub_deadman.publish(Bool(data=held))
        twist = Twist()
        twist.linear.x = self.mapper.forward_speed() if held else 0.0
        self.pub_cmd_vel.publish(twist)
        if not held:
            # motion requests not yet answered are void once the deadman is released
            self.pending = [r for r in self.pending if r.params.get("operating_mode") not in MOVING]
        self._held = held

    # ---- requests ---------------------------------------------------------------------------
    def request(self, params: dict, why: str) -> None:
        """Queue a parameter change; it replaces queued ones on the same parameters."""
        self.pending = [r for r in self.pending if not (set(r.params) & set(params)) or r.future is not None]
        self.pending.append(_Pending(dict(params), why))
        self._service_requests()

    def _service_requests(self) -> None:
        now = time.monotonic()
        for r in list(self.pending):
            if r.future is not None:
                if r.future.done():
                    self._done(r)
                elif now - r.sent_at > self.request_timeout:
                    self.client.remove_pending_request(r.future)
                    r.future = None
                    r.next_at = now + self.retry_period
                    self.get_logger().warning(f"{r.why}: no answer from the controller in "
                                              f"{self.request_timeout:g} s; sending {r.params} again")
                continue
            if now < r.next_at:
                continue
            if not self.client.service_is_ready():
                if r.attempts == 0:
                    self.get_logger().warning(f"{r.why}: controller parameter service not available; "
                                              f"{r.params} will be sent when it is")
                r.attempts += 1
                r.next_at = now + self.retry_period
                continue
            req = SetParametersAtomically.Request(
                parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in r.params.items()])
            r.attempts += 1
            r.sent_at = now
            r.future = self.client.call_async(req)
            r.future.add_done_callback(lambda _f: self._service_requests())

    def _done(self, r: _Pending) -> None:
        if r in self.pending:
            self.pending.remove(r)
        try:
            result = r.future.result().result
        except Exception as exc:  # noqa: BLE001 - a failed call is retried like an unanswered one
            self.get_logger().warning(f"{r.why}: request failed ({exc}); sending {r.params} again")
            r.future = None
            r.next_at = time.monotonic() + self.retry_period
            self.pending.append(r)
            return
        self.results.append((r.params, bool(result.successful), result.reason))
        if result.successful:
            self.get_logger().info(f"{r.why}: {r.params}")
        else:
            self.get_logger().warning(f"{r.why}: {r.params} refused by the controller: {result.reason}")

    def _check_timeout(self):
        if not self.mapping.require_deadman:
            return
        now = time.monotonic()
        if now - self._last_joy <= self.mapping.joy_timeout:
            return
        if not self._timed_out:
            self._timed_out = True
            self.get_logger().warning("no Joy: deadman released")
            self._set_held(False)
        # not latched: as long as Joy is missing, a controller that moves is asked to hold
        if self.current.operating_mode in MOVING and now - self._last_timeout_request >= self.mapping.joy_timeout:
            self._last_timeout_request = now
            self.get_logger().warning("no Joy while the deadman is required: controller to hold")
            self.request({"operating_mode": "hold"}, "joy timeout")


def main(args=None) -> int:
    return run(TeleopNode, args)


if __name__ == "__main__":
    sys.exit(main())
