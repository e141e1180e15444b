"""A robot's joint and IMU calibration applied where the bridge meets the hardware.

The drives and the sensor board speak raw readings; everything above the bridge (its limiter
included) works in the description's joint coordinates. With a calibration merged into the
description (robot.motor_offset, robot.link_offset, robot.gyro_bias):

    coordinate = raw - offset          motor positions (drive feedback), link angles
    raw target = coordinate + offset   position targets sent to the drives
    gyro       = raw - bias

Velocities and torques are unchanged by a constant offset. The wrappers pass every other
attribute through to the transport or board they wrap, so the bridge's callers see the same
objects. Invariant (tested): for any offsets, a target the limiter releases in coordinates
reaches the drive as exactly that coordinate plus the joint's offset, and the feedback the
bridge reports is the drive's raw position minus the offset.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..drives.interface import Feedback


class CalibratedDrives:
    """A drive transport seen in joint coordinates: targets shifted out, positions shifted back."""

    def __init__(self, inner: Any, motor_offset: Any):
        self.inner = inner
        self.offset = np.asarray(motor_offset, dtype=float).copy()
        if self.offset.shape != (inner.n,) or not np.isfinite(self.offset).all():
            raise ValueError(f"motor_offset: {self.offset.tolist()} is not {inner.n} finite values")

    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        fb = self.inner.exchange(np.asarray(targets, dtype=float) + self.offset, controlwords)
        return replace(fb, theta=fb.theta - self.offset)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class CalibratedBoard:
    """A sensor board seen in joint coordinates: link angles minus their offsets, gyro minus its bias."""

    def __init__(self, inner: Any, link_offset: Any, gyro_bias: Any):
        self.inner = inner
        self.offset = np.asarray(link_offset, dtype=float).copy()
        self.bias = np.asarray(gyro_bias, dtype=float).copy()
        if self.offset.ndim != 1 or not np.isfinite(self.offset).all():
            raise ValueError(f"link_offset: {self.offset.tolist()} is not finite values per joint")
        if self.bias.shape != (3,) or not np.isfinite(self.bias).all():
            raise ValueError(f"gyro_bias: {self.bias.tolist()} is not 3 finite values")
        self._offset, self._bias = self.offset.tolist(), self.bias.tolist()      # the 1 kHz path's floats

    def poll(self) -> list:
        offset, bias = self._offset, self._bias
        return [replace(s, q=[v - o for v, o in zip(s.q, offset, strict=True)],
                        gyro=[v - b for v, b in zip(s.gyro, bias, strict=True)])
                for s in self.inner.poll()]

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def calibrated(robot: Any, transport: Any, board: Any) -> tuple[Any, Any]:
    """(transport, board) wrapped where the robot's description carries a calibration; as given otherwise."""
    if np.any(np.asarray(robot.motor_offset, dtype=float) != 0.0):
        transport = CalibratedDrives(transport, robot.motor_offset)
    if np.any(np.asarray(robot.link_offset, dtype=float) != 0.0) or any(float(b) != 0.0 for b in robot.gyro_bias):
        board = CalibratedBoard(board, robot.link_offset, robot.gyro_bias)
    return transport, board
