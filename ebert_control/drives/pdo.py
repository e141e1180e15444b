"""Process data layouts (byte-exact, little endian as CANopen and CoE require), unit
scaling, and the CAN bus-load budget.

CANopen (classic CAN, 8 bytes a frame), per drive:
  RPDO1 cyclic, on SYNC:  0x607A target position            int32 counts          (4 bytes)
  RPDO2 on change:        0x6040 controlword uint16, 0x6060 modes of operation int8 (3 bytes)
  TPDO1 cyclic, on SYNC:  0x6064 position actual int32 counts, 0x606C velocity actual
                          int16 mrad/s, 0x6077 torque actual int16 per mille of rated (8 bytes)
  TPDO2 on change:        0x6041 statusword uint16, 0x6061 modes display int8,
                          0x603F error code uint16                               (5 bytes)
Only the cyclic PDOs and SYNC load the bus every millisecond; the controlword and the
statusword travel only when they change (plus the 10 Hz heartbeat).

EtherCAT (CoE) has room for one PDO each way with everything in it:
  RxPDO: controlword u16, target position i32, target velocity i32, target torque i16,
         modes of operation i8                                                   (13 bytes)
  TxPDO: statusword u16, position actual i32, velocity actual i32, torque actual i16,
         modes display i8, error code u16                                         (15 bytes)
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

# ---- scaling -----------------------------------------------------------------------------
COUNTS_PER_RAD = 16384 / (2 * math.pi)     # 14-bit encoder on the joint's motor side
VELOCITY_UNIT = 1e-3                        # rad/s per LSB of the CAN velocity (mrad/s)
ETHERCAT_VELOCITY_UNIT = 1e-6               # rad/s per LSB of the 32-bit CoE velocity
RATED_TORQUE = 3.0                          # N m, motor rated torque (0x6076); torque unit = 1/1000 of it


def rad_to_counts(theta: float) -> int:
    return int(round(theta * COUNTS_PER_RAD))


def counts_to_rad(counts: int) -> float:
    return counts / COUNTS_PER_RAD


def _sat16(v: float) -> int:
    return max(-32768, min(32767, int(round(v))))


def torque_to_raw(tau: float) -> int:
    return _sat16(tau / RATED_TORQUE * 1000.0)


def raw_to_torque(raw: int) -> float:
    return raw * RATED_TORQUE / 1000.0


# ---- CANopen PDOs ----------------------------------------------------------------------------
RPDO1 = struct.Struct("<i")
RPDO2 = struct.Struct("<Hb")
TPDO1 = struct.Struct("<ihh")
TPDO2 = struct.Struct("<HbH")

# Mapping entries (index << 16 | subindex << 8 | bit length), as read back from 0x1600 / 0x1A00.
RPDO1_MAPPING = (0x607A0020,)
TPDO1_MAPPING = (0x60640020, 0x606C0010, 0x60770010)


def pack_rpdo1(theta: float) -> bytes:
    return RPDO1.pack(rad_to_counts(theta))


def unpack_rpdo1(data: bytes) -> float:
    return counts_to_rad(RPDO1.unpack(data)[0])


def pack_rpdo2(controlword: int, mode: int) -> bytes:
    return RPDO2.pack(controlword, mode)


def unpack_rpdo2(data: bytes) -> tuple[int, int]:
    return RPDO2.unpack(data)


def pack_tpdo1(theta: float, thetad: float, torque: float) -> bytes:
    return TPDO1.pack(rad_to_counts(theta), _sat16(thetad / VELOCITY_UNIT), torque_to_raw(torque))


def unpack_tpdo1(data: bytes) -> tuple[float, float, float]:
    pos, vel, tq = TPDO1.unpack(data)
    return counts_to_rad(pos), vel * VELOCITY_UNIT, raw_to_torque(tq)


def pack_tpdo2(statusword: int, mode: int, error_code: int) -> bytes:
    return TPDO2.pack(statusword, mode, error_code)


def unpack_tpdo2(data: bytes) -> tuple[int, int, int]:
    return TPDO2.unpack(data)


# ---- EtherCAT process image -------------------------------------------------------------------
ECAT_RX = struct.Struct("<HiihB")    # B: modes of operation is int8; values 8..10 fit either way
ECAT_TX = struct.Struct("<HiihbH")


def pack_ecat_rx(controlword: int, theta: float, velocity: float, torque: float, mode: int) -> bytes:
    return ECAT_RX.pack(controlword, rad_to_counts(theta), int(round(velocity / ETHERCAT_VELOCITY_UNIT)),
                        torque_to_raw(torque), mode)


def unpack_ecat_tx(data: bytes):
    sw, pos, vel, tq, mode, err = ECAT_TX.unpack(data)
    return sw, counts_to_rad(pos), vel * ETHERCAT_VELOCITY_UNIT, raw_to_torque(tq), mode, err


# ---- CAN bus load ---------------------------------------------------------------------------------

def can_frame_bits(dlc: int) -> int:
    """Worst-case bits on the wire of a classic CAN frame with an 11-bit identifier:
    47 bits of frame overhead (SOF .. interframe space) + 8 dlc data bits + the worst-case
    stuff bits over the 34 + 8 dlc stuffed bits."""
    if not 0 <= dlc <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, not {dlc}")
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


def canfd_frame_bits(dlc: int, bitrate: int, data_bitrate: int) -> float:
    """Approximate CAN FD frame length in nominal-bit times (arbitration at `bitrate`,
    data phase at `data_bitrate`), worst-case stuffing and a 17/21-bit CRC."""
    crc = 17 if dlc <= 16 else 21
    arbitration = 30 + 3                      # SOF..BRS incl. stuffing margin, + ACK/EOF below
    data_phase = (4 + 8 * dlc + crc + 8 + (8 * dlc) // 4) * bitrate / data_bitrate
    return arbitration + data_phase + 12      # CRC delimiter, ACK, EOF, IFS


@dataclass(frozen=True)
class BusLoad:
    channel: str
    drives: int
    bits_per_cycle: float
    bitrate: int
    rate_hz: float

    @property
    def load(self) -> float:
        return self.bits_per_cycle * self.rate_hz / self.bitrate


def cyclic_bus_load(channel: str, drives: int, bitrate: int, rate_hz: float, fd: bool = False,
                    data_bitrate: int | None = None, heartbeat_hz: float = 10.0) -> BusLoad:
    """Bus load of the cyclic traffic: SYNC + RPDO1 + TPDO1 per drive every cycle, plus heartbeats."""
    if fd:
        bits = lambda n: canfd_frame_bits(n, bitrate, data_bitrate or bitrate)  # noqa: E731
    else:
        bits = can_frame_bits
    per_cycle = bits(0) + drives * (bits(RPDO1.size) + bits(TPDO1.size))
    per_cycle += drives * bits(1) * heartbeat_hz / rate_hz
    return BusLoad(channel, drives, per_cycle, bitrate, rate_hz)
