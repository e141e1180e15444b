"""Series elastic actuator torques and power terms (docs/method.md sections 2 and 6)."""
from __future__ import annotations

import numpy as np

from ..robot import N_JOINTS


def joint_torques(k_leg: np.ndarray, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
    """tau = K_q (theta - q), per leg with the coupled [shoulder | hip, knee] stiffness (12,)."""
    d = (np.asarray(theta) - np.asarray(q)).reshape(4, 3)
    return d.dot(k_leg.T).reshape(N_JOINTS)          # .dot: `@` costs twice as much on these sizes


def power_terms(thetad: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> tuple[float, float]:
    """(thetad^T tau, qd^T tau) in W: what the motors put into the springs, what the springs give the links."""
    return float(np.dot(thetad, tau)), float(np.dot(qd, tau))


class SeaTorques:
    """The estimate stage's joint torques (the sea_torque node's and the simulator's): tau =
    K (theta - q) with K the block-diagonal 12 x 12 stiffness, into an array of its own that
    every call overwrites (two numpy calls, no allocation)."""

    __slots__ = ("k_full", "tau", "_d")

    def __init__(self, k_leg: np.ndarray):
        self.k_full = np.kron(np.eye(4), np.asarray(k_leg, dtype=float))
        self.tau = np.zeros(N_JOINTS)
        self._d = np.zeros(N_JOINTS)

    def update(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """This cycle's torques: `tau`, valid until the next call (copy to keep)."""
        np.subtract(theta, q, self._d)          # positional out: the keyword costs a third more
        np.dot(self.k_full, self._d, self.tau)
        return self.tau
