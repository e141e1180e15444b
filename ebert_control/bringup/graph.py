"""The node graph of the stack and its parameters, shared by ebert-up, the benchmarks and tests."""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field

from rclpy.parameter import Parameter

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


CONTROL_CHAIN = ["hardware_bridge", "sea_torque", "imu_fusion", "tau_z", "controller"]


@dataclass
class NodeSpec:
    name: str
    params: dict = field(default_factory=dict)
    params_files: list = field(default_factory=list)    # --ros-args --params-file; params win over them
    namespace: str = ""

    def node_class(self):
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
