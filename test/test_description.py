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
    assert urdf.verify(text, robot.__class__(**{**robot.__dict__, "sim_segment_mass": 0.03})) == []
    root = ET.fromstring(text)
    inertials = root.findall("link/inertial")
    assert len(inertials) == 1 + 8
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
