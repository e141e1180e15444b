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
