"""Configuration read and checked before a node starts: config files, the parameter files of
the process, and StartupError, which names what is wrong."""
from __future__ import annotations

import sys

from .. import config
from ..schema import ConfigError


class StartupError(RuntimeError):
    """A node cannot start (bad configuration); main() reports it and exits with status 2."""


def load_config(node, kind: str, parameter: str):
    """Load config `kind` from the file named by string parameter `parameter` ('' = default)."""
    path = node.get_parameter(parameter).value or None
    try:
        return config.load(kind, path)
    except ConfigError as exc:
        raise StartupError(str(exc)) from None


def checked_parameter_files(args=None):
    """The --ros-args --params-file files of this process, read and checked (ros_params.py:
    structure, nodes, types, ranges) before rclpy sees them; StartupError names file, node,
    key and reason."""
    from .. import ros_params

    try:
        return ros_params.ParameterFiles(ros_params.files_from_args(sys.argv if args is None else args))
    except ConfigError as exc:
        raise StartupError(str(exc)) from None


def create_checked(node_factory, files):
    """node_factory() with rclpy's refusals of a parameter file's values (type, descriptor
    range) reported by file, node and key; then every key the files address to this node by
    name must be one it declared."""
    from rclpy.exceptions import ParameterException

    try:
        node = node_factory()
    except ParameterException as exc:
        text = str(exc)
        key = text.rsplit(": ", 1)[-1]
        raise StartupError(f"{files.source_of(key) or 'parameters'}: key '{key}': {text.rsplit(': ', 1)[0]}") from None
    try:
        files.check_declared(node.get_name(), node.get_namespace(), node.list_parameters([], 0).names)
    except ConfigError as exc:
        node.destroy_node()
        raise StartupError(str(exc)) from None
    return node
