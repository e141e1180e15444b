"""The joy package's two Joy layouts (config/teleop/): conversions both ways, joy_evdev making a
layout exactly, teleop understanding either, and a message of the wrong layout refused."""
import numpy as np
import pytest
import yaml

from ebert_control import config
from ebert_control.control import joy_layouts as L
from ebert_control.control import joystick as J
from ebert_control.control.teleop import Current, TeleopMapper
from ebert_control.schema import ConfigError

ABSINFO = {J.ABS_X: (-32768, 32767), J.ABS_Y: (-32768, 32767), J.ABS_Z: (0, 255), J.ABS_RX: (-32768, 32767),
           J.ABS_RY: (-32768, 32767), J.ABS_RZ: (0, 255), J.ABS_HAT0X: (-1, 1), J.ABS_HAT0Y: (-1, 1)}


@pytest.fixture(scope="module", params=L.LAYOUTS)
def layout(request):
    return L.load(request.param)


def test_round_trip_over_random_inputs(layout):
    rng = np.random.default_rng(11)
    for _ in range(500):
        axes = list(rng.uniform(-1, 1, 6)) + [float(rng.integers(-1, 2)), float(rng.integers(-1, 2))]
        buttons = [int(b) for b in rng.integers(0, 2, 11)]
        out_a, out_b = layout.from_canonical(axes, buttons)
        assert (len(out_a), len(out_b)) == (layout.axes, layout.buttons)
        assert layout.check(out_a, out_b) == ""
        back_a, back_b = layout.to_canonical(out_a, out_b)
        np.testing.assert_allclose(back_a, axes, atol=1e-12)
        assert back_b == buttons


def test_game_controller_layout_is_sdls():
    gc = L.load("game_controller_node")
    released = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    axes, buttons = gc.from_canonical(released, [0] * 11)
    assert axes == [0.0] * 6 and buttons == [0] * 21           # triggers released are 0 there
    lb_up = [0] * 11
    lb_up[4] = 1
    axes, buttons = gc.from_canonical(released[:6] + [0.0, 1.0], lb_up)
    assert buttons[9] == 1 and buttons[11] == 1 and sum(buttons) == 2   # LEFTSHOULDER, DPAD_UP
    pressed = list(released)
    pressed[5] = -1.0
    assert gc.from_canonical(pressed, [0] * 11)[0][5] == -1.0          # TRIGGERRIGHT pressed


def test_joy_evdev_state_to_each_layout_and_teleop_reads_it():
    state = J.JoyState(ABSINFO)
    for e in [(J.EV_KEY, J.BTN_TL, 1), (J.EV_KEY, J.BTN_SOUTH, 1), (J.EV_ABS, J.ABS_HAT0Y, -1)]:
        state.apply(*e)                       # LB (deadman) + A, d-pad up
    for name in L.LAYOUTS:
        layout = L.load(name)
        axes, buttons = layout.from_canonical(state.axes(), state.buttons())
        assert (len(axes), len(buttons)) == (layout.axes, layout.buttons)
        mapper = TeleopMapper(config.load("teleop"))
        actions = mapper.update(*layout.to_canonical(axes, buttons), Current())
        assert [a.params for a in actions] == [{"operating_mode": "excite"}, {"theta_hat": 0.06}], name


def test_wrong_layout_is_detected():
    jn, gc = L.load("joy_node"), L.load("game_controller_node")
    axes, buttons = jn.from_canonical([0.0] * 8, [0] * 11)
    assert "8 axes and 11 buttons; the game_controller_node layout has 6 and 21" in gc.check(axes, buttons)


def test_bad_layout_files(tmp_path):
    good = yaml.safe_load((config.config_dir() / "teleop" / "game_controller_node.yaml").read_text())
    for change, needle in ((lambda d: d["button_index"].update(a=25), "button_index.a"),
                           (lambda d: d.update(dpad_buttons={}), "dpad_axes"),
                           (lambda d: d.update(trigger_released=0.5), "trigger_released"),
                           (lambda d: d["axis_index"].pop("rt"), "axis_index.rt")):
        d = yaml.safe_load(yaml.safe_dump(good))
        change(d)
        path = tmp_path / "game_controller_node.yaml"
        path.write_text(yaml.safe_dump(d))
        with pytest.raises(ConfigError) as exc:
            L.load("game_controller_node", path)
        assert str(path) in str(exc.value) and needle in str(exc.value)
    with pytest.raises(ConfigError, match="unknown layout 'xbox'"):
        L.load("xbox")
