"""Gamepad mapping: synthetic Joy messages -> parameter changes; evdev events -> Joy."""
import os

import pytest

from ebert_control import config
from ebert_control.control import joystick as J
from ebert_control.control.teleop import Current, TeleopMapper

A, B, X, Y, LB, RB, BACK, START, LOGO, LS, RS = range(11)


def joy(buttons=(), dpad=(0, 0)):
    b = [0] * 11
    for i in buttons:
        b[i] = 1
    axes = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, float(dpad[0]), float(dpad[1])]
    return axes, b


@pytest.fixture
def mapper():
    return TeleopMapper(config.load("teleop"))


def test_nothing_without_deadman(mapper):
    assert mapper.update(*joy([A]), Current()) == []
    assert mapper.update(*joy(dpad=(0, 1)), Current()) == []


def test_excite_step_ramp_stop_with_deadman(mapper):
    cur = Current()
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB, A]), cur)
    assert a.params == {"operating_mode": "excite"}
    assert mapper.update(*joy([LB, A]), cur) == []                        # held: no repeat
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB, B]), cur)
    assert a.params == {"operating_mode": "step", "posture": "stepping"}
    (a,) = mapper.update(*joy([LB, X]), cur)
    assert a.params == {"operating_mode": "ramp"}
    (a,) = mapper.update(*joy([LB, Y]), cur)
    assert a.params == {"operating_mode": "stop"}


def test_amplitude_eps_mode_and_velocity(mapper):
    cur = Current(theta_hat=0.05, eps_tau=0.05, mode=3, velocity_limit=4.8)
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB], dpad=(0, 1)), cur)                  # d-pad up
    assert a.params == {"theta_hat": 0.06}
    assert mapper.update(*joy([LB], dpad=(0, 1)), cur) == []             # held
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB, RB], dpad=(0, -1)), cur)              # RB + down
    assert a.params == {"eps_tau": 0.04}
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB], dpad=(-1, 0)), cur)                  # d-pad right (-1): next mode
    assert a.params == {"mode": 4}
    mapper.update(*joy([LB]), cur)
    (a,) = mapper.update(*joy([LB], dpad=(1, 0)), Current(mode=1))      # left from 1 wraps to 6
    assert a.params == {"mode": 6}
    (a,) = mapper.update(*joy([LB, RS]), cur)
    assert a.params == {"velocity_limit": 5.0}                           # capped at the hardware maximum
    (a,) = mapper.update(*joy([LB, LS]), cur)
    assert a.params == {"velocity_limit": 4.3}


def test_e_stop_needs_no_deadman_and_release_stops(mapper):
    (a,) = mapper.update(*joy([BACK]), Current())
    assert a.kind == "e_stop"
    mapper.update(*joy([LB]), Current(operating_mode="excite"))
    (a,) = mapper.update(*joy([]), Current(operating_mode="excite"))
    assert a.params == {"operating_mode": "stop"} and a.why == "deadman released"


ABSINFO = {J.ABS_X: (-32768, 32767), J.ABS_Y: (-32768, 32767), J.ABS_Z: (0, 255), J.ABS_RX: (-32768, 32767),
           J.ABS_RY: (-32768, 32767), J.ABS_RZ: (0, 255), J.ABS_HAT0X: (-1, 1), J.ABS_HAT0Y: (-1, 1)}


def _record(tmp_path, events):
    path = tmp_path / "f710.events"
    path.write_bytes(b"".join(J.INPUT_EVENT.pack(100, 1000 * i, *e) for i, e in enumerate(events)))
    return path


def test_recorded_events_to_joy(tmp_path):
    events = [(J.EV_KEY, J.BTN_TL, 1), (J.EV_KEY, J.BTN_SOUTH, 1), (J.EV_SYN, 0, 0),
              (J.EV_ABS, J.ABS_HAT0Y, -1),            # d-pad up (kernel: up is -1)
              (J.EV_ABS, J.ABS_Y, -32768),            # left stick fully up
              (J.EV_ABS, J.ABS_RZ, 255),              # right trigger pressed
              (J.EV_ABS, J.ABS_X, 500),               # inside the deadzone
              (J.EV_KEY, J.BTN_WEST, 1), (J.EV_SYN, 0, 0)]
    recorded = J.read_recording(_record(tmp_path, events))
    assert recorded == events
    state = J.JoyState(ABSINFO)
    for e in recorded:
        state.apply(*e)
    axes, buttons = state.axes(), state.buttons()
    assert buttons[A] == 1 and buttons[LB] == 1 and buttons[Y] == 1 and buttons[B] == 0
    assert axes[7] == 1.0 and axes[1] == pytest.approx(1.0) and axes[5] == pytest.approx(-1.0)
    assert axes[0] == 0.0 and axes[2] == 1.0                 # LT untouched: released
    # the same Joy through the mapper: deadman + A pressed -> excite
    actions = TeleopMapper(config.load("teleop")).update(axes, buttons, Current())
    assert [a.params for a in actions] == [{"operating_mode": "excite"}, {"operating_mode": "stop"},
                                           {"theta_hat": 0.06}]


def test_python_evdev_events_are_understood():
    evdev = pytest.importorskip("evdev")
    state = J.JoyState(ABSINFO)
    ev = evdev.InputEvent(1, 0, evdev.ecodes.EV_KEY, evdev.ecodes.BTN_SOUTH, 1)
    assert state.apply(ev.type, ev.code, ev.value)
    assert state.buttons()[A] == 1
    assert evdev.ecodes.BTN_NORTH == J.BTN_NORTH and evdev.ecodes.ABS_HAT0Y == J.ABS_HAT0Y


@pytest.mark.skipif(not os.access("/dev/uinput", os.W_OK), reason="no /dev/uinput on this machine")
def test_uinput_virtual_gamepad():
    evdev = pytest.importorskip("evdev")
    caps = {evdev.ecodes.EV_KEY: J.BUTTONS,
            evdev.ecodes.EV_ABS: [(c, evdev.AbsInfo(0, lo, hi, 0, 0, 0)) for c, (lo, hi) in ABSINFO.items()]}
    with evdev.UInput(caps, name="ebert-test-pad") as ui:
        dev = evdev.InputDevice(ui.device.path)
        ui.write(evdev.ecodes.EV_KEY, J.BTN_SOUTH, 1)
        ui.syn()
        state = J.JoyState(ABSINFO)
        for e in dev.read():
            state.apply(e.type, e.code, e.value)
        assert state.buttons()[A] == 1
