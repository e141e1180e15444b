"""Where a composed cycle's work goes, by part of the graph (ebert-bench loop and cycle-cost).

A part is entered and left by a wrapper around a callable (a node's in-process callback, the
transport's exchange, the board read, ...). In-process delivery runs the next node inside the
publishing callback, so parts nest: `PartStack` keeps the stack of active parts and calls
`switch(old, new)` whenever the innermost one changes; what happens between two switches
belongs to the innermost part (exclusive accounting). `PartTimer` turns the switches into
thread CPU time per part; cycle_cost.py turns them into callgrind's collection toggles."""
from __future__ import annotations

import time

OUTSIDE = "outside"        # the innermost part when none is active: not counted


class PartStack:
    """Wrappers that keep the stack of active parts; `switch(old, new)` at every change of the
    innermost part (also when a part re-enters itself, old == new: every wrapper runs the same
    code whatever the switch does with it)."""

    def __init__(self, switch=None):
        self.stack = [OUTSIDE]
        self.switch = switch or (lambda old, new: None)
        self._undo: list = []

    def wrap(self, part: str, fn):
        stack, parts = self.stack, self

        def entered(*args, **kwargs):
            outer = stack[-1]
            stack.append(part)
            parts.switch(outer, part)
            try:
                return fn(*args, **kwargs)
            finally:
                stack.pop()
                parts.switch(part, outer)
        return entered

    def patch(self, obj, name: str, part: str) -> None:
        """obj.name (an instance's or a class's attribute) wrapped as `part` until restore()."""
        if isinstance(obj, type):
            before = fn = obj.__dict__[name]
        else:
            before, fn = obj.__dict__.get(name), getattr(obj, name)
        self._undo.append(("attr", obj, name, before))
        setattr(obj, name, self.wrap(part, fn))

    def instrument(self, node, part: str, period_ns: float | None = None) -> None:
        """The node's in-process stream callbacks, and its timer of `period_ns` (the bridge's cycle)."""
        from ebert_control.nodes.streams import stream_callbacks

        for entry, callback in stream_callbacks(node):
            k = entry.callbacks.index(callback)
            entry.callbacks[k] = self.wrap(part, callback)
            self._undo.append(("callback", entry, k, callback))
        if period_ns is not None:
            for t in node.timers:
                if abs(t.timer_period_ns - period_ns) < 1:
                    self._undo.append(("timer", t, "callback", t.callback))
                    t.callback = self.wrap(part, t.callback)

    def restore(self) -> None:
        for kind, obj, key, before in reversed(self._undo):
            if kind == "callback":
                obj.callbacks[key] = before
            elif kind == "timer":
                obj.callback = before
            elif before is None:                      # an instance attribute over the class's
                delattr(obj, key)
            else:
                setattr(obj, key, before)
        self._undo.clear()


class PartTimer(PartStack):
    """CPU time of the executor thread by part of the composed graph, exclusive of the parts a
    part calls. Each switch costs one thread-CPU clock read (about 0.5 us)."""

    PARTS = ("bridge", "sea_torque", "imu_fusion", "tau_z", "controller")

    def __init__(self, parts: tuple = PARTS):
        super().__init__(self._switch)
        self.ns = dict.fromkeys(parts, 0)
        self._clock = time.thread_time_ns
        self._last = 0

    def _switch(self, old: str, new: str) -> None:
        now = self._clock()
        if old != OUTSIDE:
            self.ns[old] = self.ns.get(old, 0) + now - self._last
        self._last = now

    def reset(self) -> None:
        for k in self.ns:
            self.ns[k] = 0
