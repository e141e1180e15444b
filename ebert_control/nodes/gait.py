"""gait: cmd_vel (geometry_msgs/Twist) -> the controller's mode and gait parameters, through the
gait selector (control/gait_selector.py) and the gait map (config/gaitmap.yaml).

Subscribes cmd_vel and controller_state; at rate_hz it asks the selector for the command and,
when that changed, sets the controller's operating_mode, mode, posture (stepping), theta_hat,
step, eps_tau and velocity_limit in one request (<controller>/set_parameters_atomically), so the
controller validates them as one and shows them on controller_state. Of a Twist only linear.x
(forward speed, m/s) is used; a non-zero linear.y, linear.z or angular component is reported as
unsupported (a warning, and in the diagnostics) and ignored. No cmd_vel for cmd_vel_timeout
seconds counts as a zero command: the gait winds down and stops. The selector's state (phase,
commanded and expected speed, mode, target mode, saturated, unsupported fields) goes out on
/diagnostics at rate_hz.

This node never enables a drive and never overrides the controller's deadman: on hardware the
controller moves only while teleop's deadman is held, whatever this node asks for. A request
the controller refuses is logged with its reason and not repeated until the command changes.
"""
from __future__ import annotations

import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ebert_msgs.msg import ControllerState
from geometry_msgs.msg import Twist
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter

from ..control.gait_selector import Selector, maps_from_gaitmap
from ..schema import ConfigError
from .configuration import StartupError
from .parameters import declare, guard
from .startup import run
from .streams import LATCHED_QOS, StreamNode

UNSUPPORTED = (("linear", "y"), ("linear", "z"), ("angular", "x"), ("angular", "y"), ("angular", "z"))


class GaitNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("gait", **kwargs)
        declare(self, "gait")
        guard(self, "gait")
        def g(n):
            return self.get_parameter(n).value
        from ..sim import gaitmap as gm

        try:
            data = gm.load(g("gaitmap") or None)
            self.selector = Selector(maps_from_gaitmap(data), switch_margin=float(g("switch_margin")),
                                     dwell_s=float(g("dwell_s")), decay_s=float(g("decay_s")),
                                     wind_s=float(g("wind_s")), excite_s=float(data.source.excite_seconds))
        except (ConfigError, ValueError) as exc:
            raise StartupError(str(exc)) from None
        rate = float(g("rate_hz"))
        self.client = self.create_client(SetParametersAtomically, f"{g('controller_node')}/set_parameters_atomically")
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Twist, "cmd_vel", self._on_cmd_vel, 10)
        self.create_subscription(ControllerState, "controller_state", self._on_state, LATCHED_QOS)
        self._v = 0.0
        self._cmd_at = -math.inf
        self._unsupported: list[str] = []
        self._warned: tuple = ()
        self._state: ControllerState | None = None
        self._sent = None              # the last request the controller accepted (or that is in flight)
        self._future = None
        self._refused = None
        self._cmd = None
        self.create_timer(1.0 / rate, self._tick)

    def _on_cmd_vel(self, msg: Twist) -> None:
        v = float(msg.linear.x)
        self._v = v if math.isfinite(v) else 0.0
        self._cmd_at = time.monotonic()
        bad = [f"{a}.{b}" for a, b in UNSUPPORTED if getattr(getattr(msg, a), b) != 0.0]
        self._unsupported = bad
        if bad and tuple(bad) != self._warned:
            self.get_logger().warning(f"cmd_vel: {', '.join(bad)} unsupported (only linear.x, the forward speed, "
                                      "is used): ignored")
        self._warned = tuple(bad)

    def _on_state(self, msg: ControllerState) -> None:
        self._state = msg

    def _tick(self) -> None:
        fresh = time.monotonic() - self._cmd_at <= float(self.get_parameter("cmd_vel_timeout").value)
        v = self._v if fresh else 0.0
        at_rest = self._state is not None and self._state.operating_mode == ControllerState.HOLD
        cmd = self.selector.update(v, at_rest, time.monotonic())
        self._cmd = cmd
        self._request(cmd)
        self._publish_diagnostics(cmd, fresh)

    def _request(self, cmd) -> None:
        if self._future is not None and not self._future.done():
            return
        if self._future is not None:
            res = self._future.result()
            ok = res is not None and res.result.successful
            if not ok:
                self._refused = self._sent
                self.get_logger().warning(f"controller refused {self._sent}: "
                                          f"{res.result.reason if res is not None else 'no answer'}")
                self._sent = None
            self._future = None
        want = {"operating_mode": cmd.operating_mode, "mode": int(cmd.mode), "posture": "stepping",
                "theta_hat": float(cmd.theta_hat), "step": [float(x) for x in cmd.step],
                "eps_tau": float(cmd.eps_tau), "velocity_limit": float(cmd.velocity_limit)}
        if self._state is not None and cmd.operating_mode == "hold" and \
                self._state.operating_mode in (ControllerState.HOLD, ControllerState.STOP):
            want["operating_mode"] = ("hold" if self._state.operating_mode == ControllerState.HOLD else "stop")
        if want == self._sent or want == self._refused or not self.client.service_is_ready():
            return
        req = SetParametersAtomically.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                          for k, v in want.items()])
        self._sent, self._refused = want, None
        self._future = self.client.call_async(req)

    def _publish_diagnostics(self, cmd, fresh: bool) -> None:
        st = DiagnosticStatus(name="gait: selector", hardware_id="ebert")
        st.level = DiagnosticStatus.WARN if (self._unsupported or cmd.saturated) else DiagnosticStatus.OK
        st.message = (f"{cmd.phase}, M{cmd.mode}" + (f" -> M{cmd.target_mode}" if cmd.target_mode != cmd.mode else "")
                      + (", saturated" if cmd.saturated else "")
                      + (f", unsupported {', '.join(self._unsupported)}" if self._unsupported else ""))
        values = {"phase": cmd.phase, "commanded_mps": f"{cmd.commanded_mps:.4f}",
                  "expected_mps": f"{cmd.expected_mps:.4f}",
                  "mode": str(cmd.mode), "target_mode": str(cmd.target_mode), "operating_mode": cmd.operating_mode,
                  "theta_hat": f"{cmd.theta_hat:.4f}", "saturated": str(cmd.saturated).lower(),
                  "cmd_vel_fresh": str(fresh).lower(), "unsupported": ",".join(self._unsupported)}
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args=None) -> int:
    return run(GaitNode, args)


if __name__ == "__main__":
    sys.exit(main())
