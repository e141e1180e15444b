"""Robot description: joint order, springs, derived joint zeros, kinematics, URDF/Pinocchio."""
import numpy as np
import pytest

from ebert_control import robot as R
from ebert_control.model import urdf
from ebert_control.model.conservative import PinnedTrunkModel, standing_footprint
from ebert_control.model.kinematics import leg_fk, leg_ik, rot_rpy


def test_canonical_joint_order():
    assert R.JOINT_NAMES[:4] == ("fr_shoulder", "fr_hip", "fr_knee", "fl_shoulder")
    assert R.JOINT_NAMES[-1] == "hl_knee" and len(R.JOINT_NAMES) == 12


def test_reorder_b_step_order():
    # The published table writes b_step in [HL, FL, FR, HR]: the trot pattern [1, 0, 1, 0] pairs HL with FR.
    assert R.reorder([1, 0, 1, 0], R.B_STEP_ORDER) == [1, 0, 0, 1]       # canonical [FR, FL, HR, HL]
    assert R.reorder([0, 0, 1, 1], R.B_STEP_ORDER) == [1, 0, 1, 0]       # pace: right pair


def test_stiffness_matrix(robot):
    k = robot.stiffness()
    assert k.shape == (12, 12)
    np.testing.assert_allclose(k[0:3, 0:3], [[13.0, 0, 0], [0, 13.1, -6.55], [0, -6.55, 6.55]])
    assert np.count_nonzero(k[0:3, 3:]) == 0
    # the coupled block is a 6.55 spring on the anatomical hip and one on the anatomical knee
    hip, knee = 6.55, 6.55
    t = np.array([[1.0, 0.0], [-1.0, 1.0]])     # (thigh, shank) -> (hip, knee) anatomical
    np.testing.assert_allclose(t.T @ np.diag([hip, knee]) @ t, k[1:3, 1:3], atol=0.06)


def test_standing_fact_defines_joint_zeros(robot):
    # Level trunk at the standing height, theta = q = theta0: every foot under its hip axis at z = 0.
    q0 = robot.theta0("standing")
    r, _ = leg_fk(robot, q0)
    feet = np.array([leg.shoulder for leg in robot.legs]) + r + [0, 0, robot.standing_height]
    np.testing.assert_allclose(feet, standing_footprint(robot), atol=1e-12)
    np.testing.assert_allclose(standing_footprint(robot)[:, :2], [[0.165, -0.09], [0.165, 0.09],
                                                                 [-0.165, -0.09], [-0.165, 0.09]])
    # knees bend backward: the knee is behind the hip-foot line
    a = q0[1] + robot.zero_offset[1]
    assert -robot.thigh * np.sin(a) < 0


def test_shoulder_sign_is_adduction_on_both_sides(robot):
    q = robot.theta0("standing")
    q[[0, 3]] = 0.1                          # fr and fl shoulders +0.1 rad
    r, _ = leg_fk(robot, q)
    assert r[0, 1] > 0 and r[1, 1] < 0       # both feet move toward the midline


def test_ik_inverts_fk_and_jacobian(robot):
    rng = np.random.default_rng(1)
    q = robot.theta0("stepping") + 0.2 * rng.standard_normal(12)
    r, jac = leg_fk(robot, q)
    np.testing.assert_allclose(leg_ik(robot, r).reshape(12), q, atol=1e-12)
    h = 1e-6
    for k in range(3):
        dq = np.zeros((4, 3))
        dq[:, k] = h
        num = (leg_fk(robot, q + dq.reshape(12))[0] - leg_fk(robot, q - dq.reshape(12))[0]) / (2 * h)
        np.testing.assert_allclose(jac[:, :, k], num, atol=1e-9)


def test_ik_refuses_unreachable_foot(robot):
    with pytest.raises(ValueError, match="out of reach"):
        leg_ik(robot, np.tile([0.0, 0.0, -0.5], (4, 1)))


def test_pinocchio_model_matches_analytic_kinematics(robot):
    import pinocchio as pin

    model, data = urdf.pinocchio_model(robot)
    assert model.nq == 19 and model.nv == 18
    trunk = PinnedTrunkModel.for_posture(robot, "stepping")
    x = np.array([0.01, -0.02, 0.19, 0.05, -0.04, 0.1])
    config = urdf.pinocchio_configuration(model, x[:3], rot_rpy(x[3:]), trunk.joints(x))
    pin.framesForwardKinematics(model, data, config)
    for leg, foot in zip(R.LEGS, trunk.feet, strict=True):
        np.testing.assert_allclose(data.oMf[model.getFrameId(f"{leg}_foot")].translation, foot, atol=1e-12)
    # trunk inertia carried over: total mass, COM
    assert pin.computeTotalMass(model) == pytest.approx(robot.trunk_mass)
