"""The hardware_bridge node refuses a bridge.yaml with unusable safety values when it loads the
file: exit 2 naming the file, the key and the value, and no transport built, no bus opened
(the schema's refusals themselves: test_config.py)."""
import shutil
import subprocess
import sys

import pytest
import yaml

pytest.importorskip("rclpy")

from ebert_control import config

pytestmark = pytest.mark.ros_graph

CMD = [sys.executable, "-m", "ebert_control.nodes.hardware_bridge"]

# (key path in bridge.yaml, value, the dotted key and the value as the refusal names them)
BAD = [
    (("safety", "position_limits", "hip"), [1.4, -0.6], "safety.position_limits.hip", "[1.4, -0.6]"),
    (("safety", "position_limits", "knee"), [0.3, 0.3], "safety.position_limits.knee", "[0.3, 0.3]"),
    (("safety", "deflection_limit"), 0.0, "safety.deflection_limit", "value 0.0"),
    (("safety", "disable_timeout"), 0.01, "safety.disable_timeout", "value 0.01 s"),
]


def _config_copy(tmp_path, key_path, value):
    """A copy of config/ whose bridge.yaml has `value` at `key_path`; returns its bridge.yaml."""
    directory = tmp_path / "config"
    shutil.copytree(config.config_dir(), directory)
    path = directory / "bridge.yaml"
    data = yaml.safe_load(path.read_text())
    node = data
    for k in key_path[:-1]:
        node = node[k]
    node[key_path[-1]] = value
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("key_path,value,key,shown", BAD, ids=[b[2] for b in BAD])
def test_node_refuses_before_building_any_transport(tmp_path, monkeypatch, capsys, key_path, value, key, shown):
    from ebert_control.nodes import hardware_bridge

    built = []

    def build_bridge(*args, **kwargs):
        built.append(args)
        raise OSError("test: no transport may be built")

    monkeypatch.setattr(hardware_bridge, "build_bridge", build_bridge)
    path = _config_copy(tmp_path, key_path, value)
    monkeypatch.setenv("EBERT_CONFIG_DIR", str(path.parent))
    status = hardware_bridge.main(["hardware_bridge"])
    err = capsys.readouterr().err
    assert status == 2, err
    assert built == [], err
    assert f"{path}: key '{key}': " in err and shown in err, err
    assert "bridge up" not in err and "configure refused" not in err


def test_node_process_refuses_before_opening_a_bus(tmp_path):
    """On the CAN transport (bridge.yaml's virtual interface, no drive on it) an opened bus
    would end in 'no SDO response': the refusal of the file comes first."""
    path = _config_copy(tmp_path, ("safety", "deflection_limit"), 0.0)
    proc = subprocess.run(CMD + ["--ros-args", "-p", "transport:=can", "-p", f"bridge_config:={path}"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"{path}: key 'safety.deflection_limit': value 0.0 is not above the minimum 0.0 N m" in proc.stderr, \
        proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "SDO" not in proc.stderr and "bridge up" not in proc.stderr
