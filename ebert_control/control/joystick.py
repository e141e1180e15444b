"""Linux input events -> joy-driver axes and buttons (F710 / XInput order). No ROS."""
from __future__ import annotations

import struct
from pathlib import Path

EV_SYN, EV_KEY, EV_ABS = 0x00, 0x01, 0x03
# evdev codes (linux/input-event-codes.h)
ABS_X, ABS_Y, ABS_Z, ABS_RX, ABS_RY, ABS_RZ, ABS_HAT0X, ABS_HAT0Y = 0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x10, 0x11
BTN_SOUTH, BTN_EAST, BTN_NORTH, BTN_WEST, BTN_TL, BTN_TR = 0x130, 0x131, 0x133, 0x134, 0x136, 0x137
BTN_SELECT, BTN_START, BTN_MODE, BTN_THUMBL, BTN_THUMBR = 0x13A, 0x13B, 0x13C, 0x13D, 0x13E

# joy axis index: (evdev code, sign). The joy driver reports stick up, stick left and
# d-pad left/up as positive, the triggers 1 released .. -1 pressed.
AXES = [(ABS_X, -1), (ABS_Y, -1), (ABS_Z, 0), (ABS_RX, -1), (ABS_RY, -1), (ABS_RZ, 0), (ABS_HAT0X, -1),
        (ABS_HAT0Y, -1)]
# xpad: A south, B east, X north, Y west
BUTTONS = [BTN_SOUTH, BTN_EAST, BTN_NORTH, BTN_WEST, BTN_TL, BTN_TR, BTN_SELECT, BTN_START, BTN_MODE,
           BTN_THUMBL, BTN_THUMBR]

INPUT_EVENT = struct.Struct("llHHi")       # struct input_event on 64-bit Linux


class JoyState:
    def __init__(self, absinfo: dict, deadzone: float = 0.05):
        self.absinfo = absinfo                # code -> (min, max)
        self.deadzone = deadzone
        self._raw: dict[int, int | None] = {code: None for code, _ in AXES}
        self._buttons = {code: 0 for code in BUTTONS}

    def apply(self, etype: int, code: int, value: int) -> bool:
        if etype == EV_KEY and code in self._buttons:
            new = 1 if value else 0
            changed = self._buttons[code] != new
            self._buttons[code] = new
            return changed
        if etype == EV_ABS and code in self._raw:
            changed = self._raw[code] != value
            self._raw[code] = value
            return changed
        return False

    def _norm(self, code: int, sign: int, raw: int | None) -> float:
        lo, hi = self.absinfo.get(code, (-1, 1))
        if raw is None:
            return 1.0 if sign == 0 else 0.0          # trigger released / stick centred
        x = (2.0 * (raw - lo) / (hi - lo)) - 1.0 if hi > lo else 0.0
        if sign == 0:                                 # trigger: released (min) = 1, pressed (max) = -1
            return -x
        x *= sign
        return 0.0 if abs(x) < self.deadzone else max(-1.0, min(1.0, x))

    def axes(self) -> list[float]:
        return [float(self._norm(code, sign, self._raw[code])) for code, sign in AXES]

    def buttons(self) -> list[int]:
        return [self._buttons[c] for c in BUTTONS]


def read_recording(path: str | Path) -> list[tuple[int, int, int]]:
    """(type, code, value) of every event in a raw input_event dump (what /dev/input/eventN yields)."""
    data = Path(path).read_bytes()
    return [INPUT_EVENT.unpack_from(data, k)[2:] for k in range(0, len(data) - INPUT_EVENT.size + 1, INPUT_EVENT.size)]


def find_gamepad() -> str | None:
    try:
        import evdev
    except ImportError:
        return None
    for path in evdev.list_devices():
        dev = evdev.InputDevice(path)
        caps = dev.capabilities(absinfo=False)      # codes only, EV_ABS's without their ranges
        if BTN_SOUTH in caps.get(EV_KEY, []) and ABS_X in caps.get(EV_ABS, []):
            return path
    return None
