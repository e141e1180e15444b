"""Brake-orbit families: periodicity, energy conservation, the linear limit, the CLI."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control.model.conservative import PinnedTrunkModel
from ebert_control.modes import nnm


@pytest.fixture(scope="module")
def solver(robot, standing):
    return nnm.BrakeOrbitSolver(PinnedTrunkModel.for_posture(robot, "standing"), standing)


@pytest.mark.parametrize("mode", [3, 6])
def test_brake_orbits_periodic_and_conservative(solver, mode):
    e_max = nnm.default_max_energy(solver, mode)
    family = nnm.continue_family(solver, mode, e_max * np.array([0.001, 0.25, 0.5, 1.0]))
    model = solver.model
    for o in family.orbits:
        _, y = nnm.orbit(model, o.generator, o.period, samples=100)
        ret = np.abs(y[:6, -1] - o.generator).max()
        assert ret < 1e-6, f"E={o.energy}: returns with error {ret}"
        energies = np.array([model.energy(y[:, k]) for k in range(y.shape[1])]) - solver.v_eq
        drift = (energies.max() - energies.min()) / o.energy
        assert drift < 1e-6
        assert energies[0] == pytest.approx(o.energy, rel=1e-8)
        # brake orbit: at rest at the start and at the opposite turning point
        _, half = nnm.orbit(model, o.generator, o.period / 2, samples=2)
        assert np.abs(half[6:, -1]).max() < 1e-6
    # T(E) -> linear period as E -> 0
    assert family.orbits[0].period == pytest.approx(family.linear_period, rel=0.005)
    # the generator moves away from equilibrium along the linear mode
    g = family.generators - solver.x_eq
    cos = abs(g[0] @ solver.analysis.modes[mode - 1].v_mass) / np.linalg.norm(g[0]) / np.linalg.norm(
        solver.analysis.modes[mode - 1].v_mass)
    assert cos > 0.999


def test_nonlinearity_of_a_linear_cloud():
    t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    v = np.array([1.0, 2.0, 0, 0, 0, 0])
    pts = np.hstack([np.outer(np.cos(t), v), np.outer(-np.sin(t), v)])
    sv = nnm.nonlinearity(pts)
    assert sv.sum() == pytest.approx(1.0)
    assert sv[:2].sum() == pytest.approx(1.0) and sv[2] < 1e-12


def test_cli_nnm_and_plot(tmp_path):
    out = tmp_path / "nnm"
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "nnm", "--mode", "4", "--mode", "6",
                           "--energies", "3", "--samples", "60", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    record = json.loads(proc.stdout)
    assert [m["mode"] for m in record["modes"]] == [4, 6]
    for m in record["modes"]:
        assert len(m["energies_j"]) == 3 and m["max_residual"] < 1e-8
        assert abs(m["period_ratio"][0] - 1) < 0.005
        assert sum(m["singular_values"]) == pytest.approx(1.0)
    data = np.load(out / "nnm_standing_mode6.npz")
    assert data["clouds"].shape == (3, 60, 12) and data["generators"].shape == (3, 6)
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "plot", "--input", str(out),
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    plots = json.loads(proc.stdout)["plots"]
    assert len(plots) == 4
    for p in plots:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
