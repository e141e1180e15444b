"""Closed-form leg kinematics and trunk orientation (ROS-free, vectorised over legs).

A leg: shoulder rotation about trunk x (mirrored: positive is adduction on both sides),
then hip_offset radially down the leg plane, hip rotation about y (thigh angle a relative
to the trunk), thigh, knee rotation about y (shank angle b relative to the trunk), shank,
foot point. Physical angles are the robot's coordinates plus Robot.zero_offset.

All leg arrays have shape (4, 3) in canonical leg order: foot positions are relative to
each shoulder axis point, in the trunk frame.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..robot import Robot


def leg_fk(robot: Robot, q: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Foot positions r (4, 3) relative to the shoulders, trunk frame, and Jacobians dr/dq (4, 3, 3)."""
    q = np.asarray(q, dtype=float).reshape(4, 3)
    side = np.array([leg.side for leg in robot.legs])
    phi = side * (q[:, 0] + robot.zero_offset[0])
    a = q[:, 1] + robot.zero_offset[1]
    b = q[:, 2] + robot.zero_offset[2]
    l1, l2, h0 = robot.thigh, robot.shank, robot.hip_offset
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    sp, cp = np.sin(phi), np.cos(phi)
    ux = -l1 * sa - l2 * sb
    uz = -h0 - l1 * ca - l2 * cb
    r = np.stack([ux, -sp * uz, cp * uz], axis=1)
    jac = np.empty((4, 3, 3))
    jac[:, :, 0] = side[:, None] * np.stack([np.zeros(4), -cp * uz, -sp * uz], axis=1)
    jac[:, :, 1] = np.stack([-l1 * ca, -sp * l1 * sa, cp * l1 * sa], axis=1)
    jac[:, :, 2] = np.stack([-l2 * cb, -sp * l2 * sb, cp * l2 * sb], axis=1)
    return r, jac


def leg_ik(robot: Robot, r: np.ndarray) -> np.ndarray:
    """Joint coordinates q (4, 3) that put each foot at r (4, 3); knees bend backward."""
    r = np.asarray(r, dtype=float).reshape(4, 3)
    side = np.array([leg.side for leg in robot.legs])
    l1, l2, h0 = robot.thigh, robot.shank, robot.hip_offset
    phi = np.arctan2(r[:, 1], -r[:, 2])
    dist = np.hypot(r[:, 1], r[:, 2]) - h0     # hip axis to foot, along the leg plane's down axis
    rho2 = r[:, 0] ** 2 + dist ** 2
    rho = np.sqrt(rho2)
    if np.any(rho >= l1 + l2) or np.any(rho <= abs(l1 - l2)):
        raise ValueError(f"foot out of reach: hip-to-foot distances {rho} m")
    gamma = np.arctan2(-r[:, 0], dist)
    a = gamma + np.arccos((l1 * l1 + rho2 - l2 * l2) / (2 * l1 * rho))
    b = gamma - np.arccos((l2 * l2 + rho2 - l1 * l1) / (2 * l2 * rho))
    q = np.stack([side * phi, a, b], axis=1) - robot.zero_offset
    return q


def rot_rpy(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): trunk to world."""
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp = np.cos(rpy[1]), np.sin(rpy[1])
    cy, sy = np.cos(rpy[2]), np.sin(rpy[2])
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rot_rpy_derivatives(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """dR/d(roll, pitch, yaw), shape (3, 3, 3) with the derivative index first."""
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp = np.cos(rpy[1]), np.sin(rpy[1])
    cy, sy = np.cos(rpy[2]), np.sin(rpy[2])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    drx = np.array([[0, 0, 0], [0, -sr, -cr], [0, cr, -sr]])
    dry = np.array([[-sp, 0, cp], [0, 0, 0], [-cp, 0, -sp]])
    drz = np.array([[-sy, -cy, 0], [cy, -sy, 0], [0, 0, 0]])
    return np.stack([rz @ ry @ drx, rz @ dry @ rx, drz @ ry @ rx])


def body_rate_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """E with omega_body = E(rpy) d(rpy)/dt for the ZYX convention of rot_rpy."""
    cr, sr = np.cos(rpy[0]), np.sin(rpy[0])
    cp, sp = np.cos(rpy[1]), np.sin(rpy[1])
    return np.array([[1.0, 0.0, -sp], [0.0, cr, sr * cp], [0.0, -sr, cr * cp]])


def skew(v: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
