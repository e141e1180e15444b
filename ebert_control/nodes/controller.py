"""controller: the state-switching and stepping controller (METHOD.md sections 3-5).

Subscribes mode_projection (ebert_msgs/ModeProjection) and publishes motor_commands
(sensor_msgs/JointState, positions) on every input, plus control_signal (ControlSignal)
and controller_state (ControllerState, on change and at 10 Hz). A 100 Hz timer keeps
hold commands flowing when the input goes stale. Every parameter is declared, loaded
from config/controller.yaml and validated on change; a refused change says why.
"""
from __future__ import annotations

import sys
import time

from ebert_msgs.msg import ControllerState, ControlSignal, ModeProjection
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ..control.controller import OP_NAMES, Controller, OpMode, Params, table_values, validate
from ..robot import from_dict as robot_from_dict
from .common import (LATCHED_QOS, NowNs, StartupError, StreamNode, load_config, run, stream_publisher,
                     stream_subscription)
from .wire import WireError, control_signal_codec, joint_state_codec, mode_projection_codec

TUNABLE = ("operating_mode", "mode", "posture", "profile", "theta_hat", "eps_tau", "velocity_limit", "step",
           "ramp_time", "stop_rate", "input_timeout")
TABLE_KEYS = ("theta_hat", "eps_tau", "velocity_limit", "step")


def modes_for_controller(modes_cfg: dict) -> dict:
    return {posture: {m: entry["w"] for m, entry in section["modes"].items()}
            for posture, section in modes_cfg["postures"].items()}


class ControllerNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        self._now = NowNs(self)
        for name in ("robot_config", "controller_config", "modes_config"):
            self.declare_parameter(name, "", ParameterDescriptor(description="YAML path ('' = config/)", read_only=True))
        robot = robot_from_dict(load_config(self, "robot", "robot_config"))
        self.cfg = load_config(self, "controller", "controller_config")
        modes = modes_for_controller(load_config(self, "modes", "modes_config"))
        common = self.cfg["common"]
        self.declare_parameter("operating_mode", "hold", ParameterDescriptor(description="hold|excite|step|ramp|stop"))
        self.declare_parameter("mode", 3, ParameterDescriptor(description="active mode 1..6"))
        self.declare_parameter("posture", "standing", ParameterDescriptor(description="standing|stepping"))
        self.declare_parameter("profile", "sim", ParameterDescriptor(description="sim|hardware parameter set"))
        p0 = Params(operating_mode="hold", mode=self.get_parameter("mode").value,
                    posture=self.get_parameter("posture").value, profile=self.get_parameter("profile").value,
                    ramp_time=common["ramp_time"], stop_rate=common["stop_rate"],
                    input_timeout=common["input_timeout"])
        try:
            for name in ("mode", "posture", "profile"):
                validate(name, getattr(p0, name))
            table = table_values(self.cfg, p0.profile, p0.mode, stepping=False)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        p0 = Params(**{**p0.__dict__, **table})
        desc = {"theta_hat": "rad", "eps_tau": "N m", "velocity_limit": "rad/s, <= 5",
                "step": "[FR, FL, HR, HL] x [hip, knee] rad", "ramp_time": "s", "stop_rate": "rad/s",
                "input_timeout": "s"}
        for name, unit in desc.items():
            value = list(getattr(p0, name)) if name == "step" else getattr(p0, name)
            self.declare_parameter(name, value, ParameterDescriptor(description=unit))
        missing = [m for m in (1, 2, 3, 4, 5, 6) if m not in modes.get(p0.posture, {})]
        if missing:
            raise StartupError(f"modes file has no w for posture {p0.posture} modes {missing}")
        self.core = Controller(modes, {p: robot.theta0(p) for p in robot.postures}, p0, 1.0 / common["rate_hz"])
        self.add_on_set_parameters_callback(self._on_parameters)
        self._pending_table: dict | None = None
        self._reflect_timer = None
        self._hold_reason = ""

        self.pub_cmd = stream_publisher(self, JointState, "motor_commands")
        self.pub_signal = stream_publisher(self, ControlSignal, "control_signal")
        self.pub_state = self.create_publisher(ControllerState, "controller_state", LATCHED_QOS)
        # 1 kHz topics as serialized bytes (nodes/wire.py says why)
        self._c_input = mode_projection_codec()
        self._c_cmd = joint_state_codec(velocity=False, effort=False)
        self._c_signal = control_signal_codec()
        stream_subscription(self, ModeProjection, "mode_projection", self._on_input)
        self._last_input = 0.0
        self._last_state_key = None
        self._stale_reported = False
        self._ever_fresh = False
        self._stale_changes = 0
        self._last_stale_log = -1e9
        # Stale input: hold commands at 100 Hz keep the bridge's 20 ms command watchdog satisfied.
        self.create_timer(0.01, self._watchdog)
        self.create_timer(0.1, self._publish_state)
        self.get_logger().info(f"controller up: mode {p0.mode}, posture {p0.posture}, profile {p0.profile}, hold")

    # ---- parameters -------------------------------------------------------------------------
    def _on_parameters(self, params):
        changes = {}
        for p in params:
            if p.name not in TUNABLE:
                continue
            changes[p.name] = tuple(p.value) if p.name == "step" else p.value
        if not changes:
            return SetParametersResult(successful=True)
        table = {}
        selects = {"mode", "profile", "operating_mode"} & set(changes)
        if selects and not (set(TABLE_KEYS) & set(changes)):
            merged = {**self.core.params.__dict__, **changes}
            stepping = merged["operating_mode"] == "step"
            try:
                table = table_values(self.cfg, merged["profile"], int(merged["mode"]), stepping)
            except (ValueError, KeyError) as exc:
                return self._refuse(changes, str(exc))
        try:
            self.core.set(**changes, **table)
        except ValueError as exc:
            return self._refuse(changes, str(exc))
        self.get_logger().info(f"parameters set: {changes}" + (f" (table: {table})" if table else ""))
        if table:
            self._pending_table = table
            if self._reflect_timer is None:
                self._reflect_timer = self.create_timer(0.001, self._reflect_table_once)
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
            self.set_parameters([Parameter(k, value=list(v) if k == "step" else v) for k, v in table.items()])

    # ---- the cycle ---------------------------------------------------------------------------
    def _on_input(self, data: bytes):
        try:
            sec, nanosec, mode, tau_z, xd_b, in_stale = self._c_input.decode(data)
        except WireError:
            return                             # unusable input: the watchdog holds
        self._last_input = time.monotonic()
        stale = in_stale or mode != self.core.params.mode
        self._step(tau_z, xd_b, stale, "input stale" if in_stale else
                   (f"input is for mode {mode}, controller at {self.core.params.mode}" if stale else ""),
                   (sec, nanosec))

    def _watchdog(self):
        if time.monotonic() - self._last_input > max(self.core.params.input_timeout, 0.01):
            self._step(0.0, 0.0, True, "no mode_projection input")

    def _step(self, tau_z, xd_b, stale, reason, stamp=None):
        out = self.core.update(tau_z, xd_b, stale)
        # the command carries the stamp of the sensor cycle it answers (latency is measurable)
        sec, nanosec = stamp if stamp is not None else divmod(self._now(), 1_000_000_000)
        self.pub_cmd.publish(self._c_cmd.encode(sec, nanosec, out.theta))
        state = int(out.switch_state)
        self.pub_signal.publish(self._c_signal.encode(sec, nanosec, self.core.params.mode, float(tau_z), float(xd_b),
                                                      state in (1, 2), state == 2, float(out.theta_z), out.s_feet))
        if stale != self._stale_reported:
            self._stale_changes += 1
            now = time.monotonic()
            if not self._ever_fresh:                  # start-up, not a fault (nodes/common.py StaleReporter)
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
        # Params is replaced, never mutated, on any change: identity is the cheap test
        last = self._last_state_key
        if last is None or last[0] is not self.core.params or last[1] != state:
            self._last_state_key = (self.core.params, state)
            self._publish_state()

    def _publish_state(self):
        p = self.core.params
        msg = ControllerState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.operating_mode = int(OP_NAMES[p.operating_mode])
        msg.switch_state = min(int(self.core.switching.state), 2)
        msg.mode, msg.posture, msg.profile = p.mode, p.posture, p.profile
        msg.theta_hat = float(self.core.switching.theta_hat)
        msg.theta_hat_target = float(p.theta_hat)
        msg.eps_tau, msg.velocity_limit = float(p.eps_tau), float(p.velocity_limit)
        msg.input_stale = bool(self._stale_reported)
        msg.hold_reason = self._hold_reason if self._stale_reported else (
            "operating mode hold" if self.core.op is OpMode.HOLD else "")
        self.pub_state.publish(msg)


def main(args=None) -> int:
    return run(ControllerNode, args)


if __name__ == "__main__":
    sys.exit(main())
