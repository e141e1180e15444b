"""The switching and stepping laws sample by sample, theta composition, parameter refusals."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.control.controller import Controller, OperatingMode, Params, table_values, validate
from ebert_control.control.laws import (
    B_STEP_METHOD,
    SteppingLaw,
    SwitchingLaw,
    SwitchState,
    b_step,
    compose,
    rate_limit,
    step_matrix,
)
from ebert_control.robot import N_JOINTS

EPS, HAT = 0.05, 0.1


def run_law(samples, law=None):
    law = law or SwitchingLaw(EPS, HAT)
    out = []
    for tau, xd in samples:
        out.append((law.update(tau, xd), law.state))
    return out, law


def reference(tau, xd):
    """The switching law of docs/method.md section 3, literally."""
    if tau < -EPS and xd < 0:
        return -HAT
    if tau > EPS and xd > 0:
        return HAT
    return 0.0


def test_no_firing_without_leaving_the_band():
    out, law = run_law([(0.0, 0.0), (0.03, 0.5), (-0.04, -0.5), (0.049, 1.0)])
    assert all(th == 0.0 and st is SwitchState.DISARMED for th, st in out)
    assert law.fired_count == 0


def test_arming_then_firing_at_the_turning_point():
    # displaced to the negative side (tau_z > 0) and still moving away (xd_b < 0): armed
    seq = [(0.02, -0.3), (0.06, -0.2), (0.09, -0.1), (0.10, -0.01), (0.10, 0.02), (0.08, 0.2), (0.04, 0.3)]
    out, law = run_law(seq)
    states = [st for _, st in out]
    assert states == [SwitchState.DISARMED, SwitchState.ARMED, SwitchState.ARMED, SwitchState.ARMED,
                      SwitchState.FIRED, SwitchState.FIRED, SwitchState.DISARMED]
    assert [th for th, _ in out] == [0, 0, 0, 0, HAT, HAT, 0]      # fires at the direction change
    assert law.fired_count == 1


def test_sign_rule_negative_side():
    out, _ = run_law([(-0.06, 0.2), (-0.09, 0.01), (-0.09, -0.01), (-0.02, -0.3)])
    assert [th for th, _ in out] == [0, 0, -HAT, 0]


def test_rearming_on_each_half_cycle():
    t = np.arange(0, 2.0, 0.001)
    tau = -0.3 * np.sin(2 * np.pi * 2 * t)            # spring torque opposes the displacement
    xd = np.cos(2 * np.pi * 2 * t)                    # velocity of the displacement sin(...)
    out, law = run_law(zip(tau, xd, strict=True))
    assert law.fired_count == 8                       # two pushes per cycle, 4 cycles
    theta = np.array([th for th, _ in out])
    assert np.all(np.sign(theta[theta != 0]) == np.sign(tau[theta != 0]))


def test_state_machine_equals_the_law():
    rng = np.random.default_rng(3)
    tau = np.cumsum(rng.normal(0, 0.02, 5000))
    xd = np.cumsum(rng.normal(0, 0.05, 5000))
    out, _ = run_law(zip(tau, xd, strict=True))
    assert [th for th, _ in out] == [reference(a, b) for a, b in zip(tau, xd, strict=True)]


def test_kick_held_until_tau_leaves_the_band():
    law = SwitchingLaw(EPS, HAT)
    law.kick()
    assert law.update(0.0, 0.0) == HAT and law.state is SwitchState.KICK
    assert law.update(0.04, 0.0) == HAT
    assert law.update(0.06, -0.1) == 0.0 and law.state is SwitchState.ARMED


# docs/method.md section 4, canonical order [FR, FL, HR, HL]
EXPECTED_BITS = {1: [1, 0, 1, 0], 6: [1, 0, 1, 0], 2: [1, 1, 0, 0], 5: [1, 1, 0, 0], 3: [1, 0, 0, 1],
                 4: [1, 1, 1, 1]}


@pytest.mark.parametrize("mode", [1, 2, 3, 4, 5, 6])
def test_stepping_bits_for_every_mode(mode):
    assert b_step(mode).astype(int).tolist() == EXPECTED_BITS[mode]
    law = SteppingLaw(mode, EPS, [0.1] * 8)
    assert law.update(0.0).tolist() == [False] * 4                 # nothing before the first crossing
    assert law.update(0.2).astype(int).tolist() == EXPECTED_BITS[mode]
    assert law.update(0.01).astype(int).tolist() == EXPECTED_BITS[mode]   # latched inside the band
    assert law.update(-0.2).astype(int).tolist() == [1 - b for b in EXPECTED_BITS[mode]]
    assert law.update(0.0).astype(int).tolist() == [1 - b for b in EXPECTED_BITS[mode]]


def test_method_table_is_in_hl_fl_fr_hr_order():
    assert B_STEP_METHOD[3] == (1, 0, 1, 0)                # trot: HL with FR


def test_step_matrix_and_theta_composition():
    step = [-0.25, -0.2, -0.30, -0.3, -0.07, -0.07, -0.13, -0.1]   # [FR, FL, HR, HL] x [hip, knee]
    m = step_matrix(step)
    assert m.shape == (4, 3) and np.all(m[:, 0] == 0)
    assert m[2].tolist() == [0.0, -0.07, -0.07]
    law = SteppingLaw(1, EPS, step)
    law.update(0.3)                                        # b_step M1: FR and HR step
    ts = law.theta_step()
    np.testing.assert_allclose(ts, [0, -0.25, -0.2, 0, 0, 0, 0, -0.07, -0.07, 0, 0, 0])
    theta0 = np.linspace(-0.5, 0.5, N_JOINTS)
    w = np.arange(1.0, 13.0)
    theta = compose(theta0, w, 0.05, ts)
    np.testing.assert_allclose(theta, theta0 + w / np.linalg.norm(w) * 0.05 + ts)


def test_rate_limit():
    np.testing.assert_allclose(rate_limit(np.ones(3), np.zeros(3), 2.0, 0.001), 0.002)


@pytest.mark.parametrize("name,value,needle", [
    ("velocity_limit", 5.5, "velocity_limit: value 5.5 is above the maximum 5.0 rad/s"),
    ("velocity_limit", 0.0, "velocity_limit: value 0.0 is not above the minimum 0.0 rad/s (excluded)"),
    ("mode", 7, "mode: value 7 is above the maximum 6"),
    ("operating_mode", "dance",
     "operating_mode: value 'dance' is not one of ['hold', 'excite', 'step', 'ramp', 'stop']"),
    ("theta_hat", float("nan"), "theta_hat: expected a finite number, got nan"),
    ("posture", "sitting", "posture: value 'sitting' is not one of ['standing', 'stepping']"),
    ("step", (0.1,) * 7, "step: expected 8 entries, got 7"),
    ("step", (0.1,) * 7 + (1.5,), "step[7]: value 1.5 is above the maximum 1.0 rad"),
    ("stop_rate", 0.005, "stop_rate: value 0.005 is below the minimum 0.01 rad/s"),
    ("eps_tau", "big", "expected float"),
    ("colour", 1, "unknown parameter"),
])
def test_parameter_refusals(name, value, needle):
    with pytest.raises(ValueError) as exc:
        validate(name, value)
    assert needle in str(exc.value)


def _controller(robot):
    modes = config.load("modes").postures
    w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.items()}
    return Controller(w, {p: robot.theta0(p) for p in robot.postures}, Params(), 0.001)


def test_controller_refusal_leaves_parameters_unchanged(robot):
    c = _controller(robot)
    before = c.params
    with pytest.raises(ValueError, match="velocity_limit"):
        c.set(theta_hat=0.2, velocity_limit=6.0)
    assert c.params == before
    with pytest.raises(ValueError, match="needs posture 'stepping'"):
        c.set(operating_mode="step")


def test_controller_modes(robot):
    c = _controller(robot)
    theta0 = robot.theta0("standing")
    out = c.update(0.0, 0.0)
    np.testing.assert_allclose(out.theta, theta0)
    c.set(operating_mode="excite", theta_hat=0.05)          # from rest: the kick along w
    for _ in range(100):
        out = c.update(0.0, 0.0)
    w = c.w / np.linalg.norm(c.w)
    np.testing.assert_allclose(out.theta, theta0 + 0.05 * w, atol=1e-9)   # reached at 1 rad/s within 100 ms
    out = c.update(0.0, 0.0, stale=True)
    assert out.hold_reason == "input stale"
    c.set(operating_mode="stop")
    for _ in range(400):
        out = c.update(0.0, 0.0)
    np.testing.assert_allclose(out.theta, theta0, atol=1e-12)
    assert c.op is OperatingMode.HOLD


def test_controller_ramp(robot):
    c = _controller(robot)
    c.set(operating_mode="ramp", theta_hat=0.1, ramp_time=1.0)
    hats = [c.update(0.0, 0.0).theta_hat_now for _ in range(1500)]
    assert hats[499] == pytest.approx(0.05, abs=1e-3) and hats[-1] == pytest.approx(0.1)


def test_table_values_follow_method_tables():
    cfg = config.load("controller")
    assert table_values(cfg, "sim", 4, False) == {"theta_hat": 0.1, "eps_tau": 0.05, "velocity_limit": 1.0}
    t = table_values(cfg, "hardware", 1, True)
    assert t["velocity_limit"] == 3.0 and t["step"] == (-0.07, -0.07, -0.15, -0.15, -0.07, -0.07, -0.25, -0.25)
    with pytest.raises(ValueError, match="no locomotion parameters for mode 2"):
        table_values(cfg, "hardware", 2, True)


def test_kick_survives_stale_input_until_inputs_arrive(robot):
    from ebert_control.control.laws import SwitchState

    c = _controller(robot)
    c.set(operating_mode="excite")
    c.update(0.0, 0.0, stale=True)                       # excite requested before the inputs flow
    assert c.switching.state is SwitchState.KICK
    assert c.update(0.0, 0.0).theta_z == c.params.theta_hat


def _literal_output(theta0, w_unit, theta_z, step, previous, rate, dt):
    """theta = rate_limit(theta0 + w_hat theta_z + theta_step), computed afresh."""
    target = theta0 + w_unit * theta_z
    if step is not None:
        target = target + step
    return rate_limit(target, previous, rate, dt)


def test_controller_output_equals_the_law_computed_afresh_every_cycle(robot):
    """The core keeps its targets and skips the rate limiter once a target is reached: over
    random inputs, operating modes and parameter changes every output must still equal the
    composed law rate-limited from the previous output, exactly."""
    modes = config.load("modes")
    w = {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.postures.items()}
    c = Controller(w, {p: robot.theta0(p) for p in robot.postures},
                   Params(mode=3, posture="stepping", theta_hat=0.02, eps_tau=0.05, velocity_limit=2.0), 0.001)
    rng = np.random.default_rng(11)
    prev = c.update(0.0, 0.0).theta.copy()
    held = 0
    plan = {0: {"operating_mode": "excite"}, 700: {"theta_hat": 0.03}, 1400: {"operating_mode": "step"},
            2100: {"step": (0.05, -0.1, 0.05, -0.1, -0.05, 0.1, -0.05, 0.1)}, 2800: {"velocity_limit": 4.0},
            3500: {"operating_mode": "stop"}}
    tau = xd = 0.0
    for k in range(4200):
        if k in plan:
            c.set(**plan[k])
        if k % 40 == 0:                                   # slow random signals: firings and held targets
            tau, xd = rng.normal(0, 0.2), rng.normal(0, 0.1)
        was_held = c._held is not None
        out = c.update(tau, xd)
        p = c.params
        step = c.stepping.theta_step() if c.op is OperatingMode.STEP else None
        if c.op in (OperatingMode.EXCITE, OperatingMode.STEP):
            expected = _literal_output(c.theta0[p.posture], c.w_unit, out.theta_z, step, prev, p.velocity_limit, c.dt)
        else:
            expected = rate_limit(c.theta0[p.posture], prev, p.stop_rate, c.dt)
        np.testing.assert_array_equal(out.theta, expected, err_msg=f"cycle {k}")
        held += was_held
        prev = out.theta.copy()
    assert 500 < held < 4000                            # the shortcut was taken, and not always
