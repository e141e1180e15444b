"""Equilibrium, linear modes, and their agreement with the nonlinear model and the published vectors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control import config
from ebert_control.model.conservative import PinnedTrunkModel
from ebert_control.modes.linear import task_scale
from ebert_control.robot import LEGS

# docs/method.md section 1: published shapes at the standing pose, in mode order.
PUBLISHED_DOMINANT = ["y", "x", "yaw", "z", "pitch", "roll"]


@pytest.mark.parametrize("posture", ["standing", "stepping"])
def test_equilibrium_gradient(robot, posture):
    model = PinnedTrunkModel.for_posture(robot, posture)
    x = model.equilibrium()
    assert np.linalg.norm(model.gradient(x)) < 1e-9
    # gravity sags the trunk below the relaxed standing height, and it shifts and pitches a little
    assert x[2] < robot.standing_height
    assert abs(x[0]) > 1e-3 and abs(x[4]) > 1e-3
    assert abs(x[1]) < 1e-12 and abs(x[3]) < 1e-12 and abs(x[5]) < 1e-12   # left-right symmetric


def test_analytic_gradient_matches_potential(robot):
    model = PinnedTrunkModel.for_posture(robot, "stepping")
    x = np.array([0.01, -0.01, 0.2, 0.02, -0.03, 0.01])
    h = 1e-6
    num = np.array([(model.potential(x + h * e) - model.potential(x - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(model.gradient(x), num, atol=1e-7)


@pytest.mark.parametrize("which", ["standing", "stepping"])
def test_eigenvectors_mass_orthonormal(request, which):
    res = request.getfixturevalue(which)
    vm = np.array([m.v_mass for m in res.modes]).T
    np.testing.assert_allclose(vm.T @ res.mass @ vm, np.eye(6), atol=1e-9)
    freqs = [m.frequency_hz for m in res.modes]
    assert freqs == sorted(freqs) and freqs[0] > 0
    for m in res.modes:
        np.testing.assert_allclose(m.w, res.j_ik @ m.v, atol=1e-12)
        assert np.linalg.norm(task_scale_of(res) * m.v) == pytest.approx(1.0)


def task_scale_of(res):
    from ebert_control.robot import default

    return task_scale(default())


def test_standing_mode_shapes_match_published(standing):
    assert [m.dominant for m in standing.modes] == PUBLISHED_DOMINANT


def _oscillation_frequency(model, res, mode, amplitude=1e-4, periods=6):
    m = res.modes[mode - 1]
    f0 = m.frequency_hz
    x0 = res.x_eq + amplitude * m.v_mass
    t = np.linspace(0, periods / f0, 400 * periods)
    sol = model.integrate(np.concatenate([x0, np.zeros(6)]), t[-1], t_eval=t, rtol=1e-10, atol=1e-12)
    modal = (sol.y[:6].T - res.x_eq) @ res.mass @ m.v_mass     # modal coordinate
    s = np.sign(modal)
    idx = np.nonzero(s[:-1] * s[1:] < 0)[0]
    crossings = t[idx] - modal[idx] * (t[idx + 1] - t[idx]) / (modal[idx + 1] - modal[idx])
    return 1.0 / (2 * np.mean(np.diff(crossings)))


@pytest.mark.parametrize("mode", [1, 2, 3, 4, 5, 6])
def test_linear_frequency_matches_small_free_oscillation(robot, standing, mode):
    model = PinnedTrunkModel.for_posture(robot, "standing")
    f_sim = _oscillation_frequency(model, standing, mode)
    assert f_sim == pytest.approx(standing.modes[mode - 1].frequency_hz, rel=0.01)


def test_stepping_symmetry_pattern_matches_published(stepping):
    """Sign of each leg's entries relative to FR, where both vectors have a clear entry (>= 20 % of max)."""
    published = config.load("modes_published").postures["stepping"].modes
    compared = 0
    for m in stepping.modes:
        ours = m.w.reshape(4, 3)
        pub = np.array(published[m.index].w).reshape(4, 3)
        clear = (np.abs(ours) >= 0.2 * np.abs(ours).max()) & (np.abs(pub) >= 0.2 * np.abs(pub).max())
        for leg in range(1, 4):
            for joint in range(3):
                if clear[leg, joint] and clear[0, joint]:
                    compared += 1
                    assert np.sign(ours[leg, joint] * ours[0, joint]) == np.sign(pub[leg, joint] * pub[0, joint]), \
                        f"M{m.index} {LEGS[leg]} joint {joint}"
    assert compared >= 30


def test_committed_modes_file_is_current(standing, stepping):
    """config/modes.yaml (read by the tau_z node) equals what the analysis computes now."""
    data = config.load("modes")
    assert data.source == "computed"
    for res in (standing, stepping):
        entry = data.postures[res.posture]
        np.testing.assert_allclose(entry.equilibrium.x, res.x_eq, atol=1e-8)
        np.testing.assert_allclose(entry.equilibrium.tau, res.tau_eq, atol=1e-8)
        for m in res.modes:
            e = entry.modes[m.index]
            assert e.dominant == m.dominant
            assert e.frequency_hz == pytest.approx(m.frequency_hz, abs=1e-6)
            np.testing.assert_allclose(e.w, m.w, atol=1e-7)


def test_cli_linear_json(tmp_path):
    out = tmp_path / "modes.yaml"
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "linear", "--posture", "standing",
                           "--json", "--output", str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    modes = json.loads(proc.stdout)
    assert [m["index"] for m in modes] == [1, 2, 3, 4, 5, 6]
    assert [m["dominant"] for m in modes] == PUBLISHED_DOMINANT
    assert all(len(m["v"]) == 6 and len(m["w"]) == 12 for m in modes)
    assert 0.5 < modes[0]["frequency_hz"] < modes[5]["frequency_hz"] < 20
    written = config.load("modes", out)
    assert list(written.postures) == ["standing"]
    assert written.postures["standing"].modes[4].frequency_hz == pytest.approx(modes[3]["frequency_hz"],
                                                                                         abs=1e-6)
