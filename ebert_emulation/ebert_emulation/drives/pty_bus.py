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
    aid = msg.arbitration_id & (CAN_ID_MASK_EXT if msg.is_extended_id else CAN_ID_MASK_STD)
    if msg.is_extended_id:
        aid |= CAN_EFF_FLAG
    if msg.is_error_frame:
        aid |= CAN_ERR_FLAG
    if msg.is_remote_frame:
        aid |= CAN_RTR_FLAG
    stamp = int(msg.timestamp * 1000) & 0xFFFFFFFF
    return _HEAD.pack(0xAA, stamp, msg.dlc, aid) + bytes(msg.data) + b"\xBB"


class FrameParser:
    """Byte stream -> frames; resynchronises on the next 0xAA after a bad delimiter."""

    def __init__(self):
        self.buf = bytearray()
        self.bad = 0

    def feed(self, data: bytes) -> list[can.Message]:
        buf = self.buf
        buf += data
        out = []
        while True:
            start = buf.find(0xAA)
            if start < 0:
                buf.clear()
                return out
            if start:
                del buf[:start]
                self.bad += 1
            if len(buf) < _HEAD.size:
                return out
            _, stamp, dlc, aid = _HEAD.unpack_from(buf)
            if dlc > 8:
                del buf[:1]
                self.bad += 1
                continue
            end = _HEAD.size + dlc
            if len(buf) < end + 1:
                return out
            if buf[end] != 0xBB:
                del buf[:1]
                self.bad += 1
                continue
            ext = bool(aid & CAN_EFF_FLAG)
            mask = CAN_ID_MASK_EXT if ext else CAN_ID_MASK_STD
            out.append(can.Message(timestamp=stamp / 1000, arbitration_id=aid & mask,
                                   is_extended_id=ext, is_error_frame=bool(aid & CAN_ERR_FLAG),
                                   is_remote_frame=bool(aid & CAN_RTR_FLAG), dlc=dlc, data=bytes(buf[_HEAD.size:end]),
                                   check=False))
            del buf[:end + 1]


class _FdReceive:
    """Receive with a real timeout on a non-blocking file descriptor."""

    _fd: int

    def _init_receive(self) -> None:
        self._parser = FrameParser()
        self._ready: list[can.Message] = []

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
            return self._ready.pop(0), False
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
        self._write_all(encode(msg))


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
