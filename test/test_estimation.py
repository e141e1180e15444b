"""SEA torques, the tau_z projection, the attitude filter and leg odometry, on synthetic data."""
import numpy as np
import pytest

from ebert_control import config
from ebert_control.estimation.attitude import Mahony, quat_from_rpy, quat_to_matrix
from ebert_control.estimation.projection import ModeProjector, projector_from_modes
from ebert_control.estimation.sea import joint_torques, power_terms
from ebert_control.estimation.trunk_velocity import LegOdometry
from ebert_control.model.conservative import PinnedTrunkModel
from ebert_control.model.kinematics import body_rate_matrix, rot_rpy
from ebert_control.robot import N_JOINTS


def test_torques_by_hand_with_coupling(robot):
    theta = np.zeros(N_JOINTS)
    q = np.zeros(N_JOINTS)
    theta[0], q[0] = 0.1, 0.0          # fr shoulder: 13.0 * 0.1
    theta[1], q[1] = 0.2, 0.1          # fr hip   deflection 0.1
    theta[2], q[2] = -0.3, -0.25       # fr knee  deflection -0.05
    tau = joint_torques(robot.leg_stiffness(), theta, q)
    assert tau[0] == pytest.approx(1.3)
    assert tau[1] == pytest.approx(13.1 * 0.1 - 6.55 * -0.05)          # 1.6375
    assert tau[2] == pytest.approx(-6.55 * 0.1 + 6.55 * -0.05)         # -0.9825
    assert np.all(tau[3:] == 0)
    assert power_terms(np.ones(N_JOINTS), 2 * np.ones(N_JOINTS), tau) == pytest.approx((tau.sum(), 2 * tau.sum()))


def test_tau_z_for_a_known_w():
    w = np.zeros(N_JOINTS)
    w[1], w[4] = 3.0, 4.0                                    # ||w|| = 5
    tau_eq = np.full(N_JOINTS, 0.5)
    p = ModeProjector(w, np.array([0, 0, 1.0, 0, 0, 0]), tau_eq, np.ones(6))
    tau = tau_eq.copy()
    tau[1] += 1.0
    tau[4] += 2.0
    assert p.tau_z(tau) == pytest.approx((3 * 1 + 4 * 2) / 5)
    assert p.tau_z(tau_eq) == 0.0                            # zero at the static equilibrium
    assert p.xd_b(np.array([0, 0, 0.2, 0, 0, 0])) == pytest.approx(0.2)


def test_projector_from_the_modes_file(robot, standing):
    p = projector_from_modes(config.load("modes"), "standing", 4, robot)
    m = standing.modes[3]
    # a trunk velocity along the mode's own direction gives xd_b = its scaled length
    assert p.xd_b(0.1 * m.v) == pytest.approx(0.1, rel=1e-6)
    assert p.tau_z(standing.tau_eq) == pytest.approx(0.0, abs=1e-9)


def test_attitude_filter_converges_with_noise_and_bias():
    rng = np.random.default_rng(0)
    truth = quat_from_rpy(0.2, -0.15, 0.0)
    r = quat_to_matrix(truth)
    bias = np.array([0.02, -0.015, 0.01])                    # rad/s
    f = Mahony(kp=2.0, ki=1.0)
    dt = 0.001
    for _ in range(20000):                                    # 20 s at 1 kHz
        gyro = bias + rng.normal(0, 0.01, 3)
        accel = r.T @ np.array([0, 0, 9.81]) + rng.normal(0, 0.1, 3)
        f.update(gyro, accel, dt)
    est = quat_to_matrix(f.q)
    tilt_error = np.arccos(np.clip(est[2] @ r[2], -1, 1))   # angle between estimated and true "up"
    assert tilt_error < np.deg2rad(0.2)                       # bound: 0.2 degree of tilt after 20 s
    # the gyro bias is observable across gravity only: that part must be learned (to 3 mrad/s)
    up = r[2]
    e = f.bias - bias
    assert np.linalg.norm(e - (e @ up) * up) < 0.003


def test_kinematics_backends_agree(robot):
    rng = np.random.default_rng(2)
    a, p = LegOdometry(robot, "analytic"), LegOdometry(robot, "pinocchio")
    for _ in range(5):
        q = robot.theta0("stepping") + 0.2 * rng.standard_normal(N_JOINTS)
        fa, ja = a.feet_and_jacobians(q)
        fp, jp = p.feet_and_jacobians(q)
        np.testing.assert_allclose(fa, fp, atol=1e-12)
        np.testing.assert_allclose(ja, jp, atol=1e-12)


@pytest.mark.parametrize("backend", ["analytic", "pinocchio"])
def test_leg_odometry_matches_a_pinned_feet_motion(robot, backend):
    model = PinnedTrunkModel.for_posture(robot, "standing")
    x_eq = model.equilibrium()
    odo = LegOdometry(robot, backend)
    direction = np.array([0.01, 0.008, 0.006, 0.05, -0.04, 0.06])
    worst_v = worst_w = 0.0
    for t in np.linspace(0, 0.5, 26):
        x = x_eq + np.sin(2 * np.pi * 2 * t) * direction
        xd = 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * t) * direction
        q = model.joints(x)
        qd = model.ik_jacobian(x, q) @ xd
        rot = rot_rpy(x[3:])
        v_true = rot.T @ xd[:3]                             # trunk origin velocity in base_link
        w_true = body_rate_matrix(x[3:]) @ xd[3:]
        v, w = odo.twist(q, qd)                              # legs only
        worst_v = max(worst_v, np.abs(v - v_true).max())
        worst_w = max(worst_w, np.abs(w - w_true).max())
        v2, _ = odo.twist(q, qd, omega=w_true)               # with the gyro's omega
        assert np.abs(v2 - v_true).max() < 1e-9
    assert worst_v < 1e-9 and worst_w < 1e-9                 # bound: exact kinematics, 1e-9 m/s, rad/s


def _level_samples(rng, n, bias=(0.01, -0.01, 0.005)):
    for _ in range(n):
        yield np.array(bias) + rng.normal(0, 0.01, 3), np.array([0, 0, 9.81]) + rng.normal(0, 0.1, 3)


def test_one_nan_gyro_sample_is_skipped_and_the_filter_goes_on():
    rng = np.random.default_rng(4)
    f = Mahony(q0=quat_from_rpy(0.1, 0.0, 0.0))
    for g, a in _level_samples(rng, 1000):
        f.update(g, a, 0.001)
    f.update([np.nan, 0.0, 0.0], [0.0, 0.0, 9.81], 0.001)
    assert f.skipped == 1 and np.all(np.isfinite(f.q)) and np.all(np.isfinite(f.bias))
    for g, a in _level_samples(rng, 3000):
        f.update(g, a, 0.001)
    assert np.degrees(np.arccos(min(1.0, quat_to_matrix(f.q)[2, 2]))) < 1.0       # level again


def test_attitude_state_stays_finite_over_random_bad_samples():
    """Seeded property test: 20 % of the samples bad (NaN, inf, 1e300, -1e9, a negative or a
    huge dt) in random places; the state stays finite and unit, each bad sample is counted,
    and the estimate ends as good as without them."""
    rng = np.random.default_rng(14)
    bad_values = [np.nan, np.inf, -np.inf, 1e300, -1e9]
    f, clean = Mahony(), Mahony()
    n_bad = 0
    for g, a in _level_samples(rng, 5000):
        clean.update(g, a, 0.001)
        if rng.random() < 0.2:
            g, a, dt = g.copy(), a.copy(), 0.001
            k = rng.integers(7)
            v = bad_values[rng.integers(len(bad_values))]
            if k < 3:
                g[k] = v
            elif k < 6:
                a[k - 3] = v
            else:
                dt = -0.001 if rng.random() < 0.5 else 5.0
            f.update(g, a, dt)
            n_bad += 1
        else:
            f.update(g, a, 0.001)
        assert np.all(np.isfinite(f.q)) and abs(np.linalg.norm(f.q) - 1) < 1e-9
    assert f.skipped == n_bad > 800
    assert abs(quat_to_matrix(f.q)[2, 2] - quat_to_matrix(clean.q)[2, 2]) < 1e-4


def test_leg_odometry_uses_only_the_feet_in_contact(robot):
    """Two legs pinned (the true motion), two swinging with arbitrary joint rates: the stance
    legs alone give the trunk velocity; all four do not."""
    model = PinnedTrunkModel.for_posture(robot, "stepping")
    x_eq = model.equilibrium()
    odo = LegOdometry(robot)
    rng = np.random.default_rng(8)
    direction = np.array([0.01, 0.008, 0.006, 0.05, -0.04, 0.06])
    for t in np.linspace(0, 0.5, 11):
        x = x_eq + np.sin(2 * np.pi * 2 * t) * direction
        xd = 2 * np.pi * 2 * np.cos(2 * np.pi * 2 * t) * direction
        q = model.joints(x)
        qd = model.ik_jacobian(x, q) @ xd
        swing = (1, 2)                                       # FL and HR lifted (a trot's pair)
        for leg in swing:
            qd[3 * leg:3 * leg + 3] += rng.normal(0, 2.0, 3)
        v_true = rot_rpy(x[3:]).T @ xd[:3]
        w_true = body_rate_matrix(x[3:]) @ xd[3:]
        stance = (True, False, False, True)
        v = odo.velocity(q.tolist(), qd.tolist(), w_true.tolist(), stance)
        assert np.abs(np.array(v) - v_true).max() < 1e-9
        v_all = odo.velocity(q.tolist(), qd.tolist(), w_true.tolist())
        assert np.abs(np.array(v_all) - v_true).max() > 1e-3


def test_imu_attitude_steps_the_filter_by_the_stamps_and_turns_the_rate_into_base_link():
    """ImuAttitude is Mahony stepped by the stamps' differences (0.001 s for the first, at
    most 0.02 s), its bias-corrected rate turned by the mounting rotation; a bad sample is
    SKIPPED and changes nothing, its stamp included."""
    from ebert_control.estimation.attitude import SKIPPED, TAKEN, ImuAttitude

    mount = rot_rpy([0.0, 0.0, np.pi / 2])
    att, ref = ImuAttitude(2.0, 1.0, mount), Mahony(2.0, 1.0)
    assert ImuAttitude(2.0, 1.0, np.eye(3)).mount is None
    rng = np.random.default_rng(8)
    stamps = [5_000_000, 6_000_000, 6_500_000, 6_500_000, 106_500_000, 107_000_000]
    last = None
    for stamp in stamps:
        g, a = rng.normal(0, 0.1, 3), np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.1, 3)
        dt = 0.001 if last is None else min(max((stamp - last) * 1e-9, 0.0), 0.02)
        assert att.update(stamp, *g.tolist(), *a.tolist()) == TAKEN
        ref.update_scalar(*g.tolist(), *a.tolist(), dt)
        last = stamp
        assert att.filter.q_tuple == ref.q_tuple
        rate = np.array(g) - ref.bias
        np.testing.assert_allclose(att.rate, rate, rtol=0, atol=1e-15)
        np.testing.assert_allclose(att.omega, mount @ rate, rtol=0, atol=1e-12)
    before = (att.filter.q_tuple, att.omega)
    assert att.update(stamps[-1] + 1_000_000, np.nan, 0.0, 0.0, 0.0, 0.0, 9.81) == SKIPPED
    assert (att.filter.q_tuple, att.omega) == before
    att.update(stamps[-1] + 2_000_000, 0.0, 0.0, 0.0, 0.0, 0.0, 9.81)
    ref.update_scalar(0.0, 0.0, 0.0, 0.0, 0.0, 9.81, 0.002)            # from the last sample taken
    assert att.filter.q_tuple == ref.q_tuple


def test_body_twist_is_the_rotated_world_velocity():
    from ebert_control.estimation.attitude import body_twist

    rng = np.random.default_rng(9)
    for _ in range(5):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=6)
        np.testing.assert_allclose(body_twist(q.tolist(), v.tolist()),
                                   np.concatenate([quat_to_matrix(q).T @ v[:3], v[3:]]), rtol=0, atol=1e-12)
