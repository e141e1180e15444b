"""The controller core's clock, kick and parameter invariants (no ROS)."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.control.controller import MAX_STEP, Controller, OperatingMode, Params
from ebert_control.control.laws import SwitchState


def _w():
    modes = config.load("modes").postures
    return {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.items()}


def _controller(robot, w=None, **params):
    return Controller(w or _w(), {p: robot.theta0(p) for p in robot.postures}, Params(**params), 0.001)


def _trajectory(robot, period, seconds=1.6):
    """Excite from rest for 0.3 s, then STOP, calling update() every `period` s of the clock;
    theta at every multiple of 10 ms."""
    c = _controller(robot, theta_hat=0.2, velocity_limit=2.0, stop_rate=0.5)
    c.set(operating_mode="excite")
    out = {}
    n = int(round(seconds / period))
    for k in range(n + 1):
        t = k * period
        o = c.update(0.0, 0.0, now=t)
        if abs(t - 0.3) < period / 2:
            c.set(operating_mode="stop")                  # from the call at 0.3 s on
        if round(t * 1000) % 10 == 0:
            out[round(t * 100)] = o.theta.copy()
    return out, c


def test_same_trajectory_at_1khz_and_100hz_calls(robot):
    """Rates are per second of the given clock: the kick at velocity_limit, the return to
    theta0 at stop_rate (0.5 rad/s, not a tenth of it at 100 calls a second)."""
    fast, cf = _trajectory(robot, 0.001)
    slow, cs = _trajectory(robot, 0.01)
    assert fast.keys() == slow.keys()
    for k in fast:
        np.testing.assert_allclose(slow[k], fast[k], atol=1e-9, err_msg=f"t = {k * 10} ms")
    theta0 = robot.theta0("standing")
    # the kick reached 0.2 rad along w at 2 rad/s (0.1 s); STOP took it back at 0.5 rad/s
    peak = np.abs(fast[30] - theta0).max()
    assert peak > 0.05
    assert np.abs(fast[40] - theta0).max() == pytest.approx(peak - 0.05, abs=1e-9)
    assert cf.op is cs.op is OperatingMode.HOLD            # back at theta0 well before 1.6 s


def test_ramp_clock_counts_seconds(robot):
    for period in (0.001, 0.01):
        c = _controller(robot)
        c.set(operating_mode="ramp", theta_hat=0.1, ramp_time=1.0)
        hats = {round(k * period, 6): c.update(0.0, 0.0, now=k * period).theta_hat_now
                for k in range(int(1.5 / period) + 1)}
        assert hats[0.5] == pytest.approx(0.05, abs=1e-9) and hats[1.5] == pytest.approx(0.1)


def test_output_moves_at_most_rate_times_elapsed_seconds(robot):
    """Seeded property test: random call intervals (0 .. 50 ms, some backwards and some long
    stalls), random inputs and mode changes; every call moves the output by at most the rate
    in force times the elapsed time (a gap counts for at most MAX_STEP)."""
    rng = np.random.default_rng(23)
    c = _controller(robot, theta_hat=0.3, velocity_limit=3.0, stop_rate=0.5)
    t, prev = 0.0, c.update(0.0, 0.0, now=0.0).theta.copy()
    ops = ["excite", "ramp", "stop", "hold", "excite"]
    for k in range(3000):
        if k % 500 == 0:
            c.set(operating_mode=ops[(k // 500) % len(ops)])
        last = t
        r = rng.random()
        t += -0.01 if r < 0.02 else (1.0 if r < 0.04 else rng.uniform(0, 0.05))
        rate = c.params.velocity_limit if c.op in (OperatingMode.EXCITE, OperatingMode.RAMP) else c.params.stop_rate
        out = c.update(rng.normal(0, 0.3), rng.normal(0, 0.2), now=t)
        allowed = rate * min(max(t - last, 0.0), MAX_STEP)
        assert np.abs(out.theta - prev).max() <= allowed + 1e-12, f"call {k}"
        prev = out.theta.copy()


def test_stop_ends_in_hold_once_at_theta0(robot):
    c = _controller(robot, theta_hat=0.1)
    c.set(operating_mode="excite")
    for _ in range(200):
        c.update(0.0, 0.0)
    c.set(operating_mode="stop")
    n = 0
    while c.op is OperatingMode.STOP:
        out = c.update(0.0, 0.0, stale=(n % 2 == 0))     # also while the input flaps stale
        n += 1
        assert n < 1000
    np.testing.assert_array_equal(out.theta, robot.theta0("standing"))
    assert c.params.operating_mode == "hold"


def test_mode_change_while_exciting_rearms_the_kick(robot):
    c = _controller(robot, mode=3, theta_hat=0.05)
    c.set(operating_mode="excite")
    for _ in range(300):
        c.update(0.3, 0.1)                               # outside the band: armed / fired
    assert c.switching.state in (SwitchState.ARMED, SwitchState.FIRED)
    c.set(mode=4)
    assert c.switching.state is SwitchState.KICK
    out = c.update(0.0, 0.0)
    assert out.theta_z == c.params.theta_hat
    c.set(theta_hat=0.06)                                # a gain change keeps the law as it is
    assert c.switching.state is SwitchState.KICK


@pytest.mark.parametrize("tau_rest", [0.0, 0.13, -0.13])
def test_kick_has_length_with_eps_tau_zero_or_tau_outside_the_band_at_rest(robot, tau_rest):
    """eps_tau = 0 (hardware M4-M6), or a residual tau_z outside the band at rest: the kick
    lasts until the push has reached theta_hat at the velocity limit (theta_hat / v)."""
    rng = np.random.default_rng(5)
    eps = 0.0 if tau_rest == 0.0 else 0.05
    c = _controller(robot, theta_hat=0.05, eps_tau=eps, velocity_limit=1.0)
    c.set(operating_mode="excite")
    states = [c.update(tau_rest + rng.normal(0, 1e-3), 0.0).switch_state for _ in range(200)]
    kick = sum(s is SwitchState.KICK for s in states)
    assert kick == 50 == c.kick_cycles                     # 0.05 rad at 1 rad/s, 1 ms a call
    assert all(s is SwitchState.KICK for s in states[:kick])


def test_tau_eq_measured_at_rest_before_the_kick(robot):
    c = _controller(robot, theta_hat=0.05, eps_tau=0.05, tau_eq="measured", tau_eq_settle=0.2)
    c.set(operating_mode="excite")
    rng = np.random.default_rng(2)
    outs = [c.update(0.13 + rng.normal(0, 0.002), 0.0) for _ in range(400)]
    settle = [o.settling for o in outs]
    assert settle[:200] == [True] * 200 and not any(settle[201:])
    assert all(o.theta_z == 0.0 for o in outs[:200])               # holding theta0 while measuring
    assert c.tau_offset == pytest.approx(0.13, abs=0.001)
    assert outs[201].switch_state is SwitchState.KICK and outs[201].theta_z == 0.05
    assert c.kick_cycles >= 50


def test_missing_posture_is_refused_before_anything_is_replaced(robot):
    w = {"standing": _w()["standing"]}                   # a modes file without the stepping posture
    c = _controller(robot, w)
    before = c.params
    with pytest.raises(ValueError, match="no w for mode 3 at posture 'stepping'"):
        c.set(posture="stepping", theta_hat=0.2)
    assert c.params is before and c.w is not None
    c.update(0.0, 0.0)                                    # and it still runs
    with pytest.raises(ValueError, match="no w"):
        Controller(w, {p: robot.theta0(p) for p in robot.postures}, Params(posture="stepping"))


# ---- the deadman: which parameter changes move a joint (the spec's `moves`) ------------------

TUNABLE = ("operating_mode", "mode", "posture", "profile", "theta_hat", "eps_tau", "velocity_limit", "step",
           "ramp_time", "stop_rate", "input_timeout", "tau_eq", "tau_eq_settle", "injection")


def _needs_deadman(name, value, current, at_rest):
    """The rule, stated here on its own: posture at any change; operating_mode into a motion;
    input_timeout never; every other tunable parameter at any change unless at rest."""
    if value == current:
        return False
    if name == "posture":
        return True
    if name == "operating_mode":
        return value in ("excite", "step", "ramp")
    if name == "input_timeout":
        return False
    return not at_rest


def _random_value(rng, name):
    from ebert_control import params
    from ebert_control.schema import List, Num, Str

    s = params.NODES["controller"][name].spec
    if isinstance(s, Str):
        return rng.choice(s.choices)
    if isinstance(s, List):
        return tuple(round(rng.uniform(-0.05, 0.05), 4) for _ in range(s.length))
    assert isinstance(s, Num), name
    if s.integer:
        return rng.randint(int(s.lo), int(s.hi))
    lo = s.lo + 1e-3 if s.lo_open else s.lo
    return round(rng.uniform(lo, min(s.hi, lo + 2.0)), 4)


def test_the_spec_names_the_parameters_that_move_a_joint():
    from ebert_control import params

    moving = params.moving("controller")
    assert set(moving) == set(TUNABLE) - {"input_timeout"}
    assert moving["posture"].at_rest and not moving["posture"].to
    assert moving["operating_mode"].to == ("excite", "step", "ramp")
    assert all(not m.at_rest for n, m in moving.items() if n not in ("posture", "operating_mode"))


def test_changes_that_move_a_joint_are_named_and_no_other_moves_one_from_rest(robot):
    """Seeded: 400 random changes (one to three parameters, valid values) in random states
    of the controller (at rest, exciting, ramping, stopping, holding on the way back). The
    refusal without a deadman comes exactly for the changes the rule above says move a
    joint, names the first such parameter, and a change let through from rest leaves the
    output at theta0 for the next 200 cycles whatever the input."""
    import copy
    import random

    from ebert_control.control.controller import deadman_refusal

    rng = random.Random(4)
    w = _w()
    seen = {"refused": 0, "passed": 0, "passed_from_rest": 0, "at_rest": 0}
    for draw in range(400):
        c = _controller(robot, w, theta_hat=0.08, velocity_limit=2.0, stop_rate=1.0)
        op = rng.choice(["hold", "excite", "ramp", "excite_then_stop", "posture_hold"])
        if op == "posture_hold":
            c.set(posture="stepping")                    # holding, on the way to the other theta0
        elif op != "hold":
            c.set(operating_mode="excite" if op == "excite_then_stop" else op)
        for _ in range(rng.randint(0, 120)):
            c.update(rng.gauss(0, 0.2), 0.0)
        if op == "excite_then_stop":
            c.set(operating_mode="stop")
            for _ in range(rng.randint(0, 400)):
                c.update(0.0, 0.0)
        at_rest = c.at_rest
        seen["at_rest"] += at_rest
        names = rng.sample(TUNABLE, rng.randint(1, 3))
        changes = {n: _random_value(rng, n) for n in names}
        refusal = deadman_refusal(changes, c.params, at_rest)
        expected = [n for n in changes if _needs_deadman(n, changes[n], getattr(c.params, n), at_rest)]
        if expected:
            assert refusal is not None and refusal.startswith(f"{expected[0]}: "), (draw, changes, refusal)
            seen["refused"] += 1
            continue
        assert refusal is None, (draw, changes, refusal)
        seen["passed"] += 1
        if not at_rest:
            continue
        trial = copy.deepcopy(c)
        try:
            trial.set(**changes)
        except ValueError:
            continue                                     # refused for another reason: nothing applied
        seen["passed_from_rest"] += 1
        theta0 = trial.theta0[trial.params.posture]
        for _ in range(200):
            out = trial.update(rng.gauss(0, 0.3), rng.gauss(0, 0.1))
            assert out.theta.tolist() == theta0.tolist(), (draw, changes)
    assert min(seen.values()) >= 20, seen
