"""Every node parameter of the stack, declared once (no ROS here).

Per node, each parameter has a name, a spec (schema.py's Num / Str / Bool / List: its type,
range or choices, unit), a default, a description and whether it is read-only. A default
read from config/ is named as such (`FromConfig`: the file and key; the node reads the value
there at start), so config/ stays the one source of the robot's and controller's values and
of their ranges, which the spec takes from the config schemas rather than repeating.

From this table come: the ROS parameter descriptors the nodes declare (nodes/parameters.py:
description with the unit, read_only, floating_point_range / integer_range, the choices of
a string in additional_constraints); the checks of --params-file YAML (ros_params.py); the
run-time checks of a parameter change (the same `check`); argparse choices of the CLIs that
offer the same values; config/ros/<node>.yaml (the constant defaults, `defaults_yaml`); and
the parameter tables of docs/interfaces.md (tools/param_tables.py).

Types follow ROS: a double parameter refuses an integer, an integer one a double, as rclpy
does; a bool is never a number.

`moves` says when a change of a parameter moves a joint (`Moves`); with deadman_required the
controller takes such a change only while the deadman is held (control/controller.py
`deadman_refusal` reads it from here).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from . import config
from .config import MODES, POSTURES, PROFILES, PROJECTIONS
from .schema import Bool, ConfigError, List, Map, Num, Spec, Str, Table


def _choices(spec: Spec) -> tuple[str, ...]:
    assert isinstance(spec, Str) and spec.choices is not None, spec
    return spec.choices


OPERATING_MODES = ("hold", "excite", "step", "ramp", "stop")   # control/controller.py's OperatingMode
INJECTIONS = ("linear", "nnm")
JOY_LAYOUTS = _choices(config.TELEOP_LAYOUT_SCHEMA.fields["driver"])   # config/teleop/<layout>.yaml
TRANSPORTS = _choices(config.BRIDGE_SCHEMA.fields["transport"])
PLANTS = _choices(config.BRIDGE_SCHEMA.fields["plant"])


@dataclass(frozen=True)
class FromConfig:
    """A default read at start from a config/ file (`kind`, as config.load takes it) at `key`
    (dotted; <profile> and <mode> stand for the node's selection)."""

    kind: str
    key: str

    def __str__(self) -> str:
        return f"config/{self.kind}.yaml {self.key}"


@dataclass(frozen=True)
class Moves:
    """When a change of a parameter moves a joint: a change (a value other than the one in
    force) to one of `to` (empty: to any value), from rest too (`at_rest`) or only while the
    controller is not at rest (HOLD with the output at theta0 is rest: what the parameter
    governs is not under way, and its value takes effect with the next motion, which itself
    needs the deadman). `what`: what it moves, for the refusal."""

    at_rest: bool = True
    to: tuple = ()
    what: str = ""

    def applies(self, value: Any, current: Any, at_rest: bool) -> bool:
        if value == current or (self.to and value not in self.to):
            return False
        return self.at_rest or not at_rest

    def text(self) -> str:
        """The condition, for the parameter tables."""
        to = f"to {' / '.join(self.to)}" if self.to else "any change"
        return to if self.at_rest else f"{to} unless at rest"


class _Unset:
    def __repr__(self) -> str:
        return "UNSET"


UNSET = _Unset()          # declared without a value (rclpy's Parameter.Type.<type>)


@dataclass(frozen=True)
class Param:
    name: str
    spec: Spec
    default: Any
    description: str
    read_only: bool = False
    moves: Moves | None = None           # when a change moves a joint (None: never)

    @property
    def type(self) -> str:
        return type_name(self.spec)

    @property
    def unit(self) -> str:
        spec = self.spec.item if isinstance(self.spec, List) else self.spec
        return getattr(spec, "unit", "")

    @property
    def from_config(self) -> bool:
        return isinstance(self.default, FromConfig)

    def range_text(self) -> str:
        """'[lo, hi]', '(lo, hi]', 'a | b', '8 values in [lo, hi]', or ''."""
        return range_text(self.spec)

    def text(self) -> str:
        """The one-line description: meaning, unit, range (the ROS descriptor's description)."""
        parts = [self.description]
        if self.unit:
            parts.append(self.unit)
        if self.range_text():
            parts.append(self.range_text())
        return "; ".join(parts)

    def check(self, value: Any, source: str = "", strict: bool = True) -> Any:
        """The value, normalised, or ConfigError(source, name, reason). strict: the ROS type
        exactly (an integer is not a double)."""
        if strict:
            got = value_type(value)
            want = self.type
            empty_ok = self.default is UNSET or self.default == []
            if got != want and not (want.endswith("array") and got == "empty array" and empty_ok):
                known = "" if self.from_config or self.default is UNSET else f" (the default is {self.default!r})"
                raise ConfigError(source, self.name, f"expected a {want}{known}, got {got} {value!r}")
        return self.spec.check(value, self.name, source)


def type_name(spec: Spec) -> str:
    """The ROS type of a spec: bool, integer, double, string, <item> array."""
    if isinstance(spec, Bool):
        return "bool"
    if isinstance(spec, Num):
        return "integer" if spec.integer else "double"
    if isinstance(spec, Str):
        return "string"
    if isinstance(spec, List) and not isinstance(spec.item, List):
        return type_name(spec.item) + " array"
    raise TypeError(f"no ROS parameter type for {spec!r}")


def value_type(v: Any) -> str:
    """The ROS type of a YAML / Python value."""
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        kinds = {value_type(x) for x in v}
        return f"{kinds.pop()} array" if len(kinds) == 1 else ("empty array" if not v else "mixed array")
    return type(v).__name__


def _g(x: float) -> str:
    return f"{x:g}".replace("e+0", "e").replace("e+", "e") if isinstance(x, float) else str(x)


def range_text(spec: Spec) -> str:
    if isinstance(spec, Num):
        if spec.lo is None and spec.hi is None:
            return ""
        lo = "(-inf" if spec.lo is None else ("(" if spec.lo_open else "[") + _g(spec.lo)
        hi = "inf)" if spec.hi is None else _g(spec.hi) + "]"
        return f"{lo}, {hi}"
    if isinstance(spec, Str) and spec.choices is not None:
        return " | ".join(repr(c) if c == "" else c for c in spec.choices)
    if isinstance(spec, List):
        inner = range_text(spec.item)
        n = f"{spec.length} values" if spec.length is not None else "values"
        return f"{n} in {inner}" if inner else (n if spec.length is not None else "")
    return ""


def _at(schema: Spec, path: str) -> Spec:
    """The spec at a dotted path of a config schema ('*' steps into a Table's values)."""
    spec = schema
    for part in path.split("."):
        if isinstance(spec, Table):
            spec = spec.value
            if part == "*":
                continue
        if isinstance(spec, Map):
            spec = spec.fields[part]
        else:
            raise KeyError(path)
    return spec


_CTRL = config.CONTROLLER_SCHEMA
_BRIDGE = config.BRIDGE_SCHEMA
_AGE = Num(0.0001, 1.0, unit="s")
_MODE = Num(min(MODES), max(MODES), integer=True)
_ROW = "profiles.*.excitation.*"
_STEP = _at(_CTRL, "profiles.*.locomotion.*.step")          # [FR, FL, HR, HL] x [hip, knee]


def _flat(spec: Spec) -> List:
    """A fixed-size list of fixed-size lists as one flat list (a ROS array parameter)."""
    assert isinstance(spec, List) and isinstance(spec.item, List) and spec.length and spec.item.length, spec
    return List(spec.item.item, length=spec.length * spec.item.length)


def _path(kind: str, read_only: bool = True) -> Param:
    return Param(f"{kind}_config", Str(), "", f"{kind} YAML ('' = config/{kind}.yaml)", read_only)


# what moves a joint (Moves): posture at once (theta0 is the posture's); operating_mode into a
# motion; what shapes a motion (amplitude, band, rates, steps, mode, profile, injection, the
# tau_eq offset) while one is under way; input_timeout never (it only decides when the
# controller holds); stop and hold are never refused
MOVES_POSTURE = Moves(what="theta0 is the posture's")
MOVES_INTO_MOTION = Moves(to=tuple(m for m in OPERATING_MODES if m not in ("hold", "stop")))
IN_MOTION = Moves(at_rest=False, what="it changes the motion under way")


def _table(name: str, description: str) -> Param:
    return Param(name, _at(_CTRL, f"{_ROW}.{name}"),
                 FromConfig("controller", f"profiles.<profile>.excitation|locomotion.<mode>.{name}"), description,
                 moves=IN_MOTION)


def _ctrl_common(name: str, description: str, read_only: bool = False, moves: Moves | None = None) -> Param:
    return Param(name, _at(_CTRL, f"common.{name}"), FromConfig("controller", f"common.{name}"), description, read_only,
                 moves)


_NODES: dict[str, tuple[Param, ...]] = {
    "hardware_bridge": (
        _path("robot"),
        _path("bridge"),
        Param("transport", Str(("",) + TRANSPORTS), "", "transport ('' = bridge.yaml's)", True),
        Param("plant", Str(("",) + PLANTS), "", "plant behind the loopback transport ('' = bridge.yaml's)", True),
        Param("configure_at_start", Bool(), True, "configure (open the buses, check the drives) when the node starts",
              True),
        Param("velocity_limit", _at(_BRIDGE, "safety.velocity_limit"), FromConfig("bridge", "safety.velocity_limit"),
              "motor velocity limiter (the controller's limit applies below it)"),
        Param("thread_priority", Num(0, 99, integer=True), 0,
              "SCHED_FIFO priority of the thread running the 1 kHz cycle (0: normal scheduling)", True),
        Param("lock_memory", Bool(), False, "mlockall the process's memory at start", True),
    ),
    "sea_torque": (
        _path("robot"),
        Param("max_age", _AGE, 0.005, "older inputs are stale"),
    ),
    "imu_fusion": (
        _path("robot"),
        Param("max_age", _AGE, 0.005, "older inputs are stale"),
        Param("kp", Num(0.0, 100.0, unit="1/s"), 2.0, "Mahony proportional gain"),
        Param("ki", Num(0.0, 100.0, unit="1/s^2"), 1.0, "Mahony integral gain"),
        Param("tilt_stddev", Num(0.0, 3.2, unit="rad"), 0.01, "roll/pitch 1-sigma (orientation covariance)"),
        Param("yaw_stddev", Num(0.0, 10.0, unit="rad"), 1.0, "yaw 1-sigma (yaw is not observed)"),
        Param("gyro_stddev", Num(0.0, 10.0, unit="rad/s"), 0.01, "angular velocity 1-sigma"),
        Param("accel_stddev", Num(0.0, 100.0, unit="m/s^2"), 0.1, "linear acceleration 1-sigma"),
    ),
    "tau_z": (
        _path("robot"),
        _path("modes"),
        Param("mode", _MODE, 3, "active mode"),
        Param("posture", Str(POSTURES), "standing", "posture of the mode"),
        Param("follow_controller", Bool(), True, "mode and posture follow controller_state"),
        Param("projection", Str(PROJECTIONS), "linear",
              "tau_z along w, or along the nnm table's direction at the mode's energy"),
        Param("max_age", _AGE, 0.005, "older inputs are stale"),
    ),
    "controller": (
        _path("robot"),
        _path("controller"),
        _path("modes"),
        Param("operating_mode", Str(OPERATING_MODES), "hold", "what the controller does", moves=MOVES_INTO_MOTION),
        Param("mode", _MODE, 3, "active mode", moves=IN_MOTION),
        Param("posture", Str(POSTURES), "standing", "posture of the mode", moves=MOVES_POSTURE),
        Param("profile", Str(PROFILES), "sim", "parameter set of controller.yaml", moves=IN_MOTION),
        Param("injection", Str(INJECTIONS), "linear",
              "linear: push along w; nnm: along the mode's direction at its energy (modes file nnm table)",
              moves=IN_MOTION),
        _table("theta_hat", "excitation amplitude along the mode"),
        _table("eps_tau", "switching band on tau_z"),
        _table("velocity_limit", "motor velocity limit"),
        Param("step", _flat(_STEP),
              FromConfig("controller", "profiles.<profile>.locomotion.<mode>.step"),
              "step vectors [FR, FL, HR, HL] x [hip, knee] (zeros outside STEP)", moves=IN_MOTION),
        _ctrl_common("ramp_time", "time RAMP takes to reach theta_hat", moves=IN_MOTION),
        _ctrl_common("stop_rate", "motor velocity of STOP and of holds", moves=IN_MOTION),
        _ctrl_common("input_timeout", "mode_projection older than this is stale"),
        _ctrl_common("tau_eq", "tau_z's offset: the model's, or measured (averaged at theta0 before the kick)",
                     moves=IN_MOTION),
        _ctrl_common("tau_eq_settle", "time averaged when tau_eq is measured", moves=IN_MOTION),
        Param("deadman_required", _at(_CTRL, "profiles.*.deadman_required"),
              FromConfig("controller", "profiles.<profile>.deadman_required"),
              "move only while teleop's deadman is held", True),
        _ctrl_common("joy_timeout", "a pressed deadman older than this stops the robot", True),
    ),
    "teleop": (
        Param("teleop_config", Str(), "", "teleop YAML ('' = config/teleop.yaml)"),
        Param("controller_node", Str(), "controller", "whose set_parameters service teleop calls"),
        Param("joy_layout", Str(JOY_LAYOUTS), "joy_node", "layout of the Joy messages (config/teleop/)", True),
        Param("request_timeout", Num(0.01, 10.0, unit="s"), 0.5, "a request without an answer is sent again"),
        Param("retry_period", Num(0.001, 10.0, unit="s"), 0.1, "time between attempts"),
    ),
    "joy_evdev": (
        Param("device", Str(), "", "/dev/input/eventN ('' = the first gamepad found)"),
        Param("rate", Num(1.0, 1000.0, unit="Hz"), 50.0, "Joy republished at least this often"),
        Param("deadzone", Num(0.0, 0.99), 0.05, "axis deadzone"),
        Param("layout", Str(JOY_LAYOUTS), "joy_node", "Joy layout to publish (config/teleop/)", True),
    ),
    "recorder": (
        Param("output", Str(), "", "bag path ('' = runs/<UTC time>)"),
        Param("topics", List(Str()), [""], "topics to record ([''] = every topic of the stack)"),
        Param("split_size_mb", Num(0.0, 1e6, unit="MB"), 0.0, "size of one bag (0: no split)"),
        Param("split_duration_s", Num(0.0, 1e6, unit="s"), 0.0, "duration of one bag (0: no split)"),
        Param("flush_period_s", Num(0.001, 60.0, unit="s"), 0.5,
              "a chunk is written at least this often (what a kill can lose)", True),
        Param("fsync", Bool(), True, "fsync every chunk and metadata.yaml (survives power loss)", True),
    ),
    "gait": (
        Param("gaitmap", Str(), "", "gait map YAML ('' = config/gaitmap.yaml)", True),
        Param("controller_node", Str(), "controller", "whose set_parameters_atomically service the node calls", True),
        Param("rate_hz", Num(0.5, 100.0, unit="Hz"), 10.0, "selector updates per second", True),
        Param("cmd_vel_timeout", Num(unit="s"), 0.5, "without cmd_vel this long: a zero command"),
        Param("switch_margin", Num(), 0.15, "another mode must be this much cheaper (relative)", True),
        Param("dwell_s", Num(unit="s"), 3.0, "time between two mode switches at least", True),
        Param("decay_s", Num(unit="s"), 1.0, "time at rest before the next mode is excited", True),
        Param("wind_s", Num(unit="s"), 2.0, "time in which a gait winds down before a stop", True),
    ),
    "state_publisher": (
        _path("robot"),
        Param("rate", Num(1.0, 1000.0, unit="Hz"), 100.0, "joint_states and /tf", True),
        Param("publish_model", Bool(), True,
              "robot_description, leg transforms, /tf_static (false: robot_state_publisher does)", True),
        Param("frame_prefix", Str(), "", "prefix of every frame id", True),
        Param("max_age", _AGE, 0.005, "joint_torques this far behind link_states still give the efforts"),
    ),
}

# every node has these (rclpy declares use_sim_time and start_type_description_service,
# nodes/streams.py and nodes/affinity.py the other two)
COMMON: tuple[Param, ...] = (
    Param("use_sim_time", Bool(), False, "stamp and time with /clock"),
    Param("start_type_description_service", Bool(), True, "offer ~/get_type_description", True),
    Param("cpu_affinity", List(Num(0, 1023, integer=True)), UNSET, "CPUs to pin this process to (empty: any)", True),
    Param("use_intra_process_comms", Bool(), False,
          "deliver 1 kHz streams to nodes in this process directly, not over DDS", True),
)

NODES: dict[str, dict[str, Param]] = {node: {p.name: p for p in ps} for node, ps in _NODES.items()}

# Nodes that only watch the graph (nodes/foxglove_bridge.py): not part of the stack's graph
# (ebert-up starts the foxglove node on --foxglove, a launch file on its own), so neither in
# NODES nor in the parameter files' checks; their parameters declared the same way.
OBSERVERS: dict[str, dict[str, Param]] = {"foxglove": {p.name: p for p in (
    Param("host", Str(), "127.0.0.1", "address the WebSocket server binds ('0.0.0.0': every interface)", True),
    Param("port", Num(0, 65535, integer=True), 8765, "WebSocket port (0: any free port)", True),
    Param("stream_rate_hz", Num(0.0, 1000.0, unit="Hz", lo_open=True), 30.0,
          "the 1 kHz streams are sent at most this often (the newest sample)", True),
    Param("topics", List(Str()), [""], "topics to serve ([''] = every topic of the stack)", True),
)}}
COMMON_BY_NAME = {p.name: p for p in COMMON}


def node(name: str) -> dict[str, Param]:
    """The parameters a node declares itself, in declaration order."""
    return NODES[name]


def lookup(node_name: str, key: str) -> Param | None:
    """The parameter `key` of a node (its own or a common one), None if it has none."""
    return NODES[node_name].get(key) or COMMON_BY_NAME.get(key)


def check(node_name: str, key: str, value: Any, source: str = "", strict: bool = True) -> Any:
    """Normalised value of a node's parameter, or ConfigError naming source, key and reason;
    a key the node does not have passes unchecked (its qos_overrides, rclpy's own)."""
    p = lookup(node_name, key)
    if p is None:
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(source, key, f"expected a finite number, got {value!r}")
        return value
    return p.check(value, source, strict)


def reason(node_name: str, key: str, value: Any) -> str | None:
    """Why a node refuses `value` for `key` at run time ('key: reason'), None if it takes it."""
    try:
        check(node_name, key, value, node_name)
    except ConfigError as exc:
        return f"{exc.key or key}: {exc.reason}"
    return None


def moving(node_name: str) -> dict[str, Moves]:
    """{name: Moves} of the node's parameters whose change can move a joint."""
    return {n: p.moves for n, p in NODES[node_name].items() if p.moves is not None}


def choices(node_name: str, key: str) -> tuple:
    """The values a string or integer parameter takes (argparse choices offering the same)."""
    s = NODES[node_name][key].spec
    if isinstance(s, Str) and s.choices is not None:
        return tuple(s.choices)
    if isinstance(s, Num) and s.integer and s.lo is not None and s.hi is not None:
        return tuple(range(int(s.lo), int(s.hi) + 1))
    raise ValueError(f"{node_name}.{key} has no finite set of values")


def bounds(node_name: str, key: str) -> tuple:
    """(lo, hi, unit, lo excluded) of a numeric parameter, for a CLI option taking the same value."""
    s = NODES[node_name][key].spec
    if not isinstance(s, Num):
        raise ValueError(f"{node_name}.{key} is not a number")
    return s.lo, s.hi, s.unit, s.lo_open


def constant_defaults(node_name: str) -> dict[str, Any]:
    """{name: default} of the parameters whose default is a constant (config/ros/<node>.yaml)."""
    return {n: p.default for n, p in NODES[node_name].items() if not p.from_config and p.default is not UNSET}


def yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '""' if v == "" else v
    if isinstance(v, list):
        return "[" + ", ".join(yaml_value(x) for x in v) + "]"
    return repr(v)


def defaults_yaml(node_name: str) -> str:
    """config/ros/<node>.yaml: the node's parameters with constant defaults, each with its
    description; the ones read from config/ named in the header."""
    params = NODES[node_name]
    lines = [f"# {node_name}'s parameters and their defaults (`--ros-args --params-file FILE`).",
             "# Written by tools/param_tables.py from ebert_control/params.py; a test keeps them equal."]
    computed = [p for p in params.values() if p.from_config]
    if computed:
        lines.append("# Read from config/ at start (set them here only to override):")
        lines += [f"#   {p.name}: {p.default}" for p in computed]
    lines += [f"{node_name}:", "  ros__parameters:"]
    rows = [(f"{n}: {yaml_value(v)}", NODES[node_name][n].text()) for n, v in constant_defaults(node_name).items()]
    w = max(len(r[0]) for r in rows)
    lines += [f"    {kv:<{w}}  # {text}" for kv, text in rows]
    return "\n".join(lines) + "\n"
