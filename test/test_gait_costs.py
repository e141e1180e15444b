"""What a gait costs: the measures on constructed trajectories with known answers, and the
simulator's zero-order-hold work accounting closing the spring's energy balance."""
import numpy as np
import pytest

from ebert_control.analysis import gait
from ebert_control.sim.experiments import sea_work_rates


def test_positive_work_clips_each_joint_before_summing():
    t = np.arange(0.0, 2.0 + 1e-9, 0.001)
    # joint 0 gives 2 W for the first second and takes 2 W back in the second; joint 1 gives 1 W throughout
    p = np.stack([np.where(t < 1.0, 2.0, -2.0), np.ones_like(t)], axis=1)
    assert gait.positive_work(t, p) == pytest.approx(2.0 * 1.0 + 1.0 * 2.0, abs=5e-3)
    # clipped after summing, joint 0's return would have cancelled half of it: not what a motor does
    assert gait.positive_work(t, p.sum(axis=1)) == pytest.approx(3.0 + 0.0 * 1.0, abs=5e-3)


def test_cost_of_transport_known_value_and_no_forward_motion():
    # 10.791 J to carry 5.5 kg 0.2 m: m g d = 10.791 J, CoT 1
    assert gait.cost_of_transport(5.5 * 9.81 * 0.2, 5.5, 9.81, 0.2) == pytest.approx(1.0)
    assert gait.cost_of_transport(3.0, 5.5, 9.81, 0.4) == pytest.approx(3.0 / (5.5 * 9.81 * 0.4))
    assert gait.cost_of_transport(3.0, 5.5, 9.81, 0.0) is None
    assert gait.cost_of_transport(3.0, 5.5, 9.81, -0.1) is None


def _square_contact(t, freq, duty, phase=0.0):
    return ((t * freq + phase) % 1.0) < duty


def test_duty_factor_and_stride_of_a_constructed_gait():
    t = np.arange(0.0, 8.0, 0.001)
    c = np.stack([_square_contact(t, 2.0, 0.6), _square_contact(t, 2.0, 0.6, 0.5),
                  _square_contact(t, 2.5, 0.4), np.ones_like(t, dtype=bool)], axis=1)
    df = gait.duty_factor(c)
    assert df[0] == pytest.approx(0.6, abs=2e-3) and df[1] == pytest.approx(0.6, abs=2e-3)
    assert df[2] == pytest.approx(0.4, abs=2e-3) and df[3] == 1.0
    s = gait.stride(t, c[:, :2], forward_velocity=0.1)
    assert s["stride_frequency_hz"] == pytest.approx(2.0, rel=1e-3)
    assert s["stride_length_m"] == pytest.approx(0.05, rel=1e-3)
    assert s["touchdowns"] == [15, 16]         # the first foot starts on the ground: its first stance is no touchdown
    assert gait.stride(t, c[:, 3:], 0.1)["stride_frequency_hz"] is None      # a foot that never lifts


def test_a_bounce_shorter_than_min_flight_is_no_step():
    t = np.arange(0.0, 4.0, 0.001)
    c = _square_contact(t, 1.0, 0.5)
    bounce = (t % 1.0 > 0.1) & (t % 1.0 < 0.105)        # 5 ms in the air in the middle of each stance
    td = gait.touchdowns(t, c & ~bounce)
    assert np.allclose(td, [1.0, 2.0, 3.0], atol=2e-3)
    assert len(gait.touchdowns(t, c & ~bounce, min_flight=0.001)) == 3 + 4


def test_contacts_threshold():
    f = np.array([[0.0, 0.5, 1.5, 30.0]])
    assert gait.contacts(f).tolist() == [[False, False, True, True]]


def test_zero_order_hold_work_closes_the_spring_energy_balance():
    rng = np.random.default_rng(3)
    k = np.array([[13.1, -6.55], [-6.55, 6.55]])
    n, dt = 400, 1e-3
    theta = np.cumsum(rng.uniform(-5e-3, 5e-3, (n, 2)), axis=0)      # ramps at up to 5 rad/s
    q = np.cumsum(rng.normal(0, 2e-3, (n, 2)), axis=0)
    motor, link = sea_work_rates(theta, q, k, dt)
    # the motor jumps to theta[i + 1] at sample i while the link is at q[i], then the link moves to q[i + 1]
    def energy(th, qq):
        return 0.5 * (th - qq) @ k @ (th - qq)
    spring_change = energy(theta[-1], q[-1]) - energy(theta[0], q[0])
    assert (motor.sum() - link.sum()) * dt == pytest.approx(spring_change, rel=1e-9, abs=1e-12)
    # the pairing of the backward difference with the torque after the jump does not close it
    tau = (theta - q) @ k.T
    thd = np.vstack([np.zeros((1, 2)), np.diff(theta, axis=0)]) / dt
    sample_motor = np.einsum("ij,ij->i", thd, tau)
    sample_link = np.einsum("ij,ij->i", np.vstack([np.diff(q, axis=0), np.zeros((1, 2))]) / dt, tau)
    assert abs((sample_motor.sum() - sample_link.sum()) * dt - spring_change) > 10 * abs(spring_change) * 1e-3
