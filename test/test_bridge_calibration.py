"""The description's calibration applied at the bridge's edge (bridge/calibration.py): the drives
and the board speak raw readings, the bridge and everything above it joint coordinates.

Invariants: feedback = raw - offset; a target released in coordinates reaches the drive as
coordinate + offset; link angles = raw - link offset; gyro = raw - bias; the limiter's position
limits hold in coordinates, whatever the offsets."""
from dataclasses import replace

import numpy as np
import pytest
from waiting import EVENT, wait_for

from ebert_control import config
from ebert_control.boards.protocol import Sample
from ebert_control.bridge.calibration import CalibratedBoard, CalibratedDrives, calibrated
from ebert_control.bridge.core import BridgeState
from ebert_control.drives.cia402 import State
from ebert_control.drives.interface import Feedback
from ebert_control.robot import N_JOINTS
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant


class StepClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1e-6
        return self.t

    def advance(self, dt):
        self.t += dt


class RawDrives:
    """A transport that remembers the raw targets and answers a raw position."""
    n = N_JOINTS

    def __init__(self, raw_theta):
        self.raw_theta = np.asarray(raw_theta, float)
        self.sent = None
        self.closed = False

    def exchange(self, targets, controlwords):
        self.sent = np.array(targets, float)
        return Feedback(theta=self.raw_theta.copy(), thetad=np.full(N_JOINTS, 0.5), fresh=np.ones(N_JOINTS, bool))

    def states(self):
        return [State.SWITCH_ON_DISABLED] * N_JOINTS

    def close(self):
        self.closed = True


class RawBoard:
    def __init__(self, sample):
        self.sample = sample
        self.parser = "the inner board's parser"

    def poll(self):
        return [self.sample]


def test_offsets_shift_targets_out_and_readings_back_for_random_offsets():
    rng = np.random.default_rng(20261220)
    for _ in range(2000):
        motor, link = rng.uniform(-0.5, 0.5, N_JOINTS), rng.uniform(-0.5, 0.5, N_JOINTS)
        bias = rng.uniform(-0.05, 0.05, 3)
        raw = rng.uniform(-3, 3, N_JOINTS)
        d = CalibratedDrives(RawDrives(raw), motor)
        target = rng.uniform(-3, 3, N_JOINTS)
        fb = d.exchange(target, np.zeros(N_JOINTS, dtype=np.int64))
        np.testing.assert_allclose(d.inner.sent, target + motor, atol=1e-12)
        np.testing.assert_allclose(fb.theta, raw - motor, atol=1e-12)
        assert np.all(fb.thetad == 0.5) and fb.fresh.all()            # velocities untouched
        s = Sample(1, 10, rng.uniform(-3, 3, N_JOINTS), rng.uniform(-1, 1, 3), rng.uniform(-10, 10, 3), 3)
        (out,) = CalibratedBoard(RawBoard(s), link, bias).poll()
        np.testing.assert_allclose(out.q, s.q - link, atol=1e-12)
        np.testing.assert_allclose(out.gyro, s.gyro - bias, atol=1e-12)
        assert out.accel is s.accel and (out.seq, out.t_us, out.flags) == (1, 10, 3)


def test_without_a_calibration_the_hardware_is_not_wrapped(robot):
    t, b = object(), object()
    assert calibrated(robot, t, b) == (t, b)


def test_wrappers_pass_everything_else_through():
    inner = RawDrives(np.zeros(N_JOINTS))
    d = CalibratedDrives(inner, np.full(N_JOINTS, 0.1))
    assert d.states() == [State.SWITCH_ON_DISABLED] * N_JOINTS and d.n == N_JOINTS
    d.close()
    assert inner.closed
    board = CalibratedBoard(RawBoard(None), np.zeros(N_JOINTS), (0.0, 0.0, 0.0))
    assert board.parser == "the inner board's parser"


@pytest.mark.parametrize("bad", [np.full(N_JOINTS - 1, 0.1), np.array([np.nan] * N_JOINTS)])
def test_malformed_offsets_are_refused(bad):
    with pytest.raises(ValueError, match="motor_offset"):
        CalibratedDrives(RawDrives(np.zeros(N_JOINTS)), bad)


def test_the_bridge_on_the_loopback_reports_coordinates_and_commands_raw(robot):
    """A joint whose motor zero is off by 0.1 rad and whose link sensor is off by -0.05 rad: the
    bridge reports and limits coordinates; the emulated drive (raw) moves to coordinate + 0.1."""
    j = 4
    motor, link = np.zeros(N_JOINTS), np.zeros(N_JOINTS)
    motor[j], link[j] = 0.1, -0.05
    cal = replace(robot, motor_offset=motor, link_offset=link)
    clock = StepClock()
    theta0 = robot.theta0("standing")
    lb = make_loopback(cal, config.load("bridge"), RigidPlant(), initial_theta=theta0 + motor, clock=clock,
                       sleep=clock.advance)
    b = lb.bridge

    def cycle(command=None):
        clock.advance(0.001)
        if command is not None:
            b.set_command(command)
        return b.cycle()

    try:
        wait_for(lambda: b.board.parser.frames > 0
                 and all(s is State.SWITCH_ON_DISABLED for s in lb.transport.states()),
                 EVENT, "a board frame and every drive switch-on disabled", step=cycle)
        res = cycle()
        np.testing.assert_allclose(res.theta, theta0, atol=1e-3)      # raw theta0 + offset, reported as theta0
        np.testing.assert_allclose(res.q, theta0 + motor - link, atol=2e-3)   # rigid: raw link = raw motor
        ok, why = b.request_enable()
        assert ok, why
        wait_for(lambda: b.state is BridgeState.ACTIVE, EVENT, "the bridge active", step=lambda: cycle(theta0),
                 observe=lambda: (b.state, b.cause))
        goal = theta0.copy()
        goal[j] += 0.05
        wait_for(lambda: abs(b.feedback.theta[j] - goal[j]) < 1e-3, EVENT, "joint 4 at its goal in coordinates",
                 step=lambda: cycle(goal), observe=lambda: b.feedback.theta[j])
        assert lb.emulator.theta[j] == pytest.approx(goal[j] + 0.1, abs=1e-3)   # the drive: coordinate + offset
        # the position limits hold in coordinates: commanded far past the upper one, the joint stops there
        upper = b.limiter.upper[j]
        far = goal.copy()
        far[j] = upper + 1.0
        wait_for(lambda: b.feedback.theta[j] >= upper - 1e-3, EVENT, "joint 4 at its upper limit",
                 step=lambda: cycle(far), observe=lambda: (b.feedback.theta[j], upper))
        for _ in range(200):
            cycle(far)
        assert b.feedback.theta[j] <= upper + 1e-6
        assert lb.emulator.theta[j] == pytest.approx(upper + 0.1, abs=1e-3)
    finally:
        lb.close()
