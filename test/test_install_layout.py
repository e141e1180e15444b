"""The colcon install tree has what `ros2 run` needs; the venv has the console scripts."""
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
INSTALL = REPO / "install"
# Console scripts per package (each issue adds its own): the product's, and the test bench's.
EXECUTABLES = {
    "ebert_control": ["ebert-modes", "ebert-up", "ebert-analyze", "ebert-sim", "ebert-bag", "hardware_bridge",
                      "sea_torque", "tau_z", "imu_fusion", "controller", "teleop", "joy_evdev", "recorder",
                      "state_publisher"],
    "ebert_emulation": ["ebert-bench"],
}

pytestmark = pytest.mark.skipif(not INSTALL.is_dir(), reason="workspace not built (run make setup)")


def test_ament_index_markers():
    for pkg in ("ebert_control", "ebert_emulation", "ebert_msgs", "ebert_bringup", "ebert_description", "tf2_msgs"):
        marker = INSTALL / pkg / "share" / "ament_index" / "resource_index" / "packages" / pkg
        assert marker.is_file(), marker
        assert (INSTALL / pkg / "share" / pkg / "package.xml").is_file()


@pytest.mark.parametrize("pkg", sorted(EXECUTABLES))
def test_executables_in_lib_package(pkg):
    lib = INSTALL / pkg / "lib" / pkg
    for name in EXECUTABLES[pkg]:
        path = lib / name
        assert path.is_file() and os.access(path, os.X_OK), path
        # what `ros2 run <pkg> <name>` would execute must run in this environment
        if name.startswith("ebert-"):          # tools answer --help; nodes are checked end to end elsewhere
            proc = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr
            assert proc.stdout.startswith("usage: " + name)


def test_config_installed_to_share():
    share = INSTALL / "ebert_control" / "share" / "ebert_control" / "config"
    for name in ("robot.yaml", "controller.yaml", "bridge.yaml", "modes.yaml", "fastdds_shm_only.xml",
                 "drives/ebert_sea_servo.eds"):
        assert (share / name).exists(), name


def test_generated_interfaces_installed():
    share = INSTALL / "ebert_msgs" / "share" / "ebert_msgs" / "msg"
    for name in ("ControlSignal", "ControllerState", "ModeProjection", "SeaPower"):
        assert (share / f"{name}.msg").is_file()
        assert (share / f"{name}.idl").is_file()


def test_console_scripts_in_venv():
    venv_bin = REPO / ".venv" / "bin"
    for name in (n for names in EXECUTABLES.values() for n in names):
        assert (venv_bin / name).is_file(), name


def test_colcon_install_exposes_the_transport_entry_points():
    """The transport table reads entry points: the colcon-built packages' own metadata (the
    egg-info ament_python installs, on the PYTHONPATH install/setup.bash sets) carries them,
    without the venv's pip-installed copies."""
    from importlib.metadata import distributions

    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if str(REPO) in p]
    if not paths:
        pytest.skip("install/setup.bash not sourced")
    found = {}
    for dist in distributions(path=paths):
        for ep in dist.entry_points:
            if ep.group == "ebert_control.transports":
                found[ep.name] = (dist.metadata["Name"].replace("-", "_"), ep.value)
    assert {name: pkg for name, (pkg, _) in found.items()} == {
        "can": "ebert_control", "ethercat": "ebert_control", "loopback": "ebert_emulation"}, found


def test_launch_files_installed_and_compile():
    import py_compile

    launch = INSTALL / "ebert_bringup" / "share" / "ebert_bringup" / "launch"
    names = sorted(p.name for p in launch.glob("*.launch.py"))
    assert names == ["fake.launch.py", "foxglove.launch.py", "record.launch.py", "robot.launch.py", "teleop.launch.py"]
    for p in launch.glob("*.launch.py"):
        py_compile.compile(str(p), doraise=True)
