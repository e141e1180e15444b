"""Link-side plants behind the emulated drives, chosen by `bridge.yaml: plant`: `rigid`, `sim`.

A plant takes the motor positions and velocities every cycle and returns the link side:
link positions and velocities (canonical joint order) and the trunk's IMU readings in the
IMU frame (gyro rad/s, specific force m/s^2). Registered by name for `bridge.yaml: plant`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ebert_control.robot import N_JOINTS


@dataclass
class PlantOutput:
    q: np.ndarray
    qd: np.ndarray
    gyro: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 9.81]))


class Plant:
    name = "abstract"

    def reset(self, theta: np.ndarray) -> PlantOutput:
        raise NotImplementedError

    def step(self, theta: np.ndarray, thetad: np.ndarray, dt: float) -> PlantOutput:
        raise NotImplementedError


class RigidPlant(Plant):
    """No springs: the links follow the motors exactly; the trunk stands still."""

    name = "rigid"

    def __init__(self, gravity: float = 9.81):
        self.gravity = gravity

    def _out(self, theta, thetad) -> PlantOutput:
        return PlantOutput(np.array(theta, dtype=float), np.array(thetad, dtype=float),
                           np.zeros(3), np.array([0.0, 0.0, self.gravity]))

    def reset(self, theta):
        return self._out(theta, np.zeros(N_JOINTS))

    def step(self, theta, thetad, dt):
        return self._out(theta, thetad)


class SimPlant(Plant):
    """The MuJoCo model (pinned feet, standing posture) behind the emulated drives: the motor
    positions drive the SEA actuators, the links and the trunk answer with real physics."""

    name = "sim"

    def __init__(self, robot, posture: str = "standing", feet: str = "pinned"):
        from ebert_control.sim.simulator import Simulation

        self.sim = Simulation(robot, posture, feet=feet)
        self.sim.settle(0.5)

    def _out(self) -> PlantOutput:
        q, qd = self.sim.joints()
        gyro, accel = self.sim.imu()
        return PlantOutput(q, qd, gyro, accel)

    def reset(self, theta):
        self.sim.apply(theta)
        return self._out()

    def step(self, theta, thetad, dt):
        self.sim.apply(theta)
        self.sim.step()
        return self._out()


PLANTS = {"rigid": RigidPlant, "sim": SimPlant}


def make_plant(name: str, robot) -> Plant:
    if name not in PLANTS:
        raise ValueError(f"plant {name!r} is not available (known: {sorted(PLANTS)})")
    return PLANTS[name](robot.gravity) if name == "rigid" else PLANTS[name](robot)
