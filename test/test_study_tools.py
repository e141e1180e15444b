"""--controller-config of ebert-sim and ebert-up, and what an optimisation run records about itself
(seed, budget, model hash, code version) in its study."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ebert_control import config
from ebert_control.control.controller import table_values
from ebert_control.sim import optimise as opt

optuna = pytest.importorskip("optuna")
REPO = Path(__file__).resolve().parent.parent


def _controller_file(tmp_path, edit, name="controller.yaml"):
    data = yaml.safe_load((REPO / "config" / "controller.yaml").read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _sim(argv, capsys):
    from ebert_control.cli.sim import main

    status = main(argv)
    return status, capsys.readouterr()


def test_a_bad_controller_file_is_refused_naming_file_key_and_value(tmp_path, capsys):
    bad = _controller_file(tmp_path, lambda d: d["profiles"]["sim"]["locomotion"][3].update(velocity_limit=7.5))
    for command in (["step", "--mode", "3"], ["excite", "--mode", "3"], ["optimise", "--mode", "3", "--trials", "1"]):
        status, cap = _sim(command + ["--controller-config", str(bad), "--out", str(tmp_path / "o")], capsys)
        err = cap.err.strip().splitlines()
        assert status == 2 and len(err) == 1, cap.err
        assert str(bad) in err[0] and "profiles.sim.locomotion.3.velocity_limit" in err[0] and "7.5" in err[0], err
    assert not (tmp_path / "o" / "step_mode3.json").exists()
    status, cap = _sim(["step", "--mode", "3", "--controller-config", str(tmp_path / "nope.yaml")], capsys)
    assert status == 2 and f"{tmp_path / 'nope.yaml'}: top level: cannot read file" in cap.err
    assert config.override_variable("controller") not in os.environ        # the override ends with the run


def test_a_controller_file_without_the_mode_s_row_is_refused_for_stepping(tmp_path, capsys):
    path = _controller_file(tmp_path, lambda d: d["profiles"]["sim"]["locomotion"].pop(2))
    status, cap = _sim(["step", "--mode", "2", "--controller-config", str(path), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert f"{path}: key 'profiles.sim.locomotion.2': missing" in cap.err


def test_step_runs_the_rows_of_the_given_controller_file(tmp_path):
    optimised = REPO / "config" / "controller_optimised.yaml"
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "step", "--mode", "6", "--excite", "0.3",
                        "--seconds", "0.5", "--controller-config", str(optimised), "--out", str(tmp_path), "--json"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode in (0, 1), p.stderr[-2000:]
    r = json.loads(p.stdout)
    row = table_values(config.load("controller", optimised), "sim", 6, True)
    published = table_values(config.load("controller"), "sim", 6, True)
    assert row["step"] != published["step"]
    assert tuple(r["params"]["step"]) == pytest.approx(row["step"]) and r["params"]["theta_hat"] == row["theta_hat"]
    assert r["controller_config"] == str(optimised.resolve())


def test_up_refuses_a_bad_controller_file_before_starting(tmp_path):
    bad = _controller_file(tmp_path, lambda d: d["common"].update(tau_eq="guessed"))
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.up", "--controller-config", str(bad),
                        "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr[-2000:]
    last = [ln for ln in p.stderr.splitlines() if ln.strip()][-1]
    assert last.startswith(f"ebert-up: {bad}: key 'common.tau_eq'") and "guessed" in last, p.stderr[-2000:]
    assert "drives enabled" not in p.stderr


def test_the_model_hash_follows_values_not_layout(tmp_path):
    base = opt.model_hash()
    with config.use_file("controller", _controller_file(tmp_path, lambda d: None, "same.yaml")):
        assert opt.model_hash() == base                        # same values, other layout, no comments
    changed = _controller_file(tmp_path, lambda d: d["profiles"]["sim"]["locomotion"][1].update(theta_hat=0.06),
                               "c.yaml")
    with config.use_file("controller", changed):
        assert opt.model_hash() != base
    assert opt.model_hash() == base


def test_every_run_is_recorded_and_a_run_of_another_model_is_refused(tmp_path):
    from ebert_control.errors import UsageError

    storage = f"sqlite:///{tmp_path / 's.db'}"
    study = optuna.create_study(study_name="s", storage=storage, direction="maximize")
    first = opt.record_run(study, {"seed": 3, "trials": 7, "workers": 2})
    assert first["model_hash"] == opt.model_hash() and first["code_version"].startswith(("git ", "ebert_control "))
    opt.record_run(optuna.load_study(study_name="s", storage=storage), {"seed": 4, "trials": 2, "workers": 1})
    runs = opt.runs_of(optuna.load_study(study_name="s", storage=storage))
    assert [(r["seed"], r["trials"], r["workers"]) for r in runs] == [(3, 7, 2), (4, 2, 1)]
    changed = _controller_file(tmp_path, lambda d: d["profiles"]["sim"]["locomotion"][1].update(theta_hat=0.06))
    with config.use_file("controller", changed), pytest.raises(UsageError, match="built with model hash"):
        opt.record_run(optuna.load_study(study_name="s", storage=storage), {"seed": 5, "trials": 1, "workers": 1})
    assert len(opt.runs_of(optuna.load_study(study_name="s", storage=storage))) == 2


def test_the_model_hash_ignores_the_nnm_tables_not_the_modes(tmp_path):
    base = opt.model_hash()
    data = yaml.safe_load((REPO / "config" / "modes.yaml").read_text())
    stripped = {**data, "description": "another text", "postures": {
        p: {**s, "modes": {m: {k: v for k, v in e.items() if k != "nnm"} for m, e in s["modes"].items()}}
        for p, s in data["postures"].items()}}
    path = tmp_path / "modes.yaml"
    path.write_text(yaml.safe_dump(stripped, sort_keys=False))
    with config.use_file("modes", path):
        assert opt.model_hash() == base
    stripped["postures"]["stepping"]["modes"][3]["w"][0] += 1e-3
    path.write_text(yaml.safe_dump(stripped, sort_keys=False))
    with config.use_file("modes", path):
        assert opt.model_hash() != base
