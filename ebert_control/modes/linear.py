"""Linear modes of the conservative model at its static equilibrium (docs/method.md section 1)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..config import DOMINANT_AXES
from ..model.conservative import PinnedTrunkModel
from ..robot import Robot


@dataclass(frozen=True)
class LinearMode:
    index: int                 # 1..6, ascending frequency
    frequency_hz: float
    dominant: str              # x, y, z, roll, pitch or yaw
    v: np.ndarray              # (6,) task-space vector (m, rad); unit length once rotations are scaled
    w: np.ndarray              # (12,) joint-space vector J_ik v (rad), canonical joint order
    v_mass: np.ndarray         # (6,) the same direction, M_x-normalised (v_mass^T M_x v_mass = 1)


@dataclass(frozen=True)
class LinearAnalysis:
    posture: str
    x_eq: np.ndarray           # (6,) equilibrium trunk pose (p, rpy)
    q_eq: np.ndarray           # (12,) link coordinates at equilibrium
    tau_eq: np.ndarray         # (12,) spring torques at equilibrium (gravity preload)
    mass: np.ndarray           # M_x(x_eq)
    stiffness: np.ndarray      # K_x(x_eq)
    j_ik: np.ndarray           # dq/dx at x_eq (12, 6)
    modes: tuple[LinearMode, ...]


def task_scale(robot: Robot) -> np.ndarray:
    """Per-coordinate scale: 1 for translations, the radius of gyration for rotations."""
    return np.concatenate([np.ones(3), robot.radius_of_gyration])


def analyse(robot: Robot, posture: str) -> LinearAnalysis:
    model = PinnedTrunkModel.for_posture(robot, posture)
    x_eq = model.equilibrium()
    q_eq = model.joints(x_eq)
    mass = model.mass_matrix(x_eq)
    stiff = model.hessian(x_eq)
    jac = model.ik_jacobian(x_eq, q_eq)
    lam, vecs = scipy.linalg.eigh(stiff, mass)      # columns M_x-orthonormal, ascending
    scale = task_scale(robot)
    modes = []
    for i in range(6):
        vm = vecs[:, i]
        scaled = scale * vm
        k = int(np.argmax(np.abs(scaled)))
        sign = 1.0 if scaled[k] > 0 else -1.0        # convention: dominant component positive
        vm = sign * vm
        v = vm / np.linalg.norm(scale * vm)
        modes.append(LinearMode(i + 1, float(np.sqrt(lam[i]) / (2 * np.pi)), DOMINANT_AXES[k],
                                v, jac @ v, vm))
    return LinearAnalysis(posture, x_eq, q_eq, model.spring_torque(q_eq), mass, stiff, jac, tuple(modes))


def modes_file_entry(result: LinearAnalysis) -> dict:
    """The modes-file section of one posture (config/modes.yaml)."""
    def r(a: np.ndarray, n: int = 9) -> list[float]:
        return [round(float(v), n) for v in a]
    return {
        "equilibrium": {"x": r(result.x_eq), "q": r(result.q_eq), "tau": r(result.tau_eq)},
        "modes": {m.index: {"frequency_hz": round(m.frequency_hz, 6), "dominant": m.dominant,
                            "v": r(m.v), "w": r(m.w)} for m in result.modes},
    }
