"""The node graph of the stack, its parameters, and the Graph that runs it: shared by ebert-up,
the benchmarks and the tests."""
from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

from rclpy.parameter import Parameter

from ..nodes.configuration import StartupError

# executable name -> (module, class)
NODES = {
    "hardware_bridge": ("ebert_control.nodes.hardware_bridge", "HardwareBridgeNode"),
    "sea_torque": ("ebert_control.nodes.sea_torque", "SeaTorqueNode"),
    "imu_fusion": ("ebert_control.nodes.imu_fusion", "ImuFusionNode"),
    "tau_z": ("ebert_control.nodes.tau_z", "TauZNode"),
    "controller": ("ebert_control.nodes.controller", "ControllerNode"),
    "teleop": ("ebert_control.nodes.teleop", "TeleopNode"),
    "recorder": ("ebert_control.nodes.recorder", "RecorderNode"),
    "state_publisher": ("ebert_control.nodes.state_publisher", "StatePublisherNode"),
}

# nodes that need a file generated for this robot before they can start (the gait node: the
# gait map, config/gaitmap.yaml, built by ebert-sim gaitmap for the current rows): started
# only when asked for (ebert-up --cmd-vel, --extra gait)
GENERATED_INPUT_NODES = {
    "gait": ("ebert_control.nodes.gait", "GaitNode"),
}


def node_entry(name: str) -> tuple[str, str]:
    """(module, class) of a node of the stack."""
    return NODES[name] if name in NODES else GENERATED_INPUT_NODES[name]


# composed nodes torn down before the others: the drives are disabled first
TEARDOWN_FIRST = ("hardware_bridge",)

CONTROL_CHAIN = ["hardware_bridge", "sea_torque", "imu_fusion", "tau_z", "controller"]


@dataclass
class NodeSpec:
    """One node of a graph: which (name: a node of the stack, or any name with a factory), its
    parameter overrides and files, its namespace. factory: the node class or a callable taking
    the node's keyword arguments (parameter_overrides, cli_args, namespace); default: the
    stack's class of that name."""

    name: str
    params: dict = field(default_factory=dict)
    params_files: list = field(default_factory=list)    # --ros-args --params-file; params win over them
    namespace: str = ""
    factory: Callable | None = None

    def node_class(self):
        if self.factory is not None:
            return self.factory
        module, cls = node_entry(self.name)
        return getattr(importlib.import_module(module), cls)

    def create(self):
        """The node, in this process; it logs its 'up' line (as nodes/startup.run does)."""
        from ..nodes.startup import log_up

        overrides = [Parameter(k, value=v) for k, v in self.params.items()]
        cli = ["--ros-args"] + [a for f in self.params_files for a in ("--params-file", str(f))] if self.params_files \
            else None
        node = self.node_class()(parameter_overrides=overrides, cli_args=cli, namespace=self.namespace or None)
        log_up(node)
        return node

    def ros_args(self) -> list[str]:
        out = ["--ros-args"]
        for f in self.params_files:
            out += ["--params-file", str(f)]
        if self.namespace:
            out += ["-r", f"__ns:={self.namespace}"]
        for k, v in self.params.items():
            out += ["-p", f"{k}:={_param_text(v)}"]
        return out


def _param_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param_text(x) for x in v) + "]"
    return str(v)


def chain_specs(mode: int = 3, posture: str = "standing", profile: str = "sim", velocity_limit: float | None = None,
                plant: str = "", extra: tuple = (), overrides: dict | None = None) -> list[NodeSpec]:
    """The control chain (bridge .. controller) for one mode, posture and profile.

    overrides: node name -> {parameter: value}, applied last."""
    bridge = {"plant": plant} if plant else {}
    if velocity_limit is not None:
        bridge["velocity_limit"] = velocity_limit
    specs = [NodeSpec("hardware_bridge", bridge), NodeSpec("sea_torque"), NodeSpec("imu_fusion"),
             NodeSpec("tau_z", {"mode": mode, "posture": posture}),
             NodeSpec("controller", {"mode": mode, "posture": posture, "profile": profile})]
    specs += [NodeSpec(n) for n in extra]
    for spec in specs:
        spec.params.update((overrides or {}).get(spec.name, {}))
    return specs


def in_process(specs: list[NodeSpec]) -> list[NodeSpec]:
    """The specs for one process: the 1 kHz streams between its nodes skip DDS
    (use_intra_process_comms, nodes/streams.py says how and why)."""
    from ..nodes.streams import INTRA_PROCESS_PARAMETER

    for spec in specs:
        spec.params[INTRA_PROCESS_PARAMETER] = True
    return specs


class NodeBuildError(StartupError):
    """A node of a graph refused to start (StartupError: bad configuration); names the node."""

    def __init__(self, node: str, cause: BaseException):
        super().__init__(f"{node}: {cause}")
        self.node = node


PROCESS_STOP_TIMEOUT = 20.0      # s a node process has to end after SIGINT before it is killed


class Graph:
    """One owner of a running graph: builds its nodes from their specs, runs them on one
    executor, and tears everything down in one place.

        with Graph(in_process(chain_specs(mode=3))) as graph:
            graph.enable()
            graph.spin_for(10.0)

    Building (entering the context) creates the composed nodes in the order of `specs`, each in
    this process on one executor of kind `executor` ("events", "single"), then starts the
    `processes` specs each as its own process (python -m <node module> with the spec's ROS
    arguments). The bridge configures itself as it is built (opens the buses, checks the
    drives; they stay disabled); enable() activates it on request (as its ~/enable service
    does): the Graph never enables the drives by itself. A node that fails to build tears down
    what was built and the error is raised with the node named: a StartupError as
    NodeBuildError ("<node>: <reason>"), anything else as itself with a note naming the node.

    Teardown (leaving the context, or close(); once, whatever called it): a composed hardware
    bridge first, so that its drives are disabled before anything else is torn down, then the
    rest in reverse order of construction: a node process is sent SIGINT and waited for (killed after
    PROCESS_STOP_TIMEOUT s; `killed` names it), a composed node's on_shutdown() is called (the
    bridge disables the drives and lets the buses go) and the node is removed from the
    executor and destroyed; then the executor is shut down. An exception in one node's teardown
    does not stop the others'; the first is raised at the end.

    rclpy is initialised and shut down by the caller. files: the process's parameter files,
    checked (configuration.checked_parameter_files): every key they address to a composed node
    must be one it declared."""

    def __init__(self, specs, executor: str = "events", processes=(), files=None, flag=None,
                 process_stderr=None):
        self.specs, self.process_specs = list(specs), list(processes)
        self.executor_kind, self.files, self.flag = executor, files, flag
        self.process_stderr = process_stderr
        self.executor = None
        self.nodes: list = []                        # composed, in construction order
        self.processes: list = []                    # (spec name, Popen), in start order
        self.killed: list[str] = []                  # node processes that had to be killed
        self._built: list = []                       # ("node", node) | ("process", (name, Popen))
        self._closed = False

    # ---- building -------------------------------------------------------------------------------
    def __enter__(self) -> Graph:
        return self.build()

    def __exit__(self, *exc) -> None:
        self.close()

    def build(self) -> Graph:
        from ..nodes.spinning import make_executor

        if self.executor is not None or self._closed:
            raise RuntimeError("a Graph is built once")
        self.executor = make_executor(self.executor_kind)
        try:
            for spec in self.specs:
                self._create(spec)
            for spec in self.process_specs:
                module = node_entry(spec.name)[0]
                proc = subprocess.Popen([sys.executable, "-m", module] + spec.ros_args(), env=dict(os.environ),
                                        stderr=self.process_stderr)
                self.processes.append((spec.name, proc))
                self._built.append(("process", (spec.name, proc)))
        except BaseException as exc:
            try:
                self.close()
            except BaseException as teardown:        # noqa: BLE001 - the build's error is the one to see
                exc.add_note(f"and tearing down what was built raised {teardown!r}")
            raise
        return self

    def _create(self, spec: NodeSpec):
        from ..nodes.configuration import create_checked

        try:
            node = create_checked(spec.create, self.files) if self.files is not None else spec.create()
        except StartupError as exc:
            raise NodeBuildError(spec.name, exc) from exc
        except BaseException as exc:
            exc.add_note(f"while building node {spec.name!r} of the graph")
            raise
        self.nodes.append(node)
        self._built.append(("node", node))
        self.executor.add_node(node)
        return node

    def add(self, spec: NodeSpec):
        """Build one more composed node into the built graph (last in construction order, so
        first at teardown) and return it; a failure raises as in build(), the rest runs on."""
        if self.executor is None:
            raise RuntimeError("Graph.add: build the graph first")
        return self._create(spec)

    def node(self, name: str):
        """The composed node of that name (KeyError naming the nodes there are)."""
        for n in self.nodes:
            if n.get_name() == name:
                return n
        raise KeyError(f"no composed node {name!r} (nodes: {', '.join(n.get_name() for n in self.nodes)})")

    def has_node(self, name: str) -> bool:
        return any(n.get_name() == name for n in self.nodes)

    # ---- running --------------------------------------------------------------------------------
    def enable(self) -> tuple[bool, str]:
        """Activate the composed bridge (its ~/enable): (accepted, reason)."""
        return self.node("hardware_bridge").enable()

    def spin_for(self, seconds: float) -> None:
        from ..nodes.spinning import spin_for

        spin_for(self.executor, seconds, self.flag)

    def spin_until_shutdown(self, until=None) -> None:
        """Spin until the flag (SIGINT, SIGTERM) or until() is set."""
        from ..nodes.spinning import spin_until_shutdown

        spin_until_shutdown(self.executor, self.flag, until)

    def exit_status(self) -> tuple[str, int] | None:
        """(node, status) of the first composed node that asked to end the process (the bridge
        after an unrecoverable error), else None."""
        for n in self.nodes:
            status = getattr(n, "exit_status", None)
            if status is not None:
                return n.get_name(), status
        return None

    # ---- teardown -------------------------------------------------------------------------------
    def close_node(self, name: str) -> None:
        """Tear one composed node down now (on_shutdown, removed, destroyed), e.g. the recorder
        to read its finished bag while the rest runs on."""
        node = self.node(name)
        self.nodes.remove(node)
        self._built.remove(("node", node))
        try:
            node.on_shutdown()
        finally:
            self.executor.remove_node(node)
            node.destroy_node()

    def close(self) -> None:
        """Tear everything down, once: a composed hardware bridge first (its drives are disabled
        before anything else is torn down, however long the others take, e.g. a recorder
        finishing its bag), then the rest in reverse order of construction."""
        if self._closed:
            return
        self._closed = True
        first: BaseException | None = None
        built, self._built = self._built, []
        for kind, item in built:                     # every process asked at once, then waited for
            if kind == "process" and item[1].poll() is None:
                item[1].send_signal(signal.SIGINT)
        bridges = [b for b in built if b[0] == "node" and b[1].get_name() in TEARDOWN_FIRST]
        for kind, item in bridges + [b for b in reversed(built) if b not in bridges]:
            try:
                if kind == "process":
                    name, proc = item
                    try:
                        proc.wait(timeout=PROCESS_STOP_TIMEOUT)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait()
                        self.killed.append(name)
                else:
                    try:
                        item.on_shutdown()
                    finally:
                        self.executor.remove_node(item)
                        item.destroy_node()
            except BaseException as exc:             # noqa: BLE001 - the rest are torn down all the same
                if first is None:
                    first = exc
        self.nodes, self.processes = [], []
        ex, self.executor = self.executor, None
        if ex is not None:
            ex.shutdown()
        if first is not None:
            raise first
