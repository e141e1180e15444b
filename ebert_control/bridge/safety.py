"""Command safety of the bridge, whatever the controller sends (no ROS, no I/O).

Every cycle the raw command goes through, in order: joint position limits, the spring
deflection limit |K (theta_cmd - q)| <= deflection_limit per joint (with the coupled
hip-knee stiffness: the clamp is done on the torques and mapped back), and the motor
velocity limiter |theta_out - theta_prev| <= v_max dt. Malformed commands never get in.
"""
from __future__ import annotations

import numpy as np

from ..config import VELOCITY_LIMIT_MAX
from ..robot import LEG_JOINTS, Robot


def validate_command(positions, n: int = 12) -> str | None:
    """Reason a command is refused, or None when it is usable."""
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


class CommandLimiter:
    def __init__(self, robot: Robot, position_limits: dict, velocity_limit: float, deflection_limit: float,
                 dt: float):
        lower = np.array([position_limits[j][0] for j in LEG_JOINTS] * 4, dtype=float)
        upper = np.array([position_limits[j][1] for j in LEG_JOINTS] * 4, dtype=float)
        if np.any(lower >= upper):
            raise ValueError("position limits: lower must be below upper for every joint")
        self.lower, self.upper = lower, upper
        self.k_leg = robot.leg_stiffness()
        self.k_leg_inv = np.linalg.inv(self.k_leg)
        self.deflection_limit = deflection_limit
        self.dt = dt
        self.set_velocity_limit(velocity_limit)

    def set_velocity_limit(self, v: float) -> None:
        if not (0.0 < v <= VELOCITY_LIMIT_MAX):
            raise ValueError(f"velocity limit {v} rad/s outside (0, {VELOCITY_LIMIT_MAX}]")
        self.velocity_limit = v

    def within_position_limits(self, theta: np.ndarray) -> bool:
        return bool(np.all(theta >= self.lower) and np.all(theta <= self.upper))

    def limit(self, target: np.ndarray, previous: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, dict]:
        """Safe output for this cycle and which limits acted (joint index lists).

        np.minimum/np.maximum instead of np.clip and one test per rule: this runs every
        millisecond on 12 values, where numpy's per-call overhead is the whole cost."""
        flags = {}
        t = np.minimum(np.maximum(target, self.lower), self.upper)
        if (t != target).any():                  # np.array_equal's Python checks cost 2 us
            flags["position"] = np.nonzero(t != target)[0].tolist()
        # deflection: torques of each leg clamped to the box, mapped back to motor positions
        delta = (t - q).reshape(4, 3)
        tau = delta.dot(self.k_leg.T)
        lim = self.deflection_limit
        if np.abs(tau).max() > lim:
            clipped = np.abs(tau).max(axis=1) > lim
            tau_c = np.clip(tau, -lim, lim)
            delta = np.where(clipped[:, None], tau_c @ self.k_leg_inv.T, delta)
            t = q + delta.reshape(12)
            flags["deflection"] = np.nonzero(np.repeat(clipped, 3))[0].tolist()
        step = self.velocity_limit * self.dt
        out = np.minimum(np.maximum(t, previous - step), previous + step)
        if (out != t).any():
            flags["velocity"] = np.nonzero(out != t)[0].tolist()
        return out, flags
