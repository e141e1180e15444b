"""Command safety of the bridge, whatever the controller sends (no ROS, no I/O).

The limiter turns the controller's target into this cycle's motor command. With p the
previous command, t the target, q the measured link positions, s = v_max dt the velocity
step, L the deflection limit and K a leg's spring matrix (shoulder decoupled, hip and knee
coupled), the spring torque of a command is tau = K (theta - q), affine in theta.

Per leg, every cycle:
  g = clip(t, lower, upper)              the target inside the joint position limits
  d = clip(g - p, -s, s)                 per joint: the velocity limit
  out = p + a d,  a in [0, 1]            the largest a that keeps every |tau_i| <= L
(tau(a) = tau(p) + a K d is affine in a, so each torque gives a closed-form bound on a).
Where the previous command is already over the deflection limit (the link moved, the
command did not), the leg yields: it moves from p towards q + K^-1 clip(tau(p), -L, L),
scaled as one vector to the velocity limit and to the position limits. Along that line every
torque within the limit stays as it is and every torque over it shrinks towards the limit.
A leg whose q is not finite holds p.

Invariants (tested over random cycles in test/test_safety.py), for every cycle whose
previous command is within every limit (position limits, |tau(p)| <= L):
  1. lower <= out <= upper;
  2. each joint moves only within the span between its previous command and its target:
     min(p_j, t_j) <= out_j <= max(p_j, t_j) (no uncommanded motion: a joint whose target is
     its previous command does not move);
  3. |out - p| <= s per joint (velocity limit);
  4. |K (out - q)| <= L per joint (deflection limit; 1e-9 N m of rounding).
And for a cycle whose previous command is over the deflection limit: 1 and 3 hold, no torque
within the limit leaves it and no torque over it grows.

Malformed commands never get in (validate_command).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..config import VELOCITY_LIMIT_MAX
from ..robot import LEG_JOINTS, N_JOINTS, Robot

TORQUE_TOLERANCE = 1e-9       # N m: a previous command this close to the limit counts as within it


def validate_command(positions: object, n: int = N_JOINTS) -> str | None:
    """Reason a command is refused, or None when it is usable."""
    if type(positions) in (tuple, list) and len(positions) == n:      # type: ignore[arg-type]
        try:
            total = sum(positions)                                     # type: ignore[call-overload]
            if total - total == 0:                # every value finite (a NaN or inf makes the sum so)
                return None
        except TypeError:
            pass                                  # the reason below
    try:
        values = np.asarray(positions, dtype=float)
    except (TypeError, ValueError):
        return "positions are not numbers"
    if values.shape != (n,):
        return f"expected {n} positions, got {values.size}"
    finite = np.isfinite(values)
    if not finite.all():
        i = int(np.argmin(finite))
        return f"non-finite position at joint index {i} ({values[i]})"
    return None


def limit_kernel(target: ArrayLike, previous: ArrayLike, q: ArrayLike, lower: np.ndarray, upper: np.ndarray,
                 step: float | np.ndarray, k_leg: np.ndarray, k_leg_inv: np.ndarray,
                 lim: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The limiter on a batch: arrays (..., 12) of targets, previous commands and link
    positions; returns (out, alpha, over). alpha (..., 4) is each leg's step fraction, over
    (..., 4) the legs that yielded. lower, upper: (12,); step: the velocity step (s);
    k_leg, k_leg_inv: 3 x 3; lim: the deflection limit (N m). See the module docstring."""
    target, previous, q = (np.asarray(a, dtype=float) for a in (target, previous, q))
    shape = np.broadcast_shapes(target.shape, previous.shape, q.shape)
    legs = shape[:-1] + (4, 3)
    g = np.minimum(np.maximum(target, lower), upper)
    d = np.minimum(np.maximum(g - previous, -step), step).reshape(legs)
    p = np.broadcast_to(previous, shape).reshape(legs)
    ql = np.broadcast_to(q, shape).reshape(legs)
    finite = np.isfinite(ql).all(axis=-1)
    qf = np.where(np.isfinite(ql), ql, p)
    tau0 = (p - qf) @ k_leg.T
    b = d @ k_leg.T
    with np.errstate(divide="ignore", invalid="ignore"):
        # how far each torque may go along b: to +L when rising, to -L when falling
        # (half the tolerance of slack: a torque at the limit to the last bit does not block
        # a step that leaves it there)
        top = lim + 0.5 * TORQUE_TOLERANCE
        room = np.where(b > 0, np.maximum(top - tau0, 0.0), np.minimum(-top - tau0, 0.0))
        a_i = np.where(b != 0, room / np.where(b != 0, b, 1.0), np.inf)
    alpha = np.clip(a_i.min(axis=-1), 0.0, 1.0)
    over = np.abs(tau0).max(axis=-1) > lim + TORQUE_TOLERANCE
    out = p + alpha[..., None] * d
    if over.any():
        # yield: towards the command that puts each torque at its clipped value
        goal = qf + np.clip(tau0, -lim, lim) @ k_leg_inv.T
        dy = goal - p
        lo, hi = np.reshape(lower, (4, 3)), np.reshape(upper, (4, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            a_pos = np.where(dy > 0, (hi - p) / dy, np.where(dy < 0, (lo - p) / dy, np.inf))
            a_vel = step / np.abs(dy).max(axis=-1)
        a_y = np.clip(np.minimum(np.minimum(a_pos.min(axis=-1), a_vel), 1.0), 0.0, 1.0)
        a_y = np.where(np.isfinite(a_y), a_y, 0.0)
        out = np.where(over[..., None], p + a_y[..., None] * dy, out)
        alpha = np.where(over, a_y, alpha)
    out = np.where(finite[..., None], out, p)
    return out.reshape(shape), alpha, over | ~finite


class CommandLimiter:
    """Position, velocity and coupled spring-deflection limits of the motor command, as one
    step along the commanded direction per leg (invariants: module docstring)."""

    def __init__(self, robot: Robot, position_limits: Any, velocity_limit: float, deflection_limit: float,
                 dt: float):
        lower = np.array([getattr(position_limits, j)[0] for j in LEG_JOINTS] * 4, dtype=float)
        upper = np.array([getattr(position_limits, j)[1] for j in LEG_JOINTS] * 4, dtype=float)
        if np.any(lower >= upper):
            raise ValueError("position limits: lower must be below upper for every joint")
        self.lower, self.upper = lower, upper
        self.k_leg = robot.leg_stiffness()
        self.k_leg_inv = np.linalg.inv(self.k_leg)
        k = self.k_leg
        if k[0, 1] or k[0, 2] or k[1, 0] or k[2, 0]:
            raise ValueError("leg stiffness: the shoulder must be decoupled from hip and knee")
        # the fast path's Python floats: shoulder, then the hip-knee block
        self._k = (float(k[0, 0]), float(k[1, 1]), float(k[1, 2]), float(k[2, 1]), float(k[2, 2]))
        self._lower, self._upper = lower.tolist(), upper.tolist()
        self.k_full = np.kron(np.eye(4), self.k_leg)
        self.deflection_limit = float(deflection_limit)
        self.dt = dt
        self.set_velocity_limit(velocity_limit)

    def set_velocity_limit(self, v: float) -> None:
        if not (0.0 < v <= VELOCITY_LIMIT_MAX):
            raise ValueError(f"velocity limit {v} rad/s outside (0, {VELOCITY_LIMIT_MAX}]")
        self.velocity_limit = float(v)
        self.step = self.velocity_limit * self.dt

    def within_position_limits(self, theta: np.ndarray) -> bool:
        return bool(np.all(theta >= self.lower) and np.all(theta <= self.upper))

    def torques(self, theta: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Spring torques K (theta - q) of every joint."""
        return self.k_full.dot(np.asarray(theta, dtype=float) - q)

    def apply(self, target: np.ndarray, previous: np.ndarray, q: np.ndarray) -> np.ndarray:
        """This cycle's command (no flags): the simulator's loop calls this every cycle."""
        return np.array(self.limit_values(target, previous, q)[0], dtype=float)

    def limit(self, target: np.ndarray, previous: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, dict]:
        """Safe output for this cycle (an array) and which limits acted (joint index lists)."""
        out, flags = self.limit_values(target, previous, q)
        return np.array(out, dtype=float), flags

    def limit_values(self, target: Sequence[float] | np.ndarray, previous: Sequence[float] | np.ndarray,
                     q: Sequence[float] | np.ndarray) -> tuple[list[float], dict]:
        """limit() on sequences of 12 floats (lists, tuples or arrays), the output a list: the
        bridge's call every cycle.

        The usual cycle, where the full velocity-limited step keeps every torque within the
        limit, is computed in Python floats (torque is affine in the step, so
        the step is safe when both its ends are: the previous command's end is checked by the
        kernel only when the full step is not); a 12-element numpy call costs as much as a
        pass. Anything else goes through limit_kernel."""
        if type(target) is not list:
            target = target.tolist() if isinstance(target, np.ndarray) else list(target)
        if type(previous) is not list:
            previous = previous.tolist() if isinstance(previous, np.ndarray) else list(previous)
        if type(q) is not list:
            q = q.tolist() if isinstance(q, np.ndarray) else list(q)
        s = self.step
        g = [lo if t < lo else hi if t > hi else t for t, lo, hi in zip(target, self._lower, self._upper, strict=True)]
        # clip(g, p - s, p + s), as numpy rounds it
        out = [p - s if x < p - s else p + s if x > p + s else x for x, p in zip(g, previous, strict=True)]
        flags = {}
        if g != target:                          # (a NaN target differs from itself: flagged)
            flags["position"] = [j for j, (a, b) in enumerate(zip(g, target, strict=True)) if a != b]
        if out != g:
            velocity = [j for j, (x, p) in enumerate(zip(g, previous, strict=True)) if abs(x - p) > s]
            if velocity:
                flags["velocity"] = velocity
        lim = self.deflection_limit
        ks, k11, k12, k21, k22 = self._k
        for j in (0, 3, 6, 9):
            d1, d2 = out[j + 1] - q[j + 1], out[j + 2] - q[j + 2]
            t0, t1, t2 = ks * (out[j] - q[j]), k11 * d1 + k12 * d2, k21 * d1 + k22 * d2
            if not (-lim <= t0 <= lim and -lim <= t1 <= lim and -lim <= t2 <= lim):    # (NaN fails too)
                return self._kernel_path(target, previous, q, flags)
        return out, flags

    def _kernel_path(self, target: list, previous: list, q: list, flags: dict) -> tuple[list[float], dict]:
        """The full step is over the deflection limit somewhere (or q is not finite): the
        kernel's step, and the legs whose step it cut short."""
        t, p = np.array(target), np.array(previous)
        out = limit_kernel(t, p, np.array(q), self.lower, self.upper, self.step, self.k_leg, self.k_leg_inv,
                           self.deflection_limit)[0]
        g = np.minimum(np.maximum(t, self.lower), self.upper)
        want = np.abs(g - p)
        moved = np.abs(out - p)
        short = moved < np.minimum(want, self.step) - 1e-12
        if short.any():
            flags["deflection"] = np.nonzero(np.repeat(short.reshape(4, 3).any(axis=1), 3))[0].tolist()
        return out.tolist(), flags
