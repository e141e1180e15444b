"""ebert_description: the URDF generated from config/robot.yaml, its checked-in copy, and its
agreement with the description (tree, kinematics, inertia, sizes)."""
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from ebert_control.model import urdf
from ebert_control.model.kinematics import leg_fk
from ebert_control.robot import N_JOINTS

REPO = Path(__file__).resolve().parent.parent
CHECKED_IN = REPO / "ebert_description" / "urdf" / "ebert.urdf"
INSTALLED = REPO / "install" / "ebert_description" / "share" / "ebert_description" / "urdf" / "ebert.urdf"


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ebert_control.model.urdf", *args], capture_output=True, text=True,
                          timeout=60)


def test_checked_in_urdf_is_the_generators_output(robot):
    assert CHECKED_IN.read_text() == urdf.generate(robot), \
        f"regenerate: python -m ebert_control.model.urdf --output {CHECKED_IN.relative_to(REPO)}"
    assert _cli("--check", str(CHECKED_IN)).returncode == 0


@pytest.mark.skipif(not INSTALLED.exists(), reason="workspace not built (run make setup)")
def test_installed_urdf_is_the_generators_output(robot):
    assert INSTALLED.read_text() == urdf.generate(robot)


def test_urdf_agrees_with_the_description(robot):
    assert urdf.verify(CHECKED_IN.read_text(), robot, samples=200) == []


def test_tree_frames_and_geometry(robot):
    root = ET.fromstring(CHECKED_IN.read_text())
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert links["base_link"].find("inertial") is None                 # KDL refuses a root inertia
    assert joints["imu_fixed"].find("parent").get("link") == "base_link"
    assert joints["imu_fixed"].find("child").get("link") == "imu_link"
    box = links["trunk"].find("visual/geometry/box").get("size").split()
    assert [float(x) for x in box] == robot.visual["trunk_box"]
    for leg in ("fr", "fl", "hr", "hl"):
        assert [joints[f"{leg}_{j}"].get("type") for j in ("shoulder", "hip", "knee")] == ["revolute"] * 3
        for seg, length in (("thigh", robot.thigh), ("shank", robot.shank), ("shoulder_link", robot.hip_offset)):
            for tag in ("visual", "collision"):
                cyl = links[f"{leg}_{seg}"].find(f"{tag}/geometry/cylinder")
                assert float(cyl.get("length")) == length and float(cyl.get("radius")) == robot.visual["segment_radius"]
        sphere = links[f"{leg}_foot"].find("visual/geometry/sphere")
        assert float(sphere.get("radius")) == robot.visual["foot_radius"]


def test_every_inertial_is_physical(robot):
    text = urdf.generate(robot, segment_mass=0.03)      # with leg masses, as a simulator would
    assert urdf.verify(text, robot, segment_mass=0.03) == []
    assert urdf.verify(text, robot) != []               # 0.03 kg segments are not the default 0.02
    root = ET.fromstring(text)
    inertials = root.findall("link/inertial")
    assert len(inertials) == 1 + 12                     # the trunk; shoulder link, thigh, shank per leg
    for inertial in inertials:
        assert float(inertial.find("mass").get("value")) > 0
        i = inertial.find("inertia")
        ixx, iyy, izz = (float(i.get(k)) for k in ("ixx", "iyy", "izz"))
        assert min(ixx, iyy, izz) > 0 and ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy


def test_knee_conversion_by_forward_kinematics(robot):
    """URDF joint values from robot coordinates put the feet where the closed form does."""
    import pinocchio as pin

    model = pin.buildModelFromXML(CHECKED_IN.read_text())
    data = model.createData()
    idx = [model.joints[model.getJointId(n)].idx_q for n in robot.joint_names]
    rng = np.random.default_rng(7)
    for _ in range(100):
        q = rng.uniform(-1.0, 1.0, N_JOINTS)
        config = np.zeros(model.nq)
        config[idx] = urdf.to_urdf_joints(q)
        pin.framesForwardKinematics(model, data, config)
        feet = np.array([data.oMf[model.getFrameId(f"{leg}_foot")].translation for leg in ("fr", "fl", "hr", "hl")])
        closed = np.array([leg.shoulder for leg in robot.legs]) + leg_fk(robot, q)[0]
        np.testing.assert_allclose(feet, closed, atol=1e-12)
        np.testing.assert_allclose(urdf.from_urdf_joints(urdf.to_urdf_joints(q)), q, atol=1e-15)
        qd, tau = rng.normal(size=N_JOINTS), rng.normal(size=N_JOINTS)
        # the same power in both coordinates
        assert urdf.to_urdf_efforts(tau) @ urdf.to_urdf_joints(qd) == pytest.approx(tau @ qd, abs=1e-12)
    # the unconverted knee (relative to the trunk) would put the feet elsewhere
    q = np.zeros(N_JOINTS)
    q[1::3] = 0.5
    config = np.zeros(model.nq)
    config[idx] = q
    pin.framesForwardKinematics(model, data, config)
    foot = data.oMf[model.getFrameId("fr_foot")].translation
    assert np.abs(foot - (robot.legs[0].shoulder + leg_fk(robot, q)[0][0])).max() > 0.01


def _write_robot(tmp_path, change):
    data = yaml.safe_load((REPO / "config" / "robot.yaml").read_text())
    change(data)
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_urdf_that_does_not_match_the_description_is_caught(tmp_path):
    longer = _write_robot(tmp_path, lambda d: d["geometry"].update(thigh_length=0.13))
    proc = _cli("--robot", str(longer), "--check", str(CHECKED_IN))
    assert proc.returncode == 2
    assert str(CHECKED_IN) in proc.stderr and "fr_thigh" in proc.stderr and "0.13" in proc.stderr
    # a hand edit that keeps the sizes but moves a knee: caught by the kinematics
    edited = tmp_path / "edited.urdf"
    edited.write_text(CHECKED_IN.read_text().replace('<origin xyz="0 0 -0.12" rpy="0 -0.',
                                                     '<origin xyz="0.01 0 -0.12" rpy="0 -0.', 1))
    assert edited.read_text() != CHECKED_IN.read_text()
    proc = _cli("--check", str(edited))
    assert proc.returncode == 2 and "forward kinematics" in proc.stderr, proc.stderr
    # a description change the geometry check cannot see (the IMU mount) still fails the text comparison
    moved = _write_robot(tmp_path, lambda d: d.update(imu_mount={"xyz": [0.05, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}))
    proc = _cli("--robot", str(moved), "--check", str(CHECKED_IN))
    assert proc.returncode == 2 and "imu_link" in proc.stderr, proc.stderr


def test_root_inertia_refused(robot):
    text = CHECKED_IN.read_text().replace(
        '<link name="base_link"/>',
        '<link name="base_link"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>'
        '</inertial></link>')
    assert any("root link base_link has an inertia" in p for p in urdf.verify(text, robot))


@pytest.mark.parametrize("old, new, reported", [
    ('<child link="fr_thigh"/>', "", "joint fr_hip: no <child link=...>"),
    ('<axis xyz="0 1.0 0"/>', "<axis/>", "joint fr_hip axis None"),
    ('length="0.12"', "", "link fr_thigh: cylinder length None"),
])
def test_a_urdf_missing_an_element_is_reported_not_raised(robot, old, new, reported):
    text = CHECKED_IN.read_text()
    i = text.index('<joint name="fr_hip"') if "joint" in reported else text.index('<link name="fr_thigh"')
    j = text.index(old, i)
    edited = text[:j] + new + text[j + len(old):]
    problems = urdf.verify(edited, robot)
    assert any(reported in p for p in problems), problems


def test_transform_tree_names_a_joint_without_its_parent(robot):
    from ebert_control.model.tf_tree import TransformTree

    text = urdf.generate(robot)
    i = text.index('<joint name="fr_hip"')
    j = text.index("<parent ", i)
    edited = text[:j] + text[text.index("/>", j) + 2:]
    with pytest.raises(ValueError, match=r"URDF joint fr_hip: no <parent link=\.\.\.>"):
        TransformTree(edited)


def test_bad_description_exits_2(tmp_path):
    bad = _write_robot(tmp_path, lambda d: d["visual"].update(foot_radius=-1.0))
    proc = _cli("--robot", str(bad))
    assert proc.returncode == 2 and "visual.foot_radius" in proc.stderr and str(bad) in proc.stderr


def test_joint_limits_are_the_bridges_and_the_hardwares(robot):
    """Each joint's limits: the bridge's position limits (config/bridge.yaml) in the URDF's
    anatomical coordinates, the joint torque limit and the motors' velocity limit mapped the
    same way; every robot configuration the bridge allows is inside them, and the knee's box
    is the tightest (its ends are reached)."""
    from ebert_control import config

    lim = config.load("bridge").safety.position_limits
    joints = {j.get("name"): j.find("limit") for j in ET.fromstring(CHECKED_IN.read_text()).findall("joint")}
    want = {"shoulder": (lim.shoulder[0], lim.shoulder[1], robot.joint_max_torque, robot.motor_max_velocity),
            "hip": (lim.hip[0], lim.hip[1], 2 * robot.joint_max_torque, robot.motor_max_velocity),
            "knee": (lim.knee[0] - lim.hip[1], lim.knee[1] - lim.hip[0], robot.joint_max_torque,
                     2 * robot.motor_max_velocity)}
    assert want["knee"][:2] == (-2.8, 1.2) and want["hip"][:2] == (-0.6, 1.4)
    for name in robot.joint_names:
        got = tuple(float(joints[name].get(k)) for k in ("lower", "upper", "effort", "velocity"))
        assert got == pytest.approx(want[name.split("_", 1)[1]], abs=1e-12), name
    lo = np.tile([lim.shoulder[0], lim.hip[0], lim.knee[0]], 4)
    hi = np.tile([lim.shoulder[1], lim.hip[1], lim.knee[1]], 4)
    ulo = np.array([float(joints[n].get("lower")) for n in robot.joint_names])
    uhi = np.array([float(joints[n].get("upper")) for n in robot.joint_names])
    rng = np.random.default_rng(3)
    for q in rng.uniform(lo, hi, (500, 12)):
        u = urdf.to_urdf_joints(q)
        assert np.all(u >= ulo - 1e-12) and np.all(u <= uhi + 1e-12)
    corner = urdf.to_urdf_joints(np.tile([0.0, lim.hip[1], lim.knee[0]], 4))
    assert corner[2] == pytest.approx(ulo[2])                       # the knee's lower end is reached
    # torques and velocities: the anatomical hip torque and knee velocity at the robot's limits
    t = robot.joint_max_torque
    assert urdf.to_urdf_efforts(np.tile([t, t, t], 4))[1] == pytest.approx(float(joints["fr_hip"].get("effort")))


def _mujoco_from_urdf(text):
    """The URDF compiled by MuJoCo, its root given a free joint (MuJoCo welds a URDF's root)."""
    import mujoco

    spec = mujoco.MjSpec.from_string(text)
    spec.worldbody.first_body().add_freejoint()
    return spec.compile()


def test_urdf_in_pinocchio_and_mujoco_weighs_and_stands_as_the_project_model(robot):
    """The URDF loaded by Pinocchio and by MuJoCo has the project's MuJoCo model's total mass
    (trunk + 12 segments of 0.02 kg) and the same gravity load on every joint, and the
    standing equilibrium the project's simulation settles to is a static equilibrium of the
    URDF (springs, gravity and foot forces balance); with the old massless legs it is not."""
    import mujoco
    import pinocchio as pin

    from ebert_control.model.kinematics import rot_rpy
    from ebert_control.robot import LEGS
    from ebert_control.sim.simulator import Simulation

    text = CHECKED_IN.read_text()
    sim = Simulation(robot, "standing", feet="pinned")          # the project's MuJoCo model, 0.02 kg segments
    sim.settle(5.0)
    pose, (q, qd) = sim.pose(), sim.joints()
    assert np.abs(qd).max() < 1e-3
    want_mass = robot.trunk_mass + 12 * urdf.SEGMENT_MASS
    assert sum(sim.model.body_mass) == pytest.approx(want_mass, abs=1e-12)
    mj = _mujoco_from_urdf(text)
    assert sum(mj.body_mass) == pytest.approx(want_mass, abs=1e-12)
    pmodel = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    pdata = pmodel.createData()
    assert pin.computeTotalMass(pmodel) == pytest.approx(want_mass, abs=1e-12)

    # the gravity load on each joint at the settled configuration: MuJoCo (project), MuJoCo (URDF), Pinocchio
    def mujoco_gravity(model, data):
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        return np.array([data.qfrc_bias[model.jnt_dofadr[model.joint(n).id]] for n in robot.joint_names])

    sim.data.qvel[:] = 0.0
    g_project = mujoco_gravity(sim.model, sim.data)
    d = mujoco.MjData(mj)
    d.qpos[:7] = sim.data.qpos[:7]
    for n in robot.joint_names:
        d.qpos[mj.jnt_qposadr[mj.joint(n).id]] = sim.data.qpos[sim.model.jnt_qposadr[sim.model.joint(n).id]]
    g_urdf = mujoco_gravity(mj, d)
    config = urdf.pinocchio_configuration(pmodel, pose[:3], rot_rpy(pose[3:]), q)
    g_pin = pin.computeGeneralizedGravity(pmodel, pdata, config)
    vidx = [pmodel.joints[pmodel.getJointId(n)].idx_v for n in robot.joint_names]
    np.testing.assert_allclose(g_urdf, g_project, atol=1e-9)
    np.testing.assert_allclose(g_pin[vidx], g_project, atol=1e-9)

    def imbalance(model, data):
        """Largest generalized force left when the springs' torques and the best foot forces
        (least squares) hold the URDF's weight at the settled configuration."""
        config = urdf.pinocchio_configuration(model, pose[:3], rot_rpy(pose[3:]), q)
        g = pin.computeGeneralizedGravity(model, data, config)
        pin.computeJointJacobians(model, data, config)
        pin.framesForwardKinematics(model, data, config)
        jac = np.vstack([pin.getFrameJacobian(model, data, model.getFrameId(f"{leg}_foot"),
                                              pin.LOCAL_WORLD_ALIGNED)[:3] for leg in LEGS])
        springs = np.zeros(model.nv)
        springs[[model.joints[model.getJointId(n)].idx_v for n in robot.joint_names]] = \
            urdf.to_urdf_efforts(sim.torques())
        f = np.linalg.lstsq(jac.T, g - springs, rcond=None)[0]
        return float(np.abs(g - springs - jac.T @ f).max())

    assert imbalance(pmodel, pdata) < 2e-3                                  # N m: settled to 1e-3 rad/s
    massless = pin.buildModelFromXML(urdf.generate(robot, segment_mass=0.0), pin.JointModelFreeFlyer())
    assert imbalance(massless, massless.createData()) > 0.03                # the legs' weight unaccounted
