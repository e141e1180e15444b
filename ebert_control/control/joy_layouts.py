"""The Joy layouts of Jazzy's `joy` package, and conversions between them (no ROS).

A layout file (config/teleop/<driver>.yaml) says where each control of the F710 is in that
driver's sensor_msgs/Joy: joy_node (SDL joystick API: 8 axes with the d-pad as two, 11
buttons) or game_controller_node (SDL game-controller API: 6 axes, 21 buttons with the
d-pad as four, triggers 0 released). The teleop mapping (config/teleop.yaml) numbers the
controls in joy_node's order, the canonical one here: `to_canonical` turns a message of any
layout into it, `from_canonical` makes a layout's message from it (joy_evdev).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

LAYOUTS = ("joy_node", "game_controller_node")
# the canonical (joy_node, F710 at X) order
BUTTONS = ("a", "b", "x", "y", "lb", "rb", "back", "start", "guide", "left_stick", "right_stick")
AXES = ("left_x", "left_y", "lt", "right_x", "right_y", "rt", "dpad_x", "dpad_y")
TRIGGERS = ("lt", "rt")


@dataclass(frozen=True)
class Layout:
    driver: str
    axes: int
    buttons: int
    button_index: dict
    axis_index: dict
    trigger_released: float
    dpad_axes: dict
    dpad_buttons: dict

    @classmethod
    def from_settings(cls, d: Any) -> Layout:
        """From config.load("teleop_layout", ...): the index sections as lookup tables by name."""
        from .. import config

        return cls(d.driver, d.axes, d.buttons, config.as_dict(d.button_index), config.as_dict(d.axis_index),
                   d.trigger_released, config.as_dict(d.dpad_axes), config.as_dict(d.dpad_buttons))

    def check(self, axes: Sequence[float], buttons: Sequence[int]) -> str:
        """'' when a Joy message has this layout's lengths, else why not."""
        if len(axes) != self.axes or len(buttons) != self.buttons:
            return (f"Joy with {len(axes)} axes and {len(buttons)} buttons; the {self.driver} layout has "
                    f"{self.axes} and {self.buttons} (is joy_layout right?)")
        return ""

    def _trigger_in(self, v: float) -> float:
        """A trigger axis value of this layout -> canonical (1 released .. -1 pressed)."""
        return v if self.trigger_released == 1.0 else 1.0 + 2.0 * v

    def _trigger_out(self, v: float) -> float:
        return v if self.trigger_released == 1.0 else (v - 1.0) / 2.0

    def to_canonical(self, axes: Sequence[float], buttons: Sequence[int]) -> tuple[list[float], list[int]]:
        out_b = [int(buttons[self.button_index[name]]) for name in BUTTONS]
        out_a = []
        for name in AXES:
            if name in self.axis_index:
                v = float(axes[self.axis_index[name]])
                out_a.append(self._trigger_in(v) if name in TRIGGERS else v)
            elif self.dpad_axes:
                out_a.append(float(axes[self.dpad_axes[name[-1]]]))
            else:
                d = self.dpad_buttons
                pos, neg = ("left", "right") if name == "dpad_x" else ("up", "down")
                out_a.append(float(int(buttons[d[pos]]) - int(buttons[d[neg]])))
        return out_a, out_b

    def from_canonical(self, axes: Sequence[float], buttons: Sequence[int]) -> tuple[list[float], list[int]]:
        out_a = [0.0] * self.axes
        out_b = [0] * self.buttons
        for k, name in enumerate(BUTTONS):
            out_b[self.button_index[name]] = int(buttons[k])
        for k, name in enumerate(AXES):
            v = float(axes[k])
            if name in self.axis_index:
                out_a[self.axis_index[name]] = self._trigger_out(v) if name in TRIGGERS else v
            elif self.dpad_axes:
                out_a[self.dpad_axes[name[-1]]] = v
            else:
                d = self.dpad_buttons
                pos, neg = ("left", "right") if name == "dpad_x" else ("up", "down")
                out_b[d[pos]], out_b[d[neg]] = int(v > 0.5), int(v < -0.5)
        return out_a, out_b


def load(name: str, path: str | Path | None = None) -> Layout:
    """config/teleop/<name>.yaml (validated), or the file at `path`."""
    from .. import config

    if name not in LAYOUTS:
        raise config.ConfigError("joy_layout", "", f"unknown layout {name!r} (known: {', '.join(LAYOUTS)})")
    file = path if path is not None else config.config_dir() / "teleop" / f"{name}.yaml"
    d = config.load("teleop_layout", file)
    if d.trigger_released not in (0.0, 1.0):
        raise config.ConfigError(str(file), "trigger_released", "0 (0 .. -1) or 1 (1 .. -1)")
    layout = Layout.from_settings(d)
    if sorted(layout.dpad_axes) != ["x", "y"] and sorted(layout.dpad_buttons) != ["down", "left", "right", "up"]:
        raise config.ConfigError(str(file), "dpad_axes", "the d-pad is either two axes (x, y) or four buttons")
    for section, table, size in (("button_index", layout.button_index, d.buttons),
                                 ("axis_index", layout.axis_index, d.axes), ("dpad_axes", layout.dpad_axes, d.axes),
                                 ("dpad_buttons", layout.dpad_buttons, d.buttons)):
        for k, v in table.items():
            if v >= size:
                raise config.ConfigError(str(file), f"{section}.{k}", f"index {v} is beyond the layout's {size}")
    if d.driver != name:
        raise config.ConfigError(str(file), "driver", f"the file is for {d.driver}, not {name}")
    return layout
