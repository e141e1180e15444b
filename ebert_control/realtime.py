"""Real-time knobs of the 1 kHz cycle, as ros2_control_node has them (ROS-free).

- `set_thread_priority(p)`: SCHED_FIFO priority p (1-99) for the *calling thread only*, with
  SCHED_RESET_ON_FORK so that threads it creates later start as normal threads. DDS's threads
  and the rest of the process keep the normal scheduler: with the whole process at SCHED_FIFO
  the kernel's real-time throttling can stop the composed graph for tens of milliseconds,
  because its DDS threads then run at real-time priority too.
- `lock_memory()`: mlockall(MCL_CURRENT | MCL_FUTURE): no page of the process is paged out
  or faulted in lazily during the cycle.
- `freeze_heap()`: one collection, then every object alive out of the collector's reach;
  `frozen_heap()` for a stretch of a longer-lived process (unfrozen after).
Both are refused with a RealtimeError saying what is missing (CAP_SYS_NICE / an rtprio limit,
CAP_IPC_LOCK / a memlock limit) and where to set it (docs/realtime.md).
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import resource
from collections.abc import Iterator

SCHED_RESET_ON_FORK = 0x40000000
MCL_CURRENT, MCL_FUTURE = 1, 2


class RealtimeError(RuntimeError):
    """A real-time setting the process is not permitted to make; the message says why."""


def _limit(kind: int) -> str:
    soft, _hard = resource.getrlimit(kind)
    return "unlimited" if soft == resource.RLIM_INFINITY else str(soft)


def set_thread_priority(priority: int) -> None:
    """SCHED_FIFO at `priority` for the calling thread only (threads it starts later: SCHED_OTHER)."""
    if not 1 <= int(priority) <= 99:
        raise RealtimeError(f"thread_priority {priority}: SCHED_FIFO priorities are 1..99 (0: off)")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | SCHED_RESET_ON_FORK, os.sched_param(int(priority)))
    except OSError as exc:
        raise RealtimeError(
            f"thread_priority {priority}: SCHED_FIFO refused ({exc.strerror}): the process needs CAP_SYS_NICE "
            f"or an rtprio limit of at least {priority} (now {_limit(resource.RLIMIT_RTPRIO)}; limits.conf: "
            f"'@realtime - rtprio 98', see docs/realtime.md)") from None


def reset_thread_priority() -> None:
    """The calling thread back to the normal scheduler."""
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def check_thread_priority(priority: int) -> None:
    """Refuse now (at start) what set_thread_priority would refuse later: set, then undo."""
    set_thread_priority(priority)
    reset_thread_priority()


class fifo:
    """`with fifo(p):` the calling thread at SCHED_FIFO p inside the block, where permitted
    (else unchanged: `.applied` says which)."""

    def __init__(self, priority: int):
        self.priority = priority
        self.applied = False

    def __enter__(self) -> fifo:
        try:
            set_thread_priority(self.priority)
            self.applied = True
        except RealtimeError:
            pass
        return self

    def __exit__(self, *exc: object) -> None:
        if self.applied:
            reset_thread_priority()


def lock_memory() -> None:
    """Lock every current and future page of the process into RAM."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        raise RealtimeError(
            f"lock_memory: mlockall refused ({os.strerror(err)}): the process needs CAP_IPC_LOCK or a memlock "
            f"limit above its size (now {_limit(resource.RLIMIT_MEMLOCK)} bytes; limits.conf: "
            f"'@realtime - memlock unlimited', see docs/realtime.md)")


def thread_policy(tid: int) -> tuple[int, int]:
    """(policy, priority) of a thread of this process by its native id."""
    fields = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
    return int(fields[38]), int(fields[37])      # policy (field 41), rt_priority (field 40)


def locked_kb() -> int:
    """VmLck of this process in kB."""
    for line in open("/proc/self/status"):
        if line.startswith("VmLck:"):
            return int(line.split()[1])
    return 0


def freeze_heap() -> None:
    """Collect once, then move every object alive (modules, nodes, models) out of the
    collector's reach (gc.freeze), so that later collections walk only objects made since.
    A full collection over a built graph takes tens of milliseconds, which would stall the
    1 kHz loop that long, and the middle generation's pauses shrink too. Call when the graph
    is built."""
    import gc

    gc.collect()
    gc.freeze()


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """freeze_heap() for the block; the heap is unfrozen after it, so that what was alive
    before and has become garbage since is collected again."""
    import gc

    freeze_heap()
    try:
        yield
    finally:
        gc.unfreeze()
