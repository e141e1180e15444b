"""CAN between processes on one machine: python-can's `serial` interface over a pseudo-terminal.

python-can's serial interface frames each CAN frame as
  0xAA, timestamp uint32 ms, DLC, arbitration id uint32 (flags in the top bits), data, 0xBB.
`SerialCanBus` is that interface (a subclass of python-can's SerialBus, same bytes on the
wire) with a receive that honours its timeout and never blocks on a half-arrived frame:
python-can's own reads byte by byte with the port's fixed timeout, so recv(timeout=0) could
block for the port timeout and a partial frame raised. `PtyEndBus` is the other end of the
wire: a python-can bus on the pseudo-terminal's master side, held by the emulated drives'
process. A pty pair is one point-to-point CAN bus (no other listener), so `cut` on the
drives' end stops the wire: frames either way are dropped, as when a cable is pulled.
"""
from __future__ import annotations

import collections
import errno
import os
import select
import struct
import time
import tty

import can
from can.interfaces.serial.serial_can import (
    CAN_EFF_FLAG,
    CAN_ERR_FLAG,
    CAN_ID_MASK_EXT,
    CAN_ID_MASK_STD,
    CAN_RTR_FLAG,
    SerialBus,
)

_HEAD = struct.Struct("<BIBI")            # 0xAA, timestamp ms, dlc, arbitration id


def encode(msg: can.Message) -> bytes:
    if not (msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame):      # the cyclic frames
        return _HEAD.pack(0xAA, int(msg.timestamp * 1000) & 0xFFFFFFFF, msg.dlc,
                          msg.arbitration_id & CAN_ID_MASK_STD) + bytes(msg.data) + b"\xBB"
    aid = msg.arbitration_id & (CAN_ID_MASK_EXT if msg.is_extended_id else CAN_ID_MASK_STD)
    if msg.is_extended_id:
        aid |= CAN_EFF_FLAG
    if msg.is_error_frame:
        aid |= CAN_ERR_FLAG
    if msg.is_remote_frame:
        aid |= CAN_RTR_FLAG
    stamp = int(msg.timestamp * 1000) & 0xFFFFFFFF
    return _HEAD.pack(0xAA, stamp, msg.dlc, aid) + bytes(msg.data) + b"\xBB"


_new = object.__new__


def _message(stamp: int, aid: int, dlc: int, data: bytes) -> can.Message:
    """The frame as can.Message(...) would make it (every slot set, check off), without the
    keyword constructor's cost."""
    m = _new(can.Message)
    if aid <= CAN_ID_MASK_STD:               # a standard frame without flags (the cyclic PDOs)
        m.arbitration_id = aid
        m.is_extended_id = m.is_error_frame = m.is_remote_frame = False
    else:
        ext = bool(aid & CAN_EFF_FLAG)
        m.arbitration_id = aid & (CAN_ID_MASK_EXT if ext else CAN_ID_MASK_STD)
        m.is_extended_id, m.is_error_frame, m.is_remote_frame = ext, bool(aid & CAN_ERR_FLAG), bool(aid & CAN_RTR_FLAG)
    m.timestamp, m.dlc, m.data, m.channel, m.is_rx = stamp / 1000, dlc, bytearray(data), None, True
    m.is_fd = m.bitrate_switch = m.error_state_indicator = False
    return m


class FrameParser:
    """Byte stream -> frames; resynchronises on the next 0xAA after a bad delimiter."""

    def __init__(self):
        self.buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[can.Message]:
        buf = self.buf
        buf += data
        out = []
        pos, n, head, unpack = 0, len(buf), _HEAD.size, _HEAD.unpack_from
        while True:                          # whole frames in a row: read in place
            if n - pos < head + 1 or buf[pos] != 0xAA:
                break
            _, stamp, dlc, aid = unpack(buf, pos)
            end = pos + head + dlc
            if dlc > 8 or n < end + 1 or buf[end] != 0xBB:
                break
            out.append(_message(stamp, aid, dlc, buf[pos + head:end]))
            pos = end + 1
        if pos:
            del buf[:pos]
        while buf:                           # anything else: one frame at a time, resynchronising
            start = buf.find(0xAA)
            if start < 0:
                buf.clear()
                return out
            if start:
                del buf[:start]
                self.bad += 1
            if len(buf) < head:
                return out
            _, stamp, dlc, aid = unpack(buf)
            if dlc > 8:
                del buf[:1]
                self.bad += 1
                continue
            end = head + dlc
            if len(buf) < end + 1:
                return out
            if buf[end] != 0xBB:
                del buf[:1]
                self.bad += 1
                continue
            out.append(_message(stamp, aid, dlc, buf[head:end]))
            del buf[:end + 1]
        return out


class _FdReceive:
    """Receive with a real timeout on a non-blocking file descriptor."""

    _fd: int

    def _init_receive(self) -> None:
        self._parser = FrameParser()
        self._ready: collections.deque[can.Message] = collections.deque()

    def _read_available(self) -> None:
        while True:
            try:
                data = os.read(self._fd, 4096)
            except BlockingIOError:
                return
            except OSError as exc:
                if exc.errno == errno.EIO:          # the other end is closed: nothing to read
                    return
                raise can.CanOperationError(f"{self.channel_info}: read failed: {exc}") from exc
            if not data:
                return
            self._ready.extend(self._parser.feed(data))

    def _recv_internal(self, timeout):
        if not self._ready:
            self._read_available()
        if not self._ready and timeout != 0:
            deadline = None if timeout is None else time.monotonic() + timeout
            while not self._ready:
                left = None if deadline is None else max(0.0, deadline - time.monotonic())
                r, _, _ = select.select([self._fd], [], [], left)
                if r:
                    self._read_available()
                    if not self._ready:
                        time.sleep(0.0002)      # EIO or a partial frame: do not spin
                if deadline is not None and time.monotonic() >= deadline:
                    break
        if self._ready:
            return self._ready.popleft(), False
        return None, False

    def _write_all(self, data: bytes, wait: float = 0.05) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + wait
        while view:
            try:
                n = os.write(self._fd, view)
                view = view[n:]
            except BlockingIOError:
                if time.monotonic() > deadline:     # the reader is gone or stuck: the frame is lost
                    raise can.CanOperationError(f"{self.channel_info}: transmit buffer full") from None
                select.select([], [self._fd], [], 0.005)


class SerialCanBus(_FdReceive, SerialBus):
    """python-can's serial interface on a pseudo-terminal (or any serial port), with a
    receive that honours its timeout. bridge.yaml: can.interface: serial, channel: the device."""

    def __init__(self, channel: str, baudrate: int = 115200, **kwargs):
        super().__init__(channel, baudrate=baudrate, timeout=0, **kwargs)
        self._fd = self._ser.fileno()
        os.set_blocking(self._fd, False)
        self._init_receive()

    def send(self, msg: can.Message, timeout=None) -> None:
        data = encode(msg)
        try:
            n = os.write(self._fd, data)
        except BlockingIOError:
            n = 0
        if n != len(data):
            self._write_all(data[n:])

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """BusABC.recv; without filters, a frame already here (or in the pty) is taken without
        its per-call clock reads and logging."""
        if self._filters is None:
            ready = self._ready
            if not ready:
                self._read_available()
            if ready:
                return ready.popleft()
            if timeout == 0:
                return None
        return super().recv(timeout)


class PtyEndBus(_FdReceive, can.BusABC):
    """The drives' end of one pseudo-terminal CAN wire: owns the pty pair; `port` is the
    device the bridge opens with SerialCanBus."""

    def __init__(self, channel: str = "pty", **kwargs):
        self._fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd)
        self.port = os.ttyname(self._slave_fd)
        os.set_blocking(self._fd, False)
        self.channel_info = f"pty wire {channel} ({self.port})"
        self.cut = False
        self._init_receive()
        super().__init__(channel=channel, **kwargs)

    def fileno(self) -> int:
        return self._fd

    def _recv_internal(self, timeout):
        if self.cut:
            self._ready.clear()
            self._read_available()                  # what arrives on a cut wire is lost
            self._ready.clear()
            return None, False
        return super()._recv_internal(timeout)

    def send(self, msg: can.Message, timeout=None) -> None:
        if self.cut:
            return
        try:
            self._write_all(encode(msg), wait=0.0)
        except can.CanOperationError:
            pass              # nobody reads the bridge's end (bridge dead or stalled): frame lost

    def shutdown(self) -> None:
        super().shutdown()
        for fd in (self._fd, self._slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
