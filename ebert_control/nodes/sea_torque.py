"""sea_torque: joint torques tau = K_q (theta - q) and the power terms for eta.

Subscribes motor_states and link_states; on each link_states publishes joint_torques
(sensor_msgs/JointState, effort in N m) and sea_power (ebert_msgs/SeaPower). An input older
than max_age (s, by header stamp) makes the output stale: no torque is published from it,
sea_power carries stale=true, and /diagnostics reports it.
"""
from __future__ import annotations

import sys

import numpy as np
from ebert_msgs.msg import SeaPower
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..estimation.sea import joint_torques, power_terms
from ..robot import from_dict as robot_from_dict
from .common import STREAM_QOS, FreshInput, StaleReporter, check_joint_names, fill, joint_state, load_config, run


class SeaTorqueNode(Node):
    def __init__(self, **kwargs):
        super().__init__("sea_torque", **kwargs)
        self.declare_parameter("robot_config", "", ParameterDescriptor(description="YAML path", read_only=True))
        self.declare_parameter("max_age", 0.005, ParameterDescriptor(description="s: older inputs are stale"))
        robot = robot_from_dict(load_config(self, "robot", "robot_config"))
        self.k_leg = robot.leg_stiffness()
        self.motor = FreshInput()
        self.pub_tau = self.create_publisher(JointState, "joint_torques", STREAM_QOS)
        self.pub_power = self.create_publisher(SeaPower, "sea_power", STREAM_QOS)
        self.create_subscription(JointState, "motor_states", self._on_motor, STREAM_QOS)
        self.create_subscription(JointState, "link_states", self._on_link, STREAM_QOS)
        self._tau = joint_state()
        self._power = SeaPower()
        self.reporter = StaleReporter(self, "sea_torque", ("motor_states", "link_states"))
        self._max_age = self.get_parameter("max_age").value

    def _on_motor(self, msg: JointState):
        if check_joint_names(msg) is None and len(msg.position) == 12:
            self.motor.set(msg, self.get_clock().now())

    def _on_link(self, msg: JointState):
        now = self.get_clock().now()
        max_age = self._max_age
        motor = self.motor.get(now, max_age)
        link_age = FreshInput.age(msg, now)
        stale = motor is None or link_age > max_age or len(msg.position) != 12 or check_joint_names(msg) is not None
        self.reporter.update(stale, "motor_states" if motor is None else "link_states")
        p = self._power
        p.header.stamp = msg.header.stamp
        if stale:
            p.motor_power = p.link_power = 0.0
            p.stale = True
            self.pub_power.publish(p)
            return
        theta = np.array(motor.position)
        q = np.array(msg.position)
        tau = joint_torques(self.k_leg, theta, q)
        p.motor_power, p.link_power = power_terms(np.array(motor.velocity), np.array(msg.velocity), tau)
        p.stale = False
        self.pub_tau.publish(fill(self._tau, msg.header.stamp, effort=tau))
        self.pub_power.publish(p)


def main(args=None) -> int:
    return run(SeaTorqueNode, args)


if __name__ == "__main__":
    sys.exit(main())
