"""The tau_z projection along the nonlinear mode (`projection: nnm`): agreement with the linear
projection at small energy, the table's direction at large energy, the fallback without a
table, the tau_z node's parameter and info, and ebert-sim excite --projection nnm."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ebert_control import config
from ebert_control.estimation.projection import ModeProjector, NnmProjector, projector_from_modes

MODE = 3            # its table turns the direction 59 degrees off w at the family's edge


@pytest.fixture(scope="module")
def modes():
    return config.load("modes")


def _oscillate(lin, nnm, table, amp, cycles=3, f=3.0, dt=0.001):
    """tau - tau_eq along the table's direction at `amp` on each side, scaled so that the
    linear tau_z is amp cos(2 pi f t); xd_b = amp sin (the turning points at the extremes of
    tau_z). Returns per sample (t, linear tau_z, nnm tau_z, side)."""
    tau_eq = np.asarray(lin.tau_eq, dtype=float)
    u = {s: table.direction(s, amp) for s in (1, -1)}
    rows = []
    for k in range(int(cycles / f / dt)):
        t = k * dt
        c = amp * np.cos(2 * np.pi * f * t)
        s = 1 if c > 0 else -1
        tau = tau_eq + c * u[s] / (lin.w_unit @ u[s])
        xd_b = amp * np.sin(2 * np.pi * f * t)
        rows.append((t, lin.tau_z(tau), nnm.tau_z(tau, xd_b), s))
    return np.array(rows)


def test_small_energy_nnm_and_linear_agree(robot, modes):
    lin = projector_from_modes(modes, "standing", MODE, robot)
    nnm = projector_from_modes(modes, "standing", MODE, robot, "nnm")
    assert isinstance(nnm, NnmProjector) and nnm.projection == "nnm" and not nnm.fallback
    amp = 0.2           # N m: below the family's smallest orbit (|tau_z| 0.31 N m, 3.4 degrees off w)
    rows = _oscillate(lin, nnm, nnm.table, amp)
    # until a side's first turning point, the nnm projection is the linear one exactly
    first = rows[:, 0] < 1 / 3.0 / 2
    np.testing.assert_allclose(rows[first, 2], rows[first, 1], rtol=0, atol=1e-12)
    # then it projects along the table's direction at |tau_z| 0.2 N m: within 0.1 % of the amplitude
    assert np.max(np.abs(rows[:, 2] - rows[:, 1])) < 1e-3 * amp
    assert min(nnm.amplitudes.values()) == pytest.approx(amp, rel=2e-3)


def test_large_energy_projects_along_the_tables_direction(robot, modes):
    lin = projector_from_modes(modes, "standing", MODE, robot)
    nnm = projector_from_modes(modes, "standing", MODE, robot, "nnm")
    table = nnm.table
    amp = 5.0           # N m: near the family's edge (5.41 N m, where a foot would lift)
    rows = _oscillate(lin, nnm, table, amp)
    for side in (1, -1):
        looked_up = nnm.amplitudes[side]
        assert looked_up == pytest.approx(amp, rel=2e-3)             # the half-cycle's extreme, to a sample
        d = nnm.direction_in_use(side)
        np.testing.assert_allclose(d, table.direction(side, looked_up), atol=1e-12)
        angle = np.degrees(np.arccos(d @ lin.w_unit))
        assert angle > 50.0
        # the last cycle: tau - tau_eq lies along d, so tau_z_nnm = tau_z_lin / cos(angle)
        last = (rows[:, 0] > 2 / 3.0) & (rows[:, 3] == side) & (np.abs(rows[:, 1]) > 0.5)
        np.testing.assert_allclose(rows[last, 2], rows[last, 1] / np.cos(np.radians(angle)), rtol=1e-3)
        assert np.all(np.abs(rows[last, 2]) > 1.5 * np.abs(rows[last, 1]))
    # a changed direction takes effect at a zero crossing: no jump at the turning points
    assert np.max(np.abs(np.diff(rows[:, 2]))) < 2 * np.max(np.abs(np.diff(rows[:, 1]))) / np.cos(np.radians(55))
    nnm.reset()
    np.testing.assert_allclose(nnm.direction_in_use(1), lin.w_unit, atol=0)


def test_without_a_table_linear_with_the_reason_and_a_bad_table_refused(robot, modes):
    assert all(e.nnm is None for e in modes.postures["stepping"].modes.values())
    p = projector_from_modes(modes, "stepping", MODE, robot, "nnm", where="cfg/modes.yaml")
    assert type(p) is ModeProjector and p.projection == "linear"
    assert p.fallback.startswith("cfg/modes.yaml: postures.stepping.modes.3: no nnm table")
    assert p.info() == {"projection": "linear", "fallback": p.fallback}
    assert projector_from_modes(modes, "standing", MODE, robot).info() == {"projection": "linear", "fallback": None}
    turning_points = [{**config.as_dict(tp), "direction": list(np.roll(tp.direction, 3))}   # another w's directions
                      for tp in modes.postures["standing"].modes[MODE].nnm.turning_points]
    bad = config.with_values(modes, {f"postures.standing.modes.{MODE}.nnm.turning_points": turning_points})
    with pytest.raises(ValueError, match=r"cfg/modes.yaml: postures.standing.modes.3: .*another w"):
        projector_from_modes(bad, "standing", MODE, robot, "nnm", where="cfg/modes.yaml")
    with pytest.raises(ValueError, match="unknown projection 'sideways'"):
        projector_from_modes(modes, "standing", MODE, robot, "sideways")


def test_the_simulator_projects_with_the_nodes_core(robot, modes):
    """Simulation.run with projection nnm calls the projector the node uses: replaying the run's
    torques and xd_b through a fresh one gives its tau_z sample for sample, and the direction
    has turned away from w by then."""
    from ebert_control.control.controller import table_values
    from ebert_control.sim.experiments import setup_run

    table = table_values(config.load("controller"), "sim", MODE, stepping=False)
    table["theta_hat"] *= 2
    sim, proj, ctl = setup_run(robot, modes, "standing", MODE, "pinned", "sim", table, 1.0, 0.2, tau_eq="model",
                               projection="nnm")
    assert isinstance(proj, NnmProjector)
    ctl.set(operating_mode="excite")
    log = sim.run(ctl, proj, 2.0, record=("tau", "tau_z", "xd_b"))
    fresh = projector_from_modes(modes, "standing", MODE, robot, "nnm")
    replay = [fresh.tau_z(tau, xd_b) for tau, xd_b in zip(log.tau, log.xd_b, strict=True)]
    np.testing.assert_allclose(log.tau_z, replay, rtol=0, atol=1e-9)
    lin = projector_from_modes(modes, "standing", MODE, robot)
    linear = np.array([lin.tau_z(tau) for tau in log.tau])
    assert min(proj.amplitudes.values()) > 1.0                        # N m: both sides read the table (2 N m)
    assert np.max(np.abs(log.tau_z - linear)) > 0.02 * np.max(np.abs(linear))     # 7 % of it


@pytest.mark.ros_graph
def test_tau_z_node_projection_parameter_and_info():
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter
    from std_msgs.msg import String
    from waiting import EVENT, wait_for

    from ebert_control.nodes.spinning import make_executor
    from ebert_control.nodes.streams import LATCHED_QOS
    from ebert_control.nodes.tau_z import TauZNode

    rclpy.init()
    try:
        ex = make_executor("single")
        probe = rclpy.create_node("nnm_projection_probe")
        infos = []
        probe.create_subscription(String, "mode_projection/info", lambda m: infos.append(json.loads(m.data)),
                                  LATCHED_QOS)
        node = TauZNode(parameter_overrides=[Parameter("projection", value="nnm"),
                                             Parameter("follow_controller", value=False)])
        for n in (probe, node):
            ex.add_node(n)

        def wait(cond, what):
            wait_for(lambda: infos and cond(infos[-1]), EVENT, what, step=lambda: ex.spin_once(timeout_sec=0.01),
                     observe=lambda: infos[-1] if infos else None)

        assert node.get_parameter("projection").value == "nnm"
        wait(lambda i: i["projection"] == "nnm" and i["fallback"] is None and i["mode"] == 3, "info: nnm")
        assert isinstance(node.projector, NnmProjector)
        assert node.set_parameters([Parameter("projection", value="linear")])[0].successful
        wait(lambda i: i["projection"] == "linear", "info: linear")
        bad = node.set_parameters([Parameter("projection", value="sideways")])[0]
        assert not bad.successful and "projection: value 'sideways' is not one of ['linear', 'nnm']" in bad.reason
        assert node.get_parameter("projection").value == "linear"
        # nnm where the modes file has no table: along w, the info says why
        assert node.set_parameters([Parameter("projection", value="nnm"), Parameter("posture", value="stepping")]
                                   )[0].successful
        wait(lambda i: i["posture"] == "stepping", "info: stepping")
        info = infos[-1]
        assert info["projection"] == "linear" and "postures.stepping.modes.3: no nnm table" in info["fallback"]
        node.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.shutdown()


def test_sim_excite_with_the_nnm_projection(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.sim", "excite", "--mode", str(MODE), "--seconds",
                           "2", "--projection", "nnm", "--injection", "nnm", "--out", str(tmp_path), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout)
    assert r["projection"] == "nnm" and r["projection_fallback"] is None and r["injection"] == "nnm"
    assert np.isfinite(r["amplitude"]) and r["amplitude"] > 1e-3            # m: it oscillates
    assert r["eta"] is not None and 0.0 < r["eta"] < 1.0
    assert r["firings"] > 4
