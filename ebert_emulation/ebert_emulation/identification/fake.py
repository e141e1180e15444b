"""Identification experiments on the simulated plant (MuJoCo, sim/), with the robot as
the identification would record it: motor positions and velocities, drive torque feedback,
link positions and velocities and the IMU, at 1 kHz, quantised as the hardware's sensors
are (14-bit encoders and hall sensors, drive torque in 1/1000 of the rated torque).

The plant is built from a "true" description that may differ from config/robot.yaml
(`perturbed`): what the identification must find. The commands go through the bridge's
command limiter (position, velocity and deflection limits), as on the robot.

- `sweeps`: one motor at a time, a slow sine about the standing pose (feet pinned).
- `plucks`: the motors displaced slowly along each mode's joint vector, held, then returned
  to the standing pose at the velocity limit: the trunk rings down freely (a free decay),
  after a rest period at the standing pose (the statics of the COM and the mass).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ebert_control.drives import pdo
from ebert_control.identification.bagio import Recording
from ebert_control.modes.linear import analyse
from ebert_control.robot import N_JOINTS, Robot

ENCODER_STEP = 2 * np.pi / 16384          # rad, 14-bit motor encoder and hall sensors
TORQUE_STEP = pdo.RATED_TORQUE / 1000.0   # N m, drive torque feedback resolution
SEGMENT_MASS = 0.02                       # kg per leg segment, the simulator's default (the model's are massless)


def perturbed(robot: Robot, stiffness: float = 1.0, com_shift=(0.0, 0.0, 0.0), damping: float = 1.0,
              mass: float = 1.0) -> Robot:
    """The description with the springs scaled, the COM moved, the SEA damping and the trunk
    mass scaled: the plant the identification must recover."""
    return dataclasses.replace(robot, k_shoulder=robot.k_shoulder * stiffness, k_hip_knee=robot.k_hip_knee * stiffness,
                               trunk_com=robot.trunk_com + np.asarray(com_shift, float),
                               damping_ratio=robot.damping_ratio * damping, trunk_mass=robot.trunk_mass * mass)


def _quantise(x: np.ndarray, step: float) -> np.ndarray:
    return np.round(x / step) * step


class _Runner:
    """The simulation stepped with commanded motor positions through the bridge's limiter."""

    def __init__(self, true_robot: Robot, segment_mass: float = SEGMENT_MASS, settle: float = 3.0):
        import mujoco

        from ebert_control.sim.model import TO_ANATOMICAL
        from ebert_control.sim.simulator import Simulation

        self.mujoco = mujoco
        self.sim = Simulation(true_robot, "standing", feet="pinned", segment_mass=segment_mass)
        self.sim.settle(settle)
        self.limiter = self.sim.limiter()
        self.tau_map = TO_ANATOMICAL.T         # anatomical torques -> robot coordinates (same power)
        self.theta = self.sim.theta0.copy()
        self.t = 0.0
        self.rows: list = []

    def command(self, target: np.ndarray) -> None:
        q, _ = self.sim.joints()
        new = self.limiter.apply(np.asarray(target, float), self.theta, q)
        thetad = (new - self.theta) / self.sim.dt
        self.theta = new
        self.sim.apply(new)
        self.sim.step()
        self.t += self.sim.dt
        q, qd = self.sim.joints()
        # drive torque: the actuators' force (spring and damper) in robot coordinates
        tau = self.tau_map @ self.sim.data.actuator_force[:N_JOINTS]
        gyro, accel = self.sim.imu()
        self.rows.append((self.t, new, thetad, tau, q, qd, gyro, accel))

    def hold(self, target: np.ndarray, seconds: float) -> None:
        for _ in range(int(round(seconds / self.sim.dt))):
            self.command(target)

    def recording(self) -> Recording:
        cols = list(zip(*self.rows, strict=True))
        arr = [np.array(c) for c in cols]
        return Recording(arr[0], _quantise(arr[1], ENCODER_STEP), arr[2], _quantise(arr[3], TORQUE_STEP),
                         _quantise(arr[4], ENCODER_STEP), arr[5], arr[6], arr[7])


def sweeps(true_robot: Robot, amplitude: float = 0.12, period: float = 3.0, groups=((0,), (1,), (2,)),
           segment_mass: float = SEGMENT_MASS) -> Recording:
    """One slow sine of `amplitude` rad per motor group, one group after the other, the other
    motors at theta0. A group is a tuple of leg joints (0 shoulder, 1 hip, 2 knee) swept on
    all four legs at once (each leg's fit uses its own deflections; within a leg one motor
    moves at a time)."""
    run = _Runner(true_robot, segment_mass)
    theta0 = run.sim.theta0
    n = int(round(period / run.sim.dt))
    phase = 2 * np.pi * np.arange(1, n + 1) / n
    run.hold(theta0, 0.2)
    for group in groups:
        cols = [3 * leg + j for leg in range(4) for j in group]
        for ph in phase:
            target = theta0.copy()
            target[cols] += amplitude * np.sin(ph)
            run.command(target)
        run.hold(theta0, 0.2)
    return run.recording()


def _smoothstep(n: int) -> np.ndarray:
    s = np.arange(1, n + 1) / n
    return s * s * (3 - 2 * s)


def plucks(true_robot: Robot, model_robot: Robot, modes=(1, 2, 3, 4, 5, 6), amplitude: float = 0.08,
           rest: float = 1.0, ramp: float = 1.5, hold: float = 1.0, decay: float = 3.0,
           segment_mass: float = SEGMENT_MASS) -> Recording:
    """A rest period, then per mode: displace the motors by `amplitude` rad (largest joint)
    along the model's joint vector w, hold, return at the velocity limit, ring down."""
    run = _Runner(true_robot, segment_mass)
    theta0 = run.sim.theta0
    lin = analyse(model_robot, "standing")
    run.hold(theta0, rest)
    for m in modes:
        w = lin.modes[m - 1].w
        w = w / np.max(np.abs(w))
        for s in _smoothstep(int(round(ramp / run.sim.dt))):
            run.command(theta0 + amplitude * s * w)
        run.hold(theta0 + amplitude * w, hold)
        run.hold(theta0, decay)
    return run.recording()
