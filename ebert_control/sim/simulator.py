"""Headless MuJoCo simulation of eBert with the ROS-free controller core in the loop.

Control at 1 kHz, physics at 0.2 ms. The motors are ideal position sources behind the
velocity limiter (the controller's); the deflection limiter of the bridge is applied too.
The trunk starts at the static equilibrium of the posture and settles before an experiment.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..estimation.sea import joint_torques
from ..model.kinematics import rot_rpy
from ..modes.linear import analyse, task_scale
from ..robot import JOINT_NAMES, Robot
from .model import anatomical, mjcf, robot_coords


def _quat_from_matrix(r) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(r, dtype=float).reshape(9))
    return q


def _rpy_from_quat(q) -> np.ndarray:
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


@dataclass
class Log:
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)          # trunk pose (p, rpy)
    twist: list = field(default_factory=list)      # (v base_link, omega)
    q: list = field(default_factory=list)
    qd: list = field(default_factory=list)
    theta: list = field(default_factory=list)
    thetad: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    tau_z: list = field(default_factory=list)
    xd_b: list = field(default_factory=list)
    theta_z: list = field(default_factory=list)
    state: list = field(default_factory=list)

    def arrays(self) -> dict:
        return {k: np.array(v) for k, v in self.__dict__.items()}


class Simulation:
    def __init__(self, robot: Robot, posture: str = "standing", feet: str = "pinned", segment_mass: float = 0.02,
                 physics_dt: float = 2e-4, control_dt: float = 1e-3, damping: bool = True):
        self.robot = robot
        self.posture = posture
        self.model = mujoco.MjModel.from_xml_string(mjcf(robot, feet, segment_mass, physics_dt, damping))
        self.data = mujoco.MjData(self.model)
        self.substeps = int(round(control_dt / physics_dt))
        self.dt = control_dt
        self.k_leg = robot.leg_stiffness()
        self.analysis = analyse(robot, posture)
        self.scale = task_scale(robot)
        self.jq = np.array([self.model.jnt_qposadr[self.model.joint(n).id] for n in JOINT_NAMES])
        self.jv = np.array([self.model.jnt_dofadr[self.model.joint(n).id] for n in JOINT_NAMES])
        self.theta0 = robot.theta0(posture)
        self.theta = self.theta0.copy()
        self.reset()

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        x = self.analysis.x_eq
        self.data.qpos[:3] = x[:3]
        self.data.qpos[3:7] = _quat_from_matrix(rot_rpy(x[3:]))
        self.data.qpos[self.jq] = anatomical(self.analysis.q_eq)
        self.theta = self.theta0.copy()
        self.data.ctrl[:] = anatomical(self.theta)
        mujoco.mj_forward(self.model, self.data)
        self.time = 0.0

    # ---- state ------------------------------------------------------------------------------
    def pose(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[:3], _rpy_from_quat(self.data.qpos[3:7])])

    def twist(self) -> np.ndarray:
        """(linear velocity in base_link, angular velocity in base_link)."""
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, self.data.qpos[3:7])
        return np.concatenate([r.reshape(3, 3).T @ self.data.qvel[:3], self.data.qvel[3:6]])

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        """(gyro rad/s, specific force m/s^2) in the IMU frame, from MuJoCo's sensors."""
        return self.data.sensor("gyro").data.copy(), self.data.sensor("accel").data.copy()

    def joints(self) -> tuple[np.ndarray, np.ndarray]:
        return robot_coords(self.data.qpos[self.jq]), robot_coords(self.data.qvel[self.jv])

    def apply(self, theta: np.ndarray) -> None:
        self.theta = np.asarray(theta, dtype=float)
        self.data.ctrl[:] = anatomical(self.theta)

    def step(self) -> None:
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        self.time += self.dt

    def settle(self, seconds: float = 1.0) -> None:
        self.apply(self.theta0)
        for _ in range(int(seconds / self.dt)):
            self.step()
        self.time = 0.0

    def torques(self) -> np.ndarray:
        q, _ = self.joints()
        return joint_torques(self.k_leg, self.theta, q)

    # ---- experiments --------------------------------------------------------------------------
    def run(self, controller, projector, seconds: float, deflection_limit: float = 5.0, log: Log | None = None):
        """Closed loop: read, project, control, limit, apply, step. Returns the log."""
        log = log or Log()
        theta_prev = self.theta.copy()
        k_inv = np.linalg.inv(self.k_leg)
        for _ in range(int(round(seconds / self.dt))):
            q, qd = self.joints()
            tau = joint_torques(self.k_leg, self.theta, q)
            tw = self.twist()
            tz, xb = projector.tau_z(tau), projector.xd_b(tw)
            out = controller.update(tz, xb)
            theta = out.theta
            # the bridge's spring-deflection limiter, as on the robot
            d = (theta - q).reshape(4, 3)
            t_leg = d @ self.k_leg.T
            if np.any(np.abs(t_leg) > deflection_limit):
                theta = q + (np.clip(t_leg, -deflection_limit, deflection_limit) @ k_inv.T).reshape(12)
            log.t.append(self.time)
            log.x.append(self.pose())
            log.twist.append(tw)
            log.q.append(q)
            log.qd.append(qd)
            log.theta.append(self.theta.copy())
            log.thetad.append((self.theta - theta_prev) / self.dt)
            log.tau.append(tau)
            log.tau_z.append(tz)
            log.xd_b.append(xb)
            log.theta_z.append(out.theta_z)
            log.state.append(int(out.switch_state))
            theta_prev = self.theta.copy()
            self.apply(theta)
            self.step()
        return log
