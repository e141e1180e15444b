"""Headless MuJoCo simulation of eBert with the ROS-free controller core in the loop.

Control at 1 kHz, physics at 1 ms by default: one physics step per control cycle, a step
short enough that a finer one leaves the excited modes' frequencies, amplitudes and eta
unchanged to within the experiments' resolution, and several times cheaper than 0.2 ms. The
motors are ideal position sources behind the velocity limiter (the controller's) and the
bridge's own limiter (bridge/safety.py, the same call the bridge makes every cycle: position
limits, the 5 rad/s motor maximum, the coupled spring-deflection limit). Each cycle runs the
stages the nodes run (ebert_control/pipeline.py): SEA torque, the tau_z projection, the
controller core, the limiter.
The trunk starts at the static equilibrium of the posture and settles before an experiment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .. import params
from ..estimation.attitude import ImuAttitude, body_twist
from ..estimation.sea import SeaTorques, joint_torques
from ..model.kinematics import rot_rpy
from ..modes.linear import analyse, task_scale
from ..pipeline import Cycle, stance
from ..robot import JOINT_NAMES, LEGS, N_JOINTS, Robot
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
    """One row per control cycle, each field an array (filled by Simulation.run)."""
    t: np.ndarray = None
    x: np.ndarray = None           # trunk pose (p, rpy)
    twist: np.ndarray = None       # (v base_link, omega)
    q: np.ndarray = None
    qd: np.ndarray = None
    theta: np.ndarray = None
    thetad: np.ndarray = None
    tau: np.ndarray = None
    tau_z: np.ndarray = None
    xd_b: np.ndarray = None
    theta_z: np.ndarray = None
    state: np.ndarray = None
    contact: np.ndarray = None     # (n, 4) feet's normal force [FR, FL, HR, HL], N (free feet), after the cycle

    def arrays(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v is not None}


def _quats_to_matrices(quat: np.ndarray) -> np.ndarray:
    """(n, 4) [w, x, y, z] -> (n, 3, 3), vectorised for the log."""
    w, x, y, z = quat.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def _rpy_from_quats(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat.T
    return np.stack([np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                     np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0)),
                     np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))], -1)


TRUNK_TWISTS = ("state", "estimated")


class Simulation:
    def __init__(self, robot: Robot, posture: str = "standing", feet: str = "pinned", segment_mass: float = 0.02,
                 physics_dt: float = 1e-3, control_dt: float = 1e-3, damping: bool = True,
                 damping_ratio: float | None = None, damping_on: str = "link", plant: Robot | None = None,
                 friction: float = 1.0, delay_cycles: int = 0, trunk_twist: str = "state"):
        """robot: the model the controller and the estimators know (stiffness for tau, the
        equilibrium the trunk starts from); plant: the physical robot simulated (default the
        same; a perturbed copy for robustness trials). damping_on: "link" (D on the link's
        velocity, the friction stand-in) or "deflection" (D on the spring's deflection rate
        thetad - qd, a damper in parallel with the spring). delay_cycles: control cycles between
        a command and the motors reaching it (a transport delay). trunk_twist: where xd_b's
        twist comes from: "state" (the simulated trunk's, exact) or "estimated" (imu_fusion's
        estimators on the simulated IMU and joints: the attitude filter's bias-corrected rate
        and the leg odometry of the feet in contact)."""
        if damping_on not in ("link", "deflection"):
            raise ValueError(f"damping_on must be 'link' or 'deflection', not {damping_on!r}")
        if trunk_twist not in TRUNK_TWISTS:
            raise ValueError(f"trunk_twist must be one of {', '.join(TRUNK_TWISTS)}, not {trunk_twist!r}")
        if delay_cycles < 0 or int(delay_cycles) != delay_cycles:
            raise ValueError(f"delay_cycles must be a whole number >= 0, not {delay_cycles!r}")
        self.robot = robot
        self.plant = plant or robot
        self.posture = posture
        # the deflection-rate damper: ctrl = theta + (D/k) thetad makes the actuator's torque
        # k (theta - q) + D (thetad - qd) with the same bias (-k q - D qd)
        ratio = self.plant.damping_ratio if damping_ratio is None else damping_ratio
        self.deflection_damping = ratio if (damping and damping_on == "deflection") else 0.0
        self.delay_cycles = int(delay_cycles)
        self.model = mujoco.MjModel.from_xml_string(mjcf(self.plant, feet, segment_mass, physics_dt, damping,
                                                         damping_ratio, friction))
        self.data = mujoco.MjData(self.model)
        self.substeps = int(round(control_dt / physics_dt))
        self.dt = control_dt
        self.k_leg = robot.leg_stiffness()
        self.sea = SeaTorques(self.k_leg)
        self.trunk_twist = trunk_twist
        self.odometry = None
        if trunk_twist == "estimated":
            from ..estimation.trunk_velocity import LegOdometry

            self.odometry = LegOdometry(robot)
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
        self.clock_ns = 0               # the samples' stamps (trunk_twist estimated): one dt a cycle
        spec = params.NODES["imu_fusion"]
        self.attitude = ImuAttitude(spec["kp"].default, spec["ki"].default, rot_rpy(self.robot.imu_rpy))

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
    def limiter(self, deflection_limit: float | None = None):
        """The bridge's CommandLimiter with config/bridge.yaml's position and deflection limits;
        its velocity limit is the motors' maximum (the controller limits its own rate, and on the
        robot sets the bridge's limit to it)."""
        from .. import config
        from ..bridge.safety import CommandLimiter
        from ..config import VELOCITY_LIMIT_MAX

        safety = config.load("bridge").safety
        limit = safety.deflection_limit if deflection_limit is None else deflection_limit
        return CommandLimiter(self.robot, safety.position_limits, VELOCITY_LIMIT_MAX, limit, self.dt)

    def run(self, controller, projector, seconds: float, deflection_limit: float | None = None, record=None,
            limiter=None) -> Log:
        """Closed loop: read, then the cycle pipeline (ebert_control/pipeline.py: the nodes'
        estimate, project, control and limit stages), write, step. Returns the log.

        limiter: a bridge CommandLimiter (default: self.limiter(deflection_limit)).

        record: the Log fields to fill (default all). The loop itself keeps only the raw
        MuJoCo state, theta and the controller's scalars, one array row each; the fields
        (q, tau, pose, twist, ...) are computed from them afterwards, vectorised, as the loop
        computed them: at 1 kHz every numpy call in the loop costs about 1 us of a ~45 us cycle."""
        keep = set(Log.__dataclass_fields__) if record is None else set(record)
        n = int(round(seconds / self.dt))
        model, data = self.model, self.data
        nq, nv = model.nq, model.nv
        k_full = self.sea.k_full
        jq = self.jq
        qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
        # the joints sit in one block of qpos: a slice is a view, refreshed by every step
        contiguous = np.array_equal(jq, np.arange(jq[0], jq[0] + N_JOINTS))
        qa = qpos[jq[0]:jq[0] + N_JOINTS] if contiguous else None
        estimated = self.trunk_twist == "estimated"
        cycle = Cycle(self.sea, projector, controller, limiter or self.limiter(deflection_limit),
                      self.attitude if estimated else None, self.odometry if estimated else None)
        step_cycle = cycle.step
        # the trunk's state (its twist read exactly), or the IMU's sensors for the estimators
        quat, vel6 = qpos[3:7], qvel[0:6]
        jv = self.jv
        gyro = accel = None
        if estimated:
            adr = {name: model.sensor_adr[model.sensor(name).id] for name in ("gyro", "accel")}
            gyro, accel = data.sensordata[adr["gyro"]:adr["gyro"] + 3], data.sensordata[adr["accel"]:adr["accel"] + 3]
        # the log: qpos, qvel and ctrl (= the applied theta, anatomical) in one C call a cycle
        spec = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL | mujoco.mjtState.mjSTATE_CTRL)
        state_log = np.empty((n, mujoco.mj_stateSize(model, spec))) if keep else None
        scalars = []                                 # (tau_z, xd_b, theta_z, switch state) per cycle
        get_state = mujoco.mj_getState
        theta_prev = self.theta
        theta = self.theta
        # the commands on their way to the motors (delay_cycles of them), oldest first; the
        # motors (and the torque the estimators see) are at the oldest
        pending = [theta] * self.delay_cycles
        c_defl = self.deflection_damping / self.dt
        applied_prev = cmd = theta
        applied_log = [] if (c_defl and keep) else None       # ctrl is not theta with that damper
        touch = None
        if "contact" in keep and self.model.nsensor > 2:
            adr = [self.model.sensor_adr[self.model.sensor(f"{leg}_touch").id] for leg in LEGS]
            assert adr == list(range(adr[0], adr[0] + 4))
            touch, touch_log = data.sensordata[adr[0]:adr[0] + 4], []
        t0 = self.time
        step = mujoco.mj_step
        to_robot = TO_ROBOT
        clock_ns, dt_ns = self.clock_ns, int(round(self.dt * 1e9))
        substeps = range(self.substeps)
        for i in range(n):
            # read
            qj = qa if contiguous else qpos[jq]
            q = to_robot.dot(qj)
            if estimated:
                feet = None if cycle.output is None else stance(cycle.output.s_feet.tolist())
                twist = cycle.twist(clock_ns, gyro.tolist(), accel.tolist(), q.tolist(),
                                    to_robot.dot(qvel[jv]).tolist(), feet)
            else:
                twist = body_twist(quat.tolist(), vel6.tolist())
            # estimate, project, control, limit: the controller's target, the previous command, q
            new = step_cycle(theta, q, twist, cmd)
            if keep:
                out = cycle.output
                get_state(model, data, state_log[i], spec)
                scalars.append((cycle.tau_z, cycle.xd_b, out.theta_z, out.switch_state))
                if applied_log is not None:
                    applied_log.append(theta)               # as ctrl: the theta held until now
            cmd = new
            if pending:
                pending.append(new)
                theta = pending.pop(0)
            else:
                theta = new
            # write
            if c_defl:
                np.dot(TO_ANATOMICAL, theta + c_defl * (theta - applied_prev), ctrl)
                applied_prev = theta
            else:
                np.dot(TO_ANATOMICAL, theta, ctrl)
            for _ in substeps:
                step(model, data)
            clock_ns += dt_ns
            if touch is not None:
                touch_log.append(touch.copy())
        self.time = t0 + n * self.dt
        self.clock_ns = clock_ns
        self.theta = theta
        log = Log()
        if not keep:
            return log
        sc = np.array(scalars, dtype=float).reshape(n, 4)
        def q_log():
            return state_log[:, jq] @ TO_ROBOT.T
        theta_log = (np.array(applied_log) if applied_log is not None
                     else state_log[:, nq + nv:nq + nv + N_JOINTS] @ TO_ROBOT.T)          # ctrl -> theta
        fields = {"t": lambda: t0 + np.arange(n) * self.dt,
                  "x": lambda: np.concatenate([state_log[:, :3], _rpy_from_quats(state_log[:, 3:7])], axis=1),
                  "twist": lambda: np.concatenate([np.einsum("nji,nj->ni", _quats_to_matrices(state_log[:, 3:7]),
                                                             state_log[:, nq:nq + 3]),
                                                   state_log[:, nq + 3:nq + 6]], axis=1),
                  "q": q_log,
                  "qd": lambda: state_log[:, nq + self.jv] @ TO_ROBOT.T,
                  "theta": lambda: theta_log,
                  "thetad": lambda: np.diff(np.vstack([theta_prev, theta_log]), axis=0) / self.dt,
                  "tau": lambda: (theta_log - q_log()) @ k_full.T,
                  "tau_z": lambda: sc[:, 0].copy(), "xd_b": lambda: sc[:, 1].copy(),
                  "theta_z": lambda: sc[:, 2].copy(), "state": lambda: sc[:, 3].astype(int),
                  "contact": lambda: np.array(touch_log) if touch is not None else None}
        for k in keep:
            setattr(log, k, fields[k]())
        return log
