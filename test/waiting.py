"""Waiting for something to happen: the one way the tests wait.

A test that depends on an event (a first frame, a node coming up, a state change, a message
count) waits for that condition with a deadline and, when the deadline passes, fails saying
what it waited for and what it saw, never after a fixed sleep or a fixed number of cycles.
The deadline only bounds a failure: a loaded machine makes the wait longer, not the test red.
"""
from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from typing import Any

# Deadlines sized for a loaded 2-core machine: far above what anything takes on an idle one.
START = 60.0          # s: a process or a node coming up, discovery, a service appearing
EVENT = 30.0          # s: a state change or a message count once things run


class WaitTimeout(AssertionError):
    """The condition did not hold within the deadline (an AssertionError: pytest shows it as a failure)."""


def wait_for(predicate: Callable[[], Any], timeout: float, what: str, observe: Callable[[], Any] | None = None,
             step: Callable[[], Any] | None = None, interval: float = 0.01) -> Any:
    """Until `predicate()` is true: call `step()` (spin an executor once, run one bridge cycle...;
    by default sleep `interval` s), and return the predicate's value.

    After `timeout` s (time.monotonic) raise WaitTimeout naming `what` and `observe()`'s
    value (by default the predicate's last value), and how long and how many steps were
    spent. The predicate is checked before the first step and once more at the deadline,
    so a condition already true never waits and one that holds at the end is not missed.
    Exceptions raised by the predicate, `observe` or `step` propagate: they are failures
    of their own, not "not yet"."""
    start = time.monotonic()
    deadline = start + timeout
    steps = 0
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            break
        if step is None:
            time.sleep(interval)
        else:
            step()
        steps += 1
    value = predicate()
    if value:
        return value
    seen = observe() if observe is not None else value
    raise WaitTimeout(f"timed out after {time.monotonic() - start:.1f} s ({steps} steps) waiting for {what}; "
                      f"saw: {seen!r}")


def communicate(proc: subprocess.Popen, timeout: float, what: str) -> tuple[Any, Any]:
    """`proc.communicate()` within `timeout` s; past it, kill the process (a process left running
    with nobody reading its pipes blocks on a full pipe and loads every later test), collect what
    it wrote, and raise WaitTimeout naming `what` with the tail of its stderr."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        tail = (err or b"")[-2000:] if not isinstance(err, str) else err[-2000:]
        raise WaitTimeout(f"timed out after {timeout:.0f} s waiting for {what} (killed); "
                          f"stderr ends: {tail!r}") from None
