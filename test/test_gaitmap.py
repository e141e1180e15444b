"""ebert-sim gaitmap on a tiny grid: the points are trials of one grid study, the map file holds
them with their provenance, a point outside the controller's bounds is skipped, a map of other
rows is refused, and the selector reads the map."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from ebert_control import config
from ebert_control.control.gait_selector import Selector, maps_from_gaitmap
from ebert_control.schema import ConfigError
from ebert_control.sim import gaitmap as gm

optuna = pytest.importorskip("optuna")
REPO = Path(__file__).resolve().parent.parent
ROBUST = REPO / "config" / "controller_robust.yaml"


def test_points_outside_the_controller_bounds_are_not_run():
    with config.use_file("controller", ROBUST):
        row = gm.base_row(3)
        knee = max(abs(v) for pair in row["step"] for v in pair)
        assert gm.point_params(3, 1.0, 0.99 / knee) is not None
        assert gm.point_params(3, 1.0, 1.01 / knee) is None                   # a step beyond 1 rad
        assert gm.point_params(3, 1.01 / row["theta_hat"], 1.0) is None        # theta_hat beyond 1 rad
        p = gm.point_params(3, 0.5, 0.5)
        assert p["theta_hat"] == pytest.approx(row["theta_hat"] / 2)
        assert p["step"] == pytest.approx(tuple(v / 2 for pair in row["step"] for v in pair))


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("gaitmap")
    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "gaitmap", "--modes", "3",
                        "--theta-hat-factors", "1", "--step-scales", "0.5,1,3", "--excite", "0.3", "--seconds", "0.6",
                        "--workers", "2", "--out", str(out), "--map-out", str(out / "gaitmap.yaml"), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return out, json.loads(p.stdout)


def test_the_map_holds_every_point_of_the_grid_study(tiny_map):
    out, rec = tiny_map
    assert rec["grid_points"] == 3 and rec["points_done"] == 3 and rec["complete"]
    study = optuna.load_study(study_name=rec["study"], storage=rec["storage"])
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    # two worker processes shared the grid: every point ran (a grid sampler may give one to both)
    assert sorted(set(t.params["step_scale"] for t in trials)) == [0.5, 1.0, 3.0]
    data = gm.load(out / "gaitmap.yaml")
    src = data.source
    assert src.controller_config == "config/controller_robust.yaml" and src.feet == "free"
    assert src.cost_of_transport in ("measured", "not measured") and src.step_scales == (0.5, 1.0, 3.0)
    pts = data.modes[3].points
    assert [p.step_scale for p in pts] == [0.5, 1.0]                        # x3 exceeds 1 rad: not run
    by_trial = {t.params["step_scale"]: t.user_attrs["point"] for t in trials}
    for p in pts:
        t = by_trial[p.step_scale]
        assert p.velocity_mps == pytest.approx(t["velocity_mps"], abs=1e-6)
        if p.stride_hz is not None:                          # a foot touched down twice in the stepping time
            assert p.stride_m == pytest.approx(p.velocity_mps / p.stride_hz, abs=1e-5)
        assert isinstance(p.upright, bool) and abs(p.lateral_mps) < 1.0
        # the cost of transport exists exactly for the points that moved forward
        assert (p.cost_of_transport is not None) == (p.velocity_mps > 0)
        if p.cost_of_transport is not None:
            assert p.cost_of_transport == pytest.approx(t["cost_of_transport"], rel=1e-5)
            assert p.cost_of_transport > 0
    assert "skipped" in by_trial[3.0]
    assert all(Path(png).is_file() for png in rec["plots"]) and len(rec["plots"]) == 2


def test_rerunning_the_sweep_runs_no_point_again(tiny_map):
    out, rec = tiny_map
    before = len(optuna.load_study(study_name=rec["study"], storage=rec["storage"]).trials)
    with config.use_file("controller", ROBUST):
        again = gm.sweep((3,), rec["storage"], 1, (1.0,), (0.5, 1.0, 3.0), 0.3, 0.6)
        data = gm.gaitmap_data(again, (3,), (1.0,), (0.5, 1.0, 3.0), 0.3, 0.6, "sim")
    study = optuna.load_study(study_name=rec["study"], storage=rec["storage"])
    assert again["study"] == rec["study"] and len(study.trials) == before            # the grid was done
    assert again["complete"] and len(gm.points_done(study)) == 3
    assert data["modes"] == config.as_dict(gm.load(out / "gaitmap.yaml").modes)


def test_a_sweep_of_other_run_times_is_another_study(tiny_map):
    """The same grid with another stepping time is measured again, not read from the first
    sweep's trials."""
    out, rec = tiny_map
    with config.use_file("controller", ROBUST):
        other = gm.sweep((3,), rec["storage"], 1, (1.0,), (0.5, 1.0, 3.0), 0.3, 0.9)
    assert other["study"] != rec["study"] and other["complete"]
    first = {p.step_scale: p.velocity_mps for p in gm.load(out / "gaitmap.yaml").modes[3].points}
    assert all(p["velocity_mps"] != first[p["step_scale"]] for p in other["points"][3])


def test_a_map_of_other_rows_is_refused(tiny_map, tmp_path):
    out, _ = tiny_map
    data = yaml.safe_load(ROBUST.read_text())
    data["profiles"]["sim"]["locomotion"][3]["theta_hat"] = 0.2
    changed = tmp_path / "controller_robust.yaml"
    changed.write_text(yaml.safe_dump(data))
    stale = yaml.safe_load((out / "gaitmap.yaml").read_text())
    stale["source"]["controller_config"] = str(changed)
    (tmp_path / "gaitmap.yaml").write_text(yaml.safe_dump(stale))
    with pytest.raises(ConfigError, match="regenerate it"):
        gm.load(tmp_path / "gaitmap.yaml")
    assert gm.load(tmp_path / "gaitmap.yaml", check_model=False).modes[3]


def test_the_selector_reads_the_map(tiny_map):
    out, _ = tiny_map
    data = gm.load(out / "gaitmap.yaml")
    maps = maps_from_gaitmap(data)
    forward = [p for p in data.modes[3].points if p.upright and p.velocity_mps > 0]
    if not forward:
        assert maps == {}
        return
    sel = Selector(maps)
    v = max(p.velocity_mps for p in forward)
    assert sel.best_mode(v) == (3, False) and sel.best_mode(2 * v) == (3, True)


def test_driving_at_a_map_point_s_speed_reproduces_it(tiny_map):
    """The chain (selector, controller, limiter, plant) commanded to a measured point's speed runs
    that point as the map measured it (excitation from rest, then stepping): the same speed."""
    from ebert_control.robot import default
    from ebert_control.sim.drive import drive

    out, _ = tiny_map
    data = gm.load(out / "gaitmap.yaml")
    src = data.source
    forward = [p for p in data.modes[3].points if p.upright and p.velocity_mps > 0]
    assert forward, data.modes[3].points
    target = max(forward, key=lambda p: p.velocity_mps)
    r = drive(default(), data, [target.velocity_mps], seconds=src.excite_seconds + src.step_seconds,
              window_s=src.step_seconds)
    run = r["runs"][0]
    assert run["mode"] == 3 and run["phase_at_end"] == "stepping" and run["upright"] == target.upright
    assert run["theta_hat"] == pytest.approx(target.theta_hat, rel=1e-6)
    assert run["achieved_mps"] == pytest.approx(target.velocity_mps, rel=0.05, abs=2e-3)


def test_a_mode_change_in_the_chain_goes_through_rest(tiny_map):
    """Mechanics of a transition in the full chain: a second mode entered in the map (its row from
    the controller file, two speed points as inputs) and a speed step that needs it."""
    from ebert_control.robot import default
    from ebert_control.sim.drive import drive

    out, _ = tiny_map
    data = gm.load(out / "gaitmap.yaml")
    with config.use_file("controller", ROBUST):
        row = gm.base_row(6)
    top = max(p.velocity_mps for p in data.modes[3].points)
    data = config.with_values(data, {"modes.6": {"base": row, "points": [
        {"theta_hat": row["theta_hat"], "theta_hat_factor": 1.0, "step_scale": s, "velocity_mps": v, "lateral_mps": 0.0,
         "yaw_rate_rps": 0.0, "upright": True} for s, v in ((0.5, 2 * top), (1.0, 3 * top))]}})
    r = drive(default(), data, [top, 2.5 * top], seconds=4.0, continuous=True, window_s=1.0,
              selector_kw={"decay_s": 0.3, "dwell_s": 0.5})
    first, second = r["runs"]
    assert first["mode"] == 3 and second["mode"] == 6 and second["mode_changes"] == 1
    tr = r["_traces"][0]
    i = next(k for k in range(1, len(tr["mode"])) if tr["mode"][k] != tr["mode"][k - 1])
    before = tr["phase"][:i]
    assert "winding" in before[-40:] and "stopping" in before[-20:] and before[-1] == "decay"   # wound down, at rest
    assert tr["phase"][i] == "exciting"
    assert all(run["upright"] for run in r["runs"])


def test_a_map_point_s_speed_is_what_drive_reports_for_it(tmp_path):
    """A point is measured over the window `ebert-sim drive` reports (the last 10 s of 3 s
    excitation + 17 s stepping), not over its whole stepping time: the chain driven at that
    point's speed for 20 s achieves it. The M4 point (theta_hat x 1.25, steps x 0.75) of the
    robust rows walks at 0.15 m/s for its first 8 s of stepping, then stalls and walks back."""
    from ebert_control.robot import default
    from ebert_control.sim.drive import drive

    p = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "gaitmap", "--modes", "4",
                        "--theta-hat-factors", "1.25", "--step-scales", "0.75", "--excite", "3", "--seconds", "17",
                        "--out", str(tmp_path), "--map-out", str(tmp_path / "gaitmap.yaml"), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    data = gm.load(tmp_path / "gaitmap.yaml")
    point = data.modes[4].points[0]
    # the selector leaves a point that stalls out of its front (test_gait_selector): here the
    # point is driven as it is, whatever its slowest segment
    slowest = point.velocity_min_mps
    plain = config.as_dict(data)
    plain["modes"][4]["points"][0].pop("velocity_min_mps", None)
    data = config.from_data("gaitmap", plain)
    r = drive(default(), data, [point.velocity_mps], seconds=20.0)
    run = r["runs"][0]
    assert run["window_s"] == pytest.approx(10.0) and run["theta_hat"] == pytest.approx(point.theta_hat)
    assert run["achieved_mps"] == pytest.approx(point.velocity_mps, abs=5e-3)
    assert point.upright and slowest is not None and slowest <= point.velocity_mps
