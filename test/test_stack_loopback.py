"""The estimation nodes and the controller on the loopback fake (rigid plant), composed in one
process on the EventsExecutor: every stage publishes, stamps line up, and excite-mode
commands stay within the velocity and deflection limits. (Rates are measured by
`ebert-bench`: composed on these 2 cores the chain runs below 1 kHz.)"""
import time

import numpy as np
import pytest
from waiting import EVENT, START, wait_for

pytest.importorskip("rclpy")
import rclpy
from ebert_msgs.msg import ControlSignal, ModeProjection, SeaPower
from geometry_msgs.msg import TwistStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from ebert_control.bringup.graph import Graph, chain_specs
from ebert_control.nodes.spinning import spin_for
from ebert_control.nodes.streams import STREAM_QOS

pytestmark = pytest.mark.ros_graph


@pytest.fixture
def stack():
    rclpy.init()
    # composed on 2 cores the chain runs below 1 kHz: allow older inputs than the 5 ms default
    relaxed = {n: {"max_age": 0.05} for n in ("sea_torque", "imu_fusion", "tau_z")}
    with Graph(chain_specs(mode=3, posture="standing", profile="sim", overrides=relaxed)) as graph:
        probe = rclpy.create_node("stack_probe")
        graph.executor.add_node(probe)
        yield {n.get_name(): n for n in graph.nodes}, probe, graph.executor
        graph.executor.remove_node(probe)
        probe.destroy_node()
    rclpy.shutdown()


def test_chain_runs_and_excite_commands_stay_within_limits(stack, robot):
    nodes, probe, ex = stack
    rec = {k: [] for k in ("cmd", "link", "tau", "power", "proj", "twist", "imu", "signal")}
    def stamp(m):
        return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    # every command (a deep queue): the step bound below holds between consecutive ones
    from ebert_control.nodes.recorder import RECORD_QOS

    probe.create_subscription(JointState, "motor_commands",
                              lambda m: rec["cmd"].append((time.monotonic(), np.array(m.position), stamp(m))),
                              RECORD_QOS)
    probe.create_subscription(JointState, "link_states",
                              lambda m: rec["link"].append((time.monotonic(), np.array(m.position))), STREAM_QOS)
    probe.create_subscription(JointState, "joint_torques", lambda m: rec["tau"].append(stamp(m)), STREAM_QOS)
    probe.create_subscription(SeaPower, "sea_power", lambda m: rec["power"].append(m.stale), STREAM_QOS)
    probe.create_subscription(ModeProjection, "mode_projection",
                              lambda m: rec["proj"].append((stamp(m), m.stale, m.tau_z, m.xd_b)), STREAM_QOS)
    probe.create_subscription(TwistStamped, "trunk/twist", lambda m: rec["twist"].append(stamp(m)), STREAM_QOS)
    probe.create_subscription(Imu, "imu/data", lambda m: rec["imu"].append(m), STREAM_QOS)
    probe.create_subscription(ControlSignal, "control_signal", lambda m: rec["signal"].append(m), STREAM_QOS)

    b = nodes["hardware_bridge"].bridge
    def step():
        return spin_for(ex, 0.05)
    wait_for(lambda: b.board.parser.frames > 0 and rec["link"], START,
             "a sensor-board frame and link_states at the probe",
             observe=lambda: (b.board.parser.frames, {k: len(v) for k, v in rec.items()}), step=step)
    ok, why = nodes["hardware_bridge"].enable()
    assert ok, why
    wait_for(lambda: b.state.value != "enabling", EVENT, "the bridge to leave ENABLING", observe=lambda: b.cause,
             step=step)
    assert b.state.value == "active", b.cause
    res = nodes["controller"].set_parameters([Parameter("operating_mode", value="excite")])
    assert res[0].successful, res[0].reason
    for v in rec.values():
        v.clear()
    def counts():
        return {k: len(v) for k, v in rec.items()}
    wait_for(lambda: min(counts().values()) > 300 and any(abs(s.theta_z) > 0 for s in rec["signal"]), EVENT,
             "300 messages of every stream, the excitation pushing", observe=counts, step=step)

    # every stage produced its stream, stamped by the bridge's cycle (monotonic, shared stamps)
    for key in ("tau", "twist"):
        assert len(rec[key]) > 300 and np.all(np.diff(rec[key]) > 0), key
    assert set(rec["tau"]) & set(rec["twist"])                   # same cycle stamps flow through both
    # how many projections are fresh depends on the host's load (a rate: ebert-bench's figure);
    # the outcome: fresh ones come and carry the excitation, a stale one carries tau_z = xd_b = 0
    fresh = [(tz, xd) for _, stale, tz, xd in rec["proj"] if not stale]
    stale = [(tz, xd) for _, s, tz, xd in rec["proj"] if s]
    assert fresh and any(abs(tz) > 0 for tz, _ in fresh), f"{len(fresh)} fresh of {len(rec['proj'])}"
    assert all(tz == 0.0 and xd == 0.0 for tz, xd in stale), stale[:5]
    print(f"{len(fresh)} of {len(rec['proj'])} mode projections fresh")
    assert len(rec["imu"]) > 300 and rec["imu"][-1].orientation.w > 0.99      # standing still: level
    assert rec["imu"][-1].orientation_covariance[8] > rec["imu"][-1].orientation_covariance[0]

    # commands: jumps bounded by the controller's velocity limit (1 rad/s in the sim profile)
    # times the seconds of its clock between them: the stamps (a command answering a sensor
    # cycle carries its stamp, a hold command the time it was made; the clock never goes back)
    cmds = np.array([c for _, c, _ in rec["cmd"]])
    assert len(cmds) > 300
    steps = np.abs(np.diff(cmds, axis=0)).max(axis=1)
    clock = np.maximum.accumulate([t for _, _, t in rec["cmd"]])
    bad = np.nonzero(steps > 1.0 * np.diff(clock) + 1e-6)[0]
    assert not len(bad), [(steps[i], np.diff(clock)[i]) for i in bad[:5]]
    # and the spring deflection K (theta_cmd - q) within 5 N m against the link state of the moment
    link_t = np.array([t for t, _ in rec["link"]])
    links = np.array([q for _, q in rec["link"]])
    k_leg = robot.leg_stiffness()
    for t, c, _ in rec["cmd"][::10]:
        q = links[min(np.searchsorted(link_t, t), len(links) - 1)]
        tau = ((c - q).reshape(4, 3) @ k_leg.T)
        assert np.abs(tau).max() <= 5.0
    assert b.state.value == "active", b.cause
