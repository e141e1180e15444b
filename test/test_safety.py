"""Command validation and the limiters: position, coupled spring deflection, velocity."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.bridge.safety import CommandLimiter, validate_command
from ebert_control.robot import N_JOINTS


@pytest.fixture
def limiter(robot):
    s = config.load("bridge").safety
    return CommandLimiter(robot, s.position_limits, 1.0, 5.0, 0.001)


@pytest.mark.parametrize("cmd,needle", [
    ([0.0] * 11, "expected 12 positions, got 11"),
    ([0.0] * 5 + [float("nan")] + [0.0] * 6, "non-finite position at joint index 5"),
    ([0.0] * 11 + [float("inf")], "joint index 11"),
    (["a"] * N_JOINTS, "not numbers"),
])
def test_bad_commands_refused(cmd, needle):
    assert needle in validate_command(cmd)


def test_good_command_accepted():
    assert validate_command(np.zeros(N_JOINTS)) is None


def test_a_list_or_tuple_is_judged_as_its_array_would_be():
    """validate_command's shortcut for lists and tuples (a sum, no numpy) refuses exactly what the
    array path refuses, with the same reason: seeded, 20 000 commands of 11-13 values mixing
    ordinary, huge, zero and negative numbers, ints, bools, NaN, +-inf, strings and None."""
    import collections
    import random

    class Other(collections.UserList):                # a sequence that is neither: the array path
        pass

    rng = random.Random(41)
    pool = [0.0, -0.0, 1.5, -2.25, 1e308, -1e308, 7, True, float("nan"), float("inf"), float("-inf"), "a", None]
    refused = 0
    for _ in range(20_000):
        n = rng.choice((11, 12, 12, 12, 13))
        values = [rng.choice(pool) if rng.random() < 0.05 else rng.uniform(-3.0, 3.0) for _ in range(n)]
        want = validate_command(Other(values))
        assert validate_command(values) == want and validate_command(tuple(values)) == want, values
        refused += want is not None
    assert 5_000 < refused < 15_000                   # both outcomes drawn often


def test_velocity_limit(limiter, robot):
    q = robot.theta0("standing")
    out, flags = limiter.limit(q + 0.3, q, q)
    np.testing.assert_allclose(out - q, 0.001)                 # 1 rad/s x 1 ms
    assert flags["velocity"] == list(range(N_JOINTS))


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


# ---- the limiter's invariants (ebert_control/bridge/safety.py docstring) ----------------------

def _setup(robot):
    s = config.load("bridge").safety
    return CommandLimiter(robot, s.position_limits, 1.0, s.deflection_limit, 0.001)


def test_hip_step_moves_neither_knee_nor_shoulder(limiter, robot):
    """Hip +1 rad at a fixed link position: the hip moves towards its target until the
    coupled spring torque reaches the limit; the knee and the shoulder, whose targets are
    their previous commands, do not move at all."""
    q = robot.theta0("standing")
    target = q.copy()
    target[1] += 1.0
    out = q.copy()
    for _ in range(1500):
        prev = out
        out, _ = limiter.limit(target, prev, q)
        assert out[0] == prev[0] and out[2] == prev[2], out[:3] - q[:3]
    tau = robot.leg_stiffness() @ (out[:3] - q[:3])
    assert np.abs(tau).max() == pytest.approx(5.0, abs=1e-9)
    assert 0 < out[1] - q[1] < 1.0


def test_position_limit_is_not_undone_by_the_deflection_limit(limiter, robot):
    """Knee target below its -1.4 limit, the link pushed further below it: the output stays
    within the limit (a position clamp before a deflection clamp mapped back through K^-1 is
    undone by it)."""
    q = robot.theta0("standing")
    prev = q.copy()
    prev[2] = -1.39
    target = prev.copy()
    target[2] = -3.0
    link = prev.copy()
    link[2] = -2.2                                  # the spring pulls the knee down, far over the limit
    for _ in range(200):
        prev, _ = limiter.limit(target, prev, link)
        assert prev[2] >= -1.4


def _random_cycles(robot, limiter, n, seed, over_fraction=0.0):
    """n random (target, previous, q): q anywhere near the limits, previous within the
    position limits and (except an `over_fraction` of them) within the deflection limit,
    targets anywhere (inside, outside the position limits, next to the previous command)."""
    rng = np.random.default_rng(seed)
    lo, hi = limiter.lower, limiter.upper
    span = hi - lo
    L = limiter.deflection_limit
    prev = rng.uniform(lo, hi, size=(n, N_JOINTS))
    edge = rng.random((n, N_JOINTS)) < 0.05                      # previous commands at a position limit
    prev = np.where(edge, np.where(rng.random((n, N_JOINTS)) < 0.5, lo, hi), prev)
    tau = rng.uniform(-L, L, size=(n, 4, 3))
    over = rng.random(n) < over_fraction
    tau[over] *= rng.uniform(1.0, 4.0, size=(over.sum(), 4, 3))
    edge = rng.random((n, 4, 3)) < 0.2                    # torques exactly at the limit
    tau = np.where(edge & ~over[:, None, None], np.sign(tau) * L, tau)
    q = prev - (tau @ limiter.k_leg_inv.T).reshape(n, N_JOINTS)  # the links that give these torques
    m = len(q)
    kind = rng.integers(0, 4, size=(m, N_JOINTS))
    target = np.select([kind == 0, kind == 1, kind == 2],
                       [rng.uniform(lo - 0.5 * span, hi + 0.5 * span, size=(m, N_JOINTS)),   # anywhere
                        prev + rng.normal(0, 0.002, size=(m, N_JOINTS)),                       # small steps
                        prev],                                                           # unchanged
                       rng.uniform(lo, hi, size=(m, N_JOINTS)))
    return target, prev, q, over


def _check_invariants(limiter, target, prev, q, out, where=""):
    tol = 1e-12
    lo, hi = limiter.lower, limiter.upper
    assert np.all(out >= lo - tol) and np.all(out <= hi + tol), f"{where}position limits"
    below = np.minimum(prev, target) - tol
    above = np.maximum(prev, target) + tol
    bad = ~((out >= below) & (out <= above))
    assert not bad.any(), f"{where}{bad.any(axis=1).sum()} cycles moved a joint outside its commanded span"
    assert np.abs(out - prev).max() <= limiter.step + tol, f"{where}velocity limit"
    tau = ((out - q).reshape(-1, 4, 3) @ limiter.k_leg.T)
    assert np.abs(tau).max() <= limiter.deflection_limit + 1e-9, f"{where}deflection limit: {np.abs(tau).max()}"


def test_limiter_invariants_over_200k_random_cycles_vectorised(robot):
    from ebert_control.bridge.safety import limit_kernel

    lim = _setup(robot)
    total = 0
    for seed in range(4):
        target, prev, q, _ = _random_cycles(robot, lim, 80_000, seed)
        out, _, _ = limit_kernel(target, prev, q, lim.lower, lim.upper, lim.step, lim.k_leg, lim.k_leg_inv,
                                 lim.deflection_limit)
        _check_invariants(lim, target, prev, q, out, f"seed {seed}: ")
        total += len(q)
    assert total >= 200_000, total


def test_limiter_invariants_over_100k_random_cycles_of_the_bridge_path(robot):
    """The bridge's own call (the fast path and the kernel behind it), cycle by cycle."""
    lim = _setup(robot)
    target, prev, q, _ = _random_cycles(robot, lim, 130_000, 10)
    assert len(q) >= 100_000
    out = np.array([lim.limit(t, p, qi)[0] for t, p, qi in zip(target, prev, q, strict=True)])
    _check_invariants(lim, target, prev, q, out)


def test_limiter_moves_a_joint_whose_target_is_reachable(robot):
    """Not a limiter that never moves: with the full step within every limit the output is
    the velocity-limited target exactly (most random small steps)."""
    lim = _setup(robot)
    target, prev, q, _ = _random_cycles(robot, lim, 50_000, 11)
    out = np.array([lim.apply(t, p, qi) for t, p, qi in zip(target, prev, q, strict=True)])
    full = np.minimum(np.maximum(np.clip(target, lim.lower, lim.upper), prev - lim.step), prev + lim.step)
    tau_full = np.abs((full - q).reshape(-1, 4, 3) @ lim.k_leg.T).max(axis=(1, 2))
    ok = tau_full <= lim.deflection_limit
    assert ok.mean() > 0.2
    np.testing.assert_allclose(out[ok], full[ok], rtol=0, atol=1e-15)
    # and where the full step is over the limit, the step taken is the largest within it
    tau_out = np.abs((out[~ok] - q[~ok]).reshape(-1, 4, 3) @ lim.k_leg.T).max(axis=2)
    moved = np.abs(out[~ok] - prev[~ok]).reshape(-1, 4, 3).max(axis=2) > 0
    at_bound = np.isclose(tau_out, lim.deflection_limit, atol=1e-9)
    full_leg = np.isclose(out[~ok], full[~ok], rtol=0, atol=1e-15).reshape(-1, 4, 3).all(axis=2)
    assert np.all(at_bound | full_leg | ~moved)


def test_limiter_yields_when_the_link_pushed_the_spring_over_the_limit(robot):
    """Previous command over the deflection limit (the link moved): within the velocity and
    position limits, no torque within the limit leaves it and no torque over it grows."""
    from ebert_control.bridge.safety import limit_kernel

    lim = _setup(robot)
    target, prev, q, over = _random_cycles(robot, lim, 150_000, 12, over_fraction=1.0)
    legs_over = np.abs((prev - q).reshape(-1, 4, 3) @ lim.k_leg.T).max(axis=2) > lim.deflection_limit + 1e-9
    assert legs_over.sum() >= 100_000
    out, _, yielded = limit_kernel(target, prev, q, lim.lower, lim.upper, lim.step, lim.k_leg, lim.k_leg_inv,
                                   lim.deflection_limit)
    assert np.all(yielded[legs_over])
    assert np.all(out >= lim.lower - 1e-12) and np.all(out <= lim.upper + 1e-12)
    assert np.abs(out - prev).max() <= lim.step + 1e-12
    t0 = (prev - q).reshape(-1, 4, 3) @ lim.k_leg.T
    t1 = (out - q).reshape(-1, 4, 3) @ lim.k_leg.T
    L = lim.deflection_limit
    inside = np.abs(t0) <= L
    assert np.all(np.abs(t1[inside]) <= L + 1e-9)
    assert np.all(np.abs(t1) <= np.maximum(np.abs(t0), L) + 1e-9)
    reduced = np.abs(t1).max(axis=2)[legs_over] < np.abs(t0).max(axis=2)[legs_over] - 1e-9
    assert reduced.mean() > 0.5                   # it does move (blocked only at a position limit)
    # the bridge's path too
    some = slice(0, 20_000)
    out2 = np.array([lim.apply(t, p, qi) for t, p, qi in zip(target[some], prev[some], q[some], strict=True)])
    t2 = (out2 - q[some]).reshape(-1, 4, 3) @ lim.k_leg.T
    assert np.all(np.abs(t2) <= np.maximum(np.abs(t0[some]), L) + 1e-9)
    assert np.abs(out2 - prev[some]).max() <= lim.step + 1e-12


@pytest.mark.filterwarnings("ignore:invalid value encountered")
def test_non_finite_link_positions_hold_the_leg(limiter, robot):
    q = robot.theta0("standing")
    link = q.copy()
    link[4] = np.nan
    target = q + 0.3
    out, _ = limiter.limit(target, q, link)
    np.testing.assert_array_equal(out[3:6], q[3:6])                  # the fl leg holds
    np.testing.assert_allclose(out[:3], q[:3] + 0.001)               # the others move
    link[4] = np.inf
    out, _ = limiter.limit(target, q, link)
    np.testing.assert_array_equal(out[3:6], q[3:6])
