"""The bridge's judgement of its inputs (no ROS): the sensor board's samples and the drives'
feedback frames, each against the same sensor timeout.

SensorMonitor keeps the latest valid link sample (q, and qd differentiated over the board's
own time stamps) and IMU sample, the validity flags, and reports a fault when the board is
silent, or its link sensors or IMU are invalid, for `sensor_timeout` seconds *and* as many
cycles (a late cycle of the host's own is not a dropout). FeedbackWatchdog does the same for
the drives' feedback: a drive whose frames are missing that long is a fault naming it.

Both report faults through a callback (the bridge's safe state) and each reports a lasting
fault once per timeout period.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..boards.protocol import FLAG_IMU_VALID, FLAG_LINK_VALID
from ..drives.interface import Feedback

BOARD_TIME_WRAP = 0xFFFFFFFF
MAX_BOARD_DT_US = 100_000          # a longer gap between board stamps is no usable board time

Fault = Callable[[str], None]


class Counts(Protocol):
    """Where the counts go (the bridge's Counters)."""

    feedback_frames_lost: int
    invalid_link_samples: int
    invalid_imu_samples: int


@dataclass
class SensorCounts:
    feedback_frames_lost: int = 0
    invalid_link_samples: int = 0
    invalid_imu_samples: int = 0


class SensorMonitor:
    def __init__(self, n_joints: int, dt: float, sensor_timeout: float, now: float,
                 events: list[str] | None = None, counts: Counts | None = None):
        self.dt = dt
        self.sensor_timeout = sensor_timeout
        self.timeout_cycles = max(1, int(round(sensor_timeout / dt)))
        self.events = events if events is not None else []
        self.counts: Counts = counts if counts is not None else SensorCounts()
        # the latest valid sample, lists of floats (q, qd: n_joints; gyro, accel: 3)
        self.q: list = [0.0] * n_joints
        self.qd: list = [0.0] * n_joints
        self.gyro: Sequence[float] = [0.0] * 3
        self.accel: Sequence[float] = [0.0] * 3
        self.imu_valid = False
        self.link_valid = False
        self.link_finite = True
        self.have_sample = False
        self.board_t_us = -1
        self._last_sample_time = now
        self._last_valid_link = now
        self._last_valid_imu = now
        self._last_any_sample = now
        self._invalid_link_cycles = 0
        self._invalid_imu_cycles = 0
        self._missed_samples = 0

    def update(self, samples: Sequence, now: float, powered: bool, fault: Fault) -> None:
        """One cycle's samples (newest last; empty when none came). `powered`: the bridge is
        not DISABLED, so a dropout also invalidates the last sample."""
        if samples:
            self._take(samples, now)
        else:
            self._missed_samples += 1
            last = self._last_any_sample
            if now - last > self.sensor_timeout and self._missed_samples >= self.timeout_cycles:
                fault(f"sensor board dropout: no frame for {(now - last) * 1e3:.0f} ms")
                self._last_any_sample = now
                self._missed_samples = 0
                if powered:
                    self.link_valid = self.imu_valid = False
        if self.have_sample:
            self._sustained_invalid(now, fault)

    def _take(self, samples: Sequence, now: float) -> None:
        s = samples[-1]
        q = s.q.tolist() if isinstance(s.q, np.ndarray) else list(s.q)
        total = sum(q)
        finite = total - total == 0.0 or all(map(math.isfinite, q))      # (a sum that overflows)
        link_ok = bool(s.flags & FLAG_LINK_VALID) and finite
        imu = sum(s.gyro) + sum(s.accel)
        imu_ok = bool(s.flags & FLAG_IMU_VALID) and imu - imu == 0.0
        if link_ok:
            if self.have_sample and self.link_valid:
                # differentiate over the board's own time stamps: free of the host's scheduling
                # jitter, and right when the host runs slower than the board's time (the
                # simulation plant on sim time: host time had scaled qd by the graph's rate)
                dt_us = (s.t_us - self.board_t_us) & BOARD_TIME_WRAP
                if 0 < dt_us <= MAX_BOARD_DT_US:
                    dt = dt_us * 1e-6
                else:                                          # no usable board time: the host's
                    dt = max(self.dt, now - self._last_sample_time) if len(samples) == 1 \
                        else self.dt * len(samples)
                # light low-pass on the hall-sensor difference
                self.qd = [(d + (a - b) / dt) * 0.5 for d, a, b in zip(self.qd, q, self.q, strict=True)]
            else:
                self.qd = [0.0] * len(q)
            self.q = q
            self.board_t_us = s.t_us
            self._last_sample_time = now
            self._last_valid_link = now
            self._invalid_link_cycles = 0
        else:
            self.counts.invalid_link_samples += 1
        if imu_ok:
            self.gyro, self.accel = s.gyro, s.accel       # as the board gives them (lists of floats)
            self._last_valid_imu = now
            self._invalid_imu_cycles = 0
        else:
            self.counts.invalid_imu_samples += 1
        self.link_finite = finite
        if link_ok != self.link_valid or imu_ok != self.imu_valid:
            self.events.append(f"sensor board: link sensors {'valid' if link_ok else 'INVALID'}, "
                               f"IMU {'valid' if imu_ok else 'INVALID'} (flags 0x{s.flags:02X})")
        self.link_valid, self.imu_valid = link_ok, imu_ok
        self._missed_samples = 0
        self.have_sample = True
        self._last_any_sample = now

    def _sustained_invalid(self, now: float, fault: Fault) -> None:
        """Invalid data for timeout seconds and as many cycles: a fault, the flag as the cause."""
        if not self.link_valid:
            self._invalid_link_cycles += 1
            if now - self._last_valid_link > self.sensor_timeout and self._invalid_link_cycles >= self.timeout_cycles:
                why = ("link positions not finite" if not self.link_finite
                       else "link sensors invalid (flag bit 1 clear)")
                fault(f"sensor board: {why} for {(now - self._last_valid_link) * 1e3:.0f} ms")
                self._last_valid_link = now
                self._invalid_link_cycles = 0
        if not self.imu_valid:
            self._invalid_imu_cycles += 1
            if now - self._last_valid_imu > self.sensor_timeout and self._invalid_imu_cycles >= self.timeout_cycles:
                fault(f"sensor board: IMU invalid (flag bit 0 clear) for "
                      f"{(now - self._last_valid_imu) * 1e3:.0f} ms")
                self._last_valid_imu = now
                self._invalid_imu_cycles = 0


class FeedbackWatchdog:
    """Each drive's feedback: a drive without a frame for `sensor_timeout` and as many cycles
    is a fault naming it (once per timeout period)."""

    def __init__(self, names: Sequence[str], dt: float, sensor_timeout: float, now: float,
                 counts: Counts | None = None):
        self.names = list(names)
        self.sensor_timeout = sensor_timeout
        self.timeout_cycles = max(1, int(round(sensor_timeout / dt)))
        self.counts: Counts = counts if counts is not None else SensorCounts()
        self._last = np.full(len(self.names), now)
        self._missed = np.zeros(len(self.names), dtype=np.int64)

    def update(self, fb: Feedback, now: float, fault: Fault) -> None:
        if fb.lost_frames == 0:                  # the usual cycle: every drive answered
            self._last.fill(now)
            self._missed.fill(0)
            return
        self.counts.feedback_frames_lost += fb.lost_frames
        self._last[fb.fresh] = now
        self._missed[fb.fresh] = 0
        self._missed[~fb.fresh] += 1
        stale = (now - self._last > self.sensor_timeout) & (self._missed >= self.timeout_cycles)
        if stale.any():
            j = int(np.argmax(stale))
            fault(f"drive {self.names[j]}: no feedback for {(now - self._last[j]) * 1e3:.0f} ms")
            self._last[stale] = now              # report once per timeout period
            self._missed[stale] = 0
