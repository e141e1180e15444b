"""Locating and loading the validated YAML files of config/.

The files are found, in order: in $EBERT_CONFIG_DIR; in the source tree beside this
package (a checkout or an editable install); in share/ebert_control/config of an ament
prefix on AMENT_PREFIX_PATH (a colcon install or the robot's apt Jazzy workspace).
One file of a kind can be named instead: $EBERT_<KIND>_CONFIG (e.g. EBERT_CONTROLLER_CONFIG,
which `--controller-config FILE` of ebert-sim sets for its run and its worker processes).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

from .schema import Bool, ConfigError, Interval, List, Map, Num, Spec, Str, Table, Vec

MODES = (1, 2, 3, 4, 5, 6)
POSTURES = ("standing", "stepping")
PROFILES = ("sim", "hardware")
PROJECTIONS = ("linear", "nnm")   # how tau_z projects the joint torques on the mode (estimation/projection.py)
DOMINANT_AXES = ("x", "y", "z", "roll", "pitch", "yaw")
VELOCITY_LIMIT_MAX = 5.0  # rad/s, the hardware's capability for commanded motor velocity

_LEG_TRIPLE = Vec(3, -3.2, 3.2, "rad")

ROBOT_SCHEMA = Map({
    "name": Str(),
    "frames": Map({"base": Str(), "odom": Str(), "imu": Str()}),
    "legs": List(Str(("fr", "fl", "hr", "hl")), length=4),
    "leg_joints": List(Str(("shoulder", "hip", "knee")), length=3),
    "geometry": Map({
        "shoulder_x": Num(0.01, 1.0, unit="m"),
        "shoulder_y": Num(0.01, 1.0, unit="m"),
        "shoulder_z": Num(-0.5, 0.5, unit="m"),
        "hip_offset": Num(0.0, 0.2, unit="m"),
        "thigh_length": Num(0.01, 1.0, unit="m"),
        "shank_length": Num(0.01, 1.0, unit="m"),
        "standing_height": Num(0.01, 1.0, unit="m"),
        "max_height": Num(0.01, 1.0, unit="m"),
        "min_height": Num(0.0, 1.0, unit="m"),
    }),
    "trunk": Map({
        "mass": Num(0.1, 100.0, unit="kg"),
        "com": Vec(3, -0.5, 0.5, "m"),
        "inertia": Vec(3, 1e-6, 10.0, "kg m^2"),
        "sim_segment_mass": Num(0.0, 0.05, unit="kg"),
    }),
    "springs": Map({
        "shoulder": Num(0.1, 1000.0, unit="N m/rad"),
        "hip_knee": List(Vec(2, -1000.0, 1000.0, "N m/rad"), length=2),
    }),
    "motor": Map({"max_velocity": Num(0.1, 100.0, unit="rad/s"), "max_torque": Num(0.1, 100.0, unit="N m")}),
    "joint_max_torque": Num(0.1, 100.0, unit="N m"),
    "postures": Table(POSTURES, Map({"front": _LEG_TRIPLE, "hind": _LEG_TRIPLE})),
    "gravity": Num(0.0, 20.0, unit="m/s^2"),
    "imu_mount": Map({"xyz": Vec(3, -1.0, 1.0, "m"), "rpy": Vec(3, -3.2, 3.2, "rad")}),
    "visual": Map({
        "trunk_box": Vec(3, 0.001, 2.0, "m"),
        "segment_radius": Num(0.001, 0.1, unit="m"),
        "foot_radius": Num(0.001, 0.1, unit="m"),
    }),
}, optional=frozenset({"imu_mount", "visual"}), defaults={
    "imu_mount": {"xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]},
    "visual": {"trunk_box": [0.33, 0.14, 0.06], "segment_radius": 0.012, "foot_radius": 0.015},
})

_VEL = Num(0.0, VELOCITY_LIMIT_MAX, unit="rad/s", lo_open=True)   # 0 would never move
_THETA_HAT = Num(0.0, 1.0, unit="rad")
_EPS = Num(0.0, 5.0, unit="N m")
_STEP = List(Vec(2, -1.0, 1.0, "rad"), length=4)  # [FR, FL, HR, HL] x [hip, knee]

CONTROLLER_SCHEMA = Map({
    "common": Map({
        "rate_hz": Num(1.0, 10000.0, unit="Hz"),
        "ramp_time": Num(0.0, 600.0, unit="s"),
        "stop_rate": Num(0.01, VELOCITY_LIMIT_MAX, unit="rad/s"),
        "input_timeout": Num(0.001, 10.0, unit="s"),
        "joy_timeout": Num(0.01, 10.0, unit="s"),
        "tau_eq": Str(("model", "measured")),
        "tau_eq_settle": Num(0.01, 10.0, unit="s"),
    }),
    "profiles": Table(PROFILES, Map({
        "deadman_required": Bool(),
        "excitation": Table(MODES, Map({"velocity_limit": _VEL, "theta_hat": _THETA_HAT, "eps_tau": _EPS})),
        "locomotion": Table(MODES, Map({
            "velocity_limit": _VEL, "theta_hat": _THETA_HAT, "eps_tau": _EPS, "step": _STEP}), partial=True),
    })),
})

BRIDGE_SCHEMA = Map({
    "rate_hz": Num(1.0, 10000.0, unit="Hz"),
    "transport": Str(("loopback", "can", "ethercat")),
    "plant": Str(("rigid", "sim")),
    # Every value the bridge's safety uses is refused here, when the file is loaded (before a
    # node opens a bus): a deflection limit of 0 would refuse every motion, a disable timeout
    # not above the command timeout would skip the hold, equal or inverted position limits
    # admit no position. robot.yaml states no joint range: the limits stay within a turn.
    "safety": Map({
        "velocity_limit": _VEL,
        "deflection_limit": Num(0.0, 5.0, unit="N m", lo_open=True),
        "command_timeout": Num(0.001, 1.0, unit="s"),
        "disable_timeout": Num(0.001, 10.0, unit="s"),
        "sensor_timeout": Num(0.001, 1.0, unit="s"),
        "safe_hold_time": Num(0.0, 5.0, unit="s"),
        "position_limits": Map({j: Interval(-3.2, 3.2, "rad") for j in ("shoulder", "hip", "knee")}),
    }, above=(("command_timeout", "disable_timeout"),)),
    "can": Map({
        "interface": Str(("virtual", "socketcan", "pcan", "kvaser", "slcan")),
        "bitrate": Num(10_000, 1_000_000, integer=True, unit="bit/s"),
        "fd": Bool(),
        "data_bitrate": Num(10_000, 8_000_000, integer=True, unit="bit/s"),
        "max_bus_load": Num(0.05, 1.0),
        "heartbeat_timeout": Num(0.001, 10.0, unit="s"),
        "heartbeat_producer_ms": Num(1, 65535, integer=True, unit="ms"),
        "master_node_id": Num(1, 127, integer=True),
        "master_heartbeat_ms": Num(1, 65535, integer=True, unit="ms"),
        "consumer_heartbeat_ms": Num(1, 65535, integer=True, unit="ms"),
        "sdo_timeout": Num(0.01, 10.0, unit="s"),
        "emulator": Str(("in_process", "process")),
        "buses": List(Map({"channel": Str(), "legs": List(Str(("fr", "fl", "hr", "hl")), min_len=1)}), min_len=1),
        "node_id_base": Num(1, 127, integer=True),
    }),
    "drives": Map({
        "eds": Str(),
        "identity": Map({"vendor_id": Num(0, 0xFFFFFFFF, integer=True),
                         "product_code": Num(0, 0xFFFFFFFF, integer=True),
                         "revision": Num(0, 0xFFFFFFFF, integer=True)}, optional=frozenset({"revision"})),
        "abort_connection_option": Num(0, 3, integer=True),
        "quick_stop_option": Num(0, 8, integer=True),
    }),
    "ethercat": Map({
        "ifname": Str(),
        "netns": Str(),
        "expected_slaves": Num(1, 64, integer=True),
        "working_counter_misses": Num(1, 1000, integer=True),
        "working_counter_timeout": Num(0.0, 1.0, unit="s"),
        "receive_timeout": Num(0.00005, 0.01, unit="s"),
        "state_check_period": Num(0.001, 1.0, unit="s"),
        "identity": Map({"vendor_id": Num(0, 0xFFFFFFFF, integer=True),
                         "product_code": Num(0, 0xFFFFFFFF, integer=True)}),
        "sm_watchdog": Num(0.001, 6.5, unit="s"),
        "abort_connection_option": Num(0, 3, integer=True),
        "quick_stop_option": Num(0, 8, integer=True),
    }),
    "sensor_board": Map({"port": Str(), "baudrate": Num(9600, 12_000_000, integer=True)}),
})

class Free(Spec):
    """Any YAML value, taken as it is (the identification report kept beside the values)."""

    def check(self, value: Any, key: str, source: str) -> Any:
        return value


# config/calibration/<robot name>.yaml: what commissioning and identification measured on one
# robot; every section is optional and replaces the description's value when present.
CALIBRATION_SCHEMA = Map({
    "robot": Str(),
    "springs": Map({"shoulder": Num(0.1, 1000.0, unit="N m/rad"),
                    "hip_knee": List(Vec(2, -1000.0, 1000.0, "N m/rad"), length=2)}),
    "trunk": Map({"mass": Num(0.1, 100.0, unit="kg"), "com": Vec(3, -0.5, 0.5, "m")},
                 optional=frozenset({"mass", "com"})),
    "damping_ratio": Num(0.0, 0.5, unit="s"),
    "imu_mount": Map({"xyz": Vec(3, -1.0, 1.0, "m"), "rpy": Vec(3, -3.2, 3.2, "rad")}),
    "joints": Map({"motor_offset": Vec(12, -3.2, 3.2, "rad"), "link_offset": Vec(12, -3.2, 3.2, "rad")},
                  optional=frozenset({"motor_offset", "link_offset"})),
    "imu_bias": Map({"gyro": Vec(3, -1.0, 1.0, "rad/s")}),
    "drives": Free(),
    "report": Free(),
}, optional=frozenset({"springs", "trunk", "damping_ratio", "imu_mount", "joints", "imu_bias", "drives",
                       "report"}))


# A mode's nonlinear family (ebert-modes nnm): per orbit, its energy, period and amplitude
# along the linear mode, and its two turning points (x, tau_z there with the motors at theta0,
# the unit joint-space direction of the motion that starts from rest there).
_TURNING_POINT = Map({"x": Vec(6), "tau_z": Num(unit="N m"), "direction": Vec(12, -1.0, 1.0)})
_NNM_TABLE = Map({
    "stop_reason": Str(),
    "energy": List(Num(0.0, unit="J"), min_len=1),
    "period": List(Num(0.0, unit="s"), min_len=1),
    "amplitude": List(Num(0.0, unit="m"), min_len=1),
    "turning_points": List(_TURNING_POINT, min_len=2),
})

_MODE_ENTRY = Map({
    "frequency_hz": Num(0.0, 1000.0, unit="Hz"),
    "dominant": Str(DOMINANT_AXES),
    "v": Vec(6),
    "w": Vec(12),
    "nnm": _NNM_TABLE,
}, optional=frozenset({"frequency_hz", "dominant", "v", "nnm"}))

MODES_SCHEMA = Map({
    "source": Str(("computed", "published")),
    "description": Str(),
    "postures": Table(POSTURES, Map({
        "equilibrium": Map({"x": Vec(6), "q": Vec(12), "tau": Vec(12)}),
        "modes": Table(MODES, _MODE_ENTRY),
    }, optional=frozenset({"equilibrium"})), partial=True),
})

_BUTTON = Num(0, 31, integer=True)
TELEOP_SCHEMA = Map({
    "joy_timeout": Num(0.01, 10.0, unit="s"),
    "require_deadman": Bool(),
    "deadman_button": _BUTTON,
    "buttons": Map({k: _BUTTON for k in ("excite", "step", "ramp", "stop", "e_stop", "eps_modifier",
                                         "velocity_down", "velocity_up")}),
    "axes": Map({"mode_select": Num(0, 15, integer=True), "amplitude": Num(0, 15, integer=True)}),
    "increments": Map({"theta_hat": Num(0.0001, 0.5, unit="rad"), "eps_tau": Num(0.0001, 1.0, unit="N m"),
                       "velocity_limit": Num(0.01, 5.0, unit="rad/s")}),
    # the stick that commands a forward speed on cmd_vel (the gait node serves it)
    "drive": Map({"axis": Num(0, 15, integer=True), "max_speed": Num(0.0, 1.0, unit="m/s"),
                  "deadzone": Num(0.0, 0.9)}),
}, optional=frozenset({"drive"}), defaults={"drive": {"axis": 1, "max_speed": 0.1, "deadzone": 0.1}})

_INDEX = Num(0, 31, integer=True)
TELEOP_LAYOUT_SCHEMA = Map({
    "driver": Str(("joy_node", "game_controller_node")),
    "axes": Num(1, 32, integer=True),
    "buttons": Num(1, 32, integer=True),
    "button_index": Map({k: _INDEX for k in ("a", "b", "x", "y", "lb", "rb", "back", "start", "guide",
                                             "left_stick", "right_stick")}),
    "axis_index": Map({k: _INDEX for k in ("left_x", "left_y", "lt", "right_x", "right_y", "rt")}),
    "trigger_released": Num(0.0, 1.0),
    "dpad_axes": Map({"x": _INDEX, "y": _INDEX}, optional=frozenset({"x", "y"})),
    "dpad_buttons": Map({k: _INDEX for k in ("up", "down", "left", "right")},
                        optional=frozenset({"up", "down", "left", "right"})),
})

GAITMAP_POINT = Map({
    "theta_hat": _THETA_HAT, "theta_hat_factor": Num(0.0, 10.0), "step_scale": Num(0.0, 10.0),
    "velocity_mps": Num(-10.0, 10.0, unit="m/s"), "lateral_mps": Num(-10.0, 10.0, unit="m/s"),
    "yaw_rate_rps": Num(-100.0, 100.0, unit="rad/s"), "stride_hz": Num(0.0, 1000.0, unit="Hz"),
    "stride_m": Num(-10.0, 10.0, unit="m"), "upright": Bool(), "cost_of_transport": Num(0.0, 1e6),
    "velocity_min_mps": Num(-10.0, 10.0, unit="m/s"),
}, optional=frozenset({"stride_hz", "stride_m", "cost_of_transport", "velocity_min_mps"}))
GAITMAP_SCHEMA = Map({
    "source": Map({
        "generated_utc": Str(), "code_version": Str(), "model_hash": Str(), "controller_config": Str(),
        "profile": Str(PROFILES), "excite_seconds": Num(0.0, 600.0, unit="s"),
        "step_seconds": Num(0.0, 600.0, unit="s"),
        "theta_hat_factors": List(Num(0.0, 10.0), min_len=1), "step_scales": List(Num(0.0, 10.0), min_len=1),
        "feet": Str(("free",)), "ground": Str(), "study": Str(), "cost_of_transport": Str(("measured", "not measured")),
        "window_seconds": Num(0.0, 600.0, unit="s"),
    }, optional=frozenset({"window_seconds"})),
    "modes": Table(MODES, Map({
        "base": Map({"theta_hat": _THETA_HAT, "eps_tau": _EPS, "velocity_limit": _VEL, "step": _STEP}),
        "points": List(GAITMAP_POINT),
    }), partial=True),
})

SCHEMAS: dict[str, Spec] = {
    "gaitmap": GAITMAP_SCHEMA,
    "teleop": TELEOP_SCHEMA,
    "teleop_layout": TELEOP_LAYOUT_SCHEMA,
    "robot": ROBOT_SCHEMA,
    "controller": CONTROLLER_SCHEMA,
    "bridge": BRIDGE_SCHEMA,
    "modes": MODES_SCHEMA,
    "modes_published": MODES_SCHEMA,
    "calibration": CALIBRATION_SCHEMA,
}


# Settings are typed values: every Map of a schema is a frozen dataclass with a field per key
# (an optional key that is absent is None), every Table an immutable mapping (its keys are
# values chosen at run time: a mode, a posture, a profile), every List and Interval a tuple.
# The types are generated from the schemas above, which stay the one statement of each file.

class Settings:
    """Base of the generated settings types (frozen dataclasses, one per Map of a schema)."""

    if TYPE_CHECKING:
        # the fields are generated from the schema: statically any name is a value
        def __getattr__(self, name: str) -> Any: ...



K = TypeVar("K")
V = TypeVar("V")
S = TypeVar("S", bound=Settings)


class Entries(Mapping[K, V]):
    """A Table's values: an immutable mapping from its keys (modes, postures, profiles)."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[K, V]):
        self._items = dict(items)

    def __getitem__(self, key: K) -> V:
        return self._items[key]

    def __iter__(self) -> Iterator[K]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(self._items.items()))

    def __repr__(self) -> str:
        return f"Entries({self._items!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return (Entries, (self._items,))


_TYPES: dict[int, type[Settings]] = {}         # id(Map spec) -> its settings type
_SPECS: dict[type[Settings], Map] = {}          # and back


def _camel(part: str) -> str:
    return "".join(w[:1].upper() + w[1:] for w in part.split("_"))


def _annotation(spec: Spec) -> Any:
    if isinstance(spec, Map):
        return _TYPES[id(spec)]
    if isinstance(spec, Table):
        return Entries
    if isinstance(spec, (List, Interval)):
        return tuple
    if isinstance(spec, Num):
        return int if spec.integer else float
    if isinstance(spec, Str):
        return str
    if isinstance(spec, Bool):
        return bool
    return Any


def _generate(spec: Spec, name: str) -> None:
    """Create (once per spec object: a shared sub-schema shares its type) the settings types
    of `spec` and everything below it, named after where they first appear."""
    if isinstance(spec, List):
        _generate(spec.item, name)
    elif isinstance(spec, Table):
        _generate(spec.value, name)
    elif isinstance(spec, Map) and id(spec) not in _TYPES:
        for key, sub in spec.fields.items():
            # an entry of a table or a list is named in the singular: ControllerProfile, BridgeCanBus
            one = key[:-2] if key.endswith("ses") else key[:-1] if key.endswith("s") else key
            _generate(sub, name + _camel(one if isinstance(sub, (List, Table)) else key))
        fields = [(key, _annotation(sub) if key not in spec.optional or key in spec.defaults
                   else _annotation(sub) | None,
                   dataclasses.field(default=None) if key in spec.optional and key not in spec.defaults
                   else dataclasses.field())
                  for key, sub in spec.fields.items()]
        cls = dataclasses.make_dataclass(name, fields, bases=(Settings,), frozen=True, kw_only=True)
        cls.__module__, cls.__qualname__ = __name__, name
        globals()[name] = cls                  # found by name: settings pickle to worker processes
        _TYPES[id(spec)] = cls
        _SPECS[cls] = spec


for _kind, _spec in SCHEMAS.items():
    _generate(_spec, _camel(_kind))


def settings_type(kind: str) -> type[Settings]:
    """The frozen dataclass load(kind) returns."""
    return _TYPES[id(SCHEMAS[kind])]


def _build(spec: Spec, value: Any) -> Any:
    """The typed value of data `spec` has checked."""
    if isinstance(spec, Map):
        return _TYPES[id(spec)](**{key: _build(sub, value[key]) for key, sub in spec.fields.items()
                                   if key in value})
    if isinstance(spec, Table):
        return Entries({k: _build(spec.value, v) for k, v in value.items()})
    if isinstance(spec, List):
        return tuple(_build(spec.item, v) for v in value)
    if isinstance(spec, Interval):
        return tuple(value)
    return value


def as_dict(value: Any) -> Any:
    """Settings (or any value within them) as plain YAML data: dicts, lists, numbers,
    strings; absent optional keys left out. The one conversion for the edges where a dict is
    the interface: YAML written back, ROS parameters, JSON."""
    if isinstance(value, Settings):
        return {f.name: as_dict(getattr(value, f.name)) for f in dataclasses.fields(value)  # type: ignore[arg-type]
                if getattr(value, f.name) is not None}
    if isinstance(value, Mapping):
        return {k: as_dict(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [as_dict(v) for v in value]
    return value


def _key_part(spec: Spec, part: str) -> Any:
    """A dotted key's part as the key of `spec`'s mapping (a Table of modes takes 3, not '3')."""
    if isinstance(spec, Table):
        for k in spec.keys:
            if str(k) == part:
                return k
    return part


def with_values(settings: S, values: Mapping[str, Any], source: str = "settings") -> S:
    """`settings` with the values at the dotted keys of `values` replaced
    ({"safety.safe_hold_time": 2.5}, {"profiles.sim.excitation.3.velocity_limit": 1.0}, or a
    whole section), checked by the same schema (ConfigError names `source`, the key, the value)."""
    spec = _SPECS[type(settings)]
    data = as_dict(settings)
    for dotted, value in values.items():
        node: dict[Any, Any] = data
        sub: Spec = spec
        parts = dotted.split(".")
        for i, part in enumerate(parts):
            key = _key_part(sub, part)
            if i == len(parts) - 1:
                node[key] = as_dict(value)
                break
            nxt = sub.fields.get(part) if isinstance(sub, Map) else sub.value if isinstance(sub, Table) else None
            if nxt is None or not isinstance(node.get(key), dict):
                raise ConfigError(source, ".".join(parts[:i + 1]), "not a section of the settings")
            node, sub = node[key], nxt
    return _build(spec, spec.check(data, "", source))


def from_data(kind: str, data: Any, source: str = "settings") -> Settings:
    """Settings of `kind` from plain data (as_dict's, a JSON's), checked as load(kind) checks a file."""
    spec = SCHEMAS[kind]
    return _build(spec, spec.check(data, "", source))


def value_at(settings: Any, dotted: str) -> Any:
    """The value at a dotted key of settings ('profiles.sim.excitation.3.velocity_limit'), for
    what names a key as text (params.FromConfig)."""
    value = settings
    for part in dotted.split("."):
        if isinstance(value, Settings):
            value = getattr(value, part)
        else:
            value = value[next((k for k in value if str(k) == part), part)]
    return value


def config_dir() -> Path:
    """The directory holding the YAML files (see module docstring for the search order)."""
    env = os.environ.get("EBERT_CONFIG_DIR")
    if env:
        path = Path(env)
        if not path.is_dir():
            raise ConfigError(env, "", "EBERT_CONFIG_DIR is not a directory")
        return path
    source = Path(__file__).resolve().parent.parent / "config"
    if (source / "robot.yaml").is_file():
        return source
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "share" / "ebert_control" / "config"
        if (candidate / "robot.yaml").is_file():
            return candidate
    raise ConfigError("config", "", "cannot find the config directory: set EBERT_CONFIG_DIR")


def override_variable(kind: str) -> str:
    """The environment variable naming the one file of `kind` to use (EBERT_CONTROLLER_CONFIG, ...)."""
    return f"EBERT_{kind.upper()}_CONFIG"


def file_of(kind: str) -> Path:
    """The file load(kind) reads: $EBERT_<KIND>_CONFIG if set, else config_dir()/<kind>.yaml."""
    named = os.environ.get(override_variable(kind))
    return Path(named) if named else config_dir() / f"{kind}.yaml"


@contextmanager
def use_file(kind: str, path: str | os.PathLike | None) -> Iterator[None]:
    """Within the block (and in the processes it starts) load(kind) reads `path`, validated
    first (ConfigError names the file, key and value); None changes nothing."""
    if path is None:
        yield
        return
    load(kind, path)
    variable = override_variable(kind)
    before = os.environ.get(variable)
    os.environ[variable] = str(Path(path).resolve())
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(variable, None)
        else:
            os.environ[variable] = before


def _read_yaml(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read file: {exc.strerror}") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), "", f"not valid YAML: {exc}") from None


def load(kind: str, path: str | os.PathLike | None = None) -> Settings:
    """Load and validate config file `kind` (robot, controller, bridge, modes, ...): a frozen
    dataclass of settings_type(kind), its sections dataclasses too.

    `path` overrides the file location. Raises ConfigError on any problem.
    """
    if kind not in SCHEMAS:
        raise ConfigError(str(path or kind), "", f"unknown config kind {kind!r} (known: {list(SCHEMAS)})")
    file = Path(path) if path is not None else file_of(kind)
    if kind == "calibration" and path is None:
        raise ConfigError("calibration", "", "a calibration file is per robot: give its path")
    data = _read_yaml(file)
    if data is None:
        raise ConfigError(str(file), "", "file is empty")
    return from_data(kind, data, str(file))


def write_yaml(path: Path, data: Any, header: str = "") -> None:
    """Write data (settings or plain data, as_dict) as YAML (atomically: a crash never leaves a
    half-written config)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    body = yaml.safe_dump(as_dict(data), sort_keys=False, default_flow_style=None, width=120)
    tmp.write_text(header + body)
    os.replace(tmp, path)
