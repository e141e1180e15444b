"""Co-design sweep: design points, MAC tracking through crossings, the CLI's outputs."""
import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control.sim import codesign


def test_design_changes_only_what_it_names(robot):
    r = codesign.design(robot, {"springs.hip_knee_scale": 2.0, "trunk.mass": 6.0, "posture.hind_knee": -0.3},
                        "standing")
    np.testing.assert_allclose(r.k_hip_knee, 2 * robot.k_hip_knee)
    assert r.k_shoulder == robot.k_shoulder and r.trunk_mass == 6.0
    np.testing.assert_allclose(r.trunk_inertia_origin, robot.trunk_inertia_origin * 6.0 / robot.trunk_mass)
    theta0 = r.theta0("standing")
    assert theta0[8] == theta0[11] == -0.3 and theta0[2] == robot.theta0("standing")[2]
    np.testing.assert_array_equal(r.zero_offset, robot.zero_offset)      # the joints' zeros stay
    assert codesign.nominal(robot, "trunk.mass", "standing") == robot.trunk_mass
    with pytest.raises(ValueError, match="unknown parameter"):
        codesign.parse_range("springs.knee", "1:2:3")
    with pytest.raises(ValueError, match="LO:HI:N"):
        codesign.parse_range("trunk.mass", "4:7")
    with pytest.raises(ValueError, match="above 0"):
        codesign.parse_range("trunk.mass", "-1:7:3")
    np.testing.assert_allclose(codesign.parse_range("trunk.mass", "4:7:7"), np.linspace(4, 7, 7))


def test_mac_tracking_keeps_identity_through_a_crossing(robot):
    """Softer hip-knee springs: the yaw mode (M3 of the robot) passes the z and pitch modes;
    tracked by MAC it stays yaw-dominant while its place in ascending order changes."""
    grid = {"springs.hip_knee_scale": np.linspace(0.5, 1.0, 6)}
    points = [codesign.linear_point(robot, {"springs.hip_knee_scale": float(s)}, "standing")
              for s in grid["springs.hip_knee_scale"]]
    codesign.track(points, grid, {"springs.hip_knee_scale": 1.0})
    out = [codesign.tracked(p) for p in points]
    assert all(p["dominant"][2] == "yaw" for p in out)
    places = {p["order"][2] for p in points}
    assert len(places) > 1, "no crossing in the grid: the test would not test the tracking"
    assert all(p["mac_min"] > 0.8 for p in out)
    # without tracking, ascending order would have changed M3's dominant axis
    assert {p["dominant"][2] for p in points} != {"yaw"}


def test_cli_sweep_outputs(tmp_path):
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "sweep", "--param",
                           "springs.hip_knee_scale", "0.8:1.2:3", "--param", "trunk.mass", "5",
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["complete"] and len(r["points"]) == 3
    for p in r["points"]:
        assert set(p["params"]) == {"springs.hip_knee_scale", "trunk.mass"}
        assert len(p["frequencies_hz"]) == 6 and len(p["dominant"]) == 6
    nominal = next(p for p in r["points"] if p["params"]["springs.hip_knee_scale"] == 1.0
                   and p["params"]["trunk.mass"] == 5.0)
    # stiffer hip-knee springs raise the frequencies of the modes they carry; yaw (M3) barely moves
    stiff = next(p for p in r["points"] if p["params"]["springs.hip_knee_scale"] == 1.2
                 and p["params"]["trunk.mass"] == 5.0)
    for k in (0, 1, 3, 4, 5):
        assert stiff["frequencies_hz"][k] > nominal["frequencies_hz"][k] * 1.02
    assert stiff["frequencies_hz"][2] == pytest.approx(nominal["frequencies_hz"][2], rel=0.03)
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert len(rows) == 3 and float(rows[0]["M1_hz"]) > 0
    assert (out / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the study is kept: the same command again runs no point and gives the same numbers
    again = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "sweep", "--param",
                            "springs.hip_knee_scale", "0.8:1.2:3", "--param", "trunk.mass", "5",
                            "--out", str(out), "--json"], capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)["points"] == r["points"]


def test_cli_sweep_refuses_bad_parameters(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "sweep", "--param", "springs.knee", "1:2:3",
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "springs.knee: unknown parameter" in proc.stderr
