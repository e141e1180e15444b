"""CPU pinning of a node run as its own process."""
from __future__ import annotations

import os

from .configuration import StartupError


def pin_process(cpus) -> set:
    """Pin every thread of this process to `cpus` (the DDS threads too; later threads inherit).

    os.sched_setaffinity(0, ...) moves only the calling thread, so each thread of
    /proc/self/task is moved. Raises ValueError naming CPUs the machine does not have or
    this process may not use."""
    want = {int(c) for c in cpus}
    present = set(range(os.cpu_count() or 1))
    if not want or not want <= present:
        raise ValueError(f"cpu_affinity {sorted(want)}: this machine has CPUs {sorted(present)}")
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), want)
        except ProcessLookupError:                   # the thread ended meanwhile
            pass
        except OSError as exc:                       # e.g. outside this container's cpuset
            raise ValueError(f"cpu_affinity {sorted(want)}: {exc.strerror}") from None
    return want


def apply_cpu_affinity(node) -> None:
    """The `cpu_affinity` parameter of a node run as its own process: CPUs to pin the process
    to (ros2_control_node has the same), none = the scheduler's choice. Measured here: with the
    bridge and the estimation process each on its own core the bridge delivered 996.7 Hz,
    unpinned 963 Hz."""
    from rclpy.exceptions import ParameterUninitializedException

    from .parameters import declare

    declare(node, None, ("cpu_affinity",))                      # params.COMMON
    try:
        cpus = list(node.get_parameter("cpu_affinity").value)
    except ParameterUninitializedException:
        return
    if cpus:
        try:
            pinned = pin_process(cpus)
        except ValueError as exc:
            raise StartupError(str(exc)) from None
        node.get_logger().info(f"pinned to CPUs {sorted(pinned)}")
