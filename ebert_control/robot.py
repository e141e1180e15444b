"""The eBert robot description, loaded once from config/robot.yaml.

Joint naming and order live here and nowhere else: the canonical order of the 12 joints
is [FR, FL, HR, HL] x [shoulder, hip, knee]. The hip and knee coordinates are the thigh
and shank angles relative to the trunk (docs/method.md section 8); their zeros are *derived* from the
standing fact (theta0 relaxed at a level trunk standing_height above the ground with
every foot under its hip axis) and computed here, not stored.
"""
from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from . import config

T = TypeVar("T")

LEGS = ("fr", "fl", "hr", "hl")
LEG_JOINTS = ("shoulder", "hip", "knee")
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEGS for joint in LEG_JOINTS)
N_JOINTS = len(JOINT_NAMES)
DAMPING_RATIO = 0.02      # s: D gain = 0.02 k (docs/method.md section 7) unless a calibration says otherwise
# A path to a calibration file to merge, or "none" for the uncalibrated description.
CALIBRATION_ENV = "EBERT_CALIBRATION"

# Other leg orders of the published tables: the stepping pattern b_step is written [HL, FL, FR, HR].
B_STEP_ORDER = ("hl", "fl", "fr", "hr")


def reorder(values: Iterable[T], from_order: Iterable[str], to_order: Iterable[str] = LEGS) -> list[T]:
    """Reorder per-leg values given in `from_order` into `to_order` (default canonical)."""
    lookup = dict(zip(from_order, values, strict=True))
    return [lookup[leg] for leg in to_order]


def leg_slice(leg: str) -> slice:
    i = LEGS.index(leg)
    return slice(3 * i, 3 * i + 3)


@dataclass(frozen=True)
class LegGeometry:
    name: str
    shoulder: np.ndarray     # shoulder axis point in the trunk frame
    side: float              # +1 right leg, -1 left leg: shoulder angles are mirrored
    front: bool


@dataclass(frozen=True)
class Robot:
    """Immutable robot description shared by every consumer."""

    name: str
    frames: dict
    legs: tuple[LegGeometry, ...]
    hip_offset: float
    thigh: float
    shank: float
    standing_height: float
    trunk_mass: float
    trunk_com: np.ndarray
    trunk_inertia_origin: np.ndarray   # 3x3 about the trunk frame origin
    sim_segment_mass: float
    k_shoulder: float
    k_hip_knee: np.ndarray             # 2x2 in (thigh, shank) angle coordinates
    motor_max_velocity: float
    motor_max_torque: float
    joint_max_torque: float
    postures: dict                     # posture -> theta0 (12,)
    gravity: float
    zero_offset: np.ndarray            # (3,) physical angle = coordinate + offset, per leg joint
    imu_xyz: tuple = (0.0, 0.0, 0.0)   # imu_link origin in base_link (m)
    imu_rpy: tuple = (0.0, 0.0, 0.0)   # imu_link orientation in base_link (rad, fixed-axis roll, pitch, yaw)
    visual: dict = field(default_factory=dict)  # drawing sizes: trunk_box (x, y, z), segment_radius, foot_radius (m)
    # SEA damping as a simulator models it: D gain = damping_ratio x spring rate (s)
    damping_ratio: float = DAMPING_RATIO
    # joint calibration (config/calibration/<name>.yaml): raw reading - offset = coordinate
    motor_offset: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    link_offset: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    gyro_bias: tuple = (0.0, 0.0, 0.0)  # rad/s, IMU gyro reading at rest
    calibration: str = ""              # the calibration file merged into this description ('' = none)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    def trunk_inertia_com(self) -> np.ndarray:
        """Inertia about the COM (parallel-axis theorem from the origin values)."""
        c = self.trunk_com
        return self.trunk_inertia_origin - self.trunk_mass * (c @ c * np.eye(3) - np.outer(c, c))

    @property
    def radius_of_gyration(self) -> np.ndarray:
        """Per-axis radius of gyration about the COM, used to scale rotations against translations."""
        return np.sqrt(np.diag(self.trunk_inertia_com) / self.trunk_mass)

    def leg_stiffness(self) -> np.ndarray:
        k = np.zeros((3, 3))
        k[0, 0] = self.k_shoulder
        k[1:, 1:] = self.k_hip_knee
        return k

    def stiffness(self) -> np.ndarray:
        """12x12 joint stiffness K_q, block diagonal per leg in [shoulder | hip, knee]."""
        return np.kron(np.eye(4), self.leg_stiffness())

    def theta0(self, posture: str) -> np.ndarray:
        try:
            return self.postures[posture].copy()
        except KeyError:
            raise ValueError(f"unknown posture {posture!r} (known: {sorted(self.postures)})") from None


def _zero_offsets(hip_offset: float, thigh: float, shank: float, shoulder_z: float,
                  height: float, standing: np.ndarray) -> np.ndarray:
    """Offsets from the standing fact: level trunk at `height`, feet under the hip axes."""
    drop = height + shoulder_z - hip_offset          # hip axis above the ground
    reach = thigh + shank
    if not 0.0 < drop < reach:
        raise config.ConfigError("robot.yaml", "geometry.standing_height",
                                 f"a hip {drop:.3f} m above ground is unreachable with legs of {reach:.3f} m")
    # Two-link triangle with the foot straight below the hip: thigh angle a > 0 (back), shank b < 0.
    a = math.acos((thigh**2 + drop**2 - shank**2) / (2 * thigh * drop))
    b = -math.acos((shank**2 + drop**2 - thigh**2) / (2 * shank * drop))
    return np.array([0.0 - standing[0], a - standing[1], b - standing[2]])


def from_settings(d: config.Settings) -> Robot:
    """The robot of config.load("robot", ...)."""
    if tuple(d.legs) != LEGS or tuple(d.leg_joints) != LEG_JOINTS:
        raise config.ConfigError("robot.yaml", "legs", f"the canonical order is legs {list(LEGS)} "
                                 f"x joints {list(LEG_JOINTS)}; the file says {list(d.legs)} x {list(d.leg_joints)}")
    g = d.geometry
    legs = []
    for name in LEGS:
        sx = g.shoulder_x if name[0] == "f" else -g.shoulder_x
        sy = -g.shoulder_y if name[1] == "r" else g.shoulder_y
        legs.append(LegGeometry(name, np.array([sx, sy, g.shoulder_z]),
                                1.0 if name[1] == "r" else -1.0, name[0] == "f"))
    postures = {}
    for pname, p in d.postures.items():
        postures[pname] = np.array(p.front + p.front + p.hind + p.hind, dtype=float)
    standing_posture = d.postures["standing"]
    standing = np.array(standing_posture.front)
    if not np.allclose(standing_posture.front, standing_posture.hind):
        raise config.ConfigError("robot.yaml", "postures.standing",
                                 "front and hind must match: the joint zeros are defined by the standing pose")
    k_hk = np.array(d.springs.hip_knee, dtype=float)
    if not np.allclose(k_hk, k_hk.T) or np.any(np.linalg.eigvalsh(0.5 * (k_hk + k_hk.T)) <= 0):
        raise config.ConfigError("robot.yaml", "springs.hip_knee",
                                 f"{k_hk.tolist()} must be symmetric positive definite (a spring stores energy "
                                 f"whichever way it is deflected); its eigenvalues are "
                                 f"{np.round(np.linalg.eigvals(k_hk).real, 4).tolist()}")
    t = d.trunk
    imu = d.imu_mount
    return Robot(
        name=d.name, frames=config.as_dict(d.frames), legs=tuple(legs),
        hip_offset=g.hip_offset, thigh=g.thigh_length, shank=g.shank_length,
        standing_height=g.standing_height,
        trunk_mass=t.mass, trunk_com=np.array(t.com), trunk_inertia_origin=np.diag(t.inertia),
        sim_segment_mass=t.sim_segment_mass,
        k_shoulder=d.springs.shoulder, k_hip_knee=np.array(d.springs.hip_knee),
        motor_max_velocity=d.motor.max_velocity, motor_max_torque=d.motor.max_torque,
        joint_max_torque=d.joint_max_torque, postures=postures, gravity=d.gravity,
        zero_offset=_zero_offsets(g.hip_offset, g.thigh_length, g.shank_length,
                                  g.shoulder_z, g.standing_height, standing),
        imu_xyz=tuple(imu.xyz), imu_rpy=tuple(imu.rpy), visual=config.as_dict(d.visual),
    )


def calibration_path(name: str, config_dir: str | os.PathLike[str] | None = None) -> Path:
    """Where the calibration of robot `name` lives: <config dir>/calibration/<name>.yaml."""
    return Path(config_dir if config_dir is not None else config.config_dir()) / "calibration" / f"{name}.yaml"


def merge_calibration(d: config.Settings, cal: config.Settings, source: str = "calibration") -> config.Settings:
    """The description `d` with the calibration's sections in place of its values."""
    if cal.robot != d.name:
        raise config.ConfigError(source, "robot", f"the calibration is of robot {cal.robot!r}, "
                                 f"the description is {d.name!r}")
    values: dict[str, Any] = {}
    if cal.springs is not None:
        values["springs"] = cal.springs
    if cal.trunk is not None:
        values.update({f"trunk.{k}": v for k, v in config.as_dict(cal.trunk).items()})
    if cal.imu_mount is not None:
        values["imu_mount"] = cal.imu_mount
    return config.with_values(d, values, source)


def load(path: str | os.PathLike[str] | None = None,
         calibration: str | os.PathLike[str] | None = "auto") -> Robot:
    """Load the robot description (config/robot.yaml unless `path` is given), with its
    calibration merged: calibration "auto" takes $EBERT_CALIBRATION if set ("none": no
    calibration), else <config dir>/calibration/<name>.yaml when it exists (the default
    description only); a path merges that file; None merges nothing."""
    d = config.load("robot", path)
    if calibration == "auto":
        env = os.environ.get(CALIBRATION_ENV, "")
        if env:
            calibration = None if env == "none" else env
        else:
            cand = calibration_path(d.name) if path is None else None
            calibration = cand if cand is not None and cand.is_file() else None
    if calibration is None:
        return from_settings(d)
    cal = config.load("calibration", calibration)
    robot = from_settings(merge_calibration(d, cal, str(calibration)))
    extra: dict[str, Any] = {"calibration": str(Path(calibration).resolve())}
    if cal.damping_ratio is not None:
        extra["damping_ratio"] = cal.damping_ratio
    for key in ("motor_offset", "link_offset"):
        offset = getattr(cal.joints, key) if cal.joints is not None else None
        if offset is not None:
            extra[key] = np.array(offset, dtype=float)
    if cal.imu_bias is not None:
        extra["gyro_bias"] = tuple(cal.imu_bias.gyro)
    return dataclasses.replace(robot, **extra)


def calibration_record(robot: Robot) -> dict:
    """What a recording notes of the calibration in force: the robot, the file and its SHA-256
    ('none' and '' without one)."""
    import hashlib

    if not robot.calibration:
        return {"ebert_robot": robot.name, "ebert_calibration": "none", "ebert_calibration_sha256": ""}
    try:
        digest = hashlib.sha256(Path(robot.calibration).read_bytes()).hexdigest()
    except OSError:
        digest = "unreadable"
    return {"ebert_robot": robot.name, "ebert_calibration": robot.calibration, "ebert_calibration_sha256": digest}


@lru_cache(maxsize=1)
def default() -> Robot:
    """The robot description from the default config directory, loaded once."""
    return load()
