"""Executors and spinning: the executor kinds, SIGINT/SIGTERM handling that stops the
EventsExecutor, and spins that come back on time even when the graph is overloaded."""
from __future__ import annotations

import signal
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor


def make_executor(kind: str = "events"):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"unknown executor {kind!r} (events, single)")


class ShutdownFlag:
    """SIGINT/SIGTERM set it and wake the spin in progress.

    rclpy's own signal handling does not stop the EventsExecutor (spin() ignores SIGINT and
    shutdown() hangs), so this installs Python handlers and spins in slices; the handler also
    completes the future the current slice waits on, so a signal ends the spin at once.
    """

    def __init__(self):
        self.set = False
        self._waking: list = []                  # futures of the slices in progress
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, *_):
        self.set = True
        for future in list(self._waking):
            _complete(future)


def _complete(future) -> None:
    if not future.done():
        future.set_result(None)


def spin_slice(executor, seconds: float, flag: ShutdownFlag | None = None) -> None:
    """Spin for `seconds` at most, handling events in between; back on time (or at once on a
    signal) even when the graph is overloaded.

    spin_until_future_complete lets the executor handle every event without coming back to
    Python (spin_once would return after each event, a cost of its own at 1 kHz). Its timeout
    alone is not enough: when callbacks are due faster than they run (a 1 kHz callback taking
    over 1 ms), the EventsExecutor never looks at it and the call never returns. A timer
    thread completes the future the executor waits on instead, which it does notice."""
    from rclpy.task import Future

    wake = Future()
    timer = threading.Timer(seconds, _complete, (wake,))
    timer.daemon = True
    if flag is not None:
        flag._waking.append(wake)
    timer.start()
    try:
        if flag is None or not flag.set:
            executor.spin_until_future_complete(wake, timeout_sec=seconds)
    finally:
        timer.cancel()
        if flag is not None:
            flag._waking.remove(wake)


def spin_until_shutdown(executor, flag: ShutdownFlag, until=None, period: float = 0.05) -> None:
    """Spin until the flag (or `until()`) is set, looking every `period` seconds."""
    while not flag.set and rclpy.ok() and (until is None or not until()):
        spin_slice(executor, period, flag)


def spin_for(executor, seconds: float, flag: ShutdownFlag | None = None, step: float = 0.05) -> None:
    """Spin for `seconds` (or until the flag is set), the executor handling events in between."""
    end = time.perf_counter() + seconds
    while (left := end - time.perf_counter()) > 0 and not (flag is not None and flag.set):
        spin_slice(executor, min(step, left), flag)
