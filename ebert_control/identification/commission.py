"""Commissioning steps: from a robot fresh out of assembly to its calibration file.

Steps, in order (each can be re-run alone; results persist in a JSON state file):

- drives      no motion. The drives answer, identify as bridge.yaml expects (the bridge's
              configure checks identity and mapping) and are disabled; their names and states.
- zero        no motion, drives disabled. At a known pose, the motor and link sensors'
              offsets: raw reading minus the pose's coordinate. Pose `jig`: the trunk on a
              stand, every leg held at the standing angles by the jig with its spring relaxed
              (motor = link = the standing command): motor and link offsets. Pose `standing`:
              feet on the ground, motors at the standing command: the link offsets relative to
              the motors, against the model's equilibrium deflection (motor offsets are not
              observable there).
- imu         no motion. Gyro bias (mean at rest) and the IMU's mounting roll and pitch (the
              measured gravity direction against the pose's trunk attitude: level on the jig,
              the model's equilibrium standing); yaw is not observable and keeps its value.
- directions  MOVES every joint in turn: +0.05 rad over 0.3 s, held, back. The motor must
              follow in the commanded direction, the link sensor and the drive's torque
              feedback must answer with the signs of the conventions (link moves with the
              motor, spring torque grows with the deflection). Enables the drives through the
              rig (the bridge's own enable, its limits in force) only after the user's go;
              disables them at the end and on any error.

Every step checks its results against plausible bounds and refuses, with the reason, what
lies outside; a refused step stores its reason, not its values. ROS-free: a Rig (the bridge
core in-process, or the hardware_bridge node over ROS) supplies samples and motion.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..robot import JOINT_NAMES, N_JOINTS, Robot

STEPS = ("drives", "zero", "imu", "directions")
MOVING = frozenset({"directions"})
POSES = ("jig", "standing")

MAX_OFFSET = 0.35            # rad: a larger zero error is a sensor off by a tooth or a pose not as stated
MAX_GYRO_BIAS = 0.05         # rad/s
MAX_MOUNT_TILT = 0.2         # rad
GRAVITY_TOLERANCE = 0.1      # relative
MAX_REST_MOTION = 0.005      # rad/s link drift: the robot must be at rest for the static steps
REST_WAIT = 10.0             # s: how long a static step waits for the robot to come to rest
STEP_AMPLITUDE = 0.05        # rad, directions step
STEP_RAMP = 0.3              # s
STEP_HOLD = 0.2              # s
MOTOR_FOLLOW = (0.5, 1.5)    # measured / commanded motor step
MIN_LINK_RESPONSE = 0.01     # of the motor step: a smaller link motion cannot show a direction
MIN_TORQUE_RESPONSE = 0.01   # N m


class CommissionError(RuntimeError):
    """A step refused: the message says why (a result outside bounds, no go, a rig failure);
    `measured` what the step measured before it refused (kept in the state file)."""

    def __init__(self, reason: str, measured: dict | None = None):
        super().__init__(reason)
        self.measured = measured


@dataclass
class Samples:
    theta: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray


class Rig:
    """What the steps need of the robot (or its fake). `latency`: how long after a command
    its effect shows in the samples (s): ROS delivery, not the bridge core in-process."""

    latency = 0.0

    def drives(self) -> list[dict]:
        raise NotImplementedError

    def sample(self, seconds: float) -> Samples:
        raise NotImplementedError

    def enable(self) -> None:
        """Enable the drives (the bridge's enable); raise CommissionError with its refusal."""
        raise NotImplementedError

    def disable(self) -> None:
        raise NotImplementedError

    def move(self, targets, seconds: float) -> Samples:
        """Command targets(t) (12 motor positions, t from 0) every cycle for `seconds`."""
        raise NotImplementedError


# ---- state file -------------------------------------------------------------------------------

class State:
    """The steps' results in a JSON file, written atomically after every step."""

    def __init__(self, path, robot_name: str):
        self.path = Path(path)
        self.data = {"robot": robot_name, "steps": {}}
        if self.path.is_file():
            try:
                data = json.loads(self.path.read_text())
            except (OSError, ValueError) as exc:
                raise CommissionError(f"state file {self.path}: unreadable ({exc}); "
                                      "move it away to start over") from None
            if data.get("robot") != robot_name:
                raise CommissionError(f"state file {self.path} is of robot {data.get('robot')!r}, not {robot_name!r}")
            self.data = data

    def done(self, step: str) -> bool:
        return self.data["steps"].get(step, {}).get("status") == "ok"

    def result(self, step: str) -> dict:
        return self.data["steps"].get(step, {}).get("result", {})

    def record(self, step: str, status: str, result: dict | None = None, reason: str = "",
               measured: dict | None = None) -> None:
        entry = {"status": status, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        if result is not None:
            entry["result"] = result
        if measured is not None:
            entry["measured"] = measured
        if reason:
            entry["reason"] = reason
        self.data["steps"][step] = entry
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        tmp.write_text(json.dumps(self.data, indent=2) + "\n")
        os.replace(tmp, self.path)


# ---- steps ------------------------------------------------------------------------------------

def _drift(s: Samples, seconds: float) -> float:
    """The links' largest mean speed over the window: the change of the mean position between
    its halves (the hall sensors' quantisation makes a differentiated speed noisy)."""
    n = len(s.q)
    if n < 4:
        return float("inf")
    return float(np.abs(s.q[n // 2:].mean(axis=0) - s.q[:n // 2].mean(axis=0)).max() / (seconds / 2))


def sample_at_rest(rig: Rig, seconds: float, what: str, wait: float = REST_WAIT) -> Samples:
    """`seconds` of samples in which the links are at rest (drift below MAX_REST_MOTION),
    sampling again for up to `wait` s until they are."""
    waited = 0.0
    while True:
        s = rig.sample(seconds)
        speed = _drift(s, seconds)
        if speed <= MAX_REST_MOTION:
            return s
        waited += seconds
        if waited >= wait:
            raise CommissionError(f"{what}: the links still move after {wait:.0f} s ({speed:.4f} rad/s > "
                                  f"{MAX_REST_MOTION}): the robot must be at rest")


def step_drives(rig: Rig, robot: Robot, pose: str) -> dict:
    drives = rig.drives()
    names = [d["joint"] for d in drives]
    if names != list(JOINT_NAMES):
        raise CommissionError(f"the bridge reports drives for {names}, expected the 12 joints {list(JOINT_NAMES)}")
    powered = [d["joint"] for d in drives if d["state"] not in ("switch on disabled", "ready to switch on",
                                                                 "switched on")]
    if powered:
        raise CommissionError(f"drives not disabled at the start: {powered}; disable them first")
    return {"drives": drives}


def expected_pose(robot: Robot, pose: str):
    """(theta, q, gravity direction in the trunk frame) at the known pose."""
    theta0 = robot.theta0("standing")
    if pose == "jig":
        return theta0, theta0.copy(), np.array([0.0, 0.0, 1.0])
    from ..model.kinematics import rot_rpy
    from ..modes.linear import analyse

    a = analyse(robot, "standing")
    return theta0, a.q_eq, rot_rpy(a.x_eq[3:]).T @ np.array([0.0, 0.0, 1.0])


def step_zero(rig: Rig, robot: Robot, pose: str, seconds: float = 1.0) -> dict:
    s = sample_at_rest(rig, seconds, "zero")
    theta_exp, q_exp, _ = expected_pose(robot, pose)
    # raw readings: the bridge reports coordinates (raw - the offsets of the calibration it loaded,
    # the same description as `robot`); the offsets measured are of the raw readings, so that a
    # re-run on a calibrated robot measures the whole offset again, not what is left of it
    theta = s.theta.mean(axis=0) + np.asarray(robot.motor_offset, dtype=float)
    q = s.q.mean(axis=0) + np.asarray(robot.link_offset, dtype=float)
    if pose == "jig":
        motor = theta - theta_exp
        link = q - q_exp
    else:
        # the links where the model's equilibrium puts them with the motors where they are
        from ..model.conservative import PinnedTrunkModel, standing_footprint

        model = PinnedTrunkModel(robot, theta - np.asarray(robot.motor_offset, dtype=float), standing_footprint(robot))
        motor = None
        link = q - model.joints(model.equilibrium())
    bad = []
    for kind, off in (("motor", motor), ("link", link)):
        if off is None:
            continue
        for j in np.nonzero(np.abs(off) > MAX_OFFSET)[0]:
            bad.append(f"{JOINT_NAMES[j]} {kind} {off[j]:+.3f} rad")
    if bad:
        raise CommissionError(f"zero offsets beyond {MAX_OFFSET} rad: {', '.join(bad)}: a sensor a tooth off, "
                              f"a reversed sensor or the robot not in the {pose} pose")
    out = {"pose": pose, "link_offset": link.round(6).tolist()}
    if motor is not None:
        out["motor_offset"] = motor.round(6).tolist()
    return out


def _tilt(v) -> tuple[float, float]:
    return math.atan2(v[1], v[2]), math.atan2(-v[0], math.hypot(v[1], v[2]))


def step_imu(rig: Rig, robot: Robot, pose: str, seconds: float = 1.0) -> dict:
    s = sample_at_rest(rig, seconds, "imu")
    # the raw gyro: the bridge subtracts the bias of the calibration it loaded
    gyro, accel = s.gyro.mean(axis=0) + np.asarray(robot.gyro_bias, dtype=float), s.accel.mean(axis=0)
    g = float(np.linalg.norm(accel))
    if abs(g / robot.gravity - 1) > GRAVITY_TOLERANCE:
        raise CommissionError(f"the accelerometer reads {g:.2f} m/s^2 at rest, not gravity ({robot.gravity}): "
                              "its scale or the IMU is faulty")
    if np.abs(gyro).max() > MAX_GYRO_BIAS:
        raise CommissionError(f"gyro bias {np.round(gyro, 4).tolist()} rad/s beyond {MAX_GYRO_BIAS}: "
                              "the robot is not at rest or the gyro is faulty")
    _, _, down = expected_pose(robot, pose)
    (rm, pm), (re, pe) = _tilt(accel), _tilt(down)
    roll, pitch = rm - re, pm - pe
    if max(abs(roll), abs(pitch)) > MAX_MOUNT_TILT:
        raise CommissionError(f"IMU mount tilted roll {roll:+.3f}, pitch {pitch:+.3f} rad (beyond {MAX_MOUNT_TILT}): "
                              f"the IMU is mounted otherwise than its axes along the trunk's, or the robot "
                              f"is not in the {pose} pose")
    return {"pose": pose, "gyro_bias": gyro.round(6).tolist(), "accel": accel.round(5).tolist(),
            "mount_rpy": [round(roll, 6), round(pitch, 6), float(robot.imu_rpy[2])]}


def step_directions(rig: Rig, robot: Robot, pose: str, joints=range(N_JOINTS)) -> dict:
    k = robot.stiffness()
    rig.enable()
    try:
        start = rig.sample(0.2)
        theta_start = start.theta[-1].copy()
        out = {}
        problems = []
        for j in joints:
            before = rig.sample(0.1)

            def target(t, j=j):
                x = np.clip(t / STEP_RAMP, 0, 1) - np.clip((t - STEP_RAMP - STEP_HOLD) / STEP_RAMP, 0, 1)
                x = x * x * (3 - 2 * x)
                th = theta_start.copy()
                th[j] += STEP_AMPLITUDE * x
                return th

            rig.move(target, STEP_RAMP)
            if rig.latency:                  # the samples arrive late: hold until they show the hold
                rig.move(lambda t, j=j: target(STEP_RAMP, j), rig.latency)
            held = rig.move(lambda t, j=j: target(STEP_RAMP + t, j), STEP_HOLD)
            rig.move(lambda t, j=j: target(STEP_RAMP + STEP_HOLD + t, j), STEP_RAMP + 0.1 + rig.latency)
            d_theta = float(held.theta[:, j].mean() - before.theta[:, j].mean())
            d_q = float(held.q[:, j].mean() - before.q[:, j].mean())
            d_tau = float(held.torque[:, j].mean() - before.torque[:, j].mean())
            # the spring torque change the model expects from the measured deflections (the
            # coupled hip-knee block: a hip step may lower the hip torque through the knee)
            d_defl = (held.theta - held.q).mean(axis=0) - (before.theta - before.q).mean(axis=0)
            expected = float((k @ d_defl)[j])
            name = JOINT_NAMES[j]
            out[name] = {"commanded": STEP_AMPLITUDE, "motor": round(d_theta, 5), "link": round(d_q, 5),
                         "torque": round(d_tau, 4), "torque_expected": round(expected, 4)}
            ratio = d_theta / STEP_AMPLITUDE
            if not MOTOR_FOLLOW[0] <= ratio <= MOTOR_FOLLOW[1]:
                problems.append(f"{name}: the motor moved {d_theta:+.4f} rad for +{STEP_AMPLITUDE} commanded"
                                + (" (reversed: the drive's polarity is opposite to the convention)"
                                   if ratio < 0 else ""))
                continue
            if abs(d_q) < MIN_LINK_RESPONSE * abs(d_theta):
                problems.append(f"{name}: the link sensor did not answer ({d_q:+.5f} rad for a motor step of "
                                f"{d_theta:+.4f}): is it connected and read?")
            elif d_q * d_theta < 0:
                problems.append(f"{name}: the link sensor moved {d_q:+.5f} rad against the motor's {d_theta:+.4f} "
                                "(reversed: flip its sign in the sensor board's configuration)")
            if abs(expected) >= MIN_TORQUE_RESPONSE and d_tau * expected < 0:
                problems.append(f"{name}: the drive's torque changed by {d_tau:+.4f} N m where the springs' "
                                f"deflection gives {expected:+.4f}: its torque feedback is reversed")
        if problems:
            raise CommissionError("direction check: " + "; ".join(problems), out)
        return {"joints": out}
    finally:
        rig.disable()


STEP_FUNCTIONS = {"drives": step_drives, "zero": step_zero, "imu": step_imu, "directions": step_directions}


def calibration_sections(state: State, robot: Robot) -> dict:
    """What the finished steps give the calibration file."""
    out: dict = {}
    zero = state.result("zero") if state.done("zero") else {}
    joints = {k: zero[k] for k in ("motor_offset", "link_offset") if k in zero}
    if joints:
        out["joints"] = joints
    if state.done("imu"):
        imu = state.result("imu")
        out["imu_bias"] = {"gyro": imu["gyro_bias"]}
        out["imu_mount"] = {"xyz": [float(v) for v in robot.imu_xyz], "rpy": imu["mount_rpy"]}
    if state.done("drives"):
        out["drives"] = {d["joint"]: {k: v for k, v in d.items() if k != "joint"}
                         for d in state.result("drives")["drives"]}
    return out
