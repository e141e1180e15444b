"""Series elastic actuator torques and power terms (docs/method.md sections 2 and 6)."""
from __future__ import annotations

from collections.abc import Sequence
from operator import mul

import numpy as np

from ..robot import N_JOINTS


def joint_torques(k_leg: np.ndarray, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """tau = K_q (theta - q), per leg with the coupled [shoulder | hip, knee] stiffness (12,)."""
    d = (np.asarray(theta) - np.asarray(q)).reshape(4, 3)
    return d.dot(k_leg.T).reshape(N_JOINTS)          # .dot: `@` costs twice as much on these sizes


def power_terms(thetad: Sequence[float], qd: Sequence[float], tau: Sequence[float]) -> tuple[float, float]:
    """(thetad^T tau, qd^T tau) in W: what the motors put into the springs, what the springs give
    the links. Sums of products in Python floats (sequences of 12: the 1 kHz path)."""
    return float(sum(map(mul, thetad, tau))), float(sum(map(mul, qd, tau)))


class SeaTorques:
    """The estimate stage's joint torques (the sea_torque node's and the simulator's): tau =
    K (theta - q) with K the block-diagonal 12 x 12 stiffness, per leg its 3 x 3 block, in
    Python floats (sequences of 12 in, a list of 12 out: a numpy call on 12 values costs as
    much as the products)."""

    __slots__ = ("k_full", "tau", "_k", "_shoulder_decoupled")

    def __init__(self, k_leg: np.ndarray):
        k = np.asarray(k_leg, dtype=float)
        self.k_full = np.kron(np.eye(4), k)
        self._k = tuple(k.ravel().tolist())
        self._shoulder_decoupled = not (k[0, 1] or k[0, 2] or k[1, 0] or k[2, 0])
        self.tau: list[float] = [0.0] * N_JOINTS

    def update(self, theta: Sequence[float] | np.ndarray, q: Sequence[float] | np.ndarray) -> list[float]:
        """This cycle's torques, a new list (also kept as `tau`)."""
        if type(theta) is np.ndarray:            # (the simulator's): floats are cheaper to index
            theta = theta.tolist()
        if type(q) is np.ndarray:
            q = q.tolist()
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._k
        tau: list[float] = []
        if self._shoulder_decoupled:             # the robot's legs: shoulder | hip, knee (no zero products)
            for j in (0, 3, 6, 9):
                d1, d2 = theta[j + 1] - q[j + 1], theta[j + 2] - q[j + 2]
                tau += (a00 * (theta[j] - q[j]), a11 * d1 + a12 * d2, a21 * d1 + a22 * d2)
        else:
            for j in (0, 3, 6, 9):
                d0, d1, d2 = theta[j] - q[j], theta[j + 1] - q[j + 1], theta[j + 2] - q[j + 2]
                tau += (a00 * d0 + a01 * d1 + a02 * d2, a10 * d0 + a11 * d1 + a12 * d2,
                        a20 * d0 + a21 * d1 + a22 * d2)
        self.tau = tau
        return tau
