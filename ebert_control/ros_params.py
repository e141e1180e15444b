"""Standard ROS parameter files (`--ros-args --params-file FILE`, `ros__parameters`), checked
strictly before a node uses them (ROS-free: yaml and the schema).

A file maps node names to `ros__parameters`:

    controller:                 # or /controller, /<namespace>/controller, /** (every node)
      ros__parameters:
        velocity_limit: 1.5
        qos_overrides:          # nested mappings are dotted names (qos_overrides./x.subscription.depth)
          ...

`config/ros/<node>.yaml` are the defaults: every parameter of each node whose default is a
constant, with that default (a test keeps them equal to what the nodes declare). What is
refused, each with the file, the node, the key and the reason (exit 2 before the node does
anything): a file that is not such a mapping; a node that is not one of the stack's; a key
that node does not declare; a value of another type than the default's (an integer where
a float is expected is refused, as rclpy refuses it); a number outside its range. The
robot description stays in config/robot.yaml, as a URDF stays outside parameter files.
"""
from __future__ import annotations

import math
from pathlib import Path

import yaml

from .config import MODES, POSTURES, PROFILES, VELOCITY_LIMIT_MAX, config_dir
from .schema import Bool, ConfigError, List, Num, Str

NODES = ("hardware_bridge", "sea_torque", "imu_fusion", "tau_z", "controller", "teleop", "joy_evdev", "recorder",
         "state_publisher")
WILDCARD = "/**"
# every node declares these (rclpy or nodes/streams.py and nodes/affinity.py)
COMMON = ("use_sim_time", "cpu_affinity", "use_intra_process_comms", "start_type_description_service")
QOS_PREFIX = "qos_overrides."

_AGE = Num(0.0001, 1.0, unit="s")
# ranges of the parameters that have one; (node, key) before key
RANGES = {
    "max_age": _AGE,
    "velocity_limit": Num(0.0, VELOCITY_LIMIT_MAX, unit="rad/s"),
    "mode": Num(min(MODES), max(MODES), integer=True),
    "posture": Str(POSTURES),
    "profile": Str(PROFILES),
    "operating_mode": Str(("hold", "excite", "step", "ramp", "stop")),
    "theta_hat": Num(0.0, 1.0, unit="rad"),
    "eps_tau": Num(0.0, 5.0, unit="N m"),
    "ramp_time": Num(0.0, 600.0, unit="s"),
    "stop_rate": Num(0.01, VELOCITY_LIMIT_MAX, unit="rad/s"),
    "input_timeout": Num(0.001, 10.0, unit="s"),
    "tau_eq": Str(("model", "measured")),
    "injection": Str(("linear", "nnm")),
    "projection": Str(("linear", "nnm")),
    "tau_eq_settle": Num(0.01, 10.0, unit="s"),
    "joy_timeout": Num(0.01, 10.0, unit="s"),
    "request_timeout": Num(0.01, 10.0, unit="s"),
    "retry_period": Num(0.001, 10.0, unit="s"),
    "kp": Num(0.0, 100.0, unit="1/s"),
    "ki": Num(0.0, 100.0, unit="1/s^2"),
    "tilt_stddev": Num(0.0, 3.2, unit="rad"),
    "yaw_stddev": Num(0.0, 10.0, unit="rad"),
    "gyro_stddev": Num(0.0, 10.0, unit="rad/s"),
    "accel_stddev": Num(0.0, 100.0, unit="m/s^2"),
    "transport": Str(("", "loopback", "can", "ethercat")),
    "plant": Str(("", "rigid", "sim")),
    "split_size_mb": Num(0.0, 1e6, unit="MB"),
    "split_duration_s": Num(0.0, 1e6, unit="s"),
    "flush_period_s": Num(0.001, 60.0, unit="s"),
    "thread_priority": Num(0, 99, integer=True),
    "deadzone": Num(0.0, 0.99),
    "cpu_affinity": List(Num(0, 1023, integer=True)),
    ("joy_evdev", "rate"): Num(1.0, 1000.0, unit="Hz"),
    ("state_publisher", "rate"): Num(1.0, 1000.0, unit="Hz"),
    "joy_layout": Str(("joy_node", "game_controller_node")),
    ("joy_evdev", "layout"): Str(("joy_node", "game_controller_node")),
}


def _node_error(source: str, section: str, reason: str) -> ConfigError:
    exc = ConfigError(source, section, reason)
    exc.args = (f"{source}: node '{section}': {reason}",)
    return exc


def defaults_dir() -> Path:
    return config_dir() / "ros"


def _type_name(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        kinds = {_type_name(x) for x in v}
        return f"{kinds.pop()} array" if len(kinds) == 1 else ("empty array" if not v else "mixed array")
    return type(v).__name__


def _flatten(d: dict, prefix: str, out: dict, source: str, node: str) -> None:
    for k, v in d.items():
        if not isinstance(k, str):
            raise ConfigError(f"{source}: node '{node}'", f"{prefix}{k}", "parameter names are strings")
        if isinstance(v, dict):
            _flatten(v, f"{prefix}{k}.", out, source, node)
        else:
            out[prefix + k] = v


def node_of(section: str) -> str:
    """The node a section names: 'controller', '/controller', '/ns/controller' -> 'controller'."""
    return section if section == WILDCARD else section.rstrip("/").rsplit("/", 1)[-1]


def read(path) -> dict:
    """{section: {dotted key: value}} of a parameter file, its structure and nodes checked."""
    source = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(source, "", f"cannot read the parameter file: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(source, "", f"not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise ConfigError(source, "", "expected a mapping of node names to ros__parameters")
    out = {}
    for section, body in data.items():
        node = node_of(str(section))
        if node != WILDCARD and node not in NODES:
            raise _node_error(source, str(section), f"unknown node (the stack's nodes: {', '.join(NODES)}; or /**)")
        if not isinstance(body, dict) or set(body) != {"ros__parameters"} or not isinstance(body["ros__parameters"], dict):
            raise _node_error(source, str(section), "expected exactly one key, ros__parameters, holding a mapping")
        params: dict = {}
        _flatten(body["ros__parameters"], "", params, source, str(section))
        out[str(section)] = params
    return out


def defaults(node: str) -> dict:
    """config/ros/<node>.yaml's parameters for that node ({} when the file is absent)."""
    path = defaults_dir() / f"{node}.yaml"
    if not path.is_file():
        return {}
    return read(path).get(node, {})


def check_values(source: str, section: str, params: dict) -> None:
    """Types (against config/ros's default) and ranges of one section's values."""
    node = node_of(section)
    known = defaults(node) if node != WILDCARD else {}
    where = f"{source}: node '{section}'"
    for key, value in params.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(where, key, f"expected a finite number, got {value!r}")
        if key in known and _type_name(value) != _type_name(known[key]) and not (
                isinstance(known[key], list) and isinstance(value, list) and not known[key]):
            raise ConfigError(where, key, f"expected a {_type_name(known[key])} (the default is {known[key]!r}), "
                                          f"got {_type_name(value)} {value!r}")
        spec = RANGES.get((node, key), RANGES.get(key))
        if spec is not None:
            spec.check(value, key, where)


def files_from_args(argv) -> list[str]:
    """The --params-file arguments inside --ros-args ... [--] groups of a command line."""
    files, inside, i = [], False, 0
    argv = list(argv or [])
    while i < len(argv):
        a = argv[i]
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a == "--params-file" and i + 1 < len(argv):
            files.append(argv[i + 1])
            i += 1
        i += 1
    return files


class ParameterFiles:
    """The parameter files of one node process, read and checked before the node exists."""

    def __init__(self, paths):
        self.files = [(str(p), read(p)) for p in paths]
        for source, sections in self.files:
            for section, params in sections.items():
                check_values(source, section, params)

    def sections_for(self, node_name: str, namespace: str = "/"):
        """(file, section, params) addressing this node explicitly (its name, /name, /ns/name)."""
        full = (namespace.rstrip("/") + "/" + node_name) if namespace else "/" + node_name
        for source, sections in self.files:
            for section, params in sections.items():
                if section in (node_name, "/" + node_name, full):
                    yield source, section, params

    def source_of(self, key: str) -> str:
        """Which file sets `key` (the last one does), for error messages."""
        found = ""
        for source, sections in self.files:
            for section, params in sections.items():
                if key in params:
                    found = f"{source}: node '{section}'"
        return found

    def check_declared(self, node_name: str, namespace: str, declared) -> None:
        """Every key addressed to this node by name is one it declares."""
        declared = set(declared)
        for source, section, params in self.sections_for(node_name, namespace):
            for key in params:
                if key not in declared:
                    own = sorted(k for k in declared - set(COMMON) if not k.startswith(QOS_PREFIX))
                    raise ConfigError(f"{source}: node '{section}'", key,
                                      f"unknown parameter (declared: {', '.join(own)}; the common ones; "
                                      f"qos_overrides of its subscriptions)")
