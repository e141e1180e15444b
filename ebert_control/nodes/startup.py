"""A node's process from start to exit: run() creates the node (parameter files checked first),
pins it, logs its 'up' line, spins until Ctrl-C / SIGTERM and shuts it down."""
from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions

from ..realtime import freeze_heap
from .affinity import apply_cpu_affinity
from .configuration import StartupError, checked_parameter_files, create_checked
from .spinning import ShutdownFlag, make_executor, spin_until_shutdown


def log_up(node) -> None:
    """The node's one 'up' line: what it is connected to."""
    from .node_help import connections

    node.get_logger().info(f"up: {connections(node)}")


def run(node_factory, args=None, executor: str = "events") -> int:
    """Create the node, spin until Ctrl-C / SIGTERM, call node.on_shutdown(), exit status.
    --help / -h (before --ros-args) prints the node's parameters, topics and services and
    returns 0 without creating anything (nodes/node_help.py). Parameter files given with
    --ros-args --params-file are checked first (exit 2)."""
    argv = sys.argv if args is None else list(args)
    if isinstance(node_factory, type):
        from .node_help import print_help, wants_help

        if wants_help(argv):
            return print_help(node_factory, argv)
    try:
        files = checked_parameter_files(args)
    except StartupError as exc:
        print(f"{getattr(node_factory, '__name__', 'node')}: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    flag = ShutdownFlag()
    node = None
    status = 0
    try:
        node = create_checked(node_factory, files)
        apply_cpu_affinity(node)
        log_up(node)
        ex = make_executor(executor)
        ex.add_node(node)
        freeze_heap()
        spin_until_shutdown(ex, flag, until=lambda: getattr(node, "exit_status", None) is not None)
        status = getattr(node, "exit_status", None) or 0
    except StartupError as exc:
        print(f"{getattr(node_factory, '__name__', 'node')}: {exc}", file=sys.stderr)
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.on_shutdown()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return status
