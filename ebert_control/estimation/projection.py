"""The 1-D control space of the active mode (docs/method.md section 2).

Two projections of the joint torques on the mode (`projection: linear | nnm`):
- linear: tau_z = w^T (tau - tau_eq) / ||w||, the linear mode's joint-space vector.
- nnm: tau_z = d^T (tau - tau_eq), d the unit joint-space direction of the motion from the
  mode's turning point at its current energy, read from the modes file's nnm table with the
  same energy estimate and interpolation as the controller's `injection: nnm`
  (control/injection.py TurningPointDirection): the extreme linear tau_z of the half-cycle, from
  the sample |tau_z| leaves the band eps until the turning point (xd_b takes tau_z's sign).
  A direction looked up at a turning point is used from the next time tau_z enters that side
  (once a cycle per side, at a zero crossing, where tau - tau_eq is small: tau_z has no jump
  at the turning points); until a side has had a turning point it is w / ||w||, which d
  continues at small energy, so the two projections agree there.
xd_b, the trunk velocity along the mode's task-space vector v, is the same in both: at a
brake orbit's turning point the whole velocity is zero, so its sign changes there along any
direction.
"""
from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from operator import mul
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import PROJECTIONS

if TYPE_CHECKING:
    from ..control.injection import InjectionTable, TurningPointDirection
    from ..control.laws import SwitchingLaw
    from ..robot import Robot

EPS_TAU = 0.05          # N m: the band whose leaving starts a half-cycle (the excitation tables' eps_tau)


@dataclass(frozen=True)
class ModeProjector:
    """tau_z = w^T (tau - tau_eq) / ||w||; xd_b = trunk velocity along the mode's direction.

    v is the mode's task-space vector in (x, y, z, roll, pitch, yaw), `scale` the per-axis
    scale (1 for translations, the radius of gyration for rotations) under which S v is a
    unit vector. Near the equilibrium the trunk twist (linear velocity, angular velocity in
    base_link) equals the coordinate rates, so xd_b = (S v)^T (S twist) in m/s.

    projection: what it projects with ("linear"); fallback: why, when "nnm" was asked for
    and the modes file has no nnm table for the mode ("" otherwise).
    """

    w: np.ndarray
    v: np.ndarray
    tau_eq: np.ndarray
    scale: np.ndarray
    fallback: str = ""
    # derived in __post_init__ (not arguments, not compared, not shown)
    _w_unit: np.ndarray = field(init=False, repr=False, compare=False)
    _direction: np.ndarray = field(init=False, repr=False, compare=False)
    _tau_offset: float = field(init=False, repr=False, compare=False)
    _d: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _w_floats: tuple[float, ...] = field(init=False, repr=False, compare=False)

    projection = "linear"

    def __post_init__(self) -> None:
        w = np.asarray(self.w, dtype=float)
        sv = np.asarray(self.scale, dtype=float) * np.asarray(self.v, dtype=float)
        object.__setattr__(self, "_w_unit", w / np.linalg.norm(w))
        object.__setattr__(self, "_direction", sv / np.linalg.norm(sv) * np.asarray(self.scale, dtype=float))
        object.__setattr__(self, "_tau_offset", float(self._w_unit @ np.asarray(self.tau_eq, dtype=float)))
        object.__setattr__(self, "_d", tuple(self._direction.tolist()))
        object.__setattr__(self, "_w_floats", tuple(self._w_unit.tolist()))

    # the projection as numbers: tau_z = w_unit . tau - tau_offset, xd_b = direction . twist
    @property
    def w_unit(self) -> np.ndarray:
        return self._w_unit

    @property
    def tau_offset(self) -> float:
        return self._tau_offset

    @property
    def direction(self) -> np.ndarray:
        return self._direction

    def tau_z(self, tau: Sequence[float] | np.ndarray, xd_b: float = 0.0) -> float:
        """tau: 12 values (a sequence of floats or an array); xd_b: this sample's (unused here;
        the nnm projection reads it). w_unit . tau_eq is taken once; the product in Python
        floats (a numpy call on 12 values, with the conversion of a sequence, costs more)."""
        if type(tau) is np.ndarray:
            tau = tau.tolist()
        return sum(map(mul, self._w_floats, tau)) - self._tau_offset

    def xd_b(self, twist: Iterable[float]) -> float:
        """twist: six floats (v, omega in base_link), in scalar arithmetic (a numpy call on six
        values costs more than the products)."""
        d0, d1, d2, d3, d4, d5 = self._d
        vx, vy, vz, wx, wy, wz = twist
        return float(d0 * vx + d1 * vy + d2 * vz + d3 * wx + d4 * wy + d5 * wz)

    def info(self) -> dict[str, str | None]:
        return {"projection": self.projection, "fallback": self.fallback or None}


@dataclass(frozen=True)
class NnmProjector(ModeProjector):
    """tau_z along the nnm table's direction at the mode's current energy (module docstring);
    one instance per run of a mode (it follows the oscillation sample by sample)."""

    table: InjectionTable | None = None    # control/injection.py InjectionTable of this mode
    eps_tau: float = EPS_TAU
    _tau_eq: np.ndarray = field(init=False, repr=False, compare=False)
    _dtau: np.ndarray = field(init=False, repr=False, compare=False)
    _law: SwitchingLaw = field(init=False, repr=False, compare=False)
    _turning: TurningPointDirection = field(init=False, repr=False, compare=False)
    _s: _Sides = field(init=False, repr=False, compare=False)

    projection = "nnm"

    def __post_init__(self) -> None:
        from ..control.injection import TurningPointDirection
        from ..control.laws import SwitchingLaw

        super().__post_init__()
        if self.table is None:
            raise ValueError("nnm projection: no nnm table")
        if not np.allclose(self.table.w_unit, self._w_unit, rtol=0, atol=1e-9):
            raise ValueError("nnm projection: the table belongs to another w")
        object.__setattr__(self, "_tau_eq", np.asarray(self.tau_eq, dtype=float))
        object.__setattr__(self, "_dtau", np.zeros(len(self._tau_eq)))      # tau - tau_eq, every sample
        object.__setattr__(self, "_law", SwitchingLaw(self.eps_tau, 0.0))
        object.__setattr__(self, "_turning", TurningPointDirection(self.table))
        object.__setattr__(self, "_s", _Sides(self._w_unit))

    @property
    def amplitudes(self) -> dict[int, float]:
        """|tau_z| per side (+1, -1) at which the direction in use was looked up (0: w)."""
        return dict(self._s.amp)

    def direction_in_use(self, side: int) -> np.ndarray:
        return self._s.d[1 if side > 0 else -1]

    def reset(self) -> None:
        """Back to w on both sides (a fresh start of the oscillation)."""
        self._law.reset()
        self._turning.reset()
        object.__setattr__(self, "_s", _Sides(self._w_unit))

    def tau_z(self, tau: Sequence[float] | np.ndarray, xd_b: float = 0.0) -> float:
        dtau = self._dtau
        np.subtract(tau, self._tau_eq, dtau)
        st = self._s
        # (w_unit, d) of the side in force, in one product; on a zero crossing d changes
        lin, out = st.m[st.side].dot(dtau).tolist()
        side = 1 if lin > 0.0 else -1
        if side != st.side:                             # a zero crossing: this side's latest direction
            st.side = side
            st.d[side] = st.next_d[side]
            st.amp[side] = st.next_amp[side]
            st.m[side] = np.vstack([self._w_unit, st.d[side]])
            out = float(st.d[side].dot(dtau))
        law = self._law
        before = law.state
        law.update(lin, xd_b)
        if self._turning.update(before, law.state, law.side, lin):
            st.next_d[law.side] = self._turning.direction
            st.next_amp[law.side] = self._turning.amplitude
        return out


class _Sides:
    """Per side (+1, -1): the direction in use and the extreme it was looked up at, and the
    ones of that side's last turning point (in use from its next zero crossing)."""

    __slots__ = ("side", "d", "amp", "next_d", "next_amp", "m")

    def __init__(self, w_unit: np.ndarray):
        self.side = 1
        self.d = {1: w_unit, -1: w_unit}
        self.m = {s: np.vstack([w_unit, w_unit]) for s in (1, -1)}      # (w_unit, d) per side
        self.amp = {1: 0.0, -1: 0.0}
        self.next_d = {1: w_unit, -1: w_unit}
        self.next_amp = {1: 0.0, -1: 0.0}


def projector_from_modes(modes_cfg: Any, posture: str, mode_index: int, robot: Robot, projection: str = "linear",
                         eps_tau: float = EPS_TAU, where: str = "modes file") -> ModeProjector:
    """The mode's projector. projection nnm without an nnm table for the mode: the linear one,
    its `fallback` naming the file and key; an nnm table that does not continue w: ValueError."""
    from ..control.injection import InjectionTable
    from ..modes.linear import task_scale

    if projection not in PROJECTIONS:
        raise ValueError(f"unknown projection {projection!r} ({', '.join(PROJECTIONS)})")
    section = modes_cfg.postures.get(posture)
    if section is None or section.equilibrium is None:
        raise ValueError(f"modes file has no computed section for posture {posture!r} (run ebert-modes linear)")
    entry = section.modes[mode_index]
    if entry.v is None:
        raise ValueError(f"modes file has no task-space vector v for mode {mode_index} at {posture}")
    args = (np.array(entry.w), np.array(entry.v), np.array(section.equilibrium.tau), task_scale(robot))
    if projection == "linear":
        return ModeProjector(*args)
    key = f"{where}: postures.{posture}.modes.{mode_index}"
    if entry.nnm is None:
        return ModeProjector(*args, fallback=f"{key}: no nnm table (run ebert-modes nnm): projecting along w")
    return NnmProjector(*args, table=InjectionTable.from_entry(entry, key), eps_tau=eps_tau)
