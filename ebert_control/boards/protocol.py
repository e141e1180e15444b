"""Sensor-board serial protocol (spec: docs/sensor_board_protocol.md).

Frame: SYNC1 0xEB, SYNC2 0x5A, type u8, seq u16, len u8, payload[len], crc u16; all little
endian; CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over type..payload.

Type 0x01, sensor sample (1 kHz), 41 bytes:
  t_us u32          board time stamp, microseconds (wraps)
  q i16 x 12        link positions, 14-bit hall counts (16384 per revolution), canonical order
  gyro i16 x 3      IMU angular rate, 1/900 rad/s per LSB (BNO055 16 LSB/dps), IMU frame
  accel i16 x 3     IMU specific force, 0.01 m/s^2 per LSB, IMU frame
  flags u8          bit 0 IMU valid, bit 1 link sensors valid
"""
from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

SYNC = b"\xEB\x5A"
HEADER = struct.Struct("<BHB")          # type, seq, len
CRC = struct.Struct("<H")
TYPE_SAMPLE = 0x01
SAMPLE = struct.Struct("<I12h3h3hB")
Q_COUNTS_PER_RAD = 16384 / (2 * math.pi)
GYRO_LSB = 1.0 / 900.0
ACCEL_LSB = 0.01
FLAG_IMU_VALID, FLAG_LINK_VALID = 0x01, 0x02
MAX_PAYLOAD = 64


def crc16(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass
class Sample:
    """One board sample; decode_sample gives lists of Python floats (the 1 kHz path computes
    in floats), arrays are accepted wherever a Sample is made by hand."""

    seq: int
    t_us: int
    q: Any                 # rad, 12 values
    gyro: Any              # rad/s, 3 values
    accel: Any             # m/s^2, 3 values
    flags: int


_SCALE = np.concatenate((np.full(12, Q_COUNTS_PER_RAD), np.full(3, 1.0 / GYRO_LSB), np.full(3, 1.0 / ACCEL_LSB)))
_UNSCALE = 1.0 / _SCALE


def encode_sample(seq: int, t_us: int, q: ArrayLike, gyro: ArrayLike, accel: ArrayLike,
                  flags: int = FLAG_IMU_VALID | FLAG_LINK_VALID) -> bytes:
    raw = np.concatenate((q, gyro, accel)) * _SCALE          # one pass: these run every millisecond
    counts = np.minimum(np.maximum(np.rint(raw), -32768.0), 32767.0).astype(np.int64).tolist()
    payload = SAMPLE.pack(t_us & 0xFFFFFFFF, *counts, flags)
    body = HEADER.pack(TYPE_SAMPLE, seq & 0xFFFF, len(payload)) + payload
    return SYNC + body + CRC.pack(crc16(body))


_Q_RAD, _GYRO, _ACCEL = float(_UNSCALE[0]), float(_UNSCALE[12]), float(_UNSCALE[15])   # as floats


def decode_sample(seq: int, payload: bytes, offset: int = 0) -> Sample:
    """The sample in payload (at offset: SAMPLE.size bytes)."""
    v = SAMPLE.unpack_from(payload, offset)
    k, g, a = _Q_RAD, _GYRO, _ACCEL
    return Sample(seq, v[0], [c * k for c in v[1:13]], [v[13] * g, v[14] * g, v[15] * g],
                  [v[16] * a, v[17] * a, v[18] * a], v[19])


_FRAME = 2 + HEADER.size + SAMPLE.size + CRC.size        # a sample frame's bytes: sync, header, payload, CRC


class StreamParser:
    """Incremental parser: feed bytes, get samples; resynchronises after garbage or a bad CRC."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.crc_errors = 0
        self.framing_errors = 0
        self.lost = 0                 # sequence numbers skipped
        self.frames = 0
        self._last_seq: int | None = None

    def feed(self, data: bytes) -> list[Sample]:
        if not self.buf and len(data) == _FRAME and data[:2] == SYNC:
            # the usual read: exactly one whole sample frame (one a millisecond), read in place
            ftype, seq, length = HEADER.unpack_from(data, 2)
            if ftype == TYPE_SAMPLE and length == SAMPLE.size and \
                    CRC.unpack_from(data, _FRAME - CRC.size)[0] == crc16(data[2:_FRAME - CRC.size]):
                if self._last_seq is not None:
                    self.lost += (seq - self._last_seq - 1) & 0xFFFF
                self._last_seq = seq
                self.frames += 1
                return [decode_sample(seq, data, 2 + HEADER.size)]
        self.buf += data
        out = []
        buf = self.buf
        while True:
            start = buf.find(SYNC)
            if start < 0:
                # keep a trailing 0xEB: it may be the first half of the next sync
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                if len(buf) > keep:
                    self.framing_errors += 1
                del buf[:len(buf) - keep]
                break
            if start:
                self.framing_errors += 1
                del buf[:start]
            if len(buf) < 2 + HEADER.size:
                break
            ftype, seq, length = HEADER.unpack_from(buf, 2)
            if length > MAX_PAYLOAD:
                self.framing_errors += 1
                del buf[:1]
                continue
            total = 2 + HEADER.size + length + CRC.size
            if len(buf) < total:
                break
            body = bytes(buf[2:2 + HEADER.size + length])
            (crc,) = CRC.unpack_from(buf, total - CRC.size)
            if crc != crc16(body):
                self.crc_errors += 1
                del buf[:1]               # resync: the real frame may start inside this one
                continue
            del buf[:total]
            if ftype != TYPE_SAMPLE or length != SAMPLE.size:
                self.framing_errors += 1
                continue
            if self._last_seq is not None:
                self.lost += (seq - self._last_seq - 1) & 0xFFFF
            self._last_seq = seq
            self.frames += 1
            out.append(decode_sample(seq, body[HEADER.size:]))
        return out
