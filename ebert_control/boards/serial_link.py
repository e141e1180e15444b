"""The sensor board on a serial port (pyserial); its emulator on a pseudo-terminal is
ebert_emulation.board."""
from __future__ import annotations

import os

import serial

from .protocol import Sample, StreamParser


class BoardReader:
    """Non-blocking reader: `poll()` returns the samples that arrived since the last call."""

    def __init__(self, port: str, baudrate: int = 2_000_000):
        try:
            self.serial = serial.Serial(port, baudrate=baudrate, timeout=0)
        except serial.SerialException as exc:
            raise OSError(f"sensor board port {port}: {exc}") from exc
        self.port = port
        self._fd = self.serial.fd
        self.parser = StreamParser()

    def poll(self) -> list[Sample]:
        # pyserial opened and configured the port; the 1 kHz read asks how much is waiting
        # (one ioctl) and reads exactly that with one os.read: serial.read() adds a select
        # per call, and a read with nothing flushed yet waits on the tty layer
        try:
            n = self.serial.in_waiting
            data = os.read(self._fd, n) if n else b""
        except BlockingIOError:
            return []
        except (serial.SerialException, OSError) as exc:
            raise OSError(f"sensor board port {self.port}: read failed: {exc}") from exc
        return self.parser.feed(data) if data else []

    def close(self) -> None:
        self.serial.close()
