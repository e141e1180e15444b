"""Where a composed cycle's CPU goes: the executor thread's time by part of the graph
(ebert-bench loop and cycle-cost)."""
from __future__ import annotations

import time


class PartTimer:
    """CPU time of the executor thread by part of the composed graph, exclusive of the parts a
    part calls (in-process delivery runs the next node inside the publishing callback).

    Each wrapped callback costs two thread-CPU clock reads (about 1 us)."""

    PARTS = ("bridge", "sea_torque", "imu_fusion", "tau_z", "controller")

    def __init__(self):
        self.ns = dict.fromkeys(self.PARTS, 0)
        self._stack: list[int] = []
        self._undo: list = []

    def wrap(self, part: str, fn):
        clock, stack, ns = time.thread_time_ns, self._stack, self.ns

        def timed(*args):
            t0 = clock()
            stack.append(0)
            try:
                return fn(*args)
            finally:
                inner = stack.pop()
                dt = clock() - t0
                ns[part] += dt - inner
                if stack:
                    stack[-1] += dt
        return timed

    def instrument(self, node, part: str, period_ns: float | None = None) -> None:
        """The node's in-process stream callbacks, and its timer of `period_ns` (the bridge's cycle)."""
        from ebert_control.nodes.streams import stream_callbacks

        for entry, callback in stream_callbacks(node):
            k = entry.callbacks.index(callback)
            entry.callbacks[k] = self.wrap(part, callback)
            self._undo.append((entry, k, callback))
        if period_ns is not None:
            for t in node.timers:
                if abs(t.timer_period_ns - period_ns) < 1:
                    t.callback = self.wrap(part, t.callback)

    def reset(self) -> None:
        for k in self.ns:
            self.ns[k] = 0

    def restore(self) -> None:
        for entry, k, callback in self._undo:
            entry.callbacks[k] = callback
        self._undo.clear()


