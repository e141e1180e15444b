"""The injection direction of a mode at its current energy, from its nonlinear family.

The linear law pushes theta_z = side * theta_hat along the fixed w / ||w|| at each turning
point. With a brake-orbit family (the modes file's `nnm` table, ebert-modes nnm) the push
at a turning point follows the direction in which the motion starts from there at the
current energy: the joint-space direction of the trunk's acceleration at rest at that
turning point, through the leg kinematics. Which turning point, and so which energy, is
read from tau_z: the extreme side * tau_z of the half-cycle that ends at the turning
point (with the motors at theta0 while armed, as the table's tau_z is computed).

For each side (+1: tau_z > 0, -1: tau_z < 0) the table holds, per orbit, |tau_z| at that
side's turning point and u, the unit direction of the motion from it; the command is
theta0 + theta_z * d with d = side * u, so that d -> w / ||w|| at small energy on both sides
(checked when the table is loaded) and the linear law is the limit of this one.

Invariants (tested): d is a unit vector for every side and amplitude, so the push has the
same size theta_hat as the linear one; d is the linear w_unit at zero amplitude and
continuous in the amplitude; beyond the family's last orbit (its edge of validity) d stays
that orbit's direction.

TurningPointDirection is that estimate and look-up, sample by sample, for every user of the
table: the controller's push and the tau_z projection `nnm` (estimation/projection.py).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .laws import SwitchState

MIN_ALIGNMENT = 0.9     # cos of the angle between the smallest orbit's d and w_unit, at least


class InjectionTable:
    def __init__(self, w: np.ndarray, sides: dict):
        """sides: {+1: (amplitudes (n,), directions d (n, 12)), -1: (...)}, amplitudes |tau_z| (N m)."""
        self.w_unit = np.asarray(w, dtype=float) / np.linalg.norm(w)
        self._sides = {}
        for side, (amp, d) in sides.items():
            amp = np.asarray(amp, dtype=float)
            d = np.asarray(d, dtype=float)
            order = np.argsort(amp)
            amp, d = amp[order], d[order]
            # the family up to its first turn in amplitude (a fold), from the linear limit
            keep = np.concatenate([[True], np.diff(amp) > 1e-9])
            amp, d = amp[keep], d[keep]
            d = d / np.linalg.norm(d, axis=1, keepdims=True)
            self._sides[side] = (np.concatenate([[0.0], amp]), np.vstack([self.w_unit, d]))

    @classmethod
    def from_entry(cls, entry: Any, where: str = "modes file") -> InjectionTable:
        """From a modes-file mode entry with an `nnm` table; ValueError if it has none or its
        directions do not continue the linear w."""
        table = entry.nnm
        if table is None:
            raise ValueError(f"{where}: no nnm table (run ebert-modes nnm)")
        w_unit = np.asarray(entry.w, dtype=float) / np.linalg.norm(entry.w)
        sides: dict = {1: ([], []), -1: ([], [])}
        for tp in table.turning_points:
            side = 1 if tp.tau_z > 0 else -1
            sides[side][0].append(abs(tp.tau_z))
            sides[side][1].append(side * np.asarray(tp.direction, dtype=float))
        for side, (amp, d) in sides.items():
            if not amp:
                raise ValueError(f"{where}: the nnm table has no turning point with tau_z of sign {side:+d}")
            first = np.asarray(d[int(np.argmin(amp))])
            cos = float(first @ w_unit / np.linalg.norm(first))
            if cos < MIN_ALIGNMENT:
                raise ValueError(f"{where}: the nnm table's smallest orbit pushes at {np.degrees(np.arccos(cos)):.0f} "
                                 f"degrees from w on side {side:+d} (at most "
                                 f"{np.degrees(np.arccos(MIN_ALIGNMENT)):.0f}): it belongs to another w")
        return cls(entry.w, sides)

    def amplitude_range(self, side: int) -> float:
        return float(self._sides[side][0][-1])

    def direction(self, side: int, amplitude: float) -> np.ndarray:
        """d (12,), unit: the push is theta_z * d, theta_z = side * theta_hat."""
        amp, d = self._sides[1 if side > 0 else -1]
        a = min(max(float(amplitude), 0.0), amp[-1])
        k = int(np.searchsorted(amp, a, side="right")) - 1
        if k >= len(amp) - 1:
            return d[-1].copy()
        f = (a - amp[k]) / (amp[k + 1] - amp[k])
        v = (1 - f) * d[k] + f * d[k + 1]
        return v / np.linalg.norm(v)


class TurningPointDirection:
    """The energy estimate of a half-cycle and the table's direction at it, from the
    switching law's states: while ARMED on a side (and on the sample that FIRES) the extreme
    side * tau_z since the half-cycle began; on the sample that FIRES (the turning point) the
    direction at that extreme. DISARMED (near equilibrium) returns to the linear w_unit.

    update() costs a few comparisons a sample and one interpolation a turning point."""

    __slots__ = ("table", "peak", "side", "direction", "amplitude", "count")

    def __init__(self, table: InjectionTable):
        self.table = table
        self.reset()

    def reset(self) -> None:
        self.peak = 0.0              # the extreme side * tau_z of the half-cycle in progress
        self.side = 0
        self.direction = self.table.w_unit   # the direction looked up at the last turning point
        self.amplitude = 0.0         # the extreme it was looked up at
        self.count = 0               # turning points seen

    def update(self, before: SwitchState, state: SwitchState, side: int, tau_z: float) -> bool:
        """One sample: the law's state before and after it, its side, tau_z. True on a turning
        point (a direction was looked up: `direction`, at `amplitude`)."""
        if state is SwitchState.ARMED or (state is SwitchState.FIRED and before is not SwitchState.FIRED):
            if before in (SwitchState.DISARMED, SwitchState.KICK) or side != self.side:
                self.peak, self.side = side * tau_z, side
            elif side * tau_z > self.peak:
                self.peak = side * tau_z
            if state is SwitchState.FIRED:
                self.amplitude = self.peak
                self.direction = self.table.direction(side, self.peak)
                self.count += 1
                return True
        elif state is SwitchState.DISARMED:
            self.peak = 0.0
            self.direction = self.table.w_unit
        return False


def tables_from_modes(modes_cfg: Any) -> dict:
    """posture -> {mode: InjectionTable} for every mode of the modes file with an nnm table."""
    out: dict = {}
    for posture, section in modes_cfg.postures.items():
        for mode_index, entry in section.modes.items():
            if entry.nnm is not None:
                out.setdefault(posture, {})[mode_index] = InjectionTable.from_entry(
                    entry, f"modes file: postures.{posture}.modes.{mode_index}")
    return out
