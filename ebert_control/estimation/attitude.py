"""Mahony complementary filter: orientation from gyro + accelerometer, with gyro-bias estimate.

Why our own: it is 30 lines, runs per sample at 1 kHz without allocation, and its two gains
have a clear meaning (kp: how fast the accelerometer corrects tilt, ki: how fast the gyro
bias is learned). Yaw is unobservable without the magnetometer and drifts with the
residual bias; the published covariance says so.
Quaternions are [w, x, y, z], body (imu_link) to world (odom), REP 103 axes.

Bad samples (invariant, tested): a sample with a NaN or inf, a rate beyond max_rate or a
specific force beyond max_accel, or a dt outside [0, 1] s changes nothing and is counted
in `skipped`; the state stays finite, so one bad sample costs one sample, never the
estimate, and the filter goes on with the next good one.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike


def quat_multiply(a: Iterable[float], b: Iterable[float]) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_to_matrix(q: Iterable[float]) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy])


def quat_angle(a: ArrayLike, b: ArrayLike) -> float:
    """Angle (rad) of the rotation between two orientations."""
    return float(2 * np.arccos(min(1.0, abs(float(np.dot(a, b))))))


class Mahony:
    """State kept as Python floats: at 1 kHz numpy's per-call overhead on 3- and 4-vectors
    costs more than the math (update_scalar is the hot path; update/q/bias give arrays)."""

    def __init__(self, kp: float = 2.0, ki: float = 1.0, q0: Iterable[float] | None = None, max_rate: float = 35.0,
                 max_accel: float = 160.0) -> None:      # kp = 2 sqrt(ki): critically damped
        self.kp, self.ki = kp, ki
        self._q: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0) if q0 is None else tuple(float(v) for v in q0)
        self._b: tuple[float, ...] = (0.0, 0.0, 0.0)
        self.max_rate = max_rate          # rad/s per axis (a 2000 deg/s gyro's range)
        self.max_accel = max_accel        # m/s^2 per axis (16 g)
        self.skipped = 0

    @property
    def q(self) -> np.ndarray:
        return np.array(self._q)

    @q.setter
    def q(self, value: Iterable[float]) -> None:
        self._q = tuple(float(v) for v in value)

    @property
    def q_tuple(self) -> tuple:
        return self._q

    @property
    def bias_tuple(self) -> tuple:
        return self._b

    @property
    def bias(self) -> np.ndarray:
        return np.array(self._b)

    @bias.setter
    def bias(self, value: Iterable[float]) -> None:
        self._b = tuple(float(v) for v in value)

    def update(self, gyro: Iterable[float], accel: Iterable[float], dt: float) -> np.ndarray:
        gx, gy, gz = (float(v) for v in gyro)
        ax, ay, az = (float(v) for v in accel)
        return np.array(self.update_scalar(gx, gy, gz, ax, ay, az, dt))

    def update_scalar(self, gx: float, gy: float, gz: float, ax: float, ay: float, az: float,
                      dt: float) -> tuple:
        """One sample; returns the orientation (w, x, y, z). A bad sample is skipped (counted)."""
        total = gx + gy + gz + ax + ay + az + dt
        r, a = self.max_rate, self.max_accel
        if (total - total != 0.0 or not 0.0 <= dt <= 1.0 or not -r <= gx <= r or not -r <= gy <= r
                or not -r <= gz <= r or not -a <= ax <= a or not -a <= ay <= a or not -a <= az <= a):
            self.skipped += 1                          # NaN / inf (x - x is NaN), or out of range
            return self._q
        w, x, y, z = self._q
        bx, by, bz = self._b
        n = math.sqrt(ax * ax + ay * ay + az * az)
        cx = cy = cz = 0.0
        if 0.5 * 9.81 < n < 1.5 * 9.81:               # trust the accelerometer only near 1 g
            ax, ay, az = ax / n, ay / n, az / n
            # world z expressed in the body frame: third row of R(q)
            ux, uy, uz = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
            cx, cy, cz = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
            ki = self.ki * dt
            bx, by, bz = bx - ki * cx, by - ki * cy, bz - ki * cz
            self._b = (bx, by, bz)
        kp = self.kp
        ox, oy, oz = gx - bx + kp * cx, gy - by + kp * cy, gz - bz + kp * cz
        h = 0.5 * dt
        w, x, y, z = (w + h * (-x * ox - y * oy - z * oz), x + h * (w * ox + y * oz - z * oy),
                      y + h * (w * oy - x * oz + z * ox), z + h * (w * oz + x * oy - y * ox))
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        self._q = (w * n, x * n, y * n, z * n)
        return self._q

    def rotate(self, vx: float, vy: float, vz: float) -> tuple:
        """A body-frame vector in the world frame, R(q) v."""
        w, x, y, z = self._q
        return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y - w * z) * vy + 2 * (x * z + w * y) * vz,
                2 * (x * y + w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z - w * x) * vz,
                2 * (x * z - w * y) * vx + 2 * (y * z + w * x) * vy + (1 - 2 * (x * x + y * y)) * vz)
