"""The 1-D control space of the active mode (docs/method.md section 2)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ModeProjector:
    """tau_z = w^T (tau - tau_eq) / ||w||; xd_b = trunk velocity along the mode's direction.

    v is the mode's task-space vector in (x, y, z, roll, pitch, yaw), `scale` the per-axis
    scale (1 for translations, the radius of gyration for rotations) under which S v is a
    unit vector. Near the equilibrium the trunk twist (linear velocity, angular velocity in
    base_link) equals the coordinate rates, so xd_b = (S v)^T (S twist) in m/s.
    """

    w: np.ndarray
    v: np.ndarray
    tau_eq: np.ndarray
    scale: np.ndarray

    def __post_init__(self):
        w = np.asarray(self.w, dtype=float)
        sv = np.asarray(self.scale, dtype=float) * np.asarray(self.v, dtype=float)
        object.__setattr__(self, "_w_unit", w / np.linalg.norm(w))
        object.__setattr__(self, "_direction", sv / np.linalg.norm(sv) * np.asarray(self.scale, dtype=float))
        object.__setattr__(self, "_tau_offset", float(self._w_unit @ np.asarray(self.tau_eq, dtype=float)))

    # the projection as numbers, for loops that inline it (the simulator):
    # tau_z = w_unit . tau - tau_offset, xd_b = direction . twist
    @property
    def w_unit(self) -> np.ndarray:
        return self._w_unit

    @property
    def tau_offset(self) -> float:
        return self._tau_offset

    @property
    def direction(self) -> np.ndarray:
        return self._direction

    def tau_z(self, tau: np.ndarray) -> float:
        return float(self._w_unit.dot(np.asarray(tau) - self.tau_eq))      # .dot: `@` costs twice as much

    def xd_b(self, twist: np.ndarray) -> float:
        return float(self._direction.dot(np.asarray(twist)))


def projector_from_modes(modes_cfg: dict, posture: str, mode: int, robot) -> ModeProjector:
    from ..modes.linear import task_scale

    section = modes_cfg["postures"].get(posture)
    if section is None or "equilibrium" not in section:
        raise ValueError(f"modes file has no computed section for posture {posture!r} (run ebert-modes linear)")
    entry = section["modes"][mode]
    if "v" not in entry:
        raise ValueError(f"modes file has no task-space vector v for mode {mode} at {posture}")
    return ModeProjector(np.array(entry["w"]), np.array(entry["v"]), np.array(section["equilibrium"]["tau"]),
                         task_scale(robot))
