"""python-can's virtual bus, made cheap enough for 28 frames a millisecond in one process.

`can.interfaces.virtual.VirtualBus` is the loopback's bus: its channel registry, so any
VirtualBus on the same channel (ours or python-can's own) sees the same frames. Three of
its costs dominate a 1 kHz loopback cycle here, and this subclass removes them:
- `send` deep-copies every frame (copy.deepcopy of a can.Message: about 10 us); we fill
  the receiver's copy slot by slot (about 1 us; the keyword constructor takes 2.4 us).
- each receive queue is a `queue.Queue` (a lock, a condition variable and a notify per
  frame: about 5 us a put/get pair); ours is a deque, whose append/popleft are atomic in
  CPython, with the `put`/`get` calls VirtualBus uses.
- `BusABC.recv` runs filter matching and a debug log call per frame; with no filters set
  a non-blocking receive is a popleft.
Frames stay real CAN frames: identifier, flags, DLC, data bytes, timestamp, direction.
"""
from __future__ import annotations

import collections
import queue
import time

import can
from can.interfaces.virtual import VirtualBus

_POLL = 50e-6          # s between looks at the queue in a blocking receive


class FrameQueue(collections.deque):
    """A deque that takes `queue.Queue`'s put/get calls (unbounded: VirtualBus never sets a size)."""

    def put(self, item, block: bool = True, timeout: float | None = None) -> None:
        self.append(item)

    def get(self, block: bool = True, timeout: float | None = None):
        if not block or timeout == 0:
            try:
                return self.popleft()
            except IndexError:
                raise queue.Empty from None
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                return self.popleft()
            except IndexError:
                if deadline is not None and time.monotonic() >= deadline:
                    raise queue.Empty from None
                time.sleep(_POLL)

    def get_nowait(self):
        return self.get(block=False)


class LoopbackBus(VirtualBus):
    def __init__(self, channel="channel-0", **kwargs):
        super().__init__(channel=channel, **kwargs)
        # swap the registered queue for ours, in place, so other buses on the channel see it
        fast = FrameQueue()
        self.channel[self.channel.index(self.queue)] = fast
        self.queue = fast

    def _recv_internal(self, timeout):
        self._check_if_open()
        try:
            return self.queue.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self._filters is None and self._open:
            try:
                return self.queue.popleft()
            except IndexError:
                if timeout == 0:
                    return None
        return super().recv(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            bus_queue.put(_copy(msg, timestamp, self.channel_id, bus_queue is not self.queue), True, timeout)


_new = object.__new__


def _copy(msg: can.Message, timestamp: float, channel, is_rx: bool) -> can.Message:
    """The frame as the receiver gets it: every can.Message slot set, data copied."""
    c = _new(can.Message)
    c.timestamp, c.arbitration_id, c.is_extended_id = timestamp, msg.arbitration_id, msg.is_extended_id
    c.is_remote_frame, c.is_error_frame, c.channel, c.dlc = msg.is_remote_frame, msg.is_error_frame, channel, msg.dlc
    c.data, c.is_fd, c.is_rx = bytearray(msg.data), msg.is_fd, is_rx
    c.bitrate_switch, c.error_state_indicator = msg.bitrate_switch, msg.error_state_indicator
    return c
