"""A node's parameters declared from the spec (params.py), and its checks of a change.

`declare(node, "controller", names, defaults)` declares the named parameters (all the
node's, in the spec's order, when names is None) with a ParameterDescriptor built from the
spec: the description with the unit and range, read_only, floating_point_range or
integer_range for a numeric range (rclpy itself refuses a value outside it, naming the
parameter), additional_constraints naming the choices of a string or the excluded lower
bound. A default read from config/ is passed in `defaults`. Every value the node starts
with (a default, a -p override, a parameter file's value) passes the spec's check, or
StartupError names the parameter and the reason (exit 2).

`guard(node, "controller", then)` registers the one on-set-parameters callback: the spec's
check of every value first (what rclpy's ranges cannot say: choices, an excluded bound, the
length of an array, the edge tolerance rclpy allows), then the node's own `then` (if any),
which sees only values the spec accepts.
"""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from .. import params as spec
from ..schema import ConfigError, List, Num, Str
from .configuration import StartupError

_TYPES = {
    "bool": Parameter.Type.BOOL, "integer": Parameter.Type.INTEGER, "double": Parameter.Type.DOUBLE,
    "string": Parameter.Type.STRING, "bool array": Parameter.Type.BOOL_ARRAY,
    "integer array": Parameter.Type.INTEGER_ARRAY, "double array": Parameter.Type.DOUBLE_ARRAY,
    "string array": Parameter.Type.STRING_ARRAY,
}


def descriptor(p: spec.Param) -> ParameterDescriptor:
    """The ROS descriptor of one parameter of the spec."""
    d = ParameterDescriptor(name=p.name, type=_TYPES[p.type].value, description=p.text(), read_only=p.read_only)
    s = p.spec
    constraints = []
    if isinstance(s, Num) and s.lo is not None and s.hi is not None:
        if s.integer:
            d.integer_range = [IntegerRange(from_value=int(s.lo), to_value=int(s.hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(s.lo), to_value=float(s.hi), step=0.0)]
        if s.lo_open:
            constraints.append(f"above {s.lo:g} (excluded)")
    elif isinstance(s, Str) and s.choices is not None:
        constraints.append("one of: " + ", ".join(repr(c) if c == "" else c for c in s.choices))
    elif isinstance(s, List) and p.range_text():
        constraints.append(p.range_text())
    d.additional_constraints = "; ".join(constraints)
    return d


def _plain(value):
    """A parameter's value as the spec checks it (rclpy gives arrays as array.array or tuples)."""
    if isinstance(value, (tuple, list)) or hasattr(value, "typecode"):
        return list(value)
    return value


def declare(node, node_name: str, names=None, defaults: dict | None = None) -> None:
    """Declare `names` (None: every parameter of the node) as the spec has them; `defaults`
    gives the values of those whose default is read from config/. node_name None: the
    parameters every node has (params.COMMON)."""
    table = spec.COMMON_BY_NAME if node_name is None else spec.node(node_name)
    defaults = defaults or {}
    for name in (table if names is None else names):
        p = table[name]
        if p.from_config:
            if name not in defaults:
                raise KeyError(f"{node_name}.{name}: its default ({p.default}) must be given")
            value = defaults[name]
        else:
            value = p.default
        if value is spec.UNSET:
            value = _TYPES[p.type]
        try:
            node.declare_parameter(name, value, descriptor(p))
        except ParameterException as exc:
            # rclpy refused the value it was given (a -p override): say why in the spec's words
            given = getattr(node, "_parameter_overrides", {}).get(name)
            why = _reason(node_name, name, _plain(given.value)) if given is not None else None
            raise StartupError(f"parameter {why or f'{name}: {exc}'}") from None
        if value is _TYPES.get(p.type):
            continue                                  # declared without a value
        why = _reason(node_name, name, _plain(node.get_parameter(name).value))
        if why:
            raise StartupError(f"parameter {why}")


def _reason(node_name, name, value):
    if node_name is None:
        try:
            spec.COMMON_BY_NAME[name].check(value, "")
        except ConfigError as exc:
            return f"{exc.key or name}: {exc.reason}"
        return None
    return spec.reason(node_name, name, value)


def refusal(node_name: str, parameters) -> SetParametersResult | None:
    """The refusal of a change some value of which the spec does not accept, else None."""
    for p in parameters:
        if p.value is None:                       # declared without a value
            continue
        why = spec.reason(node_name, p.name, _plain(p.value))
        if why:
            return SetParametersResult(successful=False, reason=why)
    return None


def guard(node, node_name: str, then=None) -> None:
    """The node's on-set-parameters callback: the spec's checks, then `then(parameters)`."""
    def on_set(parameters):
        refused = refusal(node_name, parameters)
        if refused is not None:
            return refused
        return then(parameters) if then is not None else SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
