"""Command validation and the limiters: position, coupled spring deflection, velocity."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.bridge.safety import CommandLimiter, validate_command


@pytest.fixture
def limiter(robot):
    s = config.load("bridge")["safety"]
    return CommandLimiter(robot, s["position_limits"], 1.0, 5.0, 0.001)


@pytest.mark.parametrize("cmd,needle", [
    ([0.0] * 11, "expected 12 positions, got 11"),
    ([0.0] * 5 + [float("nan")] + [0.0] * 6, "non-finite position at joint index 5"),
    ([0.0] * 11 + [float("inf")], "joint index 11"),
    (["a"] * 12, "not numbers"),
])
def test_bad_commands_refused(cmd, needle):
    assert needle in validate_command(cmd)


def test_good_command_accepted():
    assert validate_command(np.zeros(12)) is None


def test_velocity_limit(limiter, robot):
    q = robot.theta0("standing")
    out, flags = limiter.limit(q + 0.3, q, q)
    np.testing.assert_allclose(out - q, 0.001)                 # 1 rad/s x 1 ms
    assert flags["velocity"] == list(range(12))


def test_velocity_limit_bounds(limiter):
    with pytest.raises(ValueError, match="outside"):
        limiter.set_velocity_limit(5.5)
    limiter.set_velocity_limit(5.0)
    assert limiter.velocity_limit == 5.0


def test_position_limits(limiter, robot):
    q = robot.theta0("standing")
    target = q.copy()
    target[0] = 2.0                                            # shoulder far past +0.5
    here = q.copy()
    here[0] = 0.5                                              # already at the limit: no rate, no deflection effect
    out, flags = limiter.limit(target, here, here)
    assert out[0] == pytest.approx(0.5) and flags["position"] == [0]


def test_coupled_deflection_limit(limiter, robot):
    q = robot.theta0("standing")
    target = q.copy()
    target[1] += 1.0                                           # fr hip 1 rad ahead of the link
    out = q.copy()
    for _ in range(1500):                                      # 1.5 s at 1 rad/s: the target is reachable
        out, flags = limiter.limit(target, out, q)
        tau = robot.leg_stiffness() @ (out[:3] - q[:3])
        assert np.all(np.abs(tau) <= 5.0 + 1e-9)
    assert max(abs(tau)) == pytest.approx(5.0)                 # settles exactly at the bound
    assert flags["deflection"] == [0, 1, 2]
    np.testing.assert_allclose(out[3:], q[3:])                 # other legs untouched
