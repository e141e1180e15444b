"""Write config/sros2/policy.xml (SROS2 access control, docs/security.md) from what the nodes
declare: each node class's publications, subscriptions, services and clients as
ebert_control/nodes/node_help.py reads them from its source (the same reading that gives the
nodes' --help and docs/interfaces.md), ebert-up's own client node from ebert_control/cli/up.py,
and a short table here of the nodes that are not this repository's (joy, the observers).

    python tools/sros2_policy.py          # write it
    python tools/sros2_policy.py --check  # exit 1 if the file differs

A name the source computes from a parameter (teleop's <controller_node>/set_parameters_atomically)
takes the parameter's default (ebert_control/params.py): a node started with another value needs
its own rule. A name the generator cannot resolve is an error, not a guess.
"""
from __future__ import annotations

import argparse
import ast
import importlib
import inspect
import re
import sys
import textwrap
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ROOT = Path(__file__).resolve().parent.parent
POLICY = ROOT / "config" / "sros2" / "policy.xml"

CONTROL, TELEOP, OBSERVER = "/ebert/control", "/ebert/teleop", "/ebert/observer"

# this repository's nodes that run outside the control process (every other node of
# bringup/graph.py is in /ebert/control: ebert-up composes them, or runs them as processes)
NODE_ENCLAVE = {"teleop": TELEOP, "joy_evdev": TELEOP}
OTHER_NODES = {"joy_evdev": ("ebert_control.nodes.joy_evdev", "JoyEvdevNode")}   # not in bringup/graph.py

# nodes of other packages: (enclave, node, publishes, subscribes, why)
EXTERNAL = [
    (TELEOP, "joy_node", ["joy"], ["joy/set_feedback"], "the joy package's driver"),
    (TELEOP, "game_controller_node", ["joy"], ["joy/set_feedback"], "the joy package's SDL game-controller driver"),
    (OBSERVER, "foxglove_bridge", [], ["*"], "a laptop: subscribes, publishes and calls nothing"),
    (OBSERVER, "rviz", [], ["*"], "a laptop: subscribes, publishes and calls nothing"),
    (OBSERVER, "rosbag2_recorder", [], ["*"], "ros2 bag record on a laptop: subscribes only"),
]

INCLUDE = "/opt/ros/jazzy/share/sros2/policies/common/node.xml"
# what sros2's common node.xml grants (node/logging.xml, node/time.xml, node/parameters.xml)
COMMON_INCLUDE = {
    ("topics", "publish"): ("rosout", "parameter_events"),
    ("topics", "subscribe"): ("parameter_events", "clock"),
    ("services", "reply"): ("~/describe_parameters", "~/get_parameter_types", "~/get_parameters",
                            "~/list_parameters", "~/set_parameters", "~/set_parameters_atomically"),
}
# the services every rclpy node serves: its parameter services and the type descriptions of
# Jazzy's REP 2011; what the include does not grant is written in every profile
NODE_SERVICES = COMMON_INCLUDE[("services", "reply")] + ("~/get_type_description",)
NODE_SERVICES_WRITTEN = tuple(s for s in NODE_SERVICES if s not in COMMON_INCLUDE[("services", "reply")])
# rclpy's LifecycleNode: its services and transition events
LIFECYCLE_SERVICES = ("~/change_state", "~/get_state", "~/get_available_states", "~/get_available_transitions",
                      "~/get_transition_graph")
LIFECYCLE_TOPICS = ("~/transition_event",)


@dataclass
class Profile:
    enclave: str
    node: str
    source: str                                       # where the rules come from (a comment in the file)
    publish: list = field(default_factory=list)
    subscribe: list = field(default_factory=list)
    reply: list = field(default_factory=list)
    request: list = field(default_factory=list)

    def groups(self) -> list[tuple[str, str, list]]:
        """(element, permission, names) of the profile, in the file's order."""
        return [("topics", "publish", self.publish), ("topics", "subscribe", self.subscribe),
                ("services", "reply", self.reply), ("services", "request", self.request)]


def policy_name(name: str) -> str:
    """A name as the policy writes it in a profile of namespace /: relative ('/diagnostics' ->
    'diagnostics'), ~/ for the node's own."""
    return name[1:] if name.startswith("/") else name


def _unique(names: Iterable[str]) -> list[str]:
    return list(dict.fromkeys(names))


_PARAM_CALL = re.compile(r"""^(?:g|self\.get_parameter)\(['"](\w+)['"]\)(?:\.value)?$""")
_PLACEHOLDER = re.compile(r"<([^<>]+)>")


def _parameter_bindings(node_class: type) -> dict[str, str]:
    """{local name: parameter} of `x = self.get_parameter("p").value` in the class's methods."""
    out = {}
    for cls in node_class.__mro__:
        if not cls.__module__.startswith("ebert_control."):
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
        for n in ast.walk(tree):
            if isinstance(n, ast.Assign) and len(n.targets) == 1 and isinstance(n.targets[0], ast.Name):
                m = _PARAM_CALL.match(ast.unparse(n.value))
                if m:
                    out[n.targets[0].id] = m.group(1)
    return out


def resolve(node: str, name: str, bindings: dict) -> str:
    """A name from node_help with its <placeholders> that are parameters replaced by the defaults."""
    from ebert_control import params

    def value(m: re.Match) -> str:
        expr = m.group(1)
        pm = _PARAM_CALL.match(expr)
        pname = pm.group(1) if pm else bindings.get(expr)
        if pname is None or pname not in params.NODES.get(node, {}):
            raise SystemExit(f"sros2_policy: {node}: cannot resolve {name!r} (computed at start, not a parameter)")
        return str(params.NODES[node][pname].default)

    return _PLACEHOLDER.sub(value, name)


def node_profile(enclave: str, node: str, node_class: type) -> Profile:
    from rclpy.lifecycle import LifecycleNode

    from ebert_control.nodes.node_help import interface

    c = interface(node_class)
    bindings = _parameter_bindings(node_class)
    p = Profile(enclave, node, f"{node_class.__module__}.{node_class.__name__}")
    if node == "recorder":
        # its subscriptions are its `topics` parameter, which takes only the stack's topics
        from ebert_control.recording.bag import STACK_TOPICS

        subscribes = list(STACK_TOPICS)
    else:
        subscribes = [resolve(node, t, bindings) for t, _, _ in c.subscribes]
    p.publish = [resolve(node, t, bindings) for t, _, _ in c.publishes]
    p.subscribe = subscribes
    p.reply = [resolve(node, t, bindings) for t, _, _ in c.services]
    p.request = [resolve(node, t, bindings) for t, _, _ in c.clients]
    if issubclass(node_class, LifecycleNode):
        p.publish += LIFECYCLE_TOPICS
        p.reply += LIFECYCLE_SERVICES
    return p


def up_client_profile() -> Profile:
    """ebert-up's own node (`ebert_up`, cli/up.py): its topics as node_help reads them from the
    module, and the services it calls through _client_calls' helpers (trigger(name),
    set_params(target, ...)) with the names given to them."""
    from ebert_control.cli import up
    from ebert_control.nodes.node_help import _Collector, _Scope

    tree = ast.parse(inspect.getsource(up))
    c = _Collector(up)
    c.walk(tree, _Scope())
    helpers: dict[str, tuple[str, ast.expr]] = {}  # helper -> (its argument, service-name template)
    order: list[str] = []                          # the helpers as _client_calls returns them
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef) and fn.name == "_client_calls":
            for inner in fn.body:
                if isinstance(inner, ast.Return) and isinstance(inner.value, ast.Tuple):
                    order = [ast.unparse(e) for e in inner.value.elts]
                if not isinstance(inner, ast.FunctionDef):
                    continue
                for call in ast.walk(inner):
                    if isinstance(call, ast.Call) and ast.unparse(call.func).endswith("create_client"):
                        helpers[inner.name] = (inner.args.args[0].arg, call.args[1])
    if not helpers or sorted(order) != sorted(helpers):
        raise SystemExit(f"sros2_policy: cli/up.py: _client_calls returns {order}, its clients are {sorted(helpers)}")
    calls: list[tuple[str, ast.expr]] = []
    for call in ast.walk(tree):
        if not isinstance(call, ast.Call) or not call.args:
            continue
        if isinstance(call.func, ast.Subscript):
            # _client_calls(...)[1]("controller", ...): a helper by its index
            idx = call.func.slice
            if (isinstance(idx, ast.Constant) and isinstance(idx.value, int)
                    and ast.unparse(call.func.value).startswith("_client_calls(")):
                calls.append((order[idx.value], call.args[0]))
        elif isinstance(call.func, ast.Name) and call.func.id in helpers:
            calls.append((call.func.id, call.args[0]))
    request = []
    for helper, given in calls:
        if not (isinstance(given, ast.Constant) and isinstance(given.value, str)):
            continue                               # the helper's own body (its argument)
        arg, template = helpers[helper]
        request.append(_substitute(template, arg, given.value))
    p = Profile(CONTROL, "ebert_up", "ebert_control.cli.up (the client node of ebert-up)")
    p.publish = [t for t, _, _ in c.publishes]
    p.subscribe = [t for t, _, _ in c.subscribes]
    p.request = request
    return p


def _substitute(template: ast.expr, arg: str, value: str) -> str:
    """A helper's create_client name (its argument, or an f-string of it) for one call's value."""
    if isinstance(template, ast.Constant):
        return str(template.value)
    if isinstance(template, ast.Name) and template.id == arg:
        return value
    if isinstance(template, ast.JoinedStr):
        out = ""
        for piece in template.values:
            if isinstance(piece, ast.Constant):
                out += str(piece.value)
            elif isinstance(piece, ast.FormattedValue) and isinstance(piece.value, ast.Name) and piece.value.id == arg:
                out += value
            else:
                raise SystemExit(f"sros2_policy: cli/up.py: cannot resolve {ast.unparse(template)}")
        return out
    raise SystemExit(f"sros2_policy: cli/up.py: cannot resolve {ast.unparse(template)}")


def profiles() -> list[Profile]:
    """Every profile of the policy, enclave by enclave, with its names as the policy writes them."""
    from ebert_control.bringup.graph import GENERATED_INPUT_NODES, NODES

    out = []
    for node, (module, cls) in {**NODES, **GENERATED_INPUT_NODES, **OTHER_NODES}.items():
        node_class = getattr(importlib.import_module(module), cls)
        out.append(node_profile(NODE_ENCLAVE.get(node, CONTROL), node, node_class))
    out.append(up_client_profile())
    for enclave, node, pub, sub, why in EXTERNAL:
        out.append(Profile(enclave, node, why, publish=list(pub), subscribe=list(sub)))
    for p in out:
        p.reply += NODE_SERVICES_WRITTEN
        for _, _, names in p.groups():
            names[:] = _unique(policy_name(n) for n in names)
    order = [CONTROL, TELEOP, OBSERVER]
    return sorted(out, key=lambda p: order.index(p.enclave))          # stable: source order within an enclave


HEADER = """<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 access control for the eBert stack (ros2 security, docs/security.md), written by
     tools/sros2_policy.py from what the nodes declare in their source (nodes/node_help.py, as
     their -help and docs/interfaces.md): edit the nodes, not this file, and run
     `python tools/sros2_policy.py` (a test checks it, and compares it with a running graph).
     Three enclaves, one per kind of process:
       /ebert/control  the control chain (ebert-up composed, or each chain node as a process):
                       the only one that may publish motor_commands and serve the bridge's
                       enable / reset / lifecycle services
       /ebert/teleop   teleop and the Joy drivers: e_stop, deadman, cmd_vel, joy, and the
                       controller's set_parameters_atomically
       /ebert/observer a laptop, Foxglove, RViz, a recorder: may subscribe, nothing else
     Topic and service names are relative to the root namespace; ~/ is the node's own.
     Every profile includes sros2's common node permissions (rosout, parameter events, its own
     parameter services, /clock; node.xml below comes from the sros2 package of an apt-installed
     Jazzy) and names ~/get_type_description, which every Jazzy node serves. Untested here: the
     PyPI Fast DDS has no security. -->
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
"""


def render(ps: list[Profile]) -> str:
    lines = [HEADER.rstrip("\n")]
    enclave = None
    for p in ps:
        if p.enclave != enclave:
            if enclave is not None:
                lines += ["      </profiles>", "    </enclave>"]
            enclave = p.enclave
            lines += [f'    <enclave path="{enclave}">', "      <profiles>"]
        lines.append(f"        <!-- {escape(p.source)} -->")
        lines.append(f'        <profile ns="/" node="{p.node}">')
        lines.append(f'          <xi:include href="{INCLUDE}" xpointer="xpointer(/profile/*)"/>')
        for element, permission, names in p.groups():
            if not names:
                continue
            item = element[:-1]
            lines.append(f'          <{element} {permission}="ALLOW">')
            lines += [f"            <{item}>{escape(n)}</{item}>" for n in names]
            lines.append(f"          </{element}>")
        lines.append("        </profile>")
    lines += ["      </profiles>", "    </enclave>", "  </enclaves>", "</policy>", ""]
    return "\n".join(lines)


def text() -> str:
    """The policy file as it must be."""
    return render(profiles())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 if the file differs")
    args = ap.parse_args(argv)
    want = text()
    if POLICY.is_file() and POLICY.read_text() == want:
        return 0
    if args.check:
        print(f"differs from the nodes' source: {POLICY.relative_to(ROOT)} (python tools/sros2_policy.py writes it)",
              file=sys.stderr)
        return 1
    POLICY.write_text(want)
    return 0


if __name__ == "__main__":
    sys.exit(main())
