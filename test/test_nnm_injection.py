"""Injection along the nonlinear mode: the table's invariants, the controller's use of it,
the hysteresis measure (no ROS, no simulation)."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.control.controller import Controller, Params
from ebert_control.control.injection import InjectionTable, tables_from_modes
from ebert_control.control.laws import SwitchState
from ebert_control.modes.hysteresis import hysteresis
from ebert_control.robot import N_JOINTS

MODE = 3


def _rotated(w_unit, angle, seed):
    """A unit vector at `angle` rad from w_unit."""
    rng = np.random.default_rng(seed)
    r = rng.normal(size=N_JOINTS)
    r -= (r @ w_unit) * w_unit
    r /= np.linalg.norm(r)
    return np.cos(angle) * w_unit + np.sin(angle) * r


def _entry(w, angles=(0.02, 0.1, 0.3, 0.5), amps=(0.1, 0.4, 0.8, 1.2), seed=0):
    """A modes-file mode entry whose nnm table turns the push away from w as tau_z grows;
    the -1 side turns the other way."""
    w = np.asarray(w, float)
    w_unit = w / np.linalg.norm(w)
    tps = []
    for a, amp in zip(angles, amps, strict=False):
        d_pos = _rotated(w_unit, a, seed)
        d_neg = _rotated(w_unit, a, seed + 1)
        # stored: the direction of motion from the turning point; d = side * direction
        tps.append({"x": [0.0] * 6, "tau_z": -amp, "direction": (-d_neg).tolist()})
        tps.append({"x": [0.0] * 6, "tau_z": amp, "direction": d_pos.tolist()})
    return {"w": w.tolist(), "nnm": {"stop_reason": "test", "energy": [0.1] * len(amps), "period": [0.3] * len(amps),
                                  "amplitude": [0.01] * len(amps), "turning_points": tps}}



def _typed(entry):
    """A modes-file mode entry as config.load("modes") gives it."""
    modes = config.with_values(config.load("modes"), {f"postures.standing.modes.{MODE}": entry})
    return modes.postures["standing"].modes[MODE]

@pytest.fixture(scope="module")
def w_modes():
    modes = config.load("modes").postures
    return {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.items()}


def test_table_directions_are_unit_continuous_and_linear_at_zero(w_modes):
    w = np.asarray(w_modes["standing"][MODE])
    table = InjectionTable.from_entry(_typed(_entry(w)))
    w_unit = w / np.linalg.norm(w)
    rng = np.random.default_rng(21)
    for side in (1, -1):
        np.testing.assert_allclose(table.direction(side, 0.0), w_unit, atol=1e-12)
        top = table.amplitude_range(side)
        assert top == pytest.approx(1.2)
        # beyond the family's edge: the edge's direction
        np.testing.assert_allclose(table.direction(side, 5.0), table.direction(side, top), atol=1e-12)
        for a in rng.uniform(-0.5, 2.0, 200):
            d = table.direction(side, a)
            assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-12)
            # continuous: a small change of amplitude turns the push by a small angle
            d2 = table.direction(side, a + 1e-4)
            assert np.linalg.norm(d2 - d) < 1e-2
        # the angle to w grows with the amplitude, as the table says
        angles = [np.arccos(np.clip(table.direction(side, a) @ w_unit, -1, 1)) for a in (0.1, 0.4, 0.8, 1.2)]
        np.testing.assert_allclose(angles, [0.02, 0.1, 0.3, 0.5], atol=1e-9)


def test_table_of_another_w_is_refused(w_modes):
    w = np.asarray(w_modes["standing"][MODE])
    bad = _entry(w, angles=(0.9, 1.0, 1.1, 1.2))          # its smallest orbit pushes 52 degrees off w
    with pytest.raises(ValueError, match="another w"):
        InjectionTable.from_entry(_typed(bad), "modes.yaml: postures.standing.modes.3")
    one_sided = _entry(w)
    one_sided["nnm"]["turning_points"] = [tp for tp in one_sided["nnm"]["turning_points"] if tp["tau_z"] > 0]
    with pytest.raises(ValueError, match="sign -1"):
        InjectionTable.from_entry(_typed(one_sided))
    with pytest.raises(ValueError, match="no nnm table"):
        InjectionTable.from_entry(_typed({"w": list(w)}))


def test_modes_schema_takes_the_table_and_refuses_a_bad_one(w_modes, tmp_path):
    data = config.with_values(config.load("modes"), {f"postures.standing.modes.{MODE}.nnm":
                                                     _entry(w_modes["standing"][MODE])["nnm"]}, "modes.yaml")
    assert MODE in tables_from_modes(data)["standing"]
    bad = config.as_dict(data)
    bad["postures"]["standing"]["modes"][MODE]["nnm"]["turning_points"][0]["direction"] = [0.0] * 11
    with pytest.raises(config.ConfigError, match=r"turning_points\[0\]\.direction.*12 entries"):
        config.MODES_SCHEMA.check(bad, "", "modes.yaml")


def _controller(robot, w_modes, tables, **params):
    return Controller(w_modes, {p: robot.theta0(p) for p in robot.postures},
                      Params(mode=MODE, theta_hat=0.1, eps_tau=0.05, velocity_limit=5.0, **params), 0.001, tables)


def test_controller_refuses_nnm_without_a_table(robot, w_modes):
    c = _controller(robot, w_modes, {})
    with pytest.raises(ValueError, match="injection: the modes file has no nnm table for mode 3"):
        c.set(injection="nnm")
    assert c.params.injection == "linear"
    with pytest.raises(ValueError, match="injection: value 'sideways' is not one of"):
        c.set(injection="sideways")


def _drive(c, amp, cycles=4, f=3.0, dt=0.001):
    """tau_z = amp cos (tau_z falls as the trunk moves along +v), xd_b = amp sin: the mode
    oscillating at f Hz, its turning points at the extremes of tau_z;
    returns, per firing, (side, the controller's push direction, the output at the end of the push)."""
    c.set(operating_mode="excite")
    fired, prev = [], None
    theta0 = c.theta0[c.params.posture]
    n = int(cycles / f / dt)
    for k in range(n):
        t = k * dt
        tau_z = amp * np.cos(2 * np.pi * f * t)
        xd_b = amp * np.sin(2 * np.pi * f * t)
        out = c.update(tau_z, xd_b, now=t)
        if out.switch_state is SwitchState.FIRED and prev is not SwitchState.FIRED and c.kick_cycles:
            fired.append([c.switching.side, c.injection_amplitude, None])
        if fired and out.switch_state is SwitchState.FIRED:
            fired[-1][2] = (out.theta - theta0) / out.theta_z
        prev = out.switch_state
    return fired


def test_controller_pushes_along_the_tables_direction_at_the_half_cycles_amplitude(robot, w_modes):
    w = np.asarray(w_modes["standing"][MODE])
    w_unit = w / np.linalg.norm(w)
    tables = {"standing": {MODE: InjectionTable.from_entry(_typed(_entry(w)))}}
    amp = 0.6
    nnm = _controller(robot, w_modes, tables, injection="nnm")
    pushes = _drive(nnm, amp)
    assert len(pushes) >= 4 and {p[0] for p in pushes} == {1, -1}
    table = tables["standing"][MODE]
    for side, looked_up, direction in pushes[1:]:
        # the half-cycle's extreme tau_z, to a sample of the 3 Hz cosine
        assert looked_up == pytest.approx(amp, rel=2e-3)
        np.testing.assert_allclose(direction, table.direction(side, looked_up), atol=1e-9)
        assert np.arccos(direction @ w_unit) > 0.15        # not the linear w: 0.2 rad off at 0.6 N m
    # the same run with injection linear pushes along w
    lin = _controller(robot, w_modes, tables, injection="linear")
    for _, _, direction in _drive(lin, amp)[1:]:
        np.testing.assert_allclose(direction, w_unit, atol=1e-12)


def test_switching_to_linear_while_exciting_returns_to_w(robot, w_modes):
    w = np.asarray(w_modes["standing"][MODE])
    tables = {"standing": {MODE: InjectionTable.from_entry(_typed(_entry(w)))}}
    c = _controller(robot, w_modes, tables, injection="nnm")
    _drive(c, 0.6, cycles=2)
    c.set(injection="linear")
    assert c._table is None
    pushes = _drive(c, 0.6, cycles=2)
    for _, _, direction in pushes:
        np.testing.assert_allclose(direction, w / np.linalg.norm(w), atol=1e-12)


def test_hysteresis_zero_on_a_path_that_retraces_and_pi_on_a_circle():
    t = np.linspace(0, 6 * 2 * np.pi, 6000, endpoint=False)
    u = np.zeros(6)
    u[0] = 1.0
    # a bent brake-orbit-like path: out and back along the same curve
    s1 = 0.01 * np.cos(t)
    bent = np.zeros((len(t), 6))
    bent[:, 0] = s1
    bent[:, 1] = 40 * s1 ** 2
    h = hysteresis(bent, u)
    assert h["cycles"] >= 4 and h["hysteresis"] < 1e-9
    circle = np.zeros((len(t), 6))
    circle[:, 0] = s1
    circle[:, 2] = 0.01 * np.sin(t)
    assert hysteresis(circle, u)["hysteresis"] == pytest.approx(np.pi, rel=0.01)
    ellipse = circle.copy()
    ellipse[:, 2] *= 0.1
    assert hysteresis(ellipse, u)["hysteresis"] == pytest.approx(0.1 * np.pi, rel=0.01)
    assert hysteresis(circle[:50], u)["hysteresis"] is None          # less than two whole cycles


def test_simulated_push_off_the_mode_opens_a_loop(robot, tmp_path, monkeypatch):
    """MuJoCo, pinned feet, M6: an nnm table whose directions lie 0.35 rad off w makes the
    controller push off the mode, and the mode-plane path opens into a wider loop than with
    the linear push (the record names the injection)."""
    import shutil

    import yaml

    from ebert_control.sim.experiments import excite

    cfg = tmp_path / "config"
    shutil.copytree(config.config_dir(), cfg)
    data = yaml.safe_load((cfg / "modes.yaml").read_text())
    entry = data["postures"]["standing"]["modes"][6]
    entry["nnm"] = _entry(entry["w"], angles=(0.35, 0.35, 0.35, 0.35), amps=(0.0001, 0.0002, 0.0003, 0.0004))["nnm"]
    # the smallest orbit must continue w: a first orbit along w, then the turn
    first = _entry(entry["w"], angles=(0.0,), amps=(0.00005,))["nnm"]["turning_points"]
    entry["nnm"]["turning_points"] = first + entry["nnm"]["turning_points"][2:]
    (cfg / "modes.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.setenv("EBERT_CONFIG_DIR", str(cfg))
    lin = excite(robot, 6, seconds=2.0, injection="linear")
    off = excite(robot, 6, seconds=2.0, injection="nnm")
    assert lin["injection"] == "linear" and off["injection"] == "nnm"
    assert lin["hysteresis"] is not None and off["hysteresis"] is not None
    assert off["hysteresis"] > 2 * lin["hysteresis"]
    assert off["hysteresis_detail"]["cross_amplitude_m"] > 2 * lin["hysteresis_detail"]["cross_amplitude_m"]
