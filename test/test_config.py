"""The YAML loader refuses every kind of bad input with the file, the key and the reason."""
import copy
import subprocess
import sys

import pytest
import yaml

from ebert_control import config
from ebert_control.schema import ConfigError


def _write(tmp_path, kind, data, name=None):
    path = tmp_path / (name or f"{kind}.yaml")
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(params=["robot", "controller", "bridge", "modes", "modes_published"])
def kind(request):
    return request.param


def test_shipped_files_validate(kind):
    data = config.load(kind)
    assert isinstance(data, config.settings_type(kind)) and config.as_dict(data)


def _raw(kind):
    return yaml.safe_load((config.config_dir() / f"{kind}.yaml").read_text())


def test_unknown_key_refused(tmp_path):
    data = _raw("robot")
    data["geometry"]["thigh_lenght"] = 0.12
    path = _write(tmp_path, "robot", data)
    with pytest.raises(ConfigError) as exc:
        config.load("robot", path)
    assert exc.value.key == "geometry.thigh_lenght"
    assert "unknown key" in exc.value.reason
    assert str(path) in str(exc.value)


def test_missing_key_refused(tmp_path):
    data = _raw("bridge")
    del data["safety"]["command_timeout"]
    with pytest.raises(ConfigError) as exc:
        config.load("bridge", _write(tmp_path, "bridge", data))
    assert exc.value.key == "safety.command_timeout"
    assert exc.value.reason == "missing required key"


def test_wrong_type_refused(tmp_path):
    data = _raw("robot")
    data["trunk"]["mass"] = "heavy"
    with pytest.raises(ConfigError) as exc:
        config.load("robot", _write(tmp_path, "robot", data))
    assert exc.value.key == "trunk.mass"
    assert "expected a number" in exc.value.reason and "'heavy'" in exc.value.reason


def test_bool_is_not_a_number(tmp_path):
    data = _raw("robot")
    data["gravity"] = True
    with pytest.raises(ConfigError, match="gravity"):
        config.load("robot", _write(tmp_path, "robot", data))


def test_wrong_length_refused(tmp_path):
    data = _raw("robot")
    data["trunk"]["com"] = [0.0, 0.0]
    with pytest.raises(ConfigError) as exc:
        config.load("robot", _write(tmp_path, "robot", data))
    assert exc.value.key == "trunk.com" and "expected 3 entries" in exc.value.reason


@pytest.mark.parametrize("key_path,value,needle", [
    (("profiles", "sim", "excitation", 3, "velocity_limit"), 6.0, "above the maximum 5.0 rad/s"),
    (("profiles", "hardware", "locomotion", 1, "eps_tau"), -0.1, "below the minimum 0.0"),
    (("common", "ramp_time"), float("nan"), "finite"),
])
def test_out_of_range_refused(tmp_path, key_path, value, needle):
    data = _raw("controller")
    node = data
    for k in key_path[:-1]:
        node = node[k]
    node[key_path[-1]] = value
    with pytest.raises(ConfigError) as exc:
        config.load("controller", _write(tmp_path, "controller", data))
    assert exc.value.key == ".".join(str(k) for k in key_path)
    assert needle in exc.value.reason


def test_unknown_mode_refused(tmp_path):
    data = _raw("controller")
    data["profiles"]["sim"]["excitation"][7] = copy.deepcopy(data["profiles"]["sim"]["excitation"][1])
    with pytest.raises(ConfigError) as exc:
        config.load("controller", _write(tmp_path, "controller", data))
    assert exc.value.key == "profiles.sim.excitation.7"


def test_choice_refused(tmp_path):
    data = _raw("bridge")
    data["transport"] = "usb"
    with pytest.raises(ConfigError) as exc:
        config.load("bridge", _write(tmp_path, "bridge", data))
    assert exc.value.key == "transport" and "'usb' is not one of" in exc.value.reason


def test_invalid_yaml_and_empty_file(tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load("robot", bad)
    bad.write_text("")
    with pytest.raises(ConfigError, match="file is empty"):
        config.load("robot", bad)
    with pytest.raises(ConfigError, match="cannot read file"):
        config.load("robot", tmp_path / "missing.yaml")


def test_leg_order_must_be_canonical(tmp_path):
    from ebert_control import robot

    data = _raw("robot")
    data["legs"] = ["fl", "fr", "hr", "hl"]
    with pytest.raises(ConfigError, match="canonical order"):
        robot.load(_write(tmp_path, "robot", data))


def test_tool_given_bad_file_exits_nonzero(tmp_path):
    data = _raw("robot")
    data["springs"]["shoulder"] = -13.0
    path = _write(tmp_path, "robot", data)
    proc = subprocess.run([sys.executable, "-m", "ebert_control.cli.modes", "--robot", str(path),
                           "linear", "--no-write"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "springs.shoulder" in proc.stderr and "below the minimum" in proc.stderr
    assert proc.stdout == ""


def test_config_dir_env_override(tmp_path, monkeypatch):
    monkeypatch.setenv("EBERT_CONFIG_DIR", str(tmp_path / "nowhere"))
    with pytest.raises(ConfigError, match="EBERT_CONFIG_DIR"):
        config.config_dir()


# Every value the bridge's safety uses, refused by config.load("bridge"): (key path, value,
# the dotted key named, text of the reason). The bridge node loads the file before it opens a
# bus (test_bridge_config_refusals.py), so these are refusals before any hardware is touched.
BRIDGE_REFUSALS = [
    (("safety", "deflection_limit"), 0.0, "safety.deflection_limit",
     "value 0.0 is not above the minimum 0.0 N m (excluded)"),
    (("safety", "deflection_limit"), -1.0, "safety.deflection_limit", "value -1.0 is not above the minimum"),
    (("safety", "velocity_limit"), 0.0, "safety.velocity_limit", "value 0.0 is not above the minimum 0.0 rad/s"),
    (("safety", "velocity_limit"), 5.5, "safety.velocity_limit", "value 5.5 is above the maximum 5.0 rad/s"),
    (("safety", "command_timeout"), 0.0, "safety.command_timeout", "value 0.0 is below the minimum 0.001 s"),
    (("safety", "disable_timeout"), 0.02, "safety.disable_timeout",
     "value 0.02 s is not above safety.command_timeout (0.02 s)"),
    (("safety", "disable_timeout"), 0.01, "safety.disable_timeout",
     "value 0.01 s is not above safety.command_timeout (0.02 s)"),
    (("safety", "sensor_timeout"), 0.0, "safety.sensor_timeout", "value 0.0 is below the minimum 0.001 s"),
    (("safety", "safe_hold_time"), -0.1, "safety.safe_hold_time", "value -0.1 is below the minimum 0.0 s"),
    (("safety", "safe_hold_time"), 6.0, "safety.safe_hold_time", "value 6.0 is above the maximum 5.0 s"),
    (("safety", "position_limits", "hip"), [1.4, -0.6], "safety.position_limits.hip",
     "value [1.4, -0.6]: the lower limit [0] 1.4 rad is not below the upper limit [1] -0.6 rad"),
    (("safety", "position_limits", "knee"), [0.3, 0.3], "safety.position_limits.knee",
     "value [0.3, 0.3]: the lower limit [0] 0.3 rad is not below the upper limit [1] 0.3 rad"),
    (("safety", "position_limits", "shoulder"), [-4.0, 0.5], "safety.position_limits.shoulder[0]",
     "value -4.0 is below the minimum -3.2 rad"),
    (("safety", "position_limits", "shoulder"), [-0.5], "safety.position_limits.shoulder", "expected 2 entries"),
    (("rate_hz",), 0, "rate_hz", "value 0 is below the minimum 1.0 Hz"),
]


def _set(data, key_path, value):
    node = data
    for k in key_path[:-1]:
        node = node[k]
    node[key_path[-1]] = value


@pytest.mark.parametrize("key_path,value,key,reason", BRIDGE_REFUSALS,
                         ids=[f"{r[2]}={r[1]}" for r in BRIDGE_REFUSALS])
def test_bridge_safety_value_refused_naming_file_key_and_value(tmp_path, key_path, value, key, reason):
    data = _raw("bridge")
    _set(data, key_path, value)
    path = _write(tmp_path, "bridge", data)
    with pytest.raises(ConfigError) as exc:
        config.load("bridge", path)
    assert exc.value.key == key
    assert str(exc.value).startswith(f"{path}: key '{key}': ") and reason in exc.value.reason, str(exc.value)


def test_bridge_position_limits_of_positive_width_and_ordered_timeouts_load(tmp_path):
    data = _raw("bridge")
    _set(data, ("safety", "position_limits", "knee"), [-0.001, 0.0])
    _set(data, ("safety", "disable_timeout"), 0.021)
    _set(data, ("safety", "deflection_limit"), 0.001)
    _set(data, ("safety", "safe_hold_time"), 0.0)
    safety = config.load("bridge", _write(tmp_path, "bridge", data)).safety
    assert safety.position_limits.knee == (-0.001, 0.0)
    assert (safety.disable_timeout, safety.deflection_limit, safety.safe_hold_time) == (0.021, 0.001, 0.0)
