"""Robustness: the perturbation sampler's ranges, the perturbed plant (and only the plant),
the command delay, and ebert-sim robustness's record, reproducible from its seed."""
import json
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

import mujoco

from ebert_control.sim import robust
from ebert_control.sim.simulator import Simulation


def test_sampler_stays_in_its_ranges_covers_them_and_is_seeded():
    ps = robust.sample(400, seed=7)
    for name, (lo, hi) in robust.RANGES.items():
        v = np.array([getattr(p, name) for p in ps], dtype=float)
        assert v.min() >= lo and v.max() <= hi, name
        # uniform: the samples reach into both ends of the range
        assert v.min() < lo + 0.1 * (hi - lo) and v.max() > hi - 0.1 * (hi - lo), name
    assert sorted({p.delay_ms for p in ps}) == [0, 1, 2, 3, 4]
    assert robust.sample(5, seed=7) == ps[:5]
    assert robust.sample(5, seed=8) != ps[:5]
    with pytest.raises(ValueError, match="friction"):
        robust.Perturbation(friction=1.5)
    with pytest.raises(ValueError, match="n must be"):
        robust.sample(0)


def test_trial_set_holds_the_nominal_model_and_corners_of_the_ranges():
    assert robust.TRIAL_SET[0] == robust.NOMINAL
    for name, (lo, hi) in robust.RANGES.items():
        vals = {getattr(p, name) for p in robust.TRIAL_SET}
        assert lo in vals and hi in vals, name


def test_perturbation_changes_the_plant_not_the_controllers_model(robot):
    p = robust.Perturbation(trunk_mass=1.1, stiffness=0.9, friction=0.7, delay_ms=3)
    sim = Simulation(robot, "stepping", feet="free", **p.sim_options(robot))
    nominal = Simulation(robot, "stepping", feet="free")
    m = mujoco.mj_getTotalmass(sim.model) - mujoco.mj_getTotalmass(nominal.model)
    assert m == pytest.approx(0.1 * robot.trunk_mass)
    # springs: the actuators' gains; the controller's stiffness (tau from theta and q) stays nominal
    np.testing.assert_allclose(sim.model.actuator_gainprm[:, 0], 0.9 * nominal.model.actuator_gainprm[:, 0])
    np.testing.assert_array_equal(sim.k_leg, nominal.k_leg)
    assert sim.model.geom("floor").friction[0] == pytest.approx(0.7)
    assert sim.delay_cycles == 3


def test_command_delay_holds_the_motors_back_by_whole_cycles(robot):
    from types import SimpleNamespace

    from ebert_control import config
    from ebert_control.estimation.projection import projector_from_modes

    class Ramp:
        """A controller whose target ramps from theta0 at 1 rad/s on every joint."""
        def __init__(self, theta0):
            self.theta0, self.n = theta0, 0

        def update(self, tau_z, xd_b):
            self.n += 1
            return SimpleNamespace(theta=self.theta0 + 1e-3 * self.n, theta_z=0.0, switch_state=0)

    proj = projector_from_modes(config.load("modes"), "standing", 1, robot)
    logs = {}
    for d in (0, 3):
        sim = Simulation(robot, "standing", delay_cycles=d)
        logs[d] = sim.run(Ramp(sim.theta0), proj, 0.05, record=("theta",)).theta
    # row i is the motor position held until sample i: without delay the i-th command
    np.testing.assert_allclose(logs[0][10] - logs[0][0], 10e-3, atol=1e-12)
    np.testing.assert_allclose(logs[3][13], logs[0][10], atol=1e-12)
    np.testing.assert_allclose(logs[3][:4], logs[0][:1].repeat(4, axis=0), atol=1e-12)
    with pytest.raises(ValueError, match="delay_cycles"):
        Simulation(robot, "standing", delay_cycles=-1)


def _robustness(tmp_path, seed):
    cmd = [sys.executable, "-m", "ebert_control.cli.sim", "robustness", "--mode", "3", "--models", "2", "--seed",
           str(seed), "--excite", "0.5", "--seconds", "1", "--json", "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_robustness_record_shape_and_seeded_reproducibility(tmp_path):
    a = _robustness(tmp_path / "a", 5)
    assert set(a) >= {"mode", "success_rate", "velocity_mps", "perturbations"}
    assert a["mode"] == 3 and set(a["velocity_mps"]) == {"mean", "min"}
    assert len(a["perturbations"]) == 2
    assert [robust.Perturbation(**{k: p[k] for k in robust.RANGES}) for p in a["perturbations"]] == robust.sample(2, 5)
    v = [p["forward_velocity_mps"] for p in a["perturbations"]]
    assert a["velocity_mps"]["min"] == min(v) and a["velocity_mps"]["mean"] == pytest.approx(np.mean(v))
    ok = [p["upright"] and p["forward_velocity_mps"] > robust.WALK_MIN_SPEED for p in a["perturbations"]]
    assert [p["success"] for p in a["perturbations"]] == ok and a["success_rate"] == np.mean(ok)
    # the same seed, run again (here in-process): the same models and the same velocities
    b = robust.robustness(3, robust.load_row(3)[0], n=2, seed=5, excite_seconds=0.5, step_seconds=1.0)
    assert b["perturbations"] == a["perturbations"]


def test_search_values_map_onto_the_step_rows_and_back():
    start = {"step": (-0.25, -0.25, -0.15, -0.15, -0.25, -0.25, -0.15, -0.15), "theta_hat": 0.2, "eps_tau": 0.1,
             "velocity_limit": 2.0}
    ext = ("eps_tau", "velocity_limit", "asymmetric")
    v = robust.start_values(start, ext)
    # left/right asymmetry of the published M2 row: right legs 0.1 rad more negative than left
    assert v["front_hip"] == pytest.approx(-0.2) and v["asym_front_hip"] == pytest.approx(-0.1)
    p = robust.values_to_params(v, start)
    np.testing.assert_allclose(p["step"], start["step"])
    assert (p["theta_hat"], p["eps_tau"], p["velocity_limit"]) == (0.2, 0.1, 2.0)
    space = robust.robust_space(start, ext)
    assert space["velocity_limit"][1] <= 5.0                      # never above the hardware's limit
    assert all(lo <= v[k] <= hi for k, (lo, hi) in space.items())
    assert "asym_front_hip" not in robust.robust_space(start)      # symmetric unless asked


def test_write_rows_gives_a_controller_file_the_schema_accepts(tmp_path):
    from ebert_control import config

    path = tmp_path / "controller_robust.yaml"
    row = {"step": (0.1, -0.2, 0.1, -0.2, -0.3, 0.4, -0.3, 0.4), "theta_hat": 0.3, "eps_tau": 0.05,
           "velocity_limit": 4.5}
    robust.write_rows(path, {2: row}, "# test\n")
    loaded, source = robust.load_row(2, path)
    assert source == str(path) and loaded["step"] == row["step"] and loaded["velocity_limit"] == 4.5
    published = config.load("controller").profiles["sim"].locomotion[3]
    assert config.load("controller", path).profiles["sim"].locomotion[3] == published
