"""The control cycle without ROS: read -> estimate -> project -> control -> limit -> write.

Each stage is one object with its state made once, and one call per cycle; the nodes call
their own stage between the 1 kHz topics, the simulator calls them all in a row (`Cycle`),
so a sample gives the same numbers on either path (test/test_pipeline.py):

| stage | call | node |
|---|---|---|
| read | motor and link positions and velocities, the IMU (simulator: MuJoCo's state and sensors) | hardware_bridge |
| estimate: SEA torque | estimation/sea.py `SeaTorques.update` | sea_torque |
| estimate: attitude | estimation/attitude.py `ImuAttitude.update` | imu_fusion |
| estimate: trunk velocity | estimation/trunk_velocity.py `LegOdometry.velocity` | imu_fusion |
| project | `project` (estimation/projection.py) | tau_z |
| control | control/controller.py `Controller.update` | controller |
| limit | bridge/safety.py `CommandLimiter.apply` | hardware_bridge |
| write | the motor command (simulator: the actuators' controls) | hardware_bridge |

Per cycle the estimate and project stages compute in Python floats: torques are a list of
12 (SeaTorques), and what has three, four or six values (quaternion, rates, twist) is
scalars; a numpy call on a dozen values costs as much as the arithmetic. What a node adds
around its stage (stamps against its clock, staleness, values that are not finite, the wire
format) stays in the node.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

    from .bridge.safety import CommandLimiter
    from .control.controller import Controller, Output
    from .estimation.attitude import ImuAttitude
    from .estimation.projection import ModeProjector
    from .estimation.sea import SeaTorques
    from .estimation.trunk_velocity import LegOdometry


def project(projector: ModeProjector, tau: np.ndarray, twist: Sequence[float]) -> tuple[float, float]:
    """(tau_z, xd_b) of one sample: xd_b first, for the nnm projection reads it."""
    xd_b = projector.xd_b(twist)
    return projector.tau_z(tau, xd_b), xd_b


def stance(step_bits: Sequence) -> tuple | None:
    """The feet in contact from the controller's step bits [FR, FL, HR, HL] (a set bit: that
    leg swings); None, all four, when none is set."""
    b0, b1, b2, b3 = step_bits
    return None if not (b0 or b1 or b2 or b3) else (not b0, not b1, not b2, not b3)


class Cycle:
    """estimate -> project -> control -> limit on one cycle's samples, with the stages' own
    objects: sea (SeaTorques), projector (estimation/projection.py), controller
    (control/controller.py Controller), limiter (bridge/safety.py CommandLimiter, or anything
    with its `apply`); attitude and odometry for a twist estimated as imu_fusion does.
    After step(): tau_z, xd_b and the controller's output of the cycle."""

    __slots__ = ("sea", "projector", "controller", "attitude", "odometry", "tau_z", "xd_b", "output", "_torques",
                 "_xd_b", "_tau_z", "_update", "_limit")

    def __init__(self, sea: SeaTorques, projector: ModeProjector, controller: Controller, limiter: CommandLimiter,
                 attitude: ImuAttitude | None = None, odometry: LegOdometry | None = None):
        self.sea, self.projector, self.controller = sea, projector, controller
        self.attitude, self.odometry = attitude, odometry
        self._torques = sea.update
        self._xd_b, self._tau_z = projector.xd_b, projector.tau_z
        self._update = controller.update
        self._limit = limiter.apply
        self.tau_z = self.xd_b = 0.0
        self.output: Output | None = None

    def twist(self, stamp_ns: int, gyro: Sequence[float], accel: Sequence[float], q: Sequence[float],
              qd: Sequence[float], feet: tuple | None = None) -> tuple:
        """The trunk twist (v, omega in base_link) estimated from an IMU sample and the link
        positions and velocities (sequences of floats), the feet in contact `feet` (None: all
        four; `stance`). A sample the attitude filter skips leaves omega at the last one taken
        (imu_fusion goes stale instead, after its max_age)."""
        att, odometry = self.attitude, self.odometry
        if att is None or odometry is None:
            raise ValueError("Cycle.twist needs the attitude and odometry stages")
        gx, gy, gz = gyro
        ax, ay, az = accel
        att.update(stamp_ns, gx, gy, gz, ax, ay, az)
        omega = att.omega
        vx, vy, vz = odometry.velocity(q, qd, omega, feet)
        wx, wy, wz = omega
        return vx, vy, vz, wx, wy, wz

    def step(self, theta: np.ndarray, q: np.ndarray, twist: Sequence[float], previous: np.ndarray) -> np.ndarray:
        """This cycle's motor command from the motor positions theta, the link positions q
        (robot coordinates), the trunk twist and the previous command."""
        tau = self._torques(theta, q)
        xd_b = self._xd_b(twist)                 # project(), its two calls bound once
        tau_z = self._tau_z(tau, xd_b)
        self.tau_z, self.xd_b = tau_z, xd_b
        out = self.output = self._update(tau_z, xd_b)
        return self._limit(out.theta, previous, q)
