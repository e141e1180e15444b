"""tau_z: the active mode's 1-D control signal (docs/method.md section 2).

Subscribes joint_torques and trunk/twist; on each joint_torques publishes mode_projection
(ebert_msgs/ModeProjection): tau_z = w^T (tau - tau_eq) / ||w|| and xd_b, the trunk velocity
along the mode's task-space direction. w, v and tau_eq come from config/modes.yaml.
Parameters: mode (1..6) and posture, validated and switchable at run time; with
follow_controller (default true) both follow controller_state so the two never disagree.
projection (linear | nnm, default linear): tau_z along w, or along the direction of the
mode's nnm table at its current energy (estimation/projection.py); for a mode the modes file
has no nnm table for, nnm projects along w and says why (a fallback, not a refusal: the
projection has to follow the controller's mode, and along w is the linear projection
itself); a table that does not continue w is refused. Inputs older than max_age, or stamped
ahead of the node's clock (beyond staleness.AHEAD_TOLERANCE_NS; rejected and counted,
`stamps_rejected`), and a tau_z or xd_b that is not finite (counted, `outputs_not_finite`):
stale=true and tau_z = xd_b = 0. What it projects on goes out latched on
mode_projection/info (std_msgs/String, JSON: mode, posture, w, projection, fallback)
whenever it changes, for the controller to check against its own (ModeProjection carries
the mode only).
"""
from __future__ import annotations

import json
import math
import sys

from ebert_msgs.msg import ControllerState, ModeProjection
from geometry_msgs.msg import TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from ..config import config_dir
from ..estimation.projection import projector_from_modes
from ..pipeline import project
from ..robot import from_settings as robot_from_settings
from .configuration import StartupError, load_config
from .parameters import declare, guard
from .staleness import Latest, NowNs, StaleReporter, StampCheck
from .startup import run
from .streams import LATCHED_QOS, StreamNode, stream_publisher, stream_subscription
from .wire import WireError, joint_state_codec, mode_projection_codec, twist_codec


class TauZNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("tau_z", **kwargs)
        self._now = NowNs(self)
        declare(self, "tau_z")
        self.robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        self.modes_cfg = load_config(self, "modes", "modes_config")
        try:
            self.projector = self._projector(self.get_parameter("posture").value, self.get_parameter("mode").value,
                                             self.get_parameter("projection").value)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        self.pub_info = self.create_publisher(String, "mode_projection/info", LATCHED_QOS)
        self._publish_info(self.get_parameter("posture").value, self.get_parameter("mode").value)
        guard(self, "tau_z", self._on_parameters)
        self.twist = Latest()
        # 1 kHz topics as serialized bytes (nodes/wire.py says why)
        self._c_tau = joint_state_codec(position=False, velocity=False)
        self._c_twist = twist_codec(self.robot.frames["base"])
        self._c_out = mode_projection_codec()
        self.pub = stream_publisher(self, ModeProjection, "mode_projection")
        stream_subscription(self, JointState, "joint_torques", self._on_torques)
        stream_subscription(self, TwistStamped, "trunk/twist", self._on_twist)
        self.create_subscription(ControllerState, "controller_state", self._on_controller, LATCHED_QOS)
        self.reporter = StaleReporter(self, "tau_z", ("joint_torques", "trunk/twist"))
        self._tau_check = StampCheck()
        self.outputs_not_finite = 0
        self.reporter.extra = {"stamps_rejected": 0, "outputs_not_finite": 0}
        self._mode = int(self.get_parameter("mode").value)
        self._max_age_ns = int(self.get_parameter("max_age").value * 1e9)

    @property
    def stamps_rejected(self) -> int:
        """Input samples whose stamp was ahead of the node's clock or older than max_age."""
        return self.twist.check.rejected + self._tau_check.rejected

    def _count(self) -> None:
        self.reporter.extra["stamps_rejected"] = self.stamps_rejected
        self.reporter.extra["outputs_not_finite"] = self.outputs_not_finite

    def _projector(self, posture, mode_index, projection):
        proj = projector_from_modes(self.modes_cfg, posture, mode_index, self.robot, projection,
                                    where=self._modes_source())
        if proj.fallback:
            self.get_logger().warning(f"projection {projection}: {proj.fallback}")
        return proj

    def _modes_source(self) -> str:
        return self.get_parameter("modes_config").value or str(config_dir() / "modes.yaml")

    def _on_parameters(self, params):
        values = {p.name: p.value for p in params}
        if "mode" in values or "posture" in values or "projection" in values:
            mode_index = values.get("mode", self.get_parameter("mode").value)
            posture = values.get("posture", self.get_parameter("posture").value)
            projection = values.get("projection", self.get_parameter("projection").value)
            try:
                self.projector = self._projector(posture, mode_index, projection)
            except ValueError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._mode = int(mode_index)
            self._publish_info(posture, mode_index)
            self.get_logger().info(f"projecting on mode {mode_index} at {posture} ({self.projector.projection})")
        if "max_age" in values:
            self._max_age_ns = int(float(values["max_age"]) * 1e9)
        return SetParametersResult(successful=True)

    def _publish_info(self, posture, mode_index) -> None:
        self.pub_info.publish(String(data=json.dumps({"mode": int(mode_index), "posture": posture,
                                                      "w": [float(v) for v in self.projector.w],
                                                      **self.projector.info()})))

    def _on_controller(self, msg: ControllerState):
        if not self.get_parameter("follow_controller").value:
            return
        if msg.mode != self.get_parameter("mode").value or msg.posture != self.get_parameter("posture").value:
            self.set_parameters([Parameter("mode", value=int(msg.mode)), Parameter("posture", value=msg.posture)])

    def _on_twist(self, data: bytes):
        try:
            sec, nanosec, *twist = self._c_twist.decode(data)
        except WireError:
            return
        if not self.twist.offer(self._now(), sec * 1_000_000_000 + nanosec, twist, self._max_age_ns):
            self._count()

    def _on_torques(self, data: bytes):
        now = self._now()
        twist = self.twist.get(now, self._max_age_ns)
        try:
            sec, nanosec, tau = self._c_tau.decode(data)
            tau_ok = self._tau_check.accept(now, sec * 1_000_000_000 + nanosec, self._max_age_ns)
            if not tau_ok:
                self._count()
        except WireError:
            sec = nanosec = 0
            tau_ok = False
        stale = twist is None or not tau_ok
        cause = "trunk/twist" if twist is None else "joint_torques"
        tau_z = xd_b = 0.0
        if not stale:
            # a NaN or inf input never reaches the projector (the nnm one keeps state): flagged
            if math.isfinite(sum(tau) + sum(twist)):
                tau_z, xd_b = project(self.projector, tau, twist)      # the project stage (pipeline.py)
            else:
                xd_b = tau_z = math.nan
            if not math.isfinite(tau_z + xd_b):
                self.outputs_not_finite += 1
                self._count()
                stale, cause, tau_z, xd_b = True, "tau_z not finite", 0.0, 0.0
        self.reporter.update(stale, cause)
        self.pub.send(self._c_out, sec, nanosec, self._mode, tau_z, xd_b, stale)


def main(args=None) -> int:
    return run(TauZNode, args)


if __name__ == "__main__":
    sys.exit(main())
