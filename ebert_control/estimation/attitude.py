"""Mahony complementary filter: orientation from gyro + accelerometer, with gyro-bias estimate.

Why our own: it is 30 lines, runs per sample at 1 kHz without allocation, and its two gains
have a clear meaning (kp: how fast the accelerometer corrects tilt, ki: how fast the gyro
bias is learned). Yaw is unobservable without the magnetometer and drifts with the
residual bias; the published covariance says so.
Quaternions are [w, x, y, z], body (imu_link) to world (odom), REP 103 axes.

`ImuAttitude` is the estimate stage the imu_fusion node and the simulator call per IMU
sample: the filter, its clock from the samples' stamps, and the bias-corrected rate turned
into base_link through the IMU's mounting rotation.

Bad samples (invariant, tested): a sample with a NaN or inf, a rate beyond max_rate or a
specific force beyond max_accel, or a dt outside [0, 1] s changes nothing and is counted
in `skipped`; the state stays finite, so one bad sample costs one sample, never the
estimate, and the filter goes on with the next good one.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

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


def body_twist(q: Sequence[float], v: Sequence[float]) -> tuple:
    """The twist in the body frame, (R(q)^T v_lin, omega), of a rigid body's orientation q =
    (w, x, y, z) and velocity v = (linear in the world frame, angular in the body frame: a
    MuJoCo free joint's), six floats, in scalar arithmetic."""
    w, x, y, z = q
    vx, vy, vz, wx, wy, wz = v
    return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz,
            2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz,
            2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz, wx, wy, wz)


TAKEN, SKIPPED, NOT_FINITE = 0, 1, 2       # what ImuAttitude.update did with a sample
DT_FIRST = 0.001       # s: the first sample's step (no stamp before it)
DT_MAX = 0.02          # s: the longest step one sample integrates (a gap in the stream)


class ImuAttitude:
    """One IMU sample per update(): the Mahony filter, stepped by the time between the stamps
    of the samples it took (DT_FIRST for the first, at most DT_MAX), and the gyro rate less the
    filter's bias in imu_link (`rate`) and in base_link (`omega`, through `mount`: the
    imu_link -> base_link rotation, None when it is the identity). State as Python floats."""

    __slots__ = ("filter", "mount", "rate", "omega", "_last_ns")

    def __init__(self, kp: float, ki: float, mount: np.ndarray | None = None):
        self.filter = Mahony(kp, ki)
        m = np.eye(3) if mount is None else np.asarray(mount, dtype=float)
        self.mount = None if np.allclose(m, np.eye(3), atol=1e-15) else tuple(map(tuple, m.tolist()))
        self.rate = (0.0, 0.0, 0.0)        # imu_link, rad/s
        self.omega = (0.0, 0.0, 0.0)       # base_link, rad/s
        self._last_ns: int | None = None

    def update(self, stamp_ns: int, gx: float, gy: float, gz: float, ax: float, ay: float, az: float) -> int:
        """TAKEN; SKIPPED (a bad sample: the filter skipped it, nothing changed); NOT_FINITE
        (the estimate is not: `omega` and the clock keep the last finite sample's)."""
        f = self.filter
        last = self._last_ns
        dt = DT_FIRST if last is None else min(max((stamp_ns - last) * 1e-9, 0.0), DT_MAX)
        skipped = f.skipped
        qw, qx, qy, qz = f.update_scalar(gx, gy, gz, ax, ay, az, dt)
        if f.skipped != skipped:
            return SKIPPED
        self._last_ns = stamp_ns
        bx, by, bz = f.bias_tuple
        wx, wy, wz = gx - bx, gy - by, gz - bz
        self.rate = (wx, wy, wz)
        if not math.isfinite(qw + qx + qy + qz + wx + wy + wz):
            return NOT_FINITE
        m = self.mount
        self.omega = (wx, wy, wz) if m is None else (m[0][0] * wx + m[0][1] * wy + m[0][2] * wz,
                                                     m[1][0] * wx + m[1][1] * wy + m[1][2] * wz,
                                                     m[2][0] * wx + m[2][1] * wy + m[2][2] * wz)
        return TAKEN
