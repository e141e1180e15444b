"""`<node> --help` / `-h`: a node's parameters (defaults, units), topics and services, read
from the node's own source, without creating the node: nothing is initialised, no
configuration is loaded, no hardware or file is touched.

The interface is what the node class declares: its parameters as params.py has them (the
node's module name is its name there; a `declare_parameter(name, default,
ParameterDescriptor(description=...))` in its source counts too), every publisher,
subscription, service and client it creates (`stream_publisher`, `stream_subscription`,
`create_publisher`, ...), found in its methods' syntax tree. A name or default that the
source computes at run time (from a configuration file) is shown as such. The parameters
every node gets from nodes/affinity.py and nodes/streams.py (cpu_affinity, use_intra_process_comms, qos_overrides)
follow. A test compares this with the parameters and topics of the nodes as constructed.
"""
from __future__ import annotations

import ast
import inspect
import sys
import textwrap

PUBLISHERS = {"stream_publisher": 1, "create_publisher": 0}        # call name -> index of the type argument
SUBSCRIPTIONS = {"stream_subscription": 1, "create_subscription": 0}
SERVICES = {"create_service": 0}
CLIENTS = {"create_client": 0}
COMMON_NAMES = ("cpu_affinity", "use_intra_process_comms")           # nodes/streams.py, nodes/affinity.py declare them
STREAM_QOS_NOTE = ("qos_overrides./<topic>.subscription.depth|history|reliability: the standard QoS overrides of "
                   "each 1 kHz input (default depth 1, best effort)")


def wants_help(argv) -> bool:
    """-h or --help among the node's own arguments (before --ros-args)."""
    for a in argv[1:]:
        if a == "--ros-args":
            return False
        if a in ("-h", "--help"):
            return True
    return False


def _call_name(call: ast.Call) -> str:
    f = call.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


class _Scope:
    """Literal values bound by enclosing `for a, b in <literal>` loops and `x = <literal>` assignments."""

    def __init__(self):
        self.literals: dict = {}

    def value(self, node):
        try:
            return True, ast.literal_eval(node)
        except (ValueError, SyntaxError, TypeError):
            pass
        if isinstance(node, ast.Name) and node.id in self.literals:
            return True, self.literals[node.id]
        return False, None


def _iter_values(scope: _Scope, it) -> list | None:
    ok, v = scope.value(it)
    if ok and isinstance(v, (list, tuple)):
        return list(v)
    if isinstance(it, ast.Call) and isinstance(it.func, ast.Attribute) and it.func.attr == "items":
        ok, d = scope.value(it.func.value)
        if ok and isinstance(d, dict):
            return list(d.items())
    return None


def _bindings(target, value) -> dict:
    if isinstance(target, ast.Name):
        return {target.id: value}
    if isinstance(target, ast.Tuple) and isinstance(value, (tuple, list)) and len(value) == len(target.elts):
        out = {}
        for t, v in zip(target.elts, value, strict=True):
            out.update(_bindings(t, v))
        return out
    return {}


class _Collector:
    def __init__(self, module):
        self.module = module
        self.parameters: list = []            # (name, default text, description)
        self.publishes: list = []             # (topic, type, note)
        self.subscribes: list = []
        self.services: list = []
        self.clients: list = []
        self.imports: dict = {}               # local name -> (package, msg|srv, type) of in-method imports

    def text(self, node, scope: _Scope, what: str) -> str:
        ok, v = scope.value(node)
        if ok:
            return v if isinstance(v, str) else repr(v)
        if isinstance(node, ast.JoinedStr):
            parts = []
            for piece in node.values:
                if isinstance(piece, ast.Constant):
                    parts.append(str(piece.value))
                elif isinstance(piece.value, ast.Name) and isinstance(getattr(self.module, piece.value.id, None),
                                                                      (int, float, str)):
                    parts.append(str(getattr(self.module, piece.value.id)))   # a module constant
                else:
                    parts.append("<" + ast.unparse(piece.value) + ">")
            return "".join(parts)
        return f"<{ast.unparse(node)}, computed at start>"

    def type_name(self, node) -> str:
        name = ast.unparse(node)
        if name in self.imports:                      # imported inside a method
            pkg, kind, real = self.imports[name]
            return f"{pkg}/{kind}/{real}"
        obj = getattr(self.module, name, None) if isinstance(node, ast.Name) else None
        mod = getattr(obj, "__module__", "") or ""
        parts = mod.split(".")
        if len(parts) >= 2 and parts[1] in ("msg", "srv"):
            return f"{parts[0]}/{parts[1]}/{name}"
        return name if isinstance(node, ast.Name) else "(per topic)"

    def call(self, call: ast.Call, scope: _Scope) -> None:
        name = _call_name(call)
        args = call.args
        if name == "declare_parameter" and args:
            pname = self.text(args[0], scope, "name")
            if len(args) > 1:
                ok, default = scope.value(args[1])
                if ok:
                    dtext = "''" if default == "" else repr(default).replace("True", "true").replace("False", "false")
                elif ast.unparse(args[1]).startswith("Parameter.Type."):
                    dtext = "(unset)"
                else:
                    dtext = "(from the configuration)"
            else:
                dtext = "(unset)"
            desc, read_only = "", False
            for a in args[2:3] + [k.value for k in call.keywords if k.arg == "descriptor"]:
                if isinstance(a, ast.Call):
                    for kw in a.keywords:
                        if kw.arg == "description":
                            desc = self.text(kw.value, scope, "description")
                        elif kw.arg == "read_only":
                            read_only = scope.value(kw.value) == (True, True)
            self.parameters.append((pname, dtext, desc + ("; read-only" if read_only else "")))
        table = next(((t, kind) for kind, t in (("publishes", PUBLISHERS), ("subscribes", SUBSCRIPTIONS),
                                                 ("services", SERVICES), ("clients", CLIENTS)) if name in t), None)
        if table is not None:
            t, kind = table
            i = t[name]
            if len(args) > i + 1:
                entry = (self.text(args[i + 1], scope, "topic"), self.type_name(args[i]),
                         "1 kHz stream" if name.startswith("stream_") else "")
                getattr(self, kind).append(entry)
        if name == "StaleReporter":
            self.publishes.append(("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "1 Hz, input freshness"))

    def walk(self, node, scope: _Scope) -> None:
        if isinstance(node, ast.For):
            values = _iter_values(scope, node.iter)
            if values:
                for v in values:
                    inner = _Scope()
                    inner.literals = {**scope.literals, **_bindings(node.target, v)}
                    for child in node.body:
                        self.walk(child, inner)
                return
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            ok, v = scope.value(node.value)
            if ok:
                scope.literals[node.targets[0].id] = v
        if isinstance(node, ast.ImportFrom) and node.module and node.module.count(".") == 1:
            pkg, kind = node.module.split(".")
            if kind in ("msg", "srv"):
                for alias in node.names:
                    self.imports[alias.asname or alias.name] = (pkg, kind, alias.name)
        if isinstance(node, ast.Call):
            self.call(node, scope)
        for child in ast.iter_child_nodes(node):
            self.walk(child, scope)


def default_text(p) -> str:
    """A parameter's default as --help and docs/interfaces.md show it."""
    from .. import params

    if p.from_config:
        return "(from the configuration)"
    if p.default is params.UNSET:
        return "(unset)"
    return "''" if p.default == "" else repr(p.default).replace("True", "true").replace("False", "false")


def _row(p) -> tuple:
    return p.name, default_text(p), p.text() + ("; read-only" if p.read_only else "")


def common_rows() -> list:
    """The rows of the parameters every node gets from nodes/streams.py and nodes/affinity.py."""
    from .. import params

    return [_row(params.COMMON_BY_NAME[n]) for n in COMMON_NAMES]


def spec_rows(node_name: str) -> list:
    """(name, default text, description) of a node's parameters in params.py ([] if it has none there)."""
    from .. import params

    if node_name not in params.NODES:
        return []
    return [_row(p) for p in params.NODES[node_name].values()]


def interface(node_class) -> _Collector:
    """What the node class declares: parameters, topics, services, clients (source order,
    methods of the class and of its eBert base classes)."""
    module = sys.modules[node_class.__module__]
    c = _Collector(module)
    c.parameters.extend(spec_rows(node_class.__module__.rsplit(".", 1)[-1]))
    ours = [k for k in node_class.__mro__ if k.__module__ == "__main__" or k.__module__.startswith("ebert_control.")]
    for cls in reversed(ours):
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
        c.walk(tree, _Scope())
    seen = set()
    for kind in ("publishes", "subscribes", "services", "clients"):
        rows = []
        for row in getattr(c, kind):
            if (kind, row[0]) not in seen:
                seen.add((kind, row[0]))
                rows.append(row)
        setattr(c, kind, rows)
    return c


def help_text(node_class, program: str) -> str:
    c = interface(node_class)
    module = sys.modules[node_class.__module__]
    doc = inspect.getdoc(module) or ""
    lines = [f"usage: {program} [--help] [--ros-args -p NAME:=VALUE ... -r FROM:=TO ...]", ""]
    if doc:
        lines += [doc, ""]
    params = c.parameters + [p for p in common_rows() if p[0] not in {q[0] for q in c.parameters}]
    w = max((len(p[0]) for p in params), default=10)
    d = max((len(p[1]) for p in params), default=8)
    lines.append("parameters (name, default, unit and meaning):")
    lines += [f"  {n:<{w}}  {dflt:<{d}}  {desc}".rstrip() for n, dflt, desc in params]
    if any(s[2] == "1 kHz stream" for s in c.subscribes):
        lines.append(f"  {STREAM_QOS_NOTE}")
    for title, rows in (("subscribes", c.subscribes), ("publishes", c.publishes), ("services (~ = this node's name)",
                                                                                    c.services),
                        ("calls", c.clients)):
        if rows:
            tw = max(len(r[0]) for r in rows)
            lines += ["", f"{title}:"]
            lines += [f"  {topic:<{tw}}  {typ}" + (f"  ({note})" if note else "") for topic, typ, note in rows]
    lines += ["", "Exit status: 0 on Ctrl-C / SIGTERM, 2 when the node cannot start (the reason on one line)."]
    return "\n".join(lines)


def print_help(node_class, argv) -> int:
    import os

    program = os.path.basename(argv[0]) if argv and argv[0] else node_class.__name__
    if program in ("__main__.py", "-c", "-m"):
        program = node_class.__module__.rsplit(".", 1)[-1]
    program = program.removesuffix(".py")
    print(help_text(node_class, program))
    return 0


_INFRASTRUCTURE = {"describe_parameters", "get_parameters", "get_parameter_types", "list_parameters",
                   "set_parameters", "set_parameters_atomically", "get_type_description", "rosout", "parameter_events"}


def connections(node) -> str:
    """The node's live subscriptions, publishers and clients (rclpy's own parameter services
    and /rosout left out), for its 'up' line; its services are in --help and `ros2 service list`."""
    def names(entities, attr):
        out = set()
        for e in entities:
            name = getattr(e, attr, "")
            if name.rsplit("/", 1)[-1] not in _INFRASTRUCTURE:
                out.add(name)
        return sorted(out)

    parts = []
    for title, entities, attr in (("subscribes", node.subscriptions, "topic_name"),
                                  ("publishes", node.publishers, "topic_name"), ("calls", node.clients, "srv_name")):
        found = names(entities, attr)
        if found:
            parts.append(f"{title} {', '.join(found)}")
    return "; ".join(parts) or "no topics"
