"""python-can's virtual bus with a cheaper frame copy, for the in-process loopback fake.

`can.interfaces.virtual.VirtualBus.send` deep-copies every frame for every receiver
(copy.deepcopy of a can.Message costs about 10 us here, half of a loopback cycle at 28
frames). This subclass keeps the virtual bus itself (its channels, queues and receive path)
and only replaces that copy with a new Message built from the same fields (about 2 us).
Frames stay real CAN frames: identifier, flags, DLC, data bytes.
"""
from __future__ import annotations

import queue
import time

import can
from can.interfaces.virtual import VirtualBus


class LoopbackBus(VirtualBus):
    def _recv_internal(self, timeout):
        if timeout == 0:                 # polled every cycle: skip the condition-variable wait
            self._check_if_open()
            try:
                return self.queue.get_nowait(), False
            except queue.Empty:
                return None, False
        return super()._recv_internal(timeout)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        timestamp = msg.timestamp if self.preserve_timestamps else time.time()
        data = bytes(msg.data)
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is self.queue and not self.receive_own_messages:
                continue
            copy = can.Message(timestamp=timestamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id, dlc=msg.dlc, data=data,
                               is_fd=msg.is_fd, is_rx=bus_queue is not self.queue, bitrate_switch=msg.bitrate_switch,
                               error_state_indicator=msg.error_state_indicator)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")
