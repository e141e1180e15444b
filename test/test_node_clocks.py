"""Inputs, clocks and the deadman (docs/safety.md): every node takes a stamp only within
[now - timeout, now + AHEAD_TOLERANCE] of its own clock and counts the others; the
controller's state machine runs on its monotonic arrival clock, so no stamp and no step of
the wall clock freezes it; an estimate that is not finite is never published as valid; a
parameter change that moves a joint needs the deadman.

The node tests make the nodes in this process and call their input callbacks directly with
serialized samples, the node's clock (`_now`) replaced by the test's where the draw needs it."""
import math
import random
import time

import numpy as np
import pytest

S = 1_000_000_000
HOUR = 3600 * S
AHEAD_TOLERANCE_NS = 50_000_000          # staleness.AHEAD_TOLERANCE_NS (asserted equal below)


def _draw_age(rng, timeout_ns):
    """now - stamp: within the window, just inside or outside its edges, or far outside."""
    r = rng.random()
    if r < 0.4:
        return rng.randint(-AHEAD_TOLERANCE_NS, timeout_ns)
    if r < 0.6:
        return rng.choice([timeout_ns, timeout_ns + 1, -AHEAD_TOLERANCE_NS, -AHEAD_TOLERANCE_NS - 1, 0])
    if r < 0.8:
        return rng.randint(timeout_ns + 1, HOUR)                  # behind
    return -rng.randint(AHEAD_TOLERANCE_NS + 1, HOUR)            # ahead


def _within(age, timeout_ns):
    return -AHEAD_TOLERANCE_NS <= age <= timeout_ns


def test_stamp_check_accepts_exactly_the_window_and_counts_the_rest():
    from ebert_control.nodes import staleness
    from ebert_control.nodes.staleness import Latest, StampCheck

    assert staleness.AHEAD_TOLERANCE_NS == AHEAD_TOLERANCE_NS
    rng = random.Random(5)
    check, latest = StampCheck(), Latest()
    now = 1_700_000_000 * S
    ahead = behind = 0
    for _ in range(200):
        timeout = rng.choice([5_000_000, 20_000_000, S // 2])
        age = _draw_age(rng, timeout)
        ok = check.accept(now, now - age, timeout)
        assert ok == _within(age, timeout), age
        ahead += age < -AHEAD_TOLERANCE_NS
        behind += age > timeout
        assert (check.ahead, check.behind, check.rejected) == (ahead, behind, ahead + behind)
        stamp_before = latest.stamp_ns
        assert latest.offer(now, now - age, age, timeout) == ok
        assert latest.stamp_ns == (now - age if ok else stamp_before)        # a rejected one is never taken
    assert ahead >= 20 and behind >= 20 and 200 - ahead - behind >= 60


def test_a_sample_stamped_ahead_goes_stale_its_timeout_after_it_arrived():
    from ebert_control.nodes.staleness import Latest

    latest = Latest()
    now = 1_700_000_000 * S
    assert latest.offer(now, now + AHEAD_TOLERANCE_NS, "x", 5_000_000)
    assert latest.get(now, 5_000_000) == "x"
    latest.arrived_ns -= 6_000_000                        # as if it arrived 6 ms ago
    assert latest.get(now, 5_000_000) is None
    # a stored sample whose stamp the clock has stepped back from is stale, not fresh for an hour
    latest.set(now, "y")
    assert latest.get(now - HOUR, 5_000_000) is None


# ---- the nodes ----------------------------------------------------------------------------------

rclpy = pytest.importorskip("rclpy")


class Capture:
    """Stands in for a node's stream publisher: keeps what is published."""

    def __init__(self):
        self.sent = []

    def publish(self, data):
        self.sent.append(data)

    def send(self, codec, *values):
        """StreamPublisher.send: the message as its bytes."""
        self.publish(codec.encode(*values))


@pytest.fixture(scope="module")
def ros():
    rclpy.init()
    made = []
    yield made
    for node in made:
        node.destroy_node()
    rclpy.shutdown()


def _make(ros, cls, **params):
    from rclpy.parameter import Parameter

    node = cls(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ros.append(node)
    return node


def _split(ns):
    return divmod(ns, S)


@pytest.mark.ros_graph
def test_sea_torque_nan_motor_sample_is_never_a_valid_torque(ros, robot):
    """A NaN motor position gives a stale power record and no torque, counted."""
    from ebert_control.nodes.sea_torque import SeaTorqueNode
    from ebert_control.nodes.wire import joint_state_codec, sea_power_codec

    node = _make(ros, SeaTorqueNode, max_age=1.0)
    node.pub_tau, node.pub_power = Capture(), Capture()
    motor, link, power = joint_state_codec(), joint_state_codec(effort=False), sea_power_codec()
    theta = robot.theta0("standing").copy()
    theta[2] = math.nan
    z = np.zeros(12)
    sec, nsec = _split(time.time_ns())
    node._on_motor(motor.encode(sec, nsec, theta, z, z))
    node._on_link(link.encode(sec, nsec, robot.theta0("standing"), z))
    assert not node.pub_tau.sent, "a NaN torque was published"
    *_, motor_power, link_power, stale = power.decode(node.pub_power.sent[-1])
    assert stale and node.outputs_not_finite == 1 and node.reporter.cause == "torque not finite"


@pytest.mark.ros_graph
def test_tau_z_nan_torque_is_published_stale(ros):
    from ebert_control.nodes.tau_z import TauZNode
    from ebert_control.nodes.wire import joint_state_codec, mode_projection_codec, twist_codec

    node = _make(ros, TauZNode, max_age=1.0)
    node.pub = Capture()
    sec, nsec = _split(time.time_ns())
    node._on_twist(twist_codec(node.robot.frames["base"]).encode(sec, nsec, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0))
    tau = np.zeros(12)
    tau[5] = math.nan
    node._on_torques(joint_state_codec(position=False, velocity=False).encode(sec, nsec, tau))
    *_, mode, tau_z, xd_b, stale = mode_projection_codec().decode(node.pub.sent[-1])
    assert stale and (tau_z, xd_b) == (0.0, 0.0) and node.outputs_not_finite == 1


@pytest.mark.ros_graph
def test_imu_fusion_publishes_no_twist_that_is_not_finite(ros, robot):
    from ebert_control.nodes.imu_fusion import ImuFusionNode
    from ebert_control.nodes.wire import joint_state_codec, raw_imu_codec

    node = _make(ros, ImuFusionNode, max_age=1.0)
    node.pub_twist, node.pub_imu, node.pub_pose = Capture(), Capture(), Capture()
    node.odometry.velocity = lambda *a: (math.nan, 0.0, 0.0)      # an estimator that fails
    sec, nsec = _split(time.time_ns())
    node._on_imu(raw_imu_codec(robot.frames["imu"]).encode(sec, nsec, 0.0, 0.0, 0.0, 0.0, 0.0, 9.81))
    node._on_link(joint_state_codec(effort=False).encode(sec, nsec, robot.theta0("standing"), np.zeros(12)))
    assert not node.pub_twist.sent and node.outputs_not_finite == 1
    assert node.reporter.stale_count == 1 and all(math.isfinite(v) for v in node._position)


@pytest.mark.ros_graph
def test_imu_fusion_stops_when_its_imu_stops_after_a_future_stamp(ros, robot):
    """The IMU's last sample stamped an hour ahead: no twist from it (rejected, counted). One
    stamped ahead within the tolerance: twists for at most max_age after it arrived."""
    from ebert_control.nodes.imu_fusion import ImuFusionNode
    from ebert_control.nodes.wire import joint_state_codec, raw_imu_codec

    node = _make(ros, ImuFusionNode)                   # max_age 5 ms
    max_age_ns = node._max_age_ns
    node.pub_twist, node.pub_imu, node.pub_pose = Capture(), Capture(), Capture()
    imu, link = raw_imu_codec(robot.frames["imu"]), joint_state_codec(effort=False)
    q, z = robot.theta0("standing"), np.zeros(12)
    for ahead in (HOUR, AHEAD_TOLERANCE_NS // 2):
        rejected = getattr(node, "stamps_rejected", 0)
        node._on_imu(imu.encode(*_split(time.time_ns() + ahead), 0.0, 0.0, 0.0, 0.0, 0.0, 9.81))
        arrived = time.monotonic_ns()
        n0 = len(node.pub_twist.sent)
        twisted_at = []
        while time.monotonic_ns() - arrived < 200_000_000:       # link_states go on for 0.2 s
            t = time.monotonic_ns()
            node._on_link(link.encode(*_split(time.time_ns()), q, z))
            if len(node.pub_twist.sent) > n0:
                n0 = len(node.pub_twist.sent)
                twisted_at.append(t - arrived)
            time.sleep(0.001)
        if ahead > AHEAD_TOLERANCE_NS:
            assert not twisted_at, f"{len(twisted_at)} twists from an IMU sample an hour ahead"
            assert node.stamps_rejected == rejected + 1 and node.imu.values is None
        else:
            assert node.stamps_rejected == rejected and node.imu.values is not None      # taken
            assert max(twisted_at, default=0) <= max_age_ns, twisted_at


def _encode_projection(stamp_ns, tau_z=0.0, mode=3):
    from ebert_control.nodes.wire import mode_projection_codec

    sec, nsec = _split(stamp_ns)
    return mode_projection_codec().encode(sec, nsec, mode, tau_z, 0.0, False)


def _controller(ros, **params):
    from ebert_control.nodes.controller import ControllerNode

    node = _make(ros, ControllerNode, **{"profile": "sim", "theta_hat": 0.1, "velocity_limit": 2.0,
                                         "stop_rate": 1.0, **params})
    node.pub_cmd, node.pub_signal = Capture(), Capture()
    return node


def _away_then_stop(node, stamp_of, deadline_s=10.0):
    """Excite for 0.1 s of inputs stamped by stamp_of(k), STOP, and feed such inputs until HOLD
    at theta0 (or the deadline); whether it got there."""
    from rclpy.parameter import Parameter

    theta0 = node.core.theta0[node.core.params.posture]
    assert node.set_parameters([Parameter("operating_mode", value="excite")])[0].successful
    end = time.monotonic() + 0.1
    k = 0
    while time.monotonic() < end:
        node._on_input(_encode_projection(stamp_of(k)))
        k += 1
        time.sleep(0.001)
    assert node.core._out.tolist() != theta0.tolist(), "the kick did not move the output"
    assert node.set_parameters([Parameter("operating_mode", value="stop")])[0].successful
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        node._on_input(_encode_projection(stamp_of(k)))
        k += 1
        if node.core.op.name == "HOLD" and node.core._out.tolist() == theta0.tolist():
            return True
        time.sleep(0.001)
    return False


@pytest.mark.ros_graph
def test_controller_returns_to_theta0_after_one_input_stamped_an_hour_ahead(ros):
    node = _controller(ros)

    def stamps(k):
        return time.time_ns() + (HOUR if k == 20 else 0)

    assert _away_then_stop(node, stamps), "STOP did not return to theta0: frozen by a stamp an hour ahead"
    assert node.stamps_rejected >= 1


@pytest.mark.ros_graph
def test_controller_returns_to_theta0_after_the_wall_clock_steps_back(ros):
    """The node's clock and every stamp step back an hour in the middle of the motion."""
    node = _controller(ros)
    step = {"back": 0}
    node._now = lambda: time.time_ns() - step["back"]

    def stamps(k):
        if k == 20:
            step["back"] = HOUR
        return time.time_ns() - step["back"]

    assert _away_then_stop(node, stamps), "STOP did not return to theta0 after the clock stepped back"


@pytest.mark.ros_graph
def test_every_node_takes_a_stamp_iff_within_its_window(ros, robot, monkeypatch):
    """Seeded, 200 draws per input of each node: taken iff within [now - timeout, now +
    AHEAD_TOLERANCE], every other one counted in stamps_rejected, and the output stale.
    The samples' arrival times (Latest's monotonic clock) follow the test's clock too: on a
    busy host a draw's two calls can be more than the 5 ms timeout apart in real time."""
    import types

    from ebert_control.nodes import staleness
    from ebert_control.nodes.imu_fusion import ImuFusionNode
    from ebert_control.nodes.sea_torque import SeaTorqueNode
    from ebert_control.nodes.tau_z import TauZNode
    from ebert_control.nodes.wire import (
        joint_state_codec,
        mode_projection_codec,
        raw_imu_codec,
        sea_power_codec,
        twist_codec,
    )

    rng = random.Random(31)
    now = {"ns": 1_700_000_000 * S}
    clock = lambda: now["ns"]                                # noqa: E731
    q, z = robot.theta0("standing"), np.zeros(12)
    motor, link = joint_state_codec(), joint_state_codec(effort=False)
    torques, power = joint_state_codec(position=False, velocity=False), sea_power_codec()
    imu, out = raw_imu_codec(robot.frames["imu"]), mode_projection_codec()
    twist = twist_codec(robot.frames["base"])

    sea = _make(ros, SeaTorqueNode)
    tau = _make(ros, TauZNode)
    fusion = _make(ros, ImuFusionNode)
    sea.pub_tau, sea.pub_power = Capture(), Capture()
    tau.pub = Capture()
    fusion.pub_twist, fusion.pub_imu, fusion.pub_pose = Capture(), Capture(), Capture()
    for node in (sea, tau, fusion):
        node._now = clock
    monkeypatch.setattr(staleness, "time", types.SimpleNamespace(monotonic_ns=clock, monotonic=time.monotonic,
                                                                time_ns=time.time_ns))
    timeout = sea._max_age_ns
    assert timeout == tau._max_age_ns == fusion._max_age_ns == 5_000_000

    def fresh():
        return _split(now["ns"])

    def send_imu(stamp):
        fusion._on_imu(imu.encode(*_split(stamp), 0.0, 0.0, 0.0, 0.0, 0.0, 9.81))

    # (node, what a draw sends (stamp), whether the output went out fresh)
    # each draw's sample alone decides: the one stored before it is dropped first
    def motor_then_link(stamp):
        sea.motor.values = None
        sea._on_motor(motor.encode(*_split(stamp), q, z, z))
        sea._on_link(link.encode(*fresh(), q, z))
        return not power.decode(sea.pub_power.sent[-1])[-1]

    def link_after_motor(stamp):
        sea._on_motor(motor.encode(*fresh(), q, z, z))
        sea._on_link(link.encode(*_split(stamp), q, z))
        return not power.decode(sea.pub_power.sent[-1])[-1]

    def twist_then_torques(stamp):
        tau.twist.values = None
        tau._on_twist(twist.encode(*_split(stamp), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        tau._on_torques(torques.encode(*fresh(), z))
        return not out.decode(tau.pub.sent[-1])[-1]

    def torques_after_twist(stamp):
        tau._on_twist(twist.encode(*fresh(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        tau._on_torques(torques.encode(*_split(stamp), z))
        return not out.decode(tau.pub.sent[-1])[-1]

    def imu_then_link(stamp):
        n = len(fusion.pub_twist.sent)
        fusion.imu.values = None
        send_imu(stamp)
        fusion._on_link(link.encode(*fresh(), q, z))
        return len(fusion.pub_twist.sent) > n

    def link_after_imu(stamp):
        n = len(fusion.pub_twist.sent)
        send_imu(now["ns"])
        fusion._on_link(link.encode(*_split(stamp), q, z))
        return len(fusion.pub_twist.sent) > n

    cases = [(sea, motor_then_link), (sea, link_after_motor), (tau, twist_then_torques), (tau, torques_after_twist),
             (fusion, imu_then_link), (fusion, link_after_imu)]
    for node, send in cases:
        inside = 0
        for i in range(200):
            now["ns"] += 1_000_000
            age = _draw_age(rng, timeout)
            rejected = node.stamps_rejected
            fresh_out = send(now["ns"] - age)
            ok = _within(age, timeout)
            assert node.stamps_rejected == rejected + (not ok), (send.__name__, i, age)
            assert fresh_out == ok, (send.__name__, i, age)
            inside += ok
            if i % 50 == 0:                     # the counter is in the diagnostics
                assert node.reporter.extra["stamps_rejected"] == node.stamps_rejected
        assert 60 <= inside <= 150, (send.__name__, inside)


@pytest.mark.ros_graph
def test_controller_takes_stamps_iff_within_input_timeout_and_returns_to_theta0_after_stop(ros):
    """Seeded: 200 inputs with random stamps (ahead, behind, within): each taken iff within
    [now - input_timeout, now + AHEAD_TOLERANCE] (the others counted, the controller holds
    on them, saying why); then STOP among 200 more such stamps: back at theta0, in HOLD."""
    from rclpy.parameter import Parameter

    node = _controller(ros, tau_eq="model")
    rng = random.Random(77)
    base, mono0 = time.time_ns(), time.monotonic_ns()
    clock = {"ns": base}
    node._now = lambda: clock["ns"]

    def tick():                               # the node's clock: real time, still within a draw
        clock["ns"] = base + (time.monotonic_ns() - mono0)
        return clock["ns"]
    timeout = int(node.core.params.input_timeout * 1e9)
    assert node.set_parameters([Parameter("operating_mode", value="excite")])[0].successful
    inside = 0
    for i in range(200):
        age = _draw_age(rng, timeout)
        rejected = node.stamps_rejected
        node._on_input(_encode_projection(tick() - age, tau_z=rng.gauss(0, 0.2)))
        ok = _within(age, timeout)
        assert node.stamps_rejected == rejected + (not ok), (i, age)
        assert node._stale_reported == (not ok), (i, age, node._hold_reason)
        if not ok:
            assert node._hold_reason.startswith("mode_projection stamp"), node._hold_reason
        inside += ok
        time.sleep(0.0005)
    assert inside >= 50
    assert node.set_parameters([Parameter("operating_mode", value="stop")])[0].successful
    theta0 = node.core.theta0[node.core.params.posture]
    for _ in range(200):
        node._on_input(_encode_projection(tick() - _draw_age(rng, timeout)))
        time.sleep(0.0005)
    end = time.monotonic() + 10.0
    while not (node.core.op.name == "HOLD" and node.core._out.tolist() == theta0.tolist()):
        assert time.monotonic() < end, "no return to theta0 after STOP"
        node._on_input(_encode_projection(tick() - _draw_age(rng, timeout)))
        time.sleep(0.001)
    assert node.get_parameter("operating_mode").value == "hold"


# ---- the deadman --------------------------------------------------------------------------------

@pytest.mark.ros_graph
def test_posture_change_without_the_deadman_is_refused_and_nothing_moves(ros):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Bool

    node = _controller(ros, profile="hardware")
    assert node.deadman_required and not node.deadman_held()
    theta0 = node.core._out.tolist()
    res = node.set_parameters([Parameter("posture", value="stepping")])[0]
    assert not res.successful, "a posture change was taken without the deadman"
    assert res.reason.startswith("posture: ") and "needs the deadman held" in res.reason, res.reason
    for _ in range(50):
        node._on_input(_encode_projection(time.time_ns()))
    assert node.core.params.posture == "standing" and node.core._out.tolist() == theta0
    assert node.deadman_refusals == 1
    node._on_deadman(Bool(data=True))
    assert node.set_parameters([Parameter("posture", value="stepping")])[0].successful


@pytest.mark.ros_graph
def test_parameter_changes_need_the_deadman_exactly_when_they_move_a_joint(ros):
    """Seeded: 200 random changes (one to three parameters) to the controller node with the
    deadman held or not, in whatever state the previous ones left it: without the deadman,
    a change the rule (test_controller_core._needs_deadman) says moves a joint is refused
    naming it; with the deadman, or for any other change, no refusal mentions the deadman."""
    from rclpy.parameter import Parameter
    from std_msgs.msg import Bool
    from test_controller_core import TUNABLE, _needs_deadman, _random_value

    from ebert_control.control.controller import validate

    node = _controller(ros, profile="hardware")
    rng = random.Random(8)
    seen = {"refused": 0, "held": 0, "free": 0}
    node._on_deadman(Bool(data=True))
    assert node.deadman_held()
    deadman = {"held": True}
    node.deadman_held = lambda: deadman["held"]      # held or not per draw, whatever the host's delays
    for i in range(200):
        held = deadman["held"] = rng.random() < 0.5      # released: the motion left to the test (no enforcement)
        for _ in range(rng.randint(0, 30)):
            node._on_input(_encode_projection(time.time_ns(), tau_z=rng.gauss(0, 0.2)))
        names = rng.sample(TUNABLE, rng.randint(1, 3))
        changes = {n: _random_value(rng, n) for n in names}
        if "profile" in changes:
            changes["profile"] = "hardware"     # sim is refused for deadman_required anyway
        before, at_rest = node.core.params, node.core.at_rest
        moving = [n for n, v in changes.items() if _needs_deadman(n, validate(n, v), getattr(before, n), at_rest)]
        res = node.set_parameters_atomically([Parameter(n, value=list(v) if n == "step" else v)
                                              for n, v in changes.items()])
        if moving and not held:
            assert not res.successful and res.reason.startswith(f"{moving[0]}: ") \
                and "needs the deadman held" in res.reason, (i, changes, res.reason)
            assert node.core.params is before
            seen["refused"] += 1
        else:
            assert "deadman" not in res.reason, (i, changes, held, res.reason)
            seen["held" if held else "free"] += 1
    assert min(seen.values()) >= 10, seen


# ---- teleop --------------------------------------------------------------------------------------

A, LB = 0, 4


def _joy(stamp_ns, buttons=()):
    from sensor_msgs.msg import Joy

    b = [0] * 11
    for i in buttons:
        b[i] = 1
    msg = Joy(axes=[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0], buttons=b)
    msg.header.stamp.sec, msg.header.stamp.nanosec = _split(stamp_ns)
    return msg


@pytest.mark.ros_graph
def test_teleop_ignores_joy_stamped_ten_seconds_ago(ros):
    from ebert_control.nodes.teleop import TeleopNode

    tel = _make(ros, TeleopNode)
    tel.pub_deadman = Capture()
    old = time.time_ns() - 10 * S
    tel._on_joy(_joy(old, [LB]))
    tel._on_joy(_joy(old, [LB, A]))
    deadman = [m.data for m in tel.pub_deadman.sent]
    assert not any(deadman) and not tel._held, "a 10 s old Joy held the deadman"
    assert not tel.pending and tel.joy_rejected == 2 == tel.joy_behind
    now = time.time_ns()                                       # a fresh one is acted on
    tel._on_joy(_joy(now, [LB]))
    tel._on_joy(_joy(now, [LB, A]))
    assert tel._held and [r.params for r in tel.pending] == [{"operating_mode": "excite"}]


@pytest.mark.ros_graph
def test_teleop_takes_a_joy_iff_within_joy_timeout(ros):
    from ebert_control.nodes.teleop import TeleopNode

    tel = _make(ros, TeleopNode)
    tel.pub_deadman = Capture()
    rng = random.Random(13)
    now = {"ns": 1_700_000_000 * S}
    tel._now = lambda: now["ns"]
    timeout = tel._joy_timeout_ns
    inside = 0
    for i in range(200):
        now["ns"] += 20_000_000
        age = _draw_age(rng, timeout)
        rejected, n = tel.joy_rejected, len(tel.pub_deadman.sent)
        tel._on_joy(_joy(now["ns"] - age, [LB]))
        ok = _within(age, timeout)
        assert tel.joy_rejected == rejected + (not ok), (i, age)
        assert len(tel.pub_deadman.sent) == n + ok, (i, age)          # acted on iff taken
        inside += ok
    assert 60 <= inside <= 150
    unstamped = tel.joy_unstamped
    tel._on_joy(_joy(0, [LB]))                                  # no stamp: judged by its arrival
    assert tel.joy_unstamped == unstamped + 1 and tel.pub_deadman.sent[-1].data
