"""The cycle pipeline (ebert_control/pipeline.py): the simulator's loop and the nodes run the
same stages, so the same samples give the same tau, twist, tau_z, xd_b and motor command on
both paths. The samples are the simulator's own (mode 3 excited from rest, pinned feet),
cycle by cycle; the nodes get them as serialized messages through their input callbacks."""
import copy
import time

import numpy as np
import pytest
from test_node_clocks import Capture

from ebert_control import config
from ebert_control.control.controller import table_values
from ebert_control.estimation.attitude import body_twist
from ebert_control.pipeline import Cycle, project, stance
from ebert_control.sim.experiments import setup_run
from ebert_control.sim.model import TO_ROBOT

CYCLES = 300           # from rest: the kick (50 cycles) and the first swing


def _simulation(robot, trunk_twist):
    table = table_values(config.load("controller"), "sim", 3, stepping=False)
    sim, proj, ctl = setup_run(robot, config.load("modes"), "standing", 3, "pinned", "sim", table, 1.0, 0.3,
                               tau_eq="model", sim_options={"trunk_twist": trunk_twist})
    ctl.set(operating_mode="excite")
    return sim, proj, ctl


def _recorded(sim, proj, ctl, n=CYCLES):
    """n one-cycle runs: per cycle the samples the loop reads (motor and link positions and
    velocities, the IMU, the trunk's state, the stamp) and what it made of them."""
    limiter = sim.limiter()
    rows = []
    for _ in range(n):
        d = sim.data
        sample = {"theta": sim.theta.copy(), "q": TO_ROBOT.dot(d.qpos[sim.jq]), "qd": TO_ROBOT.dot(d.qvel[sim.jv]),
                  "gyro": sim.imu()[0], "accel": sim.imu()[1], "quat": d.qpos[3:7].copy(),
                  "vel": d.qvel[0:6].copy(), "stamp_ns": sim.clock_ns}
        log = sim.run(ctl, proj, sim.dt, record=("tau_z", "xd_b"), limiter=limiter)
        rows.append((sample, float(log.tau_z[0]), float(log.xd_b[0]), sim.theta.copy()))
    return rows


def test_the_simulator_loop_is_the_cycle_of_stages(robot):
    """Simulation.run (exact trunk twist) against a Cycle of fresh stages fed the samples it
    read: tau_z, xd_b and the command equal to the last bit, and the motors moved."""
    from ebert_control.estimation.sea import SeaTorques

    sim, proj, ctl = _simulation(robot, "state")
    twin = copy.deepcopy(ctl)
    rows = _recorded(sim, proj, ctl)
    cycle = Cycle(SeaTorques(robot.leg_stiffness()), proj, twin, sim.limiter())
    previous = rows[0][0]["theta"]
    for sample, tau_z, xd_b, command in rows:
        twist = body_twist(sample["quat"].tolist(), sample["vel"].tolist())
        out = cycle.step(sample["theta"], sample["q"], twist, previous)
        assert (cycle.tau_z, cycle.xd_b) == (tau_z, xd_b)
        np.testing.assert_array_equal(out, command)
        previous = out
    assert np.ptp([r[3] for r in rows], axis=0).max() > 0.01                # rad: it did move
    assert max(abs(r[2]) for r in rows) > 1e-3                              # m/s: and so did the trunk


def test_the_stages_allocate_no_array_a_cycle(robot):
    """SeaTorques computes in floats (a list, kept as `tau`); project takes the twist as floats."""
    from ebert_control.estimation.projection import projector_from_modes
    from ebert_control.estimation.sea import SeaTorques, joint_torques

    sea = SeaTorques(robot.leg_stiffness())
    rng = np.random.default_rng(5)
    theta, q = rng.normal(size=12), rng.normal(size=12)
    tau = sea.update(theta, q)
    assert tau is sea.tau and isinstance(tau, list) and all(type(v) is float for v in tau)
    np.testing.assert_allclose(tau, joint_torques(robot.leg_stiffness(), theta, q), rtol=0, atol=1e-12)
    tau = sea.update(q.tolist(), tuple(theta.tolist()))                  # any sequences of floats
    np.testing.assert_allclose(tau, joint_torques(robot.leg_stiffness(), q, theta), rtol=0, atol=1e-12)
    proj = projector_from_modes(config.load("modes"), "standing", 3, robot)
    twist = rng.normal(size=6)
    tau_z, xd_b = project(proj, tau, twist.tolist())
    assert isinstance(tau_z, float) and isinstance(xd_b, float)
    assert tau_z == pytest.approx(float(proj.w_unit @ (np.array(tau) - proj.tau_eq)), abs=1e-12)
    assert xd_b == pytest.approx(float(proj.direction @ twist), abs=1e-12)
    assert stance([0.0, 0.0, 0.0, 0.0]) is None and stance([1.0, 0.0, 0.0, 1.0]) == (False, True, True, False)


# ---- the nodes ----------------------------------------------------------------------------------

@pytest.mark.ros_graph
def test_the_nodes_give_what_the_simulator_gives(robot):
    """The simulator with the nodes' estimators (trunk_twist estimated) and the chain
    sea_torque -> imu_fusion -> tau_z -> controller core -> limiter on the same samples, as
    messages: tau_z, xd_b and the command identical, cycle for cycle."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter

    from ebert_control.nodes.imu_fusion import ImuFusionNode
    from ebert_control.nodes.sea_torque import SeaTorqueNode
    from ebert_control.nodes.tau_z import TauZNode
    from ebert_control.nodes.wire import joint_state_codec, mode_projection_codec, raw_imu_codec

    sim, proj, ctl = _simulation(robot, "estimated")
    twin = copy.deepcopy(ctl)
    rows = _recorded(sim, proj, ctl)

    rclpy.init()
    nodes = []
    try:
        def make(cls, **params):
            node = cls(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
            nodes.append(node)
            return node

        sea = make(SeaTorqueNode, max_age=1.0)
        fusion = make(ImuFusionNode, max_age=1.0)
        tau_node = make(TauZNode, max_age=1.0, mode=3, posture="standing", projection="linear")
        sea.pub_tau, sea.pub_power = Capture(), Capture()
        fusion.pub_twist, fusion.pub_imu, fusion.pub_pose = Capture(), Capture(), Capture()
        tau_node.pub = Capture()
        motor, link = joint_state_codec(), joint_state_codec(effort=False)
        torques = joint_state_codec(position=False, velocity=False)
        imu = raw_imu_codec(robot.frames["imu"])
        projection = mode_projection_codec()
        limiter = sim.limiter()
        base_ns = time.time_ns() // 1_000_000 * 1_000_000
        z = np.zeros(12)
        previous = rows[0][0]["theta"]
        for i, (s, tau_z, xd_b, command) in enumerate(rows):
            stamp = base_ns + s["stamp_ns"]
            for node in (sea, fusion, tau_node):
                node._now = lambda stamp=stamp: stamp           # the nodes' clock: the sample's time
            sec, nsec = divmod(stamp, 1_000_000_000)
            sea._on_motor(motor.encode(sec, nsec, s["theta"], z, z))
            sea._on_link(link.encode(sec, nsec, s["q"], s["qd"]))
            fusion._on_imu(imu.encode(sec, nsec, *s["gyro"].tolist(), *s["accel"].tolist()))
            fusion._on_link(link.encode(sec, nsec, s["q"], s["qd"]))
            assert len(sea.pub_tau.sent) == len(fusion.pub_twist.sent) == i + 1, "a stale stage"
            tau_node._on_twist(fusion.pub_twist.sent[-1])
            tau_node._on_torques(sea.pub_tau.sent[-1])
            *_, mode, node_tau_z, node_xd_b, stale = projection.decode(tau_node.pub.sent[-1])
            assert not stale and mode == 3
            assert (node_tau_z, node_xd_b) == (tau_z, xd_b), f"cycle {i}"
            out = limiter.apply(twin.update(node_tau_z, node_xd_b).theta, previous, s["q"])
            np.testing.assert_array_equal(out, command, err_msg=f"cycle {i}")
            previous = out
        *_, tau = torques.decode(sea.pub_tau.sent[-1])
        np.testing.assert_allclose(tau, sim.sea.k_full.dot(rows[-1][0]["theta"] - rows[-1][0]["q"]), rtol=0,
                                   atol=1e-12)
        assert max(abs(r[2]) for r in rows) > 1e-3                          # m/s: the trunk moved
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown()


def test_an_unknown_trunk_twist_is_refused(robot):
    from ebert_control.sim.simulator import Simulation

    with pytest.raises(ValueError, match="trunk_twist must be one of state, estimated, not 'sideways'"):
        Simulation(robot, trunk_twist="sideways")
