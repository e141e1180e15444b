"""Process data layouts (byte-exact, little endian as CANopen and CoE require), unit
scaling, and the CAN bus-load budget. Each PDO is one ProcessImage table below; the structs,
the EtherCAT master's record dtypes, the mapping entries written to the drives and the tables
in docs/interfaces.md (tools/pdo_tables.py) are derived from it.

CANopen (classic CAN, 8 bytes a frame), per drive; every object at its CiA 402 length:
  RPDO1 cyclic, on SYNC:  0x607A target position int32 counts                    (4 bytes)
  RPDO2 on change:        0x6040 controlword uint16, 0x6060 modes of operation int8 (3 bytes)
  TPDO1 cyclic, on SYNC:  0x6064 position actual int32 counts, 0x606C velocity actual
                          int32 urad/s                                           (8 bytes)
  TPDO2 on change and every STATUS_EVENT_TIMER_MS: 0x6041 statusword uint16, 0x6061 modes
                          display int8, 0x603F error code uint16, 0x6077 torque actual int16
                          per mille of rated                                     (7 bytes)
Only the cyclic PDOs and SYNC load the bus every millisecond; the controlword travels only
when it changes, the statusword when it changes and with the torque every 10 ms (plus the
heartbeats). CAN_PDOS is the map the master writes into every drive over SDO.

EtherCAT (CoE) has room for one PDO each way with everything in it:
  RxPDO: controlword u16, target position i32, target velocity i32, target torque i16,
         modes of operation i8                                                   (13 bytes)
  TxPDO: statusword u16, position actual i32, velocity actual i32, torque actual i16,
         modes display i8, error code u16                                         (15 bytes)
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

# ---- scaling -----------------------------------------------------------------------------
COUNTS_PER_RAD = 16384 / (2 * math.pi)     # 14-bit encoder on the joint's motor side
VELOCITY_UNIT = 1e-6                        # rad/s per LSB of 0x606C velocity actual (int32, urad/s)
ETHERCAT_VELOCITY_UNIT = VELOCITY_UNIT      # the same object and unit over CoE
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


# ---- process images: one table per PDO, everything else derived ------------------------------
_NUMPY = {"H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "B": "u1", "b": "i1"}
_TYPE_NAME = {"H": "uint16", "h": "int16", "I": "uint32", "i": "int32", "B": "uint8", "b": "int8"}


@dataclass(frozen=True)
class Entry:
    """One object of a process image: the name the code uses, the CiA 402 object, its type
    (a struct code) and what it carries."""

    name: str
    index: int
    sub: int
    code: str
    what: str

    @property
    def bits(self) -> int:
        return struct.calcsize("<" + self.code) * 8

    @property
    def mapping(self) -> int:
        """The PDO mapping entry written to 0x16xx / 0x1Axx: index << 16 | subindex << 8 | bit length."""
        return self.index << 16 | self.sub << 8 | self.bits


class ProcessImage:
    """A PDO's objects in order, and what follows from them: the struct that packs and unpacks
    one image (every scalar path), the numpy record dtype of it (the vectorised EtherCAT path),
    the mapping entries the master writes, and the rows of the docs table
    (tools/pdo_tables.py)."""

    def __init__(self, name: str, entries: tuple[Entry, ...]):
        self.name = name
        self.entries = entries
        self.struct = struct.Struct("<" + "".join(e.code for e in entries))
        self.dtype = np.dtype([(e.name, _NUMPY[e.code]) for e in entries])
        self.mapping = tuple(e.mapping for e in entries)
        self.size = self.struct.size
        assert self.dtype.itemsize == self.size

    def rows(self) -> list[tuple[str, str, str, str, str]]:
        """(byte offset, object, type, field, what) per entry."""
        out, off = [], 0
        for e in self.entries:
            out.append((str(off), f"0x{e.index:04X}:{e.sub:02X}", _TYPE_NAME[e.code], e.name, e.what))
            off += e.bits // 8
        return out


_TARGET_POSITION = Entry("position", 0x607A, 0, "i", "target position, counts")
_CONTROLWORD = Entry("controlword", 0x6040, 0, "H", "controlword")
_MODE = Entry("mode", 0x6060, 0, "b", "modes of operation (8: CSP)")
_POSITION_ACTUAL = Entry("position", 0x6064, 0, "i", "position actual, counts")
_VELOCITY_ACTUAL = Entry("velocity", 0x606C, 0, "i", "velocity actual, urad/s")
_STATUSWORD = Entry("statusword", 0x6041, 0, "H", "statusword")
_MODE_DISPLAY = Entry("mode", 0x6061, 0, "b", "modes of operation display")
_ERROR_CODE = Entry("error_code", 0x603F, 0, "H", "error code")
_TORQUE_ACTUAL = Entry("torque", 0x6077, 0, "h", "torque actual, per mille of the rated torque")

# CANopen (classic CAN: at most 8 bytes a PDO)
RPDO1_IMAGE = ProcessImage("RPDO1", (_TARGET_POSITION,))
RPDO2_IMAGE = ProcessImage("RPDO2", (_CONTROLWORD, _MODE))
TPDO1_IMAGE = ProcessImage("TPDO1", (_POSITION_ACTUAL, _VELOCITY_ACTUAL))
TPDO2_IMAGE = ProcessImage("TPDO2", (_STATUSWORD, _MODE_DISPLAY, _ERROR_CODE, _TORQUE_ACTUAL))
# EtherCAT (CoE): one PDO each way with everything in it
ECAT_RX_IMAGE = ProcessImage("RxPDO", (_CONTROLWORD, _TARGET_POSITION,
                                       Entry("velocity", 0x60FF, 0, "i", "target velocity (offset), urad/s: 0"),
                                       Entry("torque", 0x6071, 0, "h", "target torque (offset), per mille: 0"),
                                       _MODE))
ECAT_TX_IMAGE = ProcessImage("TxPDO", (_STATUSWORD, _POSITION_ACTUAL, _VELOCITY_ACTUAL, _TORQUE_ACTUAL,
                                       _MODE_DISPLAY, _ERROR_CODE))
PROCESS_IMAGES = (RPDO1_IMAGE, RPDO2_IMAGE, TPDO1_IMAGE, TPDO2_IMAGE, ECAT_RX_IMAGE, ECAT_TX_IMAGE)

RPDO1 = RPDO1_IMAGE.struct
RPDO2 = RPDO2_IMAGE.struct
TPDO1 = TPDO1_IMAGE.struct
TPDO2 = TPDO2_IMAGE.struct

RPDO1_MAPPING = RPDO1_IMAGE.mapping
RPDO2_MAPPING = RPDO2_IMAGE.mapping
TPDO1_MAPPING = TPDO1_IMAGE.mapping
TPDO2_MAPPING = TPDO2_IMAGE.mapping

TRANSMISSION_SYNC = 1          # acyclic/cyclic synchronous: every SYNC
TRANSMISSION_EVENT = 0xFF      # event driven (device profile): on change, and on the event timer
STATUS_EVENT_TIMER_MS = 10     # TPDO2 also goes out this often: the torque's refresh period
COB_ID_INVALID = 1 << 31       # PDO COB-ID bit 31: PDO does not exist / is not valid


@dataclass(frozen=True)
class PdoPlan:
    """One PDO of the master's process image as it is written into a drive."""

    name: str                  # "RPDO1"
    receive: bool              # True: an RPDO (the drive receives it)
    number: int                # 1..512
    cob_base: int              # COB-ID = cob_base + node id (pre-defined connection set)
    mapping: tuple[int, ...]
    transmission_type: int
    event_timer_ms: int = 0    # TPDOs only (0x18xx sub 5)

    @property
    def comm_index(self) -> int:
        return (0x1400 if self.receive else 0x1800) + self.number - 1

    @property
    def map_index(self) -> int:
        return (0x1600 if self.receive else 0x1A00) + self.number - 1

    @property
    def bits(self) -> int:
        return sum(e & 0xFF for e in self.mapping)


CAN_PDOS = (
    PdoPlan("RPDO1", True, 1, 0x200, RPDO1_MAPPING, TRANSMISSION_SYNC),
    PdoPlan("RPDO2", True, 2, 0x300, RPDO2_MAPPING, TRANSMISSION_EVENT),
    PdoPlan("TPDO1", False, 1, 0x180, TPDO1_MAPPING, TRANSMISSION_SYNC),
    PdoPlan("TPDO2", False, 2, 0x280, TPDO2_MAPPING, TRANSMISSION_EVENT, STATUS_EVENT_TIMER_MS),
)


def pack_rpdo1(theta: float) -> bytes:
    return RPDO1.pack(rad_to_counts(theta))


def unpack_rpdo1(data: bytes) -> float:
    return counts_to_rad(RPDO1.unpack(data)[0])


def pack_rpdo2(controlword: int, operation_mode: int) -> bytes:
    return RPDO2.pack(controlword, operation_mode)


def unpack_rpdo2(data: bytes) -> tuple[int, int]:
    return RPDO2.unpack(data)


def _sat32(v: float) -> int:
    return max(-2 ** 31, min(2 ** 31 - 1, int(round(v))))


def pack_tpdo1(theta: float, thetad: float) -> bytes:
    return TPDO1.pack(rad_to_counts(theta), _sat32(thetad / VELOCITY_UNIT))


def unpack_tpdo1(data: bytes) -> tuple[float, float]:
    pos, vel = TPDO1.unpack(data)
    return counts_to_rad(pos), vel * VELOCITY_UNIT


def pack_tpdo2(statusword: int, operation_mode: int, error_code: int, torque: float = 0.0) -> bytes:
    return TPDO2.pack(statusword, operation_mode, error_code, torque_to_raw(torque))


def unpack_tpdo2(data: bytes) -> tuple[int, int, int, float]:
    sw, operation_mode, err, tq = TPDO2.unpack(data)
    return sw, operation_mode, err, raw_to_torque(tq)


# ---- EtherCAT process image -------------------------------------------------------------------
ECAT_RX = ECAT_RX_IMAGE.struct
ECAT_TX = ECAT_TX_IMAGE.struct


def pack_ecat_rx(controlword: int, theta: float, velocity: float, torque: float, operation_mode: int) -> bytes:
    return ECAT_RX.pack(controlword, rad_to_counts(theta), int(round(velocity / ETHERCAT_VELOCITY_UNIT)),
                        torque_to_raw(torque), operation_mode)


def unpack_ecat_tx(data: bytes) -> tuple[int, float, float, float, int, int]:
    sw, pos, vel, tq, operation_mode, err = ECAT_TX.unpack(data)
    return sw, counts_to_rad(pos), vel * ETHERCAT_VELOCITY_UNIT, raw_to_torque(tq), operation_mode, err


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
                    data_bitrate: int | None = None, heartbeat_hz: float = 10.0,
                    master_heartbeat_hz: float = 100.0) -> BusLoad:
    """Bus load of the periodic traffic: SYNC + RPDO1 + TPDO1 per drive every cycle, TPDO2 per
    drive every STATUS_EVENT_TIMER_MS, the drives' heartbeats and the master's."""
    def fd_bits(n: int) -> float:
        return canfd_frame_bits(n, bitrate, data_bitrate or bitrate)

    bits: Callable[[int], float] = fd_bits if fd else can_frame_bits
    per_cycle = bits(0) + drives * (bits(RPDO1.size) + bits(TPDO1.size))
    per_cycle += drives * bits(TPDO2.size) * (1000.0 / STATUS_EVENT_TIMER_MS) / rate_hz
    per_cycle += (drives * heartbeat_hz + master_heartbeat_hz) * bits(1) / rate_hz
    return BusLoad(channel, drives, per_cycle, bitrate, rate_hz)
