"""Mahony complementary filter: orientation from gyro + accelerometer, with gyro-bias estimate.

Why our own: it is 30 lines, runs per sample at 1 kHz without allocation, and its two gains
have a clear meaning (kp: how fast the accelerometer corrects tilt, ki: how fast the gyro
bias is learned). Yaw is unobservable without the magnetometer and drifts with the
residual bias; the published covariance says so.
Quaternions are [w, x, y, z], body (imu_link) to world (odom), REP 103 axes.
"""
from __future__ import annotations

import math

import numpy as np


def quat_multiply(a, b) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_to_matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_from_rpy(roll, pitch, yaw) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy])


def quat_angle(a, b) -> float:
    """Angle (rad) of the rotation between two orientations."""
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(a, b))))))


class Mahony:
    def __init__(self, kp: float = 2.0, ki: float = 1.0, q0=None):      # kp = 2 sqrt(ki): critically damped
        self.kp, self.ki = kp, ki
        self.q = np.array([1.0, 0.0, 0.0, 0.0]) if q0 is None else np.asarray(q0, dtype=float)
        self.bias = np.zeros(3)

    def update(self, gyro, accel, dt: float) -> np.ndarray:
        # Scalar arithmetic on purpose: at 1 kHz numpy's per-call overhead on 3- and
        # 4-vectors costs more than the math.
        w, x, y, z = (float(v) for v in self.q)
        ax, ay, az = (float(v) for v in accel)
        gx, gy, gz = (float(v) for v in gyro)
        bx, by, bz = (float(v) for v in self.bias)
        n = math.sqrt(ax * ax + ay * ay + az * az)
        cx = cy = cz = 0.0
        if 0.5 * 9.81 < n < 1.5 * 9.81:               # trust the accelerometer only near 1 g
            ax, ay, az = ax / n, ay / n, az / n
            # world z expressed in the body frame: third row of R(q)
            ux, uy, uz = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
            cx, cy, cz = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
            bx, by, bz = bx - self.ki * cx * dt, by - self.ki * cy * dt, bz - self.ki * cz * dt
            self.bias = np.array([bx, by, bz])
        ox, oy, oz = gx - bx + self.kp * cx, gy - by + self.kp * cy, gz - bz + self.kp * cz
        h = 0.5 * dt
        w, x, y, z = (w + h * (-x * ox - y * oy - z * oz), x + h * (w * ox + y * oz - z * oy),
                      y + h * (w * oy - x * oz + z * ox), z + h * (w * oz + x * oy - y * ox))
        n = math.sqrt(w * w + x * x + y * y + z * z)
        self.q = np.array([w / n, x / n, y / n, z / n])
        return self.q
