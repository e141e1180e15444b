"""MuJoCo, pinned feet: each mode excited from rest with the published simulation parameters
(the fast modes' velocity limit raised to 5 rad/s) settles into an oscillation at its linear
frequency; the bang-bang fires at turning points; without the controller it decays."""
import itertools

import numpy as np
import pytest

pytest.importorskip("mujoco")

from ebert_control.analysis.run import amplitude
from ebert_control.control.controller import Controller, Params
from ebert_control.robot import N_JOINTS
from ebert_control.sim.experiments import excite
from ebert_control.sim.model import anatomical, mjcf, robot_coords


def test_model_generation_refuses_bad_options(robot):
    with pytest.raises(ValueError, match="segment_mass"):
        mjcf(robot, segment_mass=0.1)
    with pytest.raises(ValueError, match="feet"):
        mjcf(robot, feet="glued")
    q = np.arange(12.0)
    np.testing.assert_allclose(robot_coords(anatomical(q)), q)


@pytest.mark.parametrize("mode", [1, 2, 3, 4, 5, 6])
def test_mode_excitation_from_rest(robot, mode):
    r = excite(robot, mode, seconds=8.0, tau_eq="measured")
    # from rest: tau_eq measured standing (M2 and M4 sit 0.15 and 0.08 N m off the model's,
    # outside eps_tau), then a kick of theta_hat / velocity_limit seconds
    assert r["tau_eq"] == "measured"
    assert r["kick_cycles"] >= round(1000 * 0.05 / r["velocity_limit"]) > 0
    assert r["frequency_hz"] == pytest.approx(r["predicted_frequency_hz"], rel=0.10)
    # sustained: the oscillation in the second half is at least as large as after one second
    assert r["amplitude"] >= 0.9 * r["amplitude_first_second"] > 0
    # pushes start at turning points: the mode velocity is near zero when the push fires
    assert r["firings"] >= 4 * 4 * r["predicted_frequency_hz"] / 5          # about two per cycle
    assert r["xd_b_at_firing_over_amplitude_median"] < 0.1
    # every mode: the springs return part of the positive work (M5 and M6, damped at about 0.4 and
    # 0.5 of critical by D = 0.02 k, only a few per cent: docs/gaits.md)
    assert 0.0 < r["eta"] < 1.0


def test_without_the_controller_the_oscillation_decays(robot):
    from ebert_control import config
    from ebert_control.estimation.projection import projector_from_modes
    from ebert_control.sim.simulator import Simulation

    sim = Simulation(robot, "standing")
    sim.settle(0.5)
    modes = config.load("modes")
    w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.postures.items()}
    ctl = Controller(w, {p: robot.theta0(p) for p in robot.postures},
                     Params(mode=4, theta_hat=0.1, eps_tau=0.05, velocity_limit=1.0), sim.dt)
    proj = projector_from_modes(modes, "standing", 4, robot)
    ctl.set(operating_mode="excite")
    a = sim.run(ctl, proj, 4.0).arrays()
    ctl.set(operating_mode="stop")                       # motors back to theta0 and held there
    b = sim.run(ctl, proj, 3.0).arrays()
    excited = amplitude(a["xd_b"][a["t"] > 3.0])
    left = amplitude(b["xd_b"][b["t"] > b["t"][0] + 2.0])
    assert excited > 0.01
    assert left < 0.1 * excited


def test_cli_excite_json(tmp_path):
    import json
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "excite", "--mode", "4", "--seconds", "4",
                           "--out", str(tmp_path), "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout)
    assert r["mode"] == 4 and set(r) >= {"frequency_hz", "predicted_frequency_hz", "amplitude", "eta"}
    assert r["frequency_hz"] == pytest.approx(r["predicted_frequency_hz"], rel=0.1)
    assert (tmp_path / "excite_mode4.json").is_file() and (tmp_path / "excite_mode4.png").is_file()


def test_step_free_feet_record(tmp_path):
    """Stepping on free feet runs and reports; M1 (pace-like) stays upright with the published
    starting values (walking forward is the optimised rows' job, not the published ones')."""
    import json
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "step", "--mode", "1", "--excite", "2",
                           "--seconds", "4", "--out", str(tmp_path), "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout)
    assert r["mode"] == 1 and isinstance(r["forward_velocity_mps"], float)
    assert r["upright"] and r["min_height_m"] > 0.1
    assert r["params"]["step"] == [-0.25, -0.25, -0.30, -0.30, -0.07, -0.07, -0.13, -0.13]


@pytest.mark.parametrize("feet", ["pinned", "free"])
def test_the_log_computed_after_the_run_equals_the_state_in_the_loop(robot, feet):
    """Simulation.run inlines tau_z and xd_b and rebuilds the log fields from the raw state
    afterwards: each row must equal what the per-step accessors and the projector give."""
    from ebert_control import config
    from ebert_control.control.controller import table_values
    from ebert_control.sim.experiments import setup_run

    table = table_values(config.load("controller"), "sim", 3, stepping=False)
    sim, proj, ctl = setup_run(robot, config.load("modes"), "standing", 3, feet, "sim", table, 1.0, 0.2, tau_eq="model")
    ctl.set(operating_mode="excite")
    sim.run(ctl, proj, 1.0)                                  # away from rest: a rotating, moving trunk
    # from here a projector with every component of w and v set, so that no term of the
    # inlined formulas can hide behind a zero of the real mode's vectors
    from ebert_control.estimation.projection import ModeProjector

    rng = np.random.default_rng(3)
    proj = ModeProjector(rng.normal(size=N_JOINTS), rng.normal(size=6), proj.tau_eq, proj.scale)
    rows = []
    for _ in range(40):
        before = {"x": sim.pose(), "twist": sim.twist(), "q": sim.joints()[0], "qd": sim.joints()[1],
                  "tau": sim.torques(), "theta": sim.theta.copy()}
        log = sim.run(ctl, proj, 0.001)
        rows.append((before, log))
    for before, log in rows:
        for k, v in before.items():
            np.testing.assert_allclose(getattr(log, k)[0], v, atol=1e-12, err_msg=k)
        assert log.tau_z[0] == pytest.approx(proj.tau_z(before["tau"]), abs=1e-12)
        assert log.xd_b[0] == pytest.approx(proj.xd_b(before["twist"]), abs=1e-12)
    assert np.ptp([b["twist"][3:] for b, _ in rows], axis=0).max() > 1e-3   # it did rotate
    assert np.ptp([b["theta"] for b, _ in rows], axis=0).max() > 1e-3   # and the motors moved


def test_simulation_commands_go_through_the_bridge_limiter(robot):
    """Every cycle of the simulated loop calls the bridge's CommandLimiter.apply with the
    controller's target, the previous command and the link positions, and applies its
    output; with a deflection limit low enough to act, the invariants hold in the loop."""
    from ebert_control import config
    from ebert_control.estimation.projection import projector_from_modes
    from ebert_control.sim.simulator import Simulation

    sim = Simulation(robot, "standing")
    sim.settle(0.3)
    modes = config.load("modes")
    w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.postures.items()}
    ctl = Controller(w, {p: robot.theta0(p) for p in robot.postures},
                     Params(mode=3, theta_hat=0.3, eps_tau=0.05, velocity_limit=5.0), sim.dt)
    proj = projector_from_modes(modes, "standing", 3, robot)
    ctl.set(operating_mode="excite")
    real = sim.limiter(deflection_limit=2.5)     # standing sag alone: up to 2.2 N m
    calls = []

    class Spy:
        def apply(self, target, previous, q):
            out = real.apply(target, previous, q)
            calls.append((np.array(target), np.array(previous), np.array(q), out))
            return out

    first = sim.theta.copy()
    sim.run(ctl, proj, 1.0, limiter=Spy(), record=())
    assert len(calls) == 1000
    np.testing.assert_array_equal(calls[0][1], first)
    for (_, _, _, out), (_, prev, _, _) in itertools.pairwise(calls):
        np.testing.assert_array_equal(prev, out)                # the output is what was applied
    np.testing.assert_array_equal(sim.theta, calls[-1][3])
    target, prev, q, out = (np.array(x) for x in zip(*calls, strict=True))
    tau = np.abs((out - q).reshape(-1, 4, 3) @ real.k_leg.T)
    assert tau.max() <= 2.5 + 1e-9
    assert np.mean(np.any(np.abs(out - np.clip(target, real.lower, real.upper)) > 1e-12, axis=1)) > 0.1  # it acted
    within = np.abs((prev - q).reshape(-1, 4, 3) @ real.k_leg.T).max(axis=(1, 2)) <= 2.5 + 1e-9
    assert within.mean() > 0.5
    o, p, t = out[within], prev[within], target[within]
    assert np.all((o >= np.minimum(p, t) - 1e-12) & (o <= np.maximum(p, t) + 1e-12))
