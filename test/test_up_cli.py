"""ebert-up's start-up choices: when the drives are enabled at start, and a start that
cannot reach its drives ends at once with status 2 and the reason."""
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
from ebert_control.cli.up import build_parser, effective_transport, enable_at_start


@pytest.mark.parametrize("argv, transport, expected", [
    ([], "loopback", True),                       # the fake: enabled, as make run needs
    (["--no-enable"], "loopback", False),
    ([], "can", False),                           # real drives: never because a launcher started
    ([], "ethercat", False),
    (["--enable"], "can", True),
])
def test_drives_enabled_at_start_only_on_the_fake_or_when_asked(argv, transport, expected):
    assert enable_at_start(build_parser().parse_args(argv), transport) is expected


def test_transport_defaults_to_bridge_yaml():
    assert effective_transport(build_parser().parse_args([])) == "loopback"
    assert effective_transport(build_parser().parse_args(["--transport", "can"])) == "can"


def run_up(*argv):
    return subprocess.run([sys.executable, "-m", "ebert_control.cli.up", *argv], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.ros_graph
def test_no_drive_answering_ends_the_start_with_the_reason():
    # bridge.yaml's CAN interface here is python-can's virtual bus: nothing answers the SDOs
    r = run_up("--transport", "can", "--duration", "2")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "ebert-up: hardware_bridge: can: drive fr_shoulder (node 1): SDO read 0x1000:00: No SDO response" \
        in r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.ros_graph
def test_excite_needs_the_drives_enabled():
    r = run_up("--no-enable", "--excite", "5")
    assert r.returncode == 2
    assert "--excite needs the drives enabled at start" in r.stderr


def test_controller_config_is_taken_before_the_parameter_files_are_checked(tmp_path):
    # --controller-config is resolved to a path, then a bad --params-file ends the start with
    # status 2 and its reason, before any node starts (no traceback on the way)
    controller_yaml = Path(__file__).resolve().parent.parent / "config" / "controller.yaml"
    r = run_up("--controller-config", str(controller_yaml), "--params-file", str(tmp_path / "missing.yaml"),
               "--duration", "1")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert f"ebert-up: {tmp_path / 'missing.yaml'}: top level: cannot read the parameter file" in r.stderr
