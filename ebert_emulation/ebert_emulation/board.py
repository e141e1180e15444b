"""An emulated sensor board on a pseudo-terminal: the bridge opens its `port` like a real
board's serial port (ebert_control.boards.serial_link.BoardReader reads it)."""
from __future__ import annotations

import os
import select
import termios
import tty

from numpy.typing import ArrayLike

from ebert_control.boards.protocol import encode_sample


class BoardEmulator:
    """A sensor board behind a pseudo-terminal pair: the bridge opens `port` like a real one.

    Invariant: a frame is in the reader's input queue when `send()` returns (unless the
    reader has not read earlier frames yet: then those are there). A real board's bytes
    reach the host on the board's time, whatever the host's scheduler does; a pty's reach
    the reader only once a kernel worker has moved them across, and a busy host can keep
    that worker off the CPU for over 100 ms while the bridge, cycling on, counts every
    cycle without a frame towards a sensor-board dropout (seen with both cores busy: a
    frame 130 cycles late). poll(2) on the slave end does that move before it answers
    (when nothing is readable yet), so `send()` hands each frame over itself: a few
    microseconds, or, on a busy host, the wait for the worker inside the cycle that sent
    it, which the bridge sees as a late cycle, not as a lost frame.

    Invariant: `send()` never blocks. A real board's UART keeps sending whether or not the
    host reads; with nobody reading (a stalled or stopped bridge, a benchmark between runs),
    the pty fills and further frames are dropped and counted in `dropped`, instead of
    stopping the thread that also runs the plant and the bridge."""

    def __init__(self) -> None:
        self.master_fd, slave_fd = os.openpty()
        tty.setraw(slave_fd)
        attrs = termios.tcgetattr(slave_fd)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(slave_fd, termios.TCSANOW, attrs)
        self.port = os.ttyname(slave_fd)
        os.set_blocking(self.master_fd, False)
        self._slave_fd = slave_fd        # kept open so the pty survives reopen by the reader
        self._hand_over = select.poll()  # on the slave end: moves written bytes to the reader's queue
        self._hand_over.register(slave_fd, select.POLLIN)
        self.seq = 0
        self.alive = True                # False: the board stops sending (dropout test)
        self.corrupt_next = False        # flip one payload bit of the next frame (CRC test)
        self.dropped = 0                 # frames (or parts of them) the full pty did not take

    def send(self, t_us: int, q: ArrayLike, gyro: ArrayLike, accel: ArrayLike) -> None:
        if not self.alive:
            return
        frame = bytearray(encode_sample(self.seq, t_us, q, gyro, accel))
        if self.corrupt_next:
            frame[10] ^= 0x01
            self.corrupt_next = False
        self.seq = (self.seq + 1) & 0xFFFF
        self.write_raw(bytes(frame))

    def write_raw(self, data: bytes) -> None:
        try:
            written = os.write(self.master_fd, data)
        except BlockingIOError:
            written = 0
        if written < len(data):
            self.dropped += 1            # a cut frame fails its CRC at the reader, as a real one would
        self._hand_over.poll(0)

    def close(self) -> None:
        """Close both ends of the pty; once (a descriptor number is not closed twice)."""
        fds, self.master_fd, self._slave_fd = (self.master_fd, self._slave_fd), -1, -1
        for fd in fds:
            if fd < 0:
                continue
            try:
                os.close(fd)
            except OSError:
                pass
