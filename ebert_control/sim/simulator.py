"""Headless MuJoCo simulation of eBert with the ROS-free controller core in the loop.

Control at 1 kHz, physics at 1 ms by default: the six excited modes' frequencies, eta and
amplitudes agree with a 0.5 ms step to 0.6 % (mode 6), 0.1 % for the others, and one
physics step per control cycle makes the run 5x cheaper than the 0.2 ms step. The motors are ideal position sources behind the
velocity limiter (the controller's); the deflection limiter of the bridge is applied too.
The trunk starts at the static equilibrium of the posture and settles before an experiment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from ..estimation.sea import joint_torques
from ..model.kinematics import rot_rpy
from ..modes.linear import analyse, task_scale
from ..robot import JOINT_NAMES, Robot
from .model import TO_ANATOMICAL, TO_ROBOT, anatomical, mjcf, robot_coords


def _quat_from_matrix(r) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(r, dtype=float).reshape(9))
    return q


def _rpy_from_quat(q) -> np.ndarray:
    w, x, y, z = q.tolist()                     # scalar math: numpy ufuncs on scalars cost ~1 us each
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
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
                 physics_dt: float = 1e-3, control_dt: float = 1e-3, damping: bool = True):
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
        self.theta = np.array(theta, dtype=float)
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
    def run(self, controller, projector, seconds: float, deflection_limit: float = 5.0, log: Log | None = None,
            record=None):
        """Closed loop: read, project, control, limit, apply, step. Returns the log.

        record: the Log fields to keep (default all); experiments that need only the trunk
        path pass ("x", "xd_b") and run faster."""
        log = log or Log()
        keep = set(Log.__dataclass_fields__) if record is None else set(record)
        theta_prev = self.theta
        # 12 x 12 maps, one matmul each per cycle (numpy's per-call cost dominates on 12 values):
        # the block-diagonal stiffness and its inverse
        k_full = np.kron(np.eye(4), self.k_leg)
        k_inv = np.linalg.inv(k_full)
        data, jq, jv = self.data, self.jq, self.jv
        ctrl = data.ctrl
        lists = {k: getattr(log, k) for k in keep}
        for _ in range(int(round(seconds / self.dt))):
            q = TO_ROBOT @ data.qpos[jq]
            tau = k_full @ (self.theta - q)
            tw = self.twist()
            tz, xb = projector.tau_z(tau), projector.xd_b(tw)
            out = controller.update(tz, xb)
            theta = out.theta                 # a fresh array from the controller
            # the bridge's spring-deflection limiter, as on the robot
            t_cmd = k_full @ (theta - q)
            if np.abs(t_cmd).max() > deflection_limit:
                theta = q + k_inv @ np.clip(t_cmd, -deflection_limit, deflection_limit)
            if keep:
                row = {"t": self.time, "twist": tw, "q": q, "tau": tau, "tau_z": tz, "xd_b": xb,
                       "theta_z": out.theta_z, "state": int(out.switch_state), "theta": self.theta}
                if "x" in keep:
                    row["x"] = self.pose()
                if "qd" in keep:
                    row["qd"] = robot_coords(data.qvel[jv])
                if "thetad" in keep:
                    row["thetad"] = (self.theta - theta_prev) / self.dt
                for k, lst in lists.items():
                    lst.append(row[k])
            theta_prev = self.theta
            self.theta = theta                # never modified in place: logged thetas stay as they were
            ctrl[:] = TO_ANATOMICAL @ theta
            self.step()
        return log
