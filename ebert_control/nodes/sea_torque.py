"""sea_torque: joint torques tau = K_q (theta - q) and the power terms for eta.

Subscribes motor_states and link_states; on each link_states publishes joint_torques
(sensor_msgs/JointState, effort in N m) and sea_power (ebert_msgs/SeaPower). An input older
than max_age (s, by header stamp) makes the output stale: no torque is published from it,
sea_power carries stale=true, and /diagnostics reports it.
"""
from __future__ import annotations

import sys

from ebert_msgs.msg import SeaPower
from sensor_msgs.msg import JointState

from ..estimation.sea import joint_torques, power_terms
from ..robot import from_dict as robot_from_dict
from .configuration import load_config
from .parameters import declare, guard
from .staleness import Latest, NowNs, StaleReporter
from .startup import run
from .streams import StreamNode, stream_publisher, stream_subscription
from .wire import WireError, joint_state_codec, sea_power_codec


class SeaTorqueNode(StreamNode):
    def __init__(self, **kwargs):
        super().__init__("sea_torque", **kwargs)
        self._now = NowNs(self)
        declare(self, "sea_torque")
        guard(self, "sea_torque")
        robot = robot_from_dict(load_config(self, "robot", "robot_config"))
        self.k_leg = robot.leg_stiffness()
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
        self._max_age_ns = int(self.get_parameter("max_age").value * 1e9)

    def _on_motor(self, data: bytes):
        try:
            sec, nanosec, theta, thetad, _ = self._c_motor.decode(data)
        except WireError:
            return                                   # unusable: the stream goes stale
        self.motor.set(sec * 1_000_000_000 + nanosec, (theta, thetad))

    def _on_link(self, data: bytes):
        now = self._now()
        motor = self.motor.get(now, self._max_age_ns)
        try:
            sec, nanosec, q, qd = self._c_link.decode(data)
            stamp = sec * 1_000_000_000 + nanosec
            link_ok = now - stamp <= self._max_age_ns
        except WireError:
            sec = nanosec = 0
            link_ok = False
        stale = motor is None or not link_ok
        self.reporter.update(stale, "motor_states" if motor is None else "link_states")
        if stale:
            # no torque from data we cannot trust: only the stale power record goes out
            self.pub_power.publish(self._c_power.encode(sec, nanosec, 0.0, 0.0, True))
            return
        theta, thetad = motor
        tau = joint_torques(self.k_leg, theta, q)
        motor_power, link_power = power_terms(thetad, qd, tau)
        self.pub_tau.publish(self._c_tau.encode(sec, nanosec, tau))
        self.pub_power.publish(self._c_power.encode(sec, nanosec, motor_power, link_power, False))


def main(args=None) -> int:
    return run(SeaTorqueNode, args)


if __name__ == "__main__":
    sys.exit(main())
