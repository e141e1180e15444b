"""Identification of the springs, the modes and the trunk against the simulated plant with
deliberately wrong parameters: stiffness -8 %, COM 5 mm forward, SEA damping x 1.5.

Tolerances: stiffness 2 %, COM 1 mm, damping ratio 20 %. The plant is MuJoCo (legs of
0.02 kg a segment, the simulator's default); the model the identification fits is the
massless-leg conservative model. The recordings are made once per module (short runs) and
written to real bags for the command-line tests."""
import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ebert_control import config
from ebert_control import robot as R
from ebert_control.identification import bagio
from ebert_control.identification import fit as F
from ebert_control.identification import modes as M
from ebert_control.identification import springs as S
from ebert_control.model.kinematics import rot_rpy
from ebert_control.modes.linear import analyse
from ebert_control.recording.bag import BagRecorder
from ebert_control.robot import N_JOINTS
from ebert_emulation.identification import fake

STIFFNESS, COM_SHIFT, DAMPING = 0.92, (0.005, 0.0, 0.0), 1.5
SEGMENT_MASS = 0.02
SWEEP_PERIOD = 2.0


@pytest.fixture(scope="module")
def nominal():
    return R.load(calibration=None)


@pytest.fixture(scope="module")
def truth(nominal):
    return fake.perturbed(nominal, stiffness=STIFFNESS, com_shift=COM_SHIFT, damping=DAMPING)


@pytest.fixture(scope="module")
def sweep(truth):
    return fake.sweeps(truth, period=SWEEP_PERIOD, segment_mass=SEGMENT_MASS)


@pytest.fixture(scope="module")
def pluck(truth, nominal):
    return fake.plucks(truth, nominal, rest=1.0, ramp=0.8, hold=0.5, decay=2.0, segment_mass=SEGMENT_MASS)


@pytest.fixture(scope="module")
def bags(tmp_path_factory, sweep, pluck):
    d = tmp_path_factory.mktemp("bags")
    return bagio.write(d / "sweep", sweep), bagio.write(d / "pluck", pluck)


# ---- springs ------------------------------------------------------------------------------------

def test_springs_recover_the_stiffness(sweep, truth):
    res = S.fit(sweep.theta, sweep.q, sweep.tau, sweep.thetad, sweep.qd)
    assert abs(res.k_shoulder / truth.k_shoulder - 1) < 0.02
    np.testing.assert_allclose(res.k_hip_knee, truth.k_hip_knee, rtol=0.02)
    for leg in res.legs:
        assert abs(leg.k_shoulder / truth.k_shoulder - 1) < 0.02, leg
        np.testing.assert_allclose(leg.k_hip_knee, truth.k_hip_knee, rtol=0.02, err_msg=leg.leg)
        # the coupling term is fitted, not imposed: the anatomical springs give -k_knee
        assert abs(leg.k_hip_knee[0, 1] / truth.k_hip_knee[0, 1] - 1) < 0.02
        assert all(0 < s < 0.05 for s in leg.std.values()), leg.std
    # -8 %: clear of the description's value by many standard errors
    assert (truth.k_shoulder / STIFFNESS - res.k_shoulder) > 50 * res.k_shoulder_std


def test_springs_refuse_a_sweep_that_left_a_joint_undeflected(sweep):
    n = int((0.2 + SWEEP_PERIOD) * 1000)                 # the shoulder sweep only
    with pytest.raises(S.IdentificationError, match=r"fr_hip .*fr_knee|deflected fr_hip"):
        S.fit(sweep.theta[:n], sweep.q[:n], sweep.tau[:n], sweep.thetad[:n], sweep.qd[:n])


def test_springs_refuse_torques_that_are_not_a_spring(sweep):
    # torque feedback of the wrong sign (a drive's torque scale or direction misconfigured)
    with pytest.raises(S.IdentificationError, match="not positive definite"):
        S.fit(sweep.theta, sweep.q, -sweep.tau, sweep.thetad, sweep.qd)


# ---- decay fits, statics, model -----------------------------------------------------------------

def test_decay_fit_recovers_a_noisy_decaying_sinusoid():
    rng = np.random.default_rng(7)
    t = np.arange(0, 3.0, 1e-3)
    f, z = 1.7, 0.12
    w = 2 * np.pi * f
    y = 0.02 * np.exp(-z * w * t) * np.cos(w * np.sqrt(1 - z * z) * t + 0.4) + 0.001 + rng.normal(0, 2e-4, len(t))
    fh, zh, fs, zs, amp, rms = M.fit_decay(t, y, 1.5)
    assert abs(fh - f) < max(3 * fs, 1e-4) and abs(fh - f) / f < 0.005
    assert abs(zh - z) < max(3 * zs, 1e-4) and abs(zh - z) / z < 0.02
    assert abs(amp - 0.02) < 0.001 and rms < 0.05


def test_statics_give_the_mass_and_com_of_the_model_exactly(truth):
    # the model's own equilibrium: torques, link positions and gravity in the trunk frame
    a = analyse(truth, "standing")
    accel = rot_rpy(a.x_eq[3:]).T @ np.array([0.0, 0.0, truth.gravity])
    rest = M.RestState(None, a.q_eq, a.tau_eq, accel, np.zeros(3), np.full(N_JOINTS, 1e-3), 1)
    st = F.statics(truth, rest)
    assert st.mass == pytest.approx(truth.trunk_mass, rel=1e-6)
    np.testing.assert_allclose(st.com_xy, truth.trunk_com[:2], atol=1e-7)
    assert st.foot_forces[:, 2].sum() == pytest.approx(truth.trunk_mass * truth.gravity, rel=0.02)


def test_statics_refuse_an_accelerometer_that_does_not_read_gravity(truth):
    a = analyse(truth, "standing")
    rest = M.RestState(None, a.q_eq, a.tau_eq, np.array([0.0, 0.0, 1.0]), np.zeros(3), np.full(N_JOINTS, 1e-3), 1)
    with pytest.raises(S.IdentificationError, match="accelerometer reads 1.00"):
        F.statics(truth, rest)


def test_model_damping_ratio_grows_with_the_sea_damping(nominal):
    lo, hi = M.model_modes(nominal), M.model_modes(dataclasses.replace(nominal, damping_ratio=0.03))
    np.testing.assert_allclose(lo.frequency_hz, lo.undamped_hz, rtol=1e-3)      # |lambda| near the undamped
    assert np.all(hi.damping_ratio > lo.damping_ratio) and np.all(lo.damping_ratio > 0.1)
    np.testing.assert_allclose(hi.damping_ratio / lo.damping_ratio, 1.5, rtol=0.05)


# ---- modes: frequencies, damping, COM, mass -----------------------------------------------------

def test_modes_recover_damping_and_com(pluck, truth, nominal, sweep):
    # the springs as a sweep measured them, then the modal fit (springs held)
    res = S.fit(sweep.theta, sweep.q, sweep.tau, sweep.thetad, sweep.qd)
    robot = dataclasses.replace(nominal, k_shoulder=res.k_shoulder, k_hip_knee=res.k_hip_knee)
    rest, est = M.identify(pluck, robot)
    assert sorted(est) == [1, 2, 3, 4, 5, 6]
    true_modes = M.model_modes(truth)
    for m, e in est.items():
        # the plant's legs have mass, the model's do not: its frequencies sit a few % below
        assert 0.93 < e.frequency_hz / true_modes.frequency_hz[m - 1] < 1.0, (m, e.frequency_hz)
        assert abs(e.damping_ratio / true_modes.damping_ratio[m - 1] - 1) < 0.1, (m, e.damping_ratio)
    mf = F.fit(robot, rest, est, hold_springs=True)
    p = mf.parameters
    assert abs(p["damping_ratio"] / truth.damping_ratio - 1) < 0.2
    assert abs(p["com_x"] - truth.trunk_com[0]) < 1e-3
    assert abs(p["com_y"] - truth.trunk_com[1]) < 1e-3
    # the description's damping (0.02) and COM (0) are far outside those tolerances
    assert abs(nominal.damping_ratio / truth.damping_ratio - 1) > 0.3
    assert truth.trunk_com[0] - nominal.trunk_com[0] > 4e-3
    # the statics' mass carries the part of the legs' weight the trunk holds
    assert truth.trunk_mass < p["trunk_mass"] < truth.trunk_mass + 12 * SEGMENT_MASS
    assert mf.held == ("spring_scale_shoulder", "spring_scale_hip_knee")


# ---- command line, calibration file, description merge ------------------------------------------

def _identify(*args):
    return subprocess.run([sys.executable, "-m", "ebert_control.cli.identify", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_identify_cli_writes_a_calibration_the_description_merges(bags, truth, tmp_path):
    sweep_bag, pluck_bag = bags
    cal = tmp_path / "ebert.yaml"
    r = _identify("springs", sweep_bag, "--out", cal)
    assert r.returncode == 0, r.stderr
    assert "| all |" in r.stdout
    r = _identify("modes", pluck_bag, "--out", cal, "--json")
    assert r.returncode == 0, r.stderr
    out = yaml.safe_load(r.stdout)
    assert out["report"]["springs_held"] is True
    assert set(out["report"]["modes"]) == {"1", "2", "3", "4", "5", "6"}
    data = config.load("calibration", cal)
    assert abs(data.springs.shoulder / truth.k_shoulder - 1) < 0.02
    np.testing.assert_allclose(data.springs.hip_knee, truth.k_hip_knee, rtol=0.02)
    assert abs(data.damping_ratio / truth.damping_ratio - 1) < 0.2
    assert abs(data.trunk.com[0] - truth.trunk_com[0]) < 1e-3
    assert set(data.report) == {"springs", "modes"}
    assert data.report["springs"]["bags"] == [str(sweep_bag.resolve())]
    merged = R.load(calibration=cal)
    assert merged.calibration == str(cal.resolve())
    assert merged.k_shoulder == data.springs.shoulder
    assert merged.damping_ratio == data.damping_ratio
    np.testing.assert_allclose(merged.trunk_com, data.trunk.com)
    assert merged.trunk_mass == data.trunk.mass


def test_identify_cli_refuses_and_writes_nothing(bags, sweep, tmp_path):
    sweep_bag, pluck_bag = bags
    cal = tmp_path / "ebert.yaml"
    n = int((0.2 + SWEEP_PERIOD) * 1000)                      # the shoulder sweep only
    part = bagio.write(tmp_path / "shoulders", bagio.Recording(*(getattr(sweep, f.name)[:n]
                                                                for f in dataclasses.fields(sweep))))
    r = _identify("springs", part, "--out", cal)
    assert r.returncode == 1 and "less than 0.02 rad" in r.stderr and not cal.exists()
    r = _identify("modes", sweep_bag, "--out", cal)           # a sweep has no rest period first
    assert r.returncode == 1 and "does not start at rest" in r.stderr and not cal.exists(), r.stderr
    # a description three times stiffer than what the sweep measures: refused as implausible
    desc = yaml.safe_load((config.config_dir() / "robot.yaml").read_text())
    desc["springs"] = {"shoulder": 39.0, "hip_knee": [[39.3, -19.65], [-19.65, 19.65]]}
    stiff = tmp_path / "robot.yaml"
    stiff.write_text(yaml.safe_dump(desc))
    r = _identify("springs", sweep_bag, "--out", cal, "--robot", stiff)
    assert r.returncode == 1 and "outside [0.5, 2.0]" in r.stderr and not cal.exists(), r.stderr
    r = _identify("springs", tmp_path / "nothing", "--out", cal)
    assert r.returncode == 2 and "no such bag" in r.stderr
    other = tmp_path / "other.yaml"
    other.write_text("robot: another\n")
    r = _identify("springs", sweep_bag, "--out", other)
    assert r.returncode == 2 and "calibrates 'another'" in r.stderr


def test_description_merge_and_its_errors(tmp_path, monkeypatch, nominal):
    cal = tmp_path / "c.yaml"
    cal.write_text(yaml.safe_dump({"robot": "ebert", "damping_ratio": 0.025,
                                   "joints": {"motor_offset": [0.01] + [0.0] * 11}}))
    monkeypatch.setenv(R.CALIBRATION_ENV, str(cal))
    r = R.load()
    assert r.damping_ratio == 0.025 and r.motor_offset[0] == 0.01 and r.k_shoulder == nominal.k_shoulder
    monkeypatch.setenv(R.CALIBRATION_ENV, "none")
    assert R.load().calibration == "" and R.load().damping_ratio == R.DAMPING_RATIO
    cal.write_text(yaml.safe_dump({"robot": "other"}))
    with pytest.raises(config.ConfigError, match="calibration is of robot 'other'"):
        R.load(calibration=cal)
    cal.write_text(yaml.safe_dump({"robot": "ebert", "damping_ratio": 0.9}))
    with pytest.raises(config.ConfigError, match=r"damping_ratio.*above the maximum 0.5"):
        R.load(calibration=cal)
    cal.write_text(yaml.safe_dump({"robot": "ebert", "springz": {}}))
    with pytest.raises(config.ConfigError, match="springz"):
        R.load(calibration=cal)


def test_bag_metadata_records_the_calibration(tmp_path):
    cal = tmp_path / "c.yaml"
    cal.write_text("robot: ebert\ndamping_ratio: 0.025\n")
    record = R.calibration_record(R.load(calibration=cal))
    assert record["ebert_calibration"] == str(cal.resolve()) and len(record["ebert_calibration_sha256"]) == 64
    assert R.calibration_record(R.load(calibration=None))["ebert_calibration"] == "none"
    bag = BagRecorder(tmp_path / "b", {"motor_states": "sensor_msgs/msg/JointState"}, fsync=False, custom_data=record)
    bag.close()
    assert bagio.custom_data(tmp_path / "b") == record
    from ebert_control.recording.reindex import reindex

    reindex(tmp_path / "b")                                  # a repaired bag keeps it
    assert bagio.custom_data(tmp_path / "b") == record


def test_bag_round_trip_keeps_every_sample(sweep, tmp_path):
    part = bagio.Recording(*(getattr(sweep, f.name)[:500] for f in dataclasses.fields(sweep)))
    back = bagio.read(bagio.write(tmp_path / "b", part))
    for f in dataclasses.fields(part):
        if f.name != "t":
            np.testing.assert_array_equal(getattr(back, f.name), getattr(part, f.name), err_msg=f.name)
    np.testing.assert_allclose(back.t, part.t - part.t[0], atol=2e-9)
