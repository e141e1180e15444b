"""sea_torque: joint torques tau = K_q (theta - q) and the power terms for eta.

Subscribes motor_states and link_states; on each link_states publishes joint_torques
(sensor_msgs/JointState, effort in N m) and sea_power (ebert_msgs/SeaPower). An input older
than max_age (s, by header stamp) makes the output stale: no torque is published from it,
sea_power carries stale=true, and /diagnostics reports it. A stamp ahead of the node's clock
(beyond staleness.AHEAD_TOLERANCE_NS) or older than max_age is rejected and counted
(`stamps_rejected`, in the diagnostics): a rejected motor sample is not taken, a rejected link
sample gives a stale output. A torque or power that is not finite (a NaN or inf input) is not
published as a torque: the output is stale, counted (`outputs_not_finite`).
"""
from __future__ import annotations

import math
import sys

from ebert_msgs.msg import SeaPower
from sensor_msgs.msg import JointState

from ..estimation.sea import SeaTorques, power_terms
from ..robot import from_settings as robot_from_settings
from .configuration import load_config
from .parameters import declare, guard
from .staleness import Latest, NowNs, StaleReporter, StampCheck
from .startup import run
from .streams import StreamNode, stream_publisher, stream_subscription
from .wire import WireError, joint_state_codec, sea_power_codec


class SeaTorqueNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("sea_torque", **kwargs)
        self._now = NowNs(self)
        declare(self, "sea_torque")
        guard(self, "sea_torque")
        robot = robot_from_settings(load_config(self, "robot", "robot_config"))
        self.k_leg = robot.leg_stiffness()
        self.sea = SeaTorques(self.k_leg)           # the estimate stage (ebert_control/pipeline.py)
        self.motor = Latest()
        # 1 kHz topics as serialized bytes (nodes/wire.py says why)
        self._c_motor = joint_state_codec()
        self._c_link = joint_state_codec(effort=False)
        self._c_tau = joint_state_codec(position=False, velocity=False)
        self._c_power = sea_power_codec()
        self.pub_tau = stream_publisher(self, JointState, "joint_torques")
        self.pub_power = stream_publisher(self, SeaPower, "sea_power")
        stream_subscription(self, JointState, "motor_states", self._on_motor)
        stream_subscription(self, JointState, "link_states", self._on_link)
        self.reporter = StaleReporter(self, "sea_torque", ("motor_states", "link_states"))
        self._link_check = StampCheck()
        self.outputs_not_finite = 0
        self.reporter.extra = {"stamps_rejected": 0, "outputs_not_finite": 0}
        self._max_age_ns = int(self.get_parameter("max_age").value * 1e9)

    @property
    def stamps_rejected(self) -> int:
        """Input samples whose stamp was ahead of the node's clock or older than max_age."""
        return self.motor.check.rejected + self._link_check.rejected

    def _count(self) -> None:
        self.reporter.extra["stamps_rejected"] = self.stamps_rejected
        self.reporter.extra["outputs_not_finite"] = self.outputs_not_finite

    def _on_motor(self, data: bytes):
        try:
            sec, nanosec, theta, thetad, _ = self._c_motor.decode(data)
        except WireError:
            return                                   # unusable: the stream goes stale
        if not self.motor.offer(self._now(), sec * 1_000_000_000 + nanosec, (theta, thetad), self._max_age_ns):
            self._count()

    def _on_link(self, data: bytes):
        now = self._now()
        motor = self.motor.get(now, self._max_age_ns)
        try:
            sec, nanosec, q, qd = self._c_link.decode(data)
            link_ok = self._link_check.accept(now, sec * 1_000_000_000 + nanosec, self._max_age_ns)
            if not link_ok:
                self._count()
        except WireError:
            sec = nanosec = 0
            link_ok = False
        stale = motor is None or not link_ok
        cause = "motor_states" if motor is None else "link_states"
        if not stale:
            theta, thetad = motor
            tau = self.sea.update(theta, q)
            motor_power, link_power = power_terms(thetad, qd, tau)
            total = sum(tau) + motor_power + link_power
            if not math.isfinite(total):                 # one NaN or inf anywhere makes the sum so
                self.outputs_not_finite += 1
                self._count()
                stale, cause = True, "torque not finite"
        self.reporter.update(stale, cause)
        if stale:
            # no torque from data we cannot trust: only the stale power record goes out
            self.pub_power.send(self._c_power, sec, nanosec, 0.0, 0.0, True)
            return
        self.pub_tau.send(self._c_tau, sec, nanosec, tau)
        self.pub_power.send(self._c_power, sec, nanosec, motor_power, link_power, False)


def main(args=None) -> int:
    return run(SeaTorqueNode, args)


if __name__ == "__main__":
    sys.exit(main())
