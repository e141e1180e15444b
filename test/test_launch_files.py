"""Every launch file, checked statically (`launch` is not installable here): arguments read are
declared, executables exist in the install layout, parameters are declared by their node,
ebert-up's options are its own, referenced files exist, included files take what they get."""
import pytest

from ebert_control.cli import launch_check as LC

FILES = LC.launch_files()


def test_all_launch_files_are_checked():
    assert sorted(p.name for p in FILES) == ["description.launch.py", "fake.launch.py", "record.launch.py",
                                             "robot.launch.py", "teleop.launch.py"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_launch_file(path):
    assert LC.LaunchFile(path).problems() == []


@pytest.mark.parametrize("old,new,needle", [
    ('"--no-enable"', '"--no-enabled"', "ebert-up does not accept --no-enabled"),
    ('a["posture"]}', 'a["postur"]}', "reads launch argument 'postur', which it does not declare"),
    ('node("sea_torque")', 'node("sea_torqe")', "Node 'sea_torqe': no such executable"),
    ('{"mode": mode, "posture": a["posture"]}', '{"mode": mode, "postur": a["posture"]}',
     "Node 'tau_z': parameter 'postur' is not one it declares"),
    ('"description.launch.py"', '"descriptio.launch.py"',
     "ebert_description/launch/descriptio.launch.py: no such file"),
    ('ebert_up = PathJoinSubstitution([FindPackagePrefix("ebert_control"), "lib", "ebert_control", "ebert-up"])',
     'ebert_up = "ebert-up"', "a bare name is not on PATH"),
    ('launch_arguments={"namespace": a["namespace"],', 'launch_arguments={"namespac": a["namespace"],',
     "passes 'namespac' to description.launch.py, which does not declare it"),
])
def test_a_broken_launch_file_is_caught(tmp_path, old, new, needle):
    source = LC.REPO / "ebert_bringup" / "launch" / "robot.launch.py"
    text = source.read_text()
    assert old in text
    broken = tmp_path / "ebert_bringup" / "launch" / "robot.launch.py"
    broken.parent.mkdir(parents=True)
    broken.write_text(text.replace(old, new, 1))
    (tmp_path / "ebert_bringup" / "package.xml").write_text((LC.REPO / "ebert_bringup" / "package.xml").read_text())
    lf = LC.LaunchFile(broken)
    lf.package = "ebert_bringup"
    problems = lf.problems()
    assert any(needle in p for p in problems), problems
