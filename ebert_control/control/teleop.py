"""Gamepad mapping (no ROS): Joy axes/buttons -> controller parameter changes and e-stop.

Edge-triggered: a button acts when pressed, a d-pad axis when it moves from 0 to +-1.
Everything but the e-stop needs the deadman button held (when required); releasing the
deadman while the robot moves asks for a smooth stop, whatever the controller was last
heard to do.

Invariant (property-tested): no input raises. A Joy whose arrays are too short for the
mapping, or hold a non-finite or out-of-range value, is a release: every button and axis
reads as idle (the e-stop too, which acts on its edge only), the deadman as not held.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .. import config
from ..config import VELOCITY_LIMIT_MAX

MOVING = ("excite", "step", "ramp")


@dataclass
class Action:
    kind: str                  # "set" | "e_stop"
    params: dict = field(default_factory=dict)
    why: str = ""


@dataclass
class Current:
    """What the teleop knows of the controller (from controller_state)."""

    operating_mode: str = "hold"
    mode: int = 3
    theta_hat: float = 0.05
    eps_tau: float = 0.05
    velocity_limit: float = 1.0


class TeleopMapper:
    def __init__(self, mapping: Any):
        """`mapping`: config.load("teleop")."""
        self.m = mapping
        self._buttons: list[int] = []
        self._axes: list[float] = []
        b = mapping.buttons
        self._n_buttons = 1 + max([mapping.deadman_button, *config.as_dict(b).values()])
        self._n_axes = 1 + max(config.as_dict(mapping.axes).values())
        self.bad_inputs = 0                  # Joy messages taken as a release
        self.bad_reason = ""

    def sanitise(self, axes: Sequence[float], buttons: Sequence[int]) -> tuple[list, list]:
        """The arrays as floats and ints, or empty ones (a release) when unusable."""
        try:
            axes = [float(a) for a in axes]
            buttons = [int(v) for v in buttons]
        except (TypeError, ValueError, OverflowError):
            return self._bad("axes or buttons not numbers")
        if len(axes) < self._n_axes or len(buttons) < self._n_buttons:
            return self._bad(f"{len(axes)} axes and {len(buttons)} buttons, the mapping needs "
                             f"{self._n_axes} and {self._n_buttons}")
        if not all(math.isfinite(a) and -1.5 <= a <= 1.5 for a in axes):
            return self._bad(f"axis value not finite or outside [-1, 1]: {axes}")
        if not all(v in (0, 1) for v in buttons):
            return self._bad(f"button value not 0 or 1: {buttons}")
        return axes, buttons

    def _bad(self, reason: str) -> tuple[list, list]:
        self.bad_inputs += 1
        self.bad_reason = reason
        return [], []

    def deadman(self, buttons: Sequence[int]) -> bool:
        m = self.m
        return (not m.require_deadman) or (m.deadman_button < len(buttons) and buttons[m.deadman_button] == 1)

    def _pressed(self, buttons: Sequence[int], index: int) -> bool:
        now = index < len(buttons) and buttons[index] == 1
        before = index < len(self._buttons) and self._buttons[index] == 1
        return now and not before

    def _axis_edge(self, axes: Sequence[float], index: int) -> int:
        now = round(axes[index]) if index < len(axes) else 0
        before = round(self._axes[index]) if index < len(self._axes) else 0
        return int(now) if now != 0 and before == 0 else 0

    def forward_speed(self) -> float:
        """The forward speed (m/s) the drive stick commands after the last update(): drive.max_speed
        x the stick's travel beyond drive.deadzone; 0 without the deadman or with unusable input."""
        d = self.m.drive
        axes, buttons = self._axes, self._buttons
        if not buttons or not axes or d.axis >= len(axes) or not self.deadman(buttons):
            return 0.0
        a = max(-1.0, min(1.0, axes[d.axis]))
        if abs(a) <= d.deadzone:
            return 0.0
        return d.max_speed * math.copysign((abs(a) - d.deadzone) / (1.0 - d.deadzone), a)

    def update(self, axes: Sequence[float], buttons: Sequence[int], cur: Current) -> list[Action]:
        m, b = self.m, self.m.buttons
        axes, buttons = self.sanitise(axes, buttons)
        out: list[Action] = []
        if self._pressed(buttons, b.e_stop):
            out.append(Action("e_stop", why="e-stop button"))
        deadman = bool(buttons) and self.deadman(buttons)
        was_deadman = bool(self._buttons) and self.deadman(self._buttons)
        if deadman:
            for name in ("excite", "step", "ramp", "stop"):
                if self._pressed(buttons, getattr(b, name)):
                    params = {"operating_mode": name}
                    if name == "step":
                        params["posture"] = "stepping"
                    out.append(Action("set", params, f"{name} button"))
            d = self._axis_edge(axes, m.axes.mode_select)
            if d:
                # d-pad left is +1 in the joy driver: left = previous mode
                mode_index = (cur.mode - 1 - d) % 6 + 1
                out.append(Action("set", {"mode": mode_index}, "mode select"))
            a = self._axis_edge(axes, m.axes.amplitude)
            if a:
                inc = m.increments
                eps_mod = b.eps_modifier < len(buttons) and buttons[b.eps_modifier] == 1
                if eps_mod:
                    out.append(Action("set", {"eps_tau": round(max(0.0, cur.eps_tau + a * inc.eps_tau), 6)},
                                      "eps_tau step"))
                else:
                    out.append(Action("set", {"theta_hat": round(max(0.0, cur.theta_hat + a * inc.theta_hat), 6)},
                                      "theta_hat step"))
            for name, sign in (("velocity_up", 1), ("velocity_down", -1)):
                if self._pressed(buttons, getattr(b, name)):
                    v = cur.velocity_limit + sign * m.increments.velocity_limit
                    out.append(Action("set", {"velocity_limit": round(min(VELOCITY_LIMIT_MAX, max(0.1, v)), 6)},
                                      name.replace("_", " ")))
        elif was_deadman:
            # whatever controller_state last said: it may not have told of the motion yet
            out.append(Action("set", {"operating_mode": "stop"}, "deadman released"))
        self._buttons, self._axes = list(buttons), list(axes)
        return out
