"""The parameter spec (ebert_control/params.py) is what every node declares (names, types,
defaults, read-only, ranges), what rclpy refuses outside a range (naming the parameter),
what the --params-file check refuses (naming file, node and key), and what the node's
on-set check refuses: the two checks agree on random values in and out of range. The
files written from it (config/ros, docs/interfaces.md's tables) equal what it writes."""
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from ebert_control import config, params, ros_params
from ebert_control.schema import Bool, ConfigError, List, Num, Str

REPO = Path(__file__).resolve().parent.parent
# joy_evdev needs a gamepad
IN_PROCESS = [n for n in params.NODES if n != "joy_evdev"]


def test_generated_files_equal_the_spec():
    p = subprocess.run([sys.executable, str(REPO / "tools" / "param_tables.py"), "--check"], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 0, p.stderr


def test_the_controller_core_and_the_spec_name_the_same_operating_modes():
    from ebert_control.control.controller import OP_NAMES

    assert tuple(OP_NAMES) == params.OPERATING_MODES


def test_ranges_of_config_values_are_the_config_schemas():
    """The controller's and the bridge's values read from config/ are checked with the very
    spec objects that check the config files."""
    row = config.CONTROLLER_SCHEMA.fields["profiles"].value.fields["excitation"].value
    ctl = params.NODES["controller"]
    for name in ("theta_hat", "eps_tau", "velocity_limit"):
        assert ctl[name].spec is row.fields[name]
    for name in ("ramp_time", "stop_rate", "input_timeout", "tau_eq", "tau_eq_settle", "joy_timeout"):
        assert ctl[name].spec is config.CONTROLLER_SCHEMA.fields["common"].fields[name]
    assert params.NODES["hardware_bridge"]["velocity_limit"].spec is \
        config.BRIDGE_SCHEMA.fields["safety"].fields["velocity_limit"]


def _yaml_refusal(tmp_path, node, key, value):
    """The --params-file check's refusal of `key: value` for `node` (None if accepted)."""
    import yaml

    path = tmp_path / f"{node}.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": {key: value}}}))
    try:
        ros_params.ParameterFiles([path])
    except ConfigError as exc:
        return path, str(exc)
    return path, None


def _numeric(node):
    """(name, Num) of the node's writable parameters with a numeric range."""
    return [(n, p.spec) for n, p in params.NODES[node].items()
            if isinstance(p.spec, Num) and p.spec.lo is not None and not p.read_only]


def _sample(rng, p):
    """A value for parameter p: in range, out of range, at an edge, not finite, of another type."""
    s = p.spec
    r = rng.random()
    if isinstance(s, Num):
        lo, hi = (-10.0 if s.lo is None else s.lo), (10.0 if s.hi is None else s.hi)
        if s.integer:
            return rng.choice([rng.randint(int(lo) - 3, int(hi) + 3), int(lo), int(hi), float(lo)])
        span = hi - lo
        if r < 0.1:
            return rng.choice([math.nan, math.inf, -math.inf, int(hi), True])
        if r < 0.3:
            return rng.choice([lo, hi, hi * (1 + 1e-7), lo - 1e-7 * max(1.0, abs(lo)), lo + 1e-9])
        return rng.uniform(lo - 0.5 * span, hi + 0.5 * span)
    if isinstance(s, Str):
        pool = list(s.choices or ["", "x"]) + ["sideways", "", "HOLD", "3"]
        return rng.choice(pool) if r < 0.9 else 3
    if isinstance(s, Bool):
        return rng.choice([True, False, 1])
    if isinstance(s, List):
        item = s.item
        n = s.length if s.length is not None and r < 0.7 else rng.randint(0, 9)
        if isinstance(item, Num):
            return [rng.uniform((item.lo or -1) * 1.5, (item.hi or 1) * 1.5) if rng.random() < 0.2 else
                    rng.uniform(item.lo or -1, item.hi or 1) for _ in range(n)]
        return [rng.choice(["", "motor_states", "nope"]) for _ in range(n)]
    raise AssertionError(p)


def test_check_refuses_what_the_range_excludes():
    vl = params.NODES["controller"]["velocity_limit"]
    assert vl.check(5.0) == 5.0 and vl.check(1e-9) == 1e-9
    for bad, reason in ((0.0, "is not above the minimum 0.0 rad/s (excluded)"), (5.0000001, "above the maximum"),
                        (2, "expected a double"), (math.nan, "expected a finite number")):
        with pytest.raises(ConfigError) as exc:
            vl.check(bad, "src")
        assert reason in str(exc.value) and "key 'velocity_limit'" in str(exc.value)
    assert params.choices("controller", "mode") == (1, 2, 3, 4, 5, 6)
    assert params.choices("hardware_bridge", "transport") == ("", "loopback", "can", "ethercat")


@pytest.mark.parametrize("node", list(params.NODES))
def test_the_yaml_check_refuses_out_of_range_with_file_node_and_key(tmp_path, node):
    for name, s in _numeric(node):
        for value in (float(s.hi) * 1.5 + 1 if not s.integer else int(s.hi) + 1,
                      (float(s.lo) - 1.0) if not s.integer else int(s.lo) - 1):
            path, refusal = _yaml_refusal(tmp_path, node, name, value)
            assert refusal is not None, f"{node}.{name} = {value!r} accepted"
            assert refusal.startswith(f"{path}: node '{node}': key '{name}': value {value!r} is "), refusal


def test_a_wildcard_key_is_checked_against_every_node_that_has_it(tmp_path):
    path = tmp_path / "all.yaml"
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    max_age: 2.0\n")
    with pytest.raises(ConfigError) as exc:
        ros_params.ParameterFiles([path])
    assert f"{path}: node '/**': key 'max_age': value 2.0 is above the maximum 1.0 s" in str(exc.value)
    path.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    max_age: 0.002\n    not_ours: 3\n")
    ros_params.ParameterFiles([path])                       # a key no node has: rclpy ignores it under /**


def test_yaml_check_and_the_controller_core_agree_on_random_values(tmp_path):
    """Seeded, ROS-free: the controller core's validate() (the simulator's path) refuses a
    value of the right type exactly when the --params-file check does."""
    from ebert_control.control.controller import Params, validate

    rng = random.Random(2222)
    ctl = params.NODES["controller"]
    names = [n for n in Params.__dataclass_fields__]
    seen = {True: 0, False: 0}
    for _ in range(300):
        p = ctl[rng.choice(names)]
        value = _sample(rng, p)
        if params.value_type(value) != p.type:
            continue                                          # validate() converts types, rclpy refuses them
        _, yaml_refusal = _yaml_refusal(tmp_path, "controller", p.name, value)
        try:
            validate(p.name, tuple(value) if isinstance(value, list) else value)
            core = None
        except ValueError as exc:
            core = str(exc)
        assert (core is None) == (yaml_refusal is None), (p.name, value, core, yaml_refusal)
        seen[core is None] += 1
    assert seen[True] >= 30 and seen[False] >= 30, seen


# ---- the nodes, in this process ---------------------------------------------------------------

rclpy = pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def nodes(tmp_path_factory):
    from ebert_control.bringup.graph import NodeSpec
    from ebert_control.nodes.affinity import apply_cpu_affinity

    rclpy.init()
    out = {}
    try:
        for name in IN_PROCESS:
            extra = {"output": str(tmp_path_factory.mktemp("bag") / "bag")} if name == "recorder" else {}
            out[name] = NodeSpec(name, extra).create()
            apply_cpu_affinity(out[name])                # as nodes/startup.run does
        yield out
    finally:
        for node in out.values():
            if hasattr(node, "on_shutdown"):
                node.on_shutdown()
            node.destroy_node()
        rclpy.shutdown()


_ROS_TYPE = {"bool": 1, "integer": 2, "double": 3, "string": 4, "integer array": 7, "double array": 8,
             "string array": 9}


def _config_default(node, p):
    """The value a FromConfig default has for the nodes as the fixture starts them (profile
    sim, mode 3, operating mode hold)."""
    if p.name == "step":
        return [0.0] * 8                                  # zeros outside STEP
    data = config.load(p.default.kind)
    key = p.default.key.replace("<profile>", "sim").replace("<mode>", "3").replace("excitation|locomotion",
                                                                                  "excitation")
    return config.value_at(data, key)


@pytest.mark.ros_graph
@pytest.mark.parametrize("name", IN_PROCESS)
def test_every_node_declares_exactly_its_spec(nodes, name):
    node = nodes[name]
    declared = {n for n in node._parameters if not n.startswith(ros_params.QOS_PREFIX)}
    assert declared - set(ros_params.COMMON) == set(params.NODES[name]), name
    assert {"use_sim_time", "cpu_affinity"} <= declared      # use_intra_process_comms: the stream nodes
    for pname, p in {**params.NODES[name], **params.COMMON_BY_NAME}.items():
        if pname not in declared:
            continue
        d = node.describe_parameter(pname)
        assert d.type == _ROS_TYPE[p.type], (name, pname, d.type)
        assert d.read_only == p.read_only, (name, pname)
        if pname in ("use_sim_time", "start_type_description_service"):
            continue                                      # rclpy's own
        assert d.description == p.text(), (name, pname, d.description)
        if pname == "cpu_affinity":
            continue                                      # unset
        value = node.get_parameter(pname).value
        value = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "typecode") else value
        want = _config_default(name, p) if p.from_config else p.default
        if (name, pname) == ("recorder", "output"):
            want = value                                  # the fixture's bag path
        assert value == want and params.value_type(value) in (p.type, "empty array"), (name, pname, value, want)
        s = p.spec
        if isinstance(s, Num) and s.integer:
            assert [(r.from_value, r.to_value) for r in d.integer_range] == [(s.lo, s.hi)], (name, pname)
            assert not d.floating_point_range
        elif isinstance(s, Num) and s.lo is not None:
            assert [(r.from_value, r.to_value) for r in d.floating_point_range] == [(s.lo, s.hi)], (name, pname)
            assert not d.integer_range
        else:
            assert not d.floating_point_range and not d.integer_range, (name, pname)
        if isinstance(s, Str) and s.choices:
            assert all(c in d.additional_constraints for c in s.choices if c), (name, pname)


@pytest.mark.ros_graph
@pytest.mark.parametrize("name", IN_PROCESS)
def test_rclpy_refuses_a_value_outside_the_range_naming_the_parameter(nodes, name):
    from rclpy.parameter import Parameter

    node = nodes[name]
    checked = 0
    for pname, s in _numeric(name):
        before = node.get_parameter(pname).value
        for value in ((int(s.hi) + 1, int(s.lo) - 1) if s.integer else (float(s.hi) + 1.0, float(s.lo) - 1.0)):
            res = node.set_parameters([Parameter(pname, value=value)])[0]
            assert not res.successful and pname in res.reason, (name, pname, value, res.reason)
            assert node.get_parameter(pname).value == before
            checked += 1
    for pname, p in params.NODES[name].items():
        if p.read_only:
            res = node.set_parameters([Parameter(pname, value=node.get_parameter(pname).value)])[0]
            assert not res.successful and pname in res.reason and "read-only" in res.reason, (name, pname)
    assert checked == 2 * len(_numeric(name))


# writable parameters whose refusal depends on more than their own value (the controller's
# state: a mode the modes file lacks, the deadman, step needing the stepping posture) or
# whose change the node acts on elsewhere; the property below asserts only that the node
# refuses what the YAML check refuses for these
_STATEFUL = {("controller", n) for n in ("operating_mode", "mode", "posture", "profile", "injection")} | \
    {("tau_z", "mode"), ("tau_z", "posture")}


@pytest.mark.ros_graph
@pytest.mark.parametrize("name", IN_PROCESS)
def test_yaml_check_and_on_set_check_agree_on_random_values(nodes, name, tmp_path):
    """Seeded: for random values in, at the edge of, and out of each writable parameter's
    range (or choices, or length, or type), the --params-file check accepts a value exactly
    when the running node does; a refusal names the parameter both times."""
    from rclpy.parameter import Parameter

    node = nodes[name]
    rng = random.Random(22)
    writable = [p for p in params.NODES[name].values() if not p.read_only]
    seen = {True: 0, False: 0}
    for _ in range(60):
        p = rng.choice(writable)
        value = _sample(rng, p)
        _, yaml_refusal = _yaml_refusal(tmp_path, name, p.name, value)
        before = node.get_parameter(p.name).value
        before = list(before) if hasattr(before, "typecode") or isinstance(before, tuple) else before
        try:
            res = node.set_parameters([Parameter(p.name, value=value)])[0]
            accepted, reason = res.successful, res.reason
        except (TypeError, AttributeError):
            # rclpy cannot even type a mixed or empty list: the node cannot take it
            accepted, reason = False, p.name
        if (name, p.name) in _STATEFUL:
            assert not (yaml_refusal and accepted), (p.name, value, yaml_refusal)
        else:
            assert accepted == (yaml_refusal is None), (p.name, value, yaml_refusal, reason)
        if not accepted:
            # rclpy's refusal of another type names no parameter (the request has one)
            assert p.name in reason or reason.startswith("Wrong parameter type"), (p.name, value, reason)
            after = node.get_parameter(p.name).value
            assert (list(after) if hasattr(after, "typecode") or isinstance(after, tuple) else after) == before
        else:
            node.set_parameters([Parameter(p.name, value=before)])
        seen[accepted] += 1
    assert seen[True] >= 5 and seen[False] >= 5, seen
