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
                           "--amplitude", "0.02", "--energies", "3", "--samples", "60", "--out", str(out), "--json",
                           "--no-write"],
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


def test_validity_at_equilibrium_and_its_faults(solver):
    """At rest the feet carry the weight; each margin reaches zero where its limit is."""
    model = solver.model
    checker = nnm.ValidityChecker(model)
    f = checker.foot_forces(solver.x_eq)
    np.testing.assert_allclose(f.sum(axis=0), [0.0, 0.0, model.weight], atol=1e-9)
    v = checker.check(solver.x_eq[None])
    assert v.margin > 0.3 and v.normal_force_min == pytest.approx(f[:, 2].min())
    # a torque limit below the equilibrium's largest spring torque: invalid, torque the reason
    tight = nnm.ValidityChecker(model, torque_limit=1.0)
    assert tight.check(solver.x_eq[None]).limiting == "spring_torque"
    assert tight.check(solver.x_eq[None]).margin < 0
    # the trunk lifted 12 cm: the feet are out of the legs' reach
    high = solver.x_eq + np.array([0, 0, 0.12, 0, 0, 0])
    v = nnm.ValidityChecker(model).check(high[None])
    assert v.limiting == "reach" and v.margin < 0
    # tilted hard to one side: the uphill feet would pull on the ground
    rolled = solver.x_eq + np.array([0, 0, 0, 0.35, 0, 0])
    limits = {"shoulder": [-2, 2], "hip": [-3, 3], "knee": [-3, 3]}
    v = nnm.ValidityChecker(model, position_limits=limits).check(rolled[None])
    assert v.normal_force_min < 0 and v.limiting == "normal_force"
    with pytest.raises(ValueError, match="unknown validity margin"):
        nnm.ValidityChecker(model, ignore=("friction",))


def test_arclength_family_stops_at_the_first_foot_lifting(robot, standing):
    """M6 (roll) by pseudo-arclength: the last orbit is the one where the smallest normal
    force over the orbit is zero; every orbit before it is valid, periodic to the tolerance."""
    model = PinnedTrunkModel.for_posture(robot, "standing")
    loose = nnm.BrakeOrbitSolver(model, standing, rtol=1e-8, atol=1e-10)
    cont = nnm.ArclengthContinuation(loose, 6, tol=1e-7, samples=40)
    family = cont.run(ds=0.3, ds_max=0.6)
    assert family.stop_reason == nnm.VALIDITY_REASONS["normal_force"]
    edge = family.orbits[-1]
    assert abs(edge.validity.margin) < 0.01
    assert all(o.validity.margin > 0 for o in family.orbits[:-1])
    assert np.all(np.diff(family.energies) > 0) and len(family.orbits) >= 3
    assert nnm.lift_off_energy(family, cont.checker) == pytest.approx(edge.energy, rel=0.03)
    # the edge at about 1 cm along the mode (rotations scaled), the period within 1 % of T0
    amp = nnm.mode_amplitude(loose, 6, np.array([edge.generator, edge.opposite]))
    assert 0.005 < amp < 0.02
    assert abs(edge.period / family.linear_period - 1) < 0.01
    # feet held: the same family goes on past the lift-off
    held = nnm.ArclengthContinuation(loose, 6, nnm.ValidityChecker(model, ignore=("normal_force",)), tol=1e-7,
                                     samples=40).run(ds=0.3, ds_max=0.6, max_steps=4)
    assert held.energies[-1] > edge.energy


def test_cli_nnm_writes_the_injection_table(tmp_path):
    import shutil

    from ebert_control import config
    from ebert_control.control.injection import tables_from_modes

    modes_file = tmp_path / "modes.yaml"
    shutil.copy(config.config_dir() / "modes.yaml", modes_file)
    out = tmp_path / "nnm"
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "nnm", "--mode", "6", "--max-steps", "2",
                           "--samples", "40", "--out", str(out), "--modes-file", str(modes_file), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    (m,) = json.loads(proc.stdout)["modes"]
    assert m["stop_reason"].startswith("step budget") and len(m["energies_j"]) == 3
    assert m["significant_singular_values"] >= 2
    data = config.load("modes", modes_file)
    table = data.postures["standing"].modes[6].nnm
    assert len(table.turning_points) == 2 * len(table.energy) == 6
    # the turning points lie on both sides of tau_z; the controller's table loads and starts at w
    assert sorted(np.sign([tp.tau_z for tp in table.turning_points])) == [-1, -1, -1, 1, 1, 1]
    t = tables_from_modes(data)["standing"][6]
    w = np.asarray(data.postures["standing"].modes[6].w)
    for side in (1, -1):
        assert t.direction(side, 1e-3) @ w / np.linalg.norm(w) > 0.999
    # a linear run keeps the table (same w)
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "linear", "--output", str(modes_file),
                           "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert config.load("modes", modes_file).postures["standing"].modes[6].nnm is not None
