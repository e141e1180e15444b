"""controller: the state-switching and stepping controller (docs/method.md sections 3-5).

Subscribes mode_projection (ebert_msgs/ModeProjection) and publishes motor_commands
(sensor_msgs/JointState, positions) on every input, plus control_signal (ControlSignal)
and controller_state (ControllerState, on change and at 10 Hz). A 100 Hz timer keeps
hold commands flowing when the input goes stale. Every parameter is declared, loaded
from config/controller.yaml and validated, at launch (a refused value: exit 2 with the
reason) and on change (a refused change says why); the parameters always show the state
in force (the automatic STOP -> HOLD, a deadman stop).

Deadman (deadman_required, read-only, default from the profile: true on hardware): the
controller moves only while the last `deadman` message (std_msgs/Bool, teleop publishes it
with every Joy) said pressed and arrived within joy_timeout; otherwise a parameter change
that moves a joint (the parameter spec's `moves`, params.py: posture, operating_mode into a
motion, and what shapes a motion while one is under way) is refused naming the parameter and
the reason, and a motion in progress goes to STOP, then HOLD, whatever asked for it. Refusals
are counted (`deadman_refusals`).

Clocks: the state machine's clock (the STOP -> theta0 return, the ramp, the kick, every rate)
advances at each input by the time.monotonic seconds since the one before; the return to
theta0 (STOP, HOLD, a hold on a stale input) by exactly those, so no stamp and no step of the
wall clock can freeze, slow or hurry it. While moving on fresh input it advances by the lesser
of those and the seconds between the accepted stamps of consecutive inputs: under
use_sim_time a graph slower than real time still kicks and ramps in seconds of the
simulation the plant moves in, and never faster than the monotonic clock. The stamp of each
mode_projection is judged against the node's ROS clock (simulation time under use_sim_time):
one older than input_timeout or ahead by more than staleness.AHEAD_TOLERANCE_NS is rejected
and counted (`stamps_rejected`, in /diagnostics) and the controller holds on it as on a
stale input.

Projection check: tau_z's mode_projection/info (latched: the mode, posture and w it projects
on) must match the controller's own mode, posture and w (same modes file); while it does
not, the input counts as stale and the controller holds, saying why. Without any info (a
bare ModeProjection publisher) only the mode of each sample is checked.

Velocity limit: the controller's velocity_limit goes out latched on ~/velocity_limit
(std_msgs/Float64); the bridge applies min(its own cap, this) and publishes the one in
force on hardware_bridge/velocity_limit, which controller_state reports (the lower of the
two until the bridge has answered).
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ebert_msgs.msg import ControllerState, ControlSignal, ModeProjection
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String

from ..control.controller import (
    MOVING,
    OP_NAMES,
    Controller,
    OperatingMode,
    Params,
    deadman_refusal,
    table_values,
    validate,
)
from ..control.injection import tables_from_modes
from ..robot import from_settings as robot_from_settings
from .configuration import StartupError, load_config
from .parameters import declare, guard
from .staleness import NowNs, StampCheck
from .startup import run
from .streams import LATCHED_QOS, StreamNode, stream_publisher, stream_subscription
from .wire import WireError, control_signal_codec, joint_state_codec, mode_projection_codec

TUNABLE = ("operating_mode", "mode", "posture", "profile", "theta_hat", "eps_tau", "velocity_limit", "step",
           "ramp_time", "stop_rate", "input_timeout", "tau_eq", "tau_eq_settle", "injection")
TABLE_KEYS = ("theta_hat", "eps_tau", "velocity_limit", "step")


def modes_for_controller(modes_cfg) -> dict:
    return {posture: {m: entry.w for m, entry in section.modes.items()}
            for posture, section in modes_cfg.postures.items()}


class ControllerNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        self._now = NowNs(self)
        declare(self, "controller", ("robot_config", "controller_config", "modes_config"))
        robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        self._hardware_id = robot.name
        self.cfg = load_config(self, "controller", "controller_config")
        modes_cfg = load_config(self, "modes", "modes_config")
        modes = modes_for_controller(modes_cfg)
        try:
            injection_tables = tables_from_modes(modes_cfg)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        common = self.cfg.common
        declare(self, "controller", ("operating_mode", "mode", "posture", "profile", "injection"))
        def g(name):
            return self.get_parameter(name).value
        try:
            table = table_values(self.cfg, g("profile"), g("mode"), stepping=g("operating_mode") == "step")
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        defaults = {"step": Params().step, **table, "ramp_time": common.ramp_time, "stop_rate": common.stop_rate,
                    "input_timeout": common.input_timeout, "tau_eq": common.tau_eq,
                    "tau_eq_settle": common.tau_eq_settle}
        defaults["deadman_required"] = bool(self.cfg.profiles[g("profile")].deadman_required)
        defaults["joy_timeout"] = float(common.joy_timeout)
        declare(self, "controller", ("theta_hat", "eps_tau", "velocity_limit", "step", "ramp_time", "stop_rate",
                                     "input_timeout", "tau_eq", "tau_eq_settle", "deadman_required", "joy_timeout"),
                {**defaults, "step": list(defaults["step"])})
        self.deadman_required = bool(g("deadman_required"))
        self.joy_timeout = float(g("joy_timeout"))
        self._deadman_at: float | None = None          # monotonic time of the last pressed deadman
        self.deadman_refusals = 0                       # parameter changes refused for the deadman
        self._input_check = StampCheck()                # mode_projection stamps against the node's clock
        # launch-time values pass the same checks as run-time ones
        launch = {name: (tuple(g(name)) if name == "step" else g(name)) for name in TUNABLE}
        try:
            clean = {name: validate(name, v) for name, v in launch.items()}
            self._check_profile(clean["profile"])
            self._check_deadman({"operating_mode": clean["operating_mode"]}, Params(), at_rest=True)
            self.core = Controller(modes, {p: robot.theta0(p) for p in robot.postures},
                                   Params(**{**clean, "operating_mode": "hold"}), 1.0 / common.rate_hz,
                                   injection_tables)
            if clean["operating_mode"] != "hold":
                self.core.set(operating_mode=clean["operating_mode"])
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        guard(self, "controller", self._on_parameters)
        self._pending_table: dict | None = None
        self._reflect_timer = None
        self._reflecting = False
        self._shown_op = self.core.params.operating_mode
        self._hold_reason = ""
        self._bridge_limit: float | None = None

        self.pub_cmd = stream_publisher(self, JointState, "motor_commands")
        self.pub_signal = stream_publisher(self, ControlSignal, "control_signal")
        self.pub_state = self.create_publisher(ControllerState, "controller_state", LATCHED_QOS)
        self.pub_limit = self.create_publisher(Float64, "~/velocity_limit", LATCHED_QOS)
        # 1 kHz topics as serialized bytes (nodes/wire.py says why)
        self._c_input = mode_projection_codec()
        self._c_cmd = joint_state_codec(velocity=False, effort=False)
        self._c_signal = control_signal_codec()
        stream_subscription(self, ModeProjection, "mode_projection", self._on_input)
        self.create_subscription(Bool, "deadman", self._on_deadman, 10)
        self.create_subscription(Float64, "hardware_bridge/velocity_limit", self._on_bridge_limit, LATCHED_QOS)
        self._projection: dict | None = None       # tau_z's mode_projection/info
        self._projection_block = ""                # why the projection does not match, "" if it does
        self.create_subscription(String, "mode_projection/info", self._on_projection_info, LATCHED_QOS)
        self._last_input = 0.0
        self._clock_s = 0.0                        # the state machine's clock (_advance)
        self._mono_last: float | None = None
        self._stamp_last: int | None = None        # ns: the last accepted stamp of a fresh input
        self._last_state_key = None
        self._stale_reported = False
        self._ever_fresh = False
        self._stale_changes = 0
        self._last_stale_log = -1e9
        # Stale input: hold commands at 100 Hz keep the bridge's 20 ms command watchdog satisfied.
        self.create_timer(0.01, self._watchdog)
        self.create_timer(0.1, self._publish_state)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(1.0, self._publish_diagnostics)
        self._publish_limit()
        p0 = self.core.params
        deadman = "required" if self.deadman_required else "not required"
        self.get_logger().info(f"controller up: mode {p0.mode}, posture {p0.posture}, profile {p0.profile}, "
                               f"{p0.operating_mode}, deadman {deadman}")

    # ---- deadman ----------------------------------------------------------------------------
    def deadman_held(self) -> bool:
        """Whether moving is allowed: no deadman required, or a pressed one seen within joy_timeout."""
        if not self.deadman_required:
            return True
        at = self._deadman_at
        return at is not None and time.monotonic() - at <= self.joy_timeout

    @property
    def stamps_rejected(self) -> int:
        """mode_projection samples whose stamp was older than input_timeout or ahead of the clock."""
        return self._input_check.rejected

    def _check_deadman(self, changes: dict, current: Params, at_rest: bool) -> None:
        """Raise ValueError naming the parameter when a change that moves a joint comes without the deadman."""
        if self.deadman_held():
            return
        why = deadman_refusal(changes, current, at_rest)
        if why is not None:
            self.deadman_refusals += 1
            raise ValueError(f"{why} and needs the deadman held (deadman_required; no pressed deadman on "
                             f"'deadman' within {self.joy_timeout:g} s)")

    def _check_profile(self, profile: str) -> None:
        if self.cfg.profiles[profile].deadman_required and not self.deadman_required:
            raise ValueError(f"profile: {profile} requires the deadman; deadman_required is false "
                             "(read-only, set at launch)")

    def _on_deadman(self, msg: Bool):
        self._deadman_at = time.monotonic() if msg.data else None
        if not msg.data:
            self._enforce_deadman()

    def _enforce_deadman(self) -> None:
        """A motion without a held deadman goes to STOP (then HOLD), shown in the parameter."""
        if self.core.op in MOVING and not self.deadman_held():
            self.core.set(operating_mode="stop")
            self.get_logger().warning("deadman not held: stop")
            self._reflect_operating_mode()

    # ---- projection check ---------------------------------------------------------------------
    def _on_projection_info(self, msg: String):
        try:
            info = json.loads(msg.data)
            info = {"mode": int(info["mode"]), "posture": str(info["posture"]),
                    "w": np.asarray(info["w"], dtype=float)}
        except (ValueError, KeyError, TypeError) as exc:
            self._projection = {"error": f"mode_projection/info unreadable: {exc}"}
        else:
            self._projection = info
        self._check_projection()

    def _check_projection(self) -> None:
        info, p = self._projection, self.core.params
        block = ""
        if info is not None:
            if "error" in info:
                block = info["error"]
            elif (info["mode"], info["posture"]) != (p.mode, p.posture):
                block = (f"tau_z projects on mode {info['mode']} at {info['posture']}, "
                         f"controller at mode {p.mode} at {p.posture}")
            elif info["w"].shape != self.core.w.shape or not np.allclose(info["w"], self.core.w, rtol=0, atol=1e-9):
                block = (f"tau_z's w for mode {p.mode} at {p.posture} differs from the controller's "
                         "(not the same modes file)")
        if block != self._projection_block:
            if block:
                self.get_logger().warning(f"holding: {block}")
            self._projection_block = block

    # ---- parameters -------------------------------------------------------------------------
    def _on_parameters(self, params):
        if self._reflecting:                    # the node showing the state in force
            return SetParametersResult(successful=True)
        changes = {}
        for p in params:
            if p.name not in TUNABLE:
                continue
            changes[p.name] = tuple(p.value) if p.name == "step" else p.value
        if not changes:
            return SetParametersResult(successful=True)
        try:                                    # the deadman first: a refusal for it names the parameter
            clean = {k: validate(k, v) for k, v in changes.items()}
            self._check_deadman(clean, self.core.params, self.core.at_rest)
        except ValueError as exc:
            return self._refuse(changes, str(exc))
        table = {}
        selects = {"mode", "profile", "operating_mode"} & set(changes)
        merged = {**self.core.params.__dict__, **changes}
        if selects and not (set(TABLE_KEYS) & set(changes)):
            stepping = merged["operating_mode"] == "step"
            try:
                table = table_values(self.cfg, merged["profile"], int(merged["mode"]), stepping)
            except (ValueError, KeyError, TypeError) as exc:
                return self._refuse(changes, str(exc))
        try:
            if "profile" in changes:
                self._check_profile(validate("profile", changes["profile"]))
            self.core.set(**changes, **table)
        except ValueError as exc:
            return self._refuse(changes, str(exc))
        self.get_logger().info(f"parameters set: {changes}" + (f" (table: {table})" if table else ""))
        self._shown_op = self.core.params.operating_mode
        self._check_projection()
        if table:
            self._pending_table = table
            if self._reflect_timer is None:
                self._reflect_timer = self.create_timer(0.001, self._reflect_table_once)
        if "velocity_limit" in changes or "velocity_limit" in table:
            self._publish_limit()
        return SetParametersResult(successful=True)

    def _refuse(self, changes, reason):
        self.get_logger().warning(f"parameter change {changes} refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)

    def _reflect_table_once(self):
        """Show the table values that a mode/profile switch loaded as the node's parameters."""
        table, self._pending_table = self._pending_table, None
        self.destroy_timer(self._reflect_timer)
        self._reflect_timer = None
        if table:
            self._show([Parameter(k, value=list(v) if k == "step" else v) for k, v in table.items()])

    def _show(self, params) -> None:
        self._reflecting = True
        try:
            self.set_parameters(params)
        finally:
            self._reflecting = False

    def _reflect_operating_mode(self) -> None:
        op = self.core.params.operating_mode
        if op != self._shown_op:
            self._shown_op = op
            self._show([Parameter("operating_mode", value=op)])

    def _publish_limit(self) -> None:
        self.pub_limit.publish(Float64(data=float(self.core.params.velocity_limit)))

    def _on_bridge_limit(self, msg: Float64):
        self._bridge_limit = float(msg.data)
        self._publish_state()

    def velocity_limit_in_force(self) -> float:
        own = float(self.core.params.velocity_limit)
        return own if self._bridge_limit is None else min(own, self._bridge_limit)

    # ---- the cycle ---------------------------------------------------------------------------
    def _on_input(self, data: bytes):
        try:
            sec, nanosec, mode_index, tau_z, xd_b, in_stale = self._c_input.decode(data)
        except WireError:
            return                             # unusable input: the watchdog holds
        self._last_input = time.monotonic()
        stamp: tuple | None = (sec, nanosec)
        stale = in_stale or mode_index != self.core.params.mode
        reason = "input stale" if in_stale else (
            f"input is for mode {mode_index}, controller at {self.core.params.mode}" if stale else "")
        if not self._input_check.accept(self._now(), sec * 1_000_000_000 + nanosec,
                                        int(self.core.params.input_timeout * 1e9)):
            # never adopted: the command carries the node's own stamp, the controller holds
            stale, reason, stamp = True, f"mode_projection {self._input_check.last_reason}", None
        elif not stale and self._projection_block:
            stale, reason = True, self._projection_block
        self._step(tau_z, xd_b, stale, reason, stamp)

    def _watchdog(self):
        self._enforce_deadman()
        if time.monotonic() - self._last_input > max(self.core.params.input_timeout, 0.01):
            self._step(0.0, 0.0, True, "no mode_projection input")

    def _advance(self, stamp_ns: int | None) -> float:
        """The state machine's clock (s) for this call: on by the monotonic seconds since the
        last call, or, moving on fresh input (stamp_ns: its accepted stamp), by the lesser of
        those and the seconds since the last such stamp (never negative)."""
        mono = time.monotonic()
        dt = 0.0 if self._mono_last is None else mono - self._mono_last
        self._mono_last = mono
        if stamp_ns is not None:
            if self._stamp_last is not None and self.core.op in MOVING:
                dt = min(dt, (stamp_ns - self._stamp_last) * 1e-9)
            self._stamp_last = stamp_ns
        self._clock_s += max(dt, 0.0)
        return self._clock_s

    def _step(self, tau_z, xd_b, stale, reason, stamp=None):
        # the state machine's clock: monotonic, or slower with the stamps while moving (_advance)
        fresh_stamp = None if stale or stamp is None else stamp[0] * 1_000_000_000 + stamp[1]
        out = self.core.update(tau_z, xd_b, stale, self._advance(fresh_stamp))
        if self.core.params.operating_mode != self._shown_op:       # STOP -> HOLD
            self._reflect_operating_mode()
        # the command carries the stamp of the sensor cycle it answers (latency is measurable)
        sec, nanosec = stamp if stamp is not None else divmod(self._now(), 1_000_000_000)
        self.pub_cmd.send(self._c_cmd, sec, nanosec, out.theta)
        state = int(out.switch_state)
        self.pub_signal.send(self._c_signal, sec, nanosec, self.core.params.mode, float(tau_z), float(xd_b),
                             state in (1, 2), state >= 2 and not stale, float(out.theta_z), out.s_feet)
        if stale != self._stale_reported:
            self._stale_changes += 1
            now = time.monotonic()
            if not self._ever_fresh:                  # start-up, not a fault (nodes/staleness.py StaleReporter)
                self._ever_fresh = not stale
                self.get_logger().info("inputs fresh: running" if not stale else
                                       f"starting: holding ({reason}) until the first fresh input")
            elif now - self._last_stale_log >= 1.0:    # a flapping input logs once a second, not per flip
                self._last_stale_log = now
                if stale:
                    self.get_logger().warning(f"holding: {reason} ({self._stale_changes} changes so far)")
                else:
                    self.get_logger().info(f"input back: control resumes ({self._stale_changes} changes so far)")
            self._stale_reported = stale
            self._hold_reason = reason if stale else ""
            self._publish_state()
        elif stale and reason != self._hold_reason:         # still holding, for another reason
            self._hold_reason = reason
            self._publish_state()
        # Params is replaced, never mutated, on any change: identity is the cheap test
        last = self._last_state_key
        if last is None or last[0] is not self.core.params or last[1] != state:
            self._last_state_key = (self.core.params, state)
            self._publish_state()

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus(name="controller: inputs", hardware_id=self._hardware_id)
        st.level = DiagnosticStatus.WARN if self._stale_reported and self._ever_fresh else DiagnosticStatus.OK
        st.message = f"holding: {self._hold_reason}" if self._stale_reported else "fresh"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("stamps_rejected", self.stamps_rejected), ("stamps_ahead", self._input_check.ahead),
            ("stamps_behind", self._input_check.behind), ("deadman_refusals", self.deadman_refusals),
            ("deadman_held", self.deadman_held()))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)

    def _publish_state(self):
        p = self.core.params
        msg = ControllerState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.operating_mode = int(OP_NAMES[p.operating_mode])
        msg.switch_state = min(int(self.core.switching.state), 2)
        msg.mode, msg.posture, msg.profile = p.mode, p.posture, p.profile
        msg.theta_hat = float(self.core.switching.theta_hat)
        msg.theta_hat_target = float(p.theta_hat)
        msg.eps_tau, msg.velocity_limit = float(p.eps_tau), self.velocity_limit_in_force()
        msg.input_stale = bool(self._stale_reported)
        if self._stale_reported:
            msg.hold_reason = self._hold_reason
        elif self.core.op is OperatingMode.HOLD:
            msg.hold_reason = "operating mode hold"
        elif self.core.settling and self.core.op in MOVING:
            msg.hold_reason = "measuring tau_eq at theta0 before the kick"
        else:
            msg.hold_reason = ""
        self.pub_state.publish(msg)


def main(args=None) -> int:
    return run(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
