"""Standard ROS parameter files (`--ros-args --params-file FILE`, `ros__parameters`), checked
strictly before a node uses them (ROS-free: yaml and the parameter spec, params.py).

A file maps node names to `ros__parameters`:

    controller:                 # or /controller, /<namespace>/controller, /** (every node)
      ros__parameters:
        velocity_limit: 1.5
        qos_overrides:          # nested mappings are dotted names (qos_overrides./x.subscription.depth)
          ...

`config/ros/<node>.yaml` are the defaults: every parameter of each node whose default is a
constant, with that default (written from params.py; a test keeps them equal). What is
refused, each with the file, the node, the key and the reason (exit 2 before the node does
anything): a file that is not such a mapping; a section of one of the stack's nodes that is
not exactly `ros__parameters`; a key that node does not declare; a value of another type
than the parameter's (an integer where a double is expected is refused, as rclpy refuses
it); a value outside its range or choices. A key under /** (or any wildcard section) is
checked against every node that has it. Sections for other nodes (a robot-wide file given
as `params_file:=`, with robot_state_publisher, joy_node, ...) are skipped, as ROS nodes skip sections that do not
name them; `ParameterFiles.ignored` lists them. Namespaces may nest as rcl allows
(`ebert: {controller: {ros__parameters: ...}}` is `ebert/controller`). The robot description
stays in config/robot.yaml, as a URDF stays outside parameter files.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from . import params as spec
from .config import config_dir
from .schema import ConfigError

NODES = tuple(spec.NODES)
WILDCARD = "/**"
# every node declares these (rclpy or nodes/streams.py and nodes/affinity.py)
COMMON = tuple(p.name for p in spec.COMMON)
QOS_PREFIX = "qos_overrides."


def _node_error(source: str, section: str, reason: str) -> ConfigError:
    exc = ConfigError(source, section, reason)
    exc.args = (f"{source}: node '{section}': {reason}",)
    return exc


def defaults_dir() -> Path:
    return config_dir() / "ros"


def _flatten(d: dict, prefix: str, out: dict, source: str, node: str) -> None:
    for k, v in d.items():
        if not isinstance(k, str):
            raise ConfigError(f"{source}: node '{node}'", f"{prefix}{k}", "parameter names are strings")
        if isinstance(v, dict):
            _flatten(v, f"{prefix}{k}.", out, source, node)
        else:
            out[prefix + k] = v


def node_of(section: str) -> str:
    """The node a section names: 'controller', '/controller', '/ns/controller' -> 'controller';
    a wildcard name ('/**', '/ns/*', '/*/**') -> WILDCARD."""
    leaf = section.rstrip("/").rsplit("/", 1)[-1]
    return WILDCARD if section == WILDCARD or "*" in leaf else leaf


def ours(section: str) -> bool:
    """A section one of the stack's nodes reads (its name, or a wildcard)."""
    node = node_of(section)
    return node == WILDCARD or node in NODES


def _sections(data: dict, prefix: str = ""):
    """(section name, body) of a file's top level, rcl's nested namespaces joined with '/':
    a mapping without ros__parameters whose values are mappings is a namespace."""
    for key, body in data.items():
        name = f"{prefix}/{key}" if prefix else str(key)
        if isinstance(body, dict) and body and "ros__parameters" not in body \
                and all(isinstance(v, dict) for v in body.values()) and not ours(name):
            yield from _sections(body, name)
        else:
            yield name, body


def read(path) -> dict:
    """{section: {dotted key: value}} of the stack's sections of a parameter file (other nodes'
    sections skipped), their structure checked."""
    source = str(path)
    data = _load(path)
    return _read_sections(source, data)[0]


def _read_sections(source: str, data: dict) -> tuple[dict, list]:
    """({section: params} of the stack's nodes, [sections of other nodes, skipped])."""
    out, ignored = {}, []
    for section, body in _sections(data):
        if not ours(section):
            ignored.append(section)
            continue
        if not isinstance(body, dict) or set(body) != {"ros__parameters"} \
                or not isinstance(body["ros__parameters"], dict):
            raise _node_error(source, section, "expected exactly one key, ros__parameters, holding a mapping")
        params: dict = {}
        _flatten(body["ros__parameters"], "", params, source, section)
        out[section] = params
    return out, ignored


def _load(path) -> dict:
    source = str(path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ConfigError(source, "", f"cannot read the parameter file: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(source, "", f"not valid YAML: {exc}") from None
    if not isinstance(data, dict) or not data:
        raise ConfigError(source, "", "expected a mapping of node names to ros__parameters")
    return data


def defaults(node: str) -> dict:
    """config/ros/<node>.yaml's parameters for that node ({} when the file is absent)."""
    path = defaults_dir() / f"{node}.yaml"
    if not path.is_file():
        return {}
    return read(path).get(node, {})


def _unknown_key(where: str, node: str, key: str) -> ConfigError:
    own = sorted(spec.NODES[node])
    return ConfigError(where, key, f"unknown parameter (declared: {', '.join(own)}; the common ones; "
                                   f"qos_overrides of its subscriptions)")


def check_values(source: str, section: str, params: dict) -> None:
    """Every key of one section known to its node (or, under /**, to none: then unchecked),
    its type and range or choices as params.py declares them."""
    node = node_of(section)
    where = f"{source}: node '{section}'"
    for key, value in params.items():
        if node == WILDCARD:
            for name in NODES:
                spec.check(name, key, value, where)
        elif spec.lookup(node, key) is None and not key.startswith(QOS_PREFIX):
            raise _unknown_key(where, node, key)
        else:
            spec.check(node, key, value, where)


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
        self.files, self.ignored = [], []          # ignored: (file, section) of other nodes
        for p in paths:
            sections, ignored = _read_sections(str(p), _load(p))
            self.files.append((str(p), sections))
            self.ignored += [(str(p), s) for s in ignored]
        for source, sections in self.files:
            for section, params in sections.items():
                check_values(source, section, params)

    def sections_for(self, node_name: str, namespace: str = "/"):
        """(file, section, params) addressing this node explicitly (its name, /name, /ns/name)."""
        full = (namespace.rstrip("/") + "/" + node_name) if namespace else "/" + node_name
        for source, sections in self.files:
            for section, params in sections.items():
                if section == node_name or "/" + section.lstrip("/") in ("/" + node_name, full):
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
