"""Settings are typed values: config.load gives frozen dataclasses generated from the schema,
and no module outside config.py reads them by string key."""
import ast
import dataclasses
import pickle
from pathlib import Path

import pytest

from ebert_control import config
from ebert_control.schema import ConfigError, List, Map

REPO = Path(__file__).resolve().parent.parent
KINDS = ("robot", "controller", "bridge", "modes", "modes_published", "teleop", "gaitmap")


def _sections(value):
    """Every dataclass within settings (the value itself included)."""
    if dataclasses.is_dataclass(value):
        yield value
        for f in dataclasses.fields(value):
            yield from _sections(getattr(value, f.name))
    elif isinstance(value, config.Entries):
        for v in value.values():
            yield from _sections(v)
    elif isinstance(value, tuple):
        for v in value:
            yield from _sections(v)


@pytest.mark.parametrize("kind", KINDS)
def test_load_gives_frozen_dataclasses_all_the_way_down(kind):
    settings = config.load(kind)
    assert isinstance(settings, config.settings_type(kind))
    sections = list(_sections(settings))
    assert len(sections) > 1
    for s in sections:
        assert dataclasses.is_dataclass(s) and type(s).__dataclass_params__.frozen
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(s, dataclasses.fields(s)[0].name, None)
    with pytest.raises(TypeError):
        settings["x"]                                             # no string-keyed reads
    assert pickle.loads(pickle.dumps(settings)) == settings      # to worker processes


def test_the_types_are_the_schema():
    bridge = config.load("bridge")
    assert [f.name for f in dataclasses.fields(bridge)] == list(config.BRIDGE_SCHEMA.fields)
    assert [f.name for f in dataclasses.fields(bridge.safety)] == list(config.BRIDGE_SCHEMA.fields["safety"].fields)
    assert isinstance(bridge.can.buses, tuple) and type(bridge.can.buses[0]).__name__ == "BridgeCanBus"
    modes = config.load("modes")
    assert isinstance(modes.postures, config.Entries) and isinstance(modes.postures["standing"].modes[3].w, tuple)


@pytest.mark.parametrize("kind", KINDS)
def test_as_dict_is_the_validated_file(kind):
    settings = config.load(kind)
    spec = config.SCHEMAS[kind]
    raw = config._read_yaml(config.file_of(kind))
    assert config.as_dict(settings) == spec.check(raw, "", kind)
    assert config.from_data(kind, config.as_dict(settings)) == settings


def test_with_values_replaces_and_checks_by_the_schema():
    bridge = config.load("bridge")
    held = config.with_values(bridge, {"safety.safe_hold_time": 2.5, "can.emulator": "process"})
    assert held.safety.safe_hold_time == 2.5 and held.can.emulator == "process"
    assert bridge.safety.safe_hold_time != 2.5 or bridge.can.emulator != "process"      # the original kept
    assert held.safety.velocity_limit == bridge.safety.velocity_limit
    ctl = config.with_values(config.load("controller"), {"profiles.sim.excitation.3.velocity_limit": 1.0})
    assert ctl.profiles["sim"].excitation[3].velocity_limit == 1.0
    with pytest.raises(ConfigError) as exc:
        config.with_values(bridge, {"safety.safe_hold_time": 9.0}, "overrides")
    assert str(exc.value) == "overrides: key 'safety.safe_hold_time': value 9.0 is above the maximum 5.0 s"
    with pytest.raises(ConfigError, match="key 'safety.hold': unknown key"):
        config.with_values(bridge, {"safety.hold": 1.0})
    with pytest.raises(ConfigError, match="key 'nowhere': not a section"):
        config.with_values(bridge, {"nowhere.x": 1.0})


# ---- no module outside config.py subscripts what config.load gives -------------------------

_LOADERS = {"load", "load_config"}


def _is_load(node):
    """config.load(...), load_config(...), ..."""
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (isinstance(f, ast.Attribute) and f.attr == "load" and isinstance(f.value, ast.Name)
            and f.value.id == "config") or (isinstance(f, ast.Name) and f.id == "load_config")


def _root(node):
    """The load call or the name at the root of an attribute chain (a.b.c -> a), else None."""
    while isinstance(node, ast.Attribute):
        node = node.value
    return node


def _map_at(spec, attrs):
    """The spec an attribute chain reaches from `spec` (None when it leaves the schema's Maps)."""
    for a in attrs:
        if isinstance(spec, List):
            return None
        if not isinstance(spec, Map) or a not in spec.fields:
            return None
        spec = spec.fields[a]
    return spec


def _kind(call):
    arg = call.args[1] if isinstance(call.func, ast.Name) and len(call.args) > 1 else (call.args[0] if call.args
                                                                                       else None)
    return arg.value if isinstance(arg, ast.Constant) and arg.value in config.SCHEMAS else None


def _scopes(tree):
    """The module and every function: the nodes of each, its nested functions left out."""
    def own(scope):
        stack = list(ast.iter_child_nodes(scope))
        while stack:
            node = stack.pop()
            yield node
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                stack.extend(ast.iter_child_nodes(node))
    yield list(own(tree))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield list(own(node))


def _string_reads(tree):
    """(line, text) of every string subscript of a load result, or of a section of one that is
    a Map by the schema (a Table is a lookup by mode, posture or profile), as far as the names
    bound to load results in each function (or the module, or `self.x` anywhere) tell."""
    out = []
    instance = {}                             # self.x = config.load(...): (kind, attribute chain)
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and _is_load(node.value):
            for t in node.targets:
                if isinstance(t, ast.Attribute):
                    instance[ast.unparse(t)] = (_kind(node.value), [])
    for nodes in _scopes(tree):
        bound, other = dict(instance), set()
        assigns = [n for n in nodes if isinstance(n, ast.Assign)]
        for _ in range(3):                    # x = load(...); y = x.a; z = y.b
            for node in assigns:
                value = node.value
                chain, base = [], value
                while isinstance(base, ast.Attribute) and ast.unparse(base) not in bound:
                    chain.insert(0, base.attr)
                    base = base.value
                if _is_load(base):
                    found = (_kind(base), chain)
                elif isinstance(value, ast.Attribute) and ast.unparse(base) in bound:
                    kind, prefix = bound[ast.unparse(base)]
                    found = (kind, prefix + chain)
                else:
                    found = None
                for t in node.targets:
                    if isinstance(t, ast.Name):
                        if found is not None:
                            bound[t.id] = found
                        else:
                            other.add(t.id)
        for name in other:                    # bound to something else too: not known to be settings
            bound.pop(name, None)
        for node in nodes:
            if not isinstance(node, ast.Subscript) or not isinstance(node.slice, ast.Constant) \
                    or not isinstance(node.slice.value, str):
                continue
            chain, base = [], node.value
            while isinstance(base, ast.Attribute) and ast.unparse(base) not in bound:
                chain.insert(0, base.attr)
                base = base.value
            if _is_load(base):
                kind = _kind(base)
            elif ast.unparse(base) in bound:
                kind, prefix = bound[ast.unparse(base)]
                chain = prefix + chain
            else:
                continue
            if kind is None:
                spec = Map({}) if not chain else None
            else:
                spec = _map_at(config.SCHEMAS[kind], chain)
            if isinstance(spec, Map):
                out.append((node.lineno, ast.unparse(node)))
    return sorted(set(out))


def test_the_walk_finds_string_reads():
    text = ('s = config.load("bridge")\nx = s["safety"]\ny = s.safety["velocity_limit"]\n'
            'z = config.load("modes").postures["standing"]\nw = load_config(self, "bridge", "p")["rate_hz"]\n'
            'c = config.load("controller").common\nr = c["rate_hz"]\n')
    assert [line for line, _ in _string_reads(ast.parse(text))] == [2, 3, 5, 7]


def test_no_module_reads_settings_by_string_key():
    found = []
    for package in ("ebert_control", "ebert_emulation", "tools", "test"):
        for path in sorted((REPO / package).rglob("*.py")):
            if path == REPO / "ebert_control" / "config.py" or path == Path(__file__):
                continue
            for line, text in _string_reads(ast.parse(path.read_text())):
                found.append(f"{path.relative_to(REPO)}:{line}: {text}")
    assert not found, "\n".join(found)
