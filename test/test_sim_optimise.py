"""Step optimisation (Optuna CMA-ES on an RDB storage) and the posture grid, on short runs."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control import config
from ebert_control.control.controller import table_values
from ebert_control.sim import optimise as opt
from ebert_control.sim.experiments import GRID, grid_posture, roam

optuna = pytest.importorskip("optuna")


def test_search_starts_at_the_published_values():
    for mode in range(1, 7):
        x0 = opt.start_point(mode)
        space = opt.search_space(mode)
        centre = {k: (lo + hi) / 2 for k, (lo, hi) in space.items()}      # CMA-ES's start
        p = opt.trial_params(centre)
        for k in opt.PARAMS[:4]:
            assert p[k] == pytest.approx(np.clip(x0[k], -0.3, 0.3), abs=1e-12)
            assert space[k][0] >= -opt.STEP_BOUND - 1e-12 and space[k][1] <= opt.STEP_BOUND + 1e-12
        assert p["theta_hat"] == pytest.approx(x0["theta_hat"])
    # M1 published: [FR, FL, HR, HL] = [-0.25, -0.30, -0.07, -0.13]: left = right, averaged
    x0 = opt.start_point(1)
    assert (x0["front_hip"], x0["hind_hip"], x0["theta_hat"]) == pytest.approx((-0.275, -0.10, 0.05))


def test_left_equals_right_in_the_controller_step():
    c = opt.as_controller_params({"front_hip": 0.1, "front_knee": 0.2, "hind_hip": -0.3, "hind_knee": -0.4,
                                  "theta_hat": 0.5})
    assert c["step"] == (0.1, 0.2, 0.1, 0.2, -0.3, -0.4, -0.3, -0.4) and c["theta_hat"] == 0.5


def test_best_parameters_land_in_a_loadable_profile_file(tmp_path):
    path = tmp_path / "controller_optimised.yaml"
    p = {"front_hip": -0.2, "front_knee": -0.35, "hind_hip": 0.05, "hind_knee": -0.1, "theta_hat": 0.12}
    opt.write_profile(path, 3, p)
    opt.write_profile(path, 1, {**p, "theta_hat": 0.07})            # a second mode joins the same file
    cfg = config.load("controller", path)                             # passes the schema
    t3 = table_values(cfg, "sim", 3, stepping=True)
    assert t3["step"] == (-0.2, -0.35, -0.2, -0.35, 0.05, -0.1, 0.05, -0.1) and t3["theta_hat"] == 0.12
    assert table_values(cfg, "sim", 1, stepping=True)["theta_hat"] == 0.07
    published = config.load("controller")
    for m in (2, 4, 5, 6):                                            # untouched rows stay published
        assert table_values(cfg, "sim", m, True) == table_values(published, "sim", m, True)
    assert t3["velocity_limit"] == table_values(published, "sim", 3, True)["velocity_limit"]


def test_a_study_in_sqlite_starts_from_the_published_values_and_continues(tmp_path):
    storage = opt.default_storage(tmp_path)
    r = opt.optimise(3, 3, storage, workers=1, excite_seconds=0.3, step_seconds=0.3, progress=False)
    assert r["trials_in_study"] == 3
    study = optuna.load_study(study_name=r["study"], storage=storage)
    first = min(study.trials, key=lambda t: t.number)
    assert first.user_attrs["params"] == pytest.approx(opt.start_point(3))   # trial 0 = published
    values = [t.value for t in study.trials]
    assert r["best_forward_velocity_mps"] == pytest.approx(max(
        t.user_attrs["forward_velocity_mps"] for t in study.trials if t.value == max(values)))
    # another run (another machine, same URL) continues the same study
    r2 = opt.optimise(3, 2, storage, workers=2, excite_seconds=0.3, step_seconds=0.3, progress=False)
    assert r2["trials_in_study"] == 5


def test_grid_postures_follow_the_method():
    assert len(GRID) == 16 and len(set(GRID)) == 16
    from ebert_control.robot import default

    name, rob = grid_posture(default(), 1, 0, 1, 1)
    th = rob.theta0(name)
    assert name == "grid_1011"
    np.testing.assert_allclose(th.reshape(4, 3)[:, 1:], [[0.5, -0.4], [0.5, -0.4], [0.3, -0.3], [0.3, -0.3]])
    np.testing.assert_allclose(th.reshape(4, 3)[:, 0], default().theta0("standing").reshape(4, 3)[:, 0])


def test_a_grid_cell_runs_with_its_own_modes(robot):
    r = roam(robot, (0, 0, 0, 0), 4, seconds=1.0)
    # grid_0000 is the standing posture: its linear mode 4 is the standing one
    from ebert_control.modes.linear import analyse

    assert r["frequency_hz"] == pytest.approx(analyse(robot, "standing").modes[3].frequency_hz, rel=1e-9)
    assert r["upright"] and np.isfinite(r["dx_m"]) and r["path_m"] >= r["distance_m"]


def test_cli_refuses_bad_arguments():
    for argv in (["grid", "--modes", "1,7"], ["optimise", "--mode", "1", "--trials", "0"]):
        p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", *argv], capture_output=True, text=True)
        assert p.returncode == 2, p.stderr
        assert "--modes" in p.stderr or "--trials" in p.stderr


def test_optimise_cli_json_record(tmp_path):
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "optimise", "--mode", "1", "--trials", "2",
                        "--excite", "0.3", "--seconds", "0.3", "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(p.stdout)
    assert r["mode"] == 1 and set(r["best_params"]) == set(opt.PARAMS)
    assert (tmp_path / "optimise_mode1.png").is_file()
    # a profile is written only when a trial beat the published row (trial 0)
    assert (tmp_path / "controller_optimised.yaml").is_file() == r["improved"]
    assert r["improved"] == (r["best_trial"] != 0)
    assert (r["profile_file"] is not None) == r["improved"]


def test_optimise_writes_no_profile_when_the_best_row_is_the_published_one(tmp_path):
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "optimise", "--mode", "1", "--trials", "1",
                        "--excite", "0.3", "--seconds", "0.3", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "no profile written: no trial beat the published row" in p.stdout
    assert not (tmp_path / "controller_optimised.yaml").exists()
    r = json.loads((tmp_path / "optimise_mode1.json").read_text())
    assert r["best_trial"] == 0 and r["improved"] is False and r["profile_file"] is None


def test_optimised_profile_is_the_published_one_but_for_its_locomotion_rows():
    published = config.load("controller")
    optimised = config.load("controller", config.config_dir() / "controller_optimised.yaml")
    rows = optimised.profiles["sim"].locomotion
    base_rows = published.profiles["sim"].locomotion
    # regenerate it when controller.yaml changes
    assert config.with_values(optimised, {"profiles.sim.locomotion": base_rows}) == published
    assert rows[2] == base_rows[2]                   # M2 gained nothing: published row kept
    for m in (1, 3, 4, 5, 6):
        assert rows[m] != base_rows[m]
        assert (rows[m].velocity_limit, rows[m].eps_tau) == (base_rows[m].velocity_limit, base_rows[m].eps_tau)


def test_at_least_four_optimised_gaits_walk_forward(robot):
    """The issue's bar: > 0.03 m/s over 8 s of stepping after optimisation, in at least four modes."""
    from ebert_control.sim.experiments import step

    cfg = config.load("controller", config.config_dir() / "controller_optimised.yaml")
    v = {}
    for m in (1, 3, 4, 5, 6):
        row = table_values(cfg, "sim", m, stepping=True)
        r = step(robot, m, params={"step": row["step"], "theta_hat": row["theta_hat"]})
        v[m] = r["forward_velocity_mps"] if r["upright"] else None
    assert sum(1 for x in v.values() if x is not None and x > 0.03) >= 4, v
