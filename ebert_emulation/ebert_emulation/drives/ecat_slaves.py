"""Emulated EtherCAT slaves: twelve CiA 402 CoE servo drives as their EtherCAT slave
controllers (ESCs) answer raw EtherCAT frames.

Written from the EtherCAT specification's register and protocol descriptions (ETG.1000.4
data link layer: frame and datagram layout, addressing modes, working counter rules;
ETG.1000.6 application layer: AL state machine and status codes, SII EEPROM layout, mailbox
and CoE SDO services; the ESC register map: 0x0000-0x0FFF registers, process RAM from 0x1000).

What one slave models:
- the ESC registers a master reads and writes while scanning and configuring: type, port
  descriptor, station address (auto-increment and configured addressing), DL control and
  status (port 0 open towards the master, port 1 towards the next slave, closed at the last),
  AL control/status/status code, PDI control, watchdog divider and times, EEPROM interface
  (0x0500-0x050F, 8-byte reads) over an SII image, FMMUs (0x0600) and sync managers (0x0800);
- the AL state machine INIT -> PRE-OP -> SAFE-OP -> OP with the slave's checks: mailbox sync
  managers as in the SII before PRE-OP, process-data sync managers matching the assigned PDOs
  before SAFE-OP, outputs received before OP; a refused request sets the error flag and an AL
  status code, acknowledged by a request with the ack bit;
- mailbox (SM0 written by the master, SM1 read by it; full/empty on the buffer's last byte;
  a request repeating the previous one's counter is discarded, as a resent frame) carrying
  CoE SDO upload and download: expedited, normal, and segmented beyond the mailbox;
  aborts with the CiA 301 codes;
- process data through FMMUs by LRD, LWR and LRW: a slave adds 1 to the working counter for a
  read and 2 for a write of an LRW (1 for LRD/LWR), once per datagram; outputs are applied to
  the drive only in OP; inputs are readable from SAFE-OP on;
- the sync-manager watchdog (0x0420 in units of (0x0400 + 2) x 40 ns), triggered by every
  write into SM2: on expiry the slave drops to SAFE-OP with status code 0x001B, and the drive
  executes its abort connection option (0x6007); leaving OP by request or fault does the same.

The drives behind the ESCs are the CAN emulator's (drives/emulator.py): the same CiA 402 state
machine and motor model, stepped once per process-data frame (and by the segment's own 1 ms
clock while no frames come: a drive runs without its master).
"""
from __future__ import annotations

import struct
import time

import numpy as np

from ebert_control.drives import cia402, pdo
from ebert_control.drives.cia402 import OperationMode, State
from ebert_control.robot import N_JOINTS

from .emulator import CanDriveEmulator

ETHERTYPE = 0x88A4

NOP, APRD, APWR, APRW, FPRD, FPWR, FPRW, BRD, BWR, BRW, LRD, LWR, LRW, ARMW, FRMW = range(15)
READS = {APRD, FPRD, BRD, LRD}
WRITES = {APWR, FPWR, BWR, LWR}

REG_STADR = 0x0010
REG_DLSTAT = 0x0110
REG_ALCTL = 0x0120
REG_ALSTAT = 0x0130
REG_ALCODE = 0x0134
REG_WD_DIV = 0x0400
REG_WD_SM = 0x0420
REG_WD_STAT = 0x0440
REG_WD_CNT = 0x0442
REG_EEP_CFG = 0x0500
REG_EEP_CTL = 0x0502
REG_EEP_ADR = 0x0504
REG_EEP_DAT = 0x0508
REG_FMMU = 0x0600
REG_SM = 0x0800
MEM_SIZE = 0x2000

AL_INIT, AL_PREOP, AL_BOOT, AL_SAFEOP, AL_OP = 1, 2, 3, 4, 8
AL_ERROR = 0x10
AL_STATES = (AL_INIT, AL_PREOP, AL_SAFEOP, AL_OP)
AL_CODE_INVALID_STATE_CHANGE = 0x0011
AL_CODE_UNKNOWN_STATE = 0x0012
AL_CODE_BOOTSTRAP_UNSUPPORTED = 0x0013
AL_CODE_INVALID_MAILBOX = 0x0016
AL_CODE_NO_VALID_OUTPUTS = 0x0019
AL_CODE_SM_WATCHDOG = 0x001B
AL_CODE_INVALID_OUTPUT_CONFIG = 0x001D
AL_CODE_INVALID_INPUT_CONFIG = 0x001E

# Memory layout of the emulated slave (what its SII announces).
MBX_OUT, MBX_IN, MBX_SIZE = 0x1000, 0x1080, 128     # SM0 master -> slave, SM1 slave -> master
PD_OUT, PD_IN = 0x1100, 0x1180                      # SM2 outputs (RxPDO), SM3 inputs (TxPDO)
SM_CONTROL = (0x26, 0x22, 0x64, 0x20)                # mailbox write / read; buffered write with watchdog / read

# SDO abort codes (CiA 301)
ABORT_TOGGLE = 0x05030000
ABORT_COMMAND = 0x05040001
ABORT_UNSUPPORTED_ACCESS = 0x06010000
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_LENGTH = 0x06070010
ABORT_NO_SUBINDEX = 0x06090011
ABORT_VALUE_RANGE = 0x06090030
ABORT_DEVICE_STATE = 0x08000022

# Objects that may be mapped into the process data: index -> (struct code, direction)
MAPPABLE = {
    cia402.OD_CONTROLWORD: ("H", "rx"), cia402.OD_TARGET_POSITION: ("i", "rx"),
    cia402.OD_TARGET_VELOCITY: ("i", "rx"), cia402.OD_TARGET_TORQUE: ("h", "rx"),
    cia402.OD_MODES_OF_OPERATION: ("b", "rx"),
    cia402.OD_STATUSWORD: ("H", "tx"), cia402.OD_POSITION_ACTUAL: ("i", "tx"),
    cia402.OD_VELOCITY_ACTUAL: ("i", "tx"), cia402.OD_TORQUE_ACTUAL: ("h", "tx"),
    cia402.OD_MODES_DISPLAY: ("b", "tx"), cia402.OD_ERROR_CODE: ("H", "tx"),
}
OD_ABORT_CONNECTION = 0x6007
OD_QUICK_STOP_OPTION = 0x605A
OD_IDENTITY = 0x1018
OD_DEVICE_NAME = 0x1008
OD_SM_COMM_TYPE = 0x1C00
OD_RXPDO_ASSIGN = 0x1C12
OD_TXPDO_ASSIGN = 0x1C13
OD_TUNING_TABLE = 0x2100          # vendor-specific DOMAIN, longer than a mailbox (segmented transfer)
TUNING_TABLE_SIZE = 300

# The vendor's default PDO mapping: controlword + target position out, statusword + position in.
DEFAULT_RXPDO = (0x60400010, 0x607A0020)
DEFAULT_TXPDO = (0x60410010, 0x60640020)
QUICK_STOP_TIME = 0.3             # s: a quick stop is complete at rest or after this long


def sii_crc(data: bytes) -> int:
    """CRC-8 of the SII configuration area (polynomial x^8 + x^2 + x + 1, start 0xFF)."""
    crc = 0xFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def sii_image(vendor_id: int, product_code: int, revision: int, serial: int, name: str) -> bytes:
    """The slave's SII EEPROM: configuration area, identity, mailbox, then the categories
    STRINGS, GENERAL, FMMU, SYNCM and the end marker."""
    head = bytearray(0x80)
    struct.pack_into("<HHHH", head, 0, 0x0C05, 0x0000, 0x0000, 0x0000)      # PDI control / config
    struct.pack_into("<IIII", head, 0x10, vendor_id, product_code, revision, serial)
    struct.pack_into("<HHHH", head, 0x30, MBX_OUT, MBX_SIZE, MBX_IN, MBX_SIZE)  # standard mailbox
    struct.pack_into("<H", head, 0x38, 0x0004)                                 # protocols: CoE
    struct.pack_into("<HH", head, 0x7C, 0x0001, 0x0001)                        # size (2 kbit - 1), version 1
    head[0x0E] = sii_crc(bytes(head[:0x0E]))

    def category(kind: int, data: bytes) -> bytes:
        if len(data) % 2:
            data += b"\x00"
        return struct.pack("<HH", kind, len(data) // 2) + data

    strings = [name.encode()[:60], b"eBert drives"]
    body = bytes([len(strings)]) + b"".join(bytes([len(s)]) + s for s in strings)
    general = bytearray(32)
    general[0], general[3] = 2, 1              # group: string 2, name: string 1
    general[5] = 0x01 | 0x04 | 0x08            # CoE details: SDO, PDO assign, PDO configuration
    general[9] = 1                             # DS402 channels
    fmmu = bytes([1, 2, 3, 0xFF])              # outputs, inputs, SM status, unused
    syncm = b"".join(struct.pack("<HHBBBB", start, length, ctrl, 0, 1, kind) for start, length, ctrl, kind in (
        (MBX_OUT, MBX_SIZE, SM_CONTROL[0], 1), (MBX_IN, MBX_SIZE, SM_CONTROL[1], 2),
        (PD_OUT, 6, SM_CONTROL[2], 3), (PD_IN, 6, SM_CONTROL[3], 4)))
    cats = category(10, body) + category(30, bytes(general)) + category(40, fmmu) + category(41, syncm)
    return bytes(head) + cats + b"\xff\xff" + b"\xff" * 14


class _Drives(CanDriveEmulator):
    """The CAN emulator's drive model (state machines, motor physics, plant, board) without
    its buses: the ESCs below are its transport."""

    def _send(self, bus, cob, data):      # no CAN bus behind these drives
        pass


class Slave:
    """One ESC with its CoE object dictionary; the drive behind it is `drives.drives[pos]`."""

    def __init__(self, pos: int, segment: Segment, identity: dict):
        self.pos = pos
        self.segment = segment
        self.drive = segment.drives.drives[pos]
        self.mem = bytearray(MEM_SIZE)
        m = self.mem
        m[0x0000], m[0x0001] = 0x11, 0x00                       # ESC type, revision
        struct.pack_into("<H", m, 0x0002, 0x0001)                # build
        m[0x0004], m[0x0005], m[0x0006] = 8, 8, 4                 # FMMUs, SMs, 4 KiB process RAM
        m[0x0007] = 0x0F                                          # ports 0 and 1: MII
        struct.pack_into("<H", m, 0x0008, 0x0000)                 # features: no DC
        m[0x0140] = 0x05                                          # PDI: SPI
        struct.pack_into("<H", m, REG_WD_DIV, 0x09C2)             # 100 us watchdog units
        struct.pack_into("<H", m, 0x0410, 1000)                   # PDI watchdog 100 ms
        struct.pack_into("<H", m, REG_WD_SM, 1000)                # SM watchdog 100 ms
        self.sii = sii_image(identity["vendor_id"], identity["product_code"], identity.get("revision", 1),
                             identity.get("serial", 1000 + pos), "eBert CiA 402 servo (emulated)")
        last = pos == segment.n - 1
        # DL status: PDI operational, link on ports 0 (and 1 unless last), port 0 open with
        # communication, port 1 open with communication or closed at the end of the line
        dl = 0x0001 | 0x0010 | 0x0200 | (0x0400 if last else 0x0020 | 0x0800)
        struct.pack_into("<H", m, REG_DLSTAT, dl)
        self.al_state = AL_INIT
        self.al_error = False
        self.al_code = 0
        self._write_al()
        self.fmmus: list[tuple] = []
        self.mbx_out_full = False          # SM0: a request waits for the slave
        self.mbx_in_full = False           # SM1: a response waits for the master
        self.mbx_pending: list[bytes] = []
        self.mbx_last_counter = 0          # mailbox header counter of the last request (repeat detection)
        self.seg_upload = None             # (data, offset, toggle) of a segmented upload
        self.seg_download = None           # (index, sub, size, buffer, toggle)
        self.outputs_seen = False
        self.last_output = 0.0
        self.watchdog_expiries = 0
        self.pd_fault = False              # injected: ignores process data (working counter fault)
        self.quick_stop_since: float | None = None
        self.od = self._object_dictionary(identity)
        self.rx_map = list(DEFAULT_RXPDO)
        self.tx_map = list(DEFAULT_TXPDO)
        self._rx_struct = self._tx_struct = None
        self.events: list[str] = []

    # ---- object dictionary ------------------------------------------------------------------
    def _object_dictionary(self, identity: dict) -> dict:
        """(index, sub) -> [code, value, access]: code a struct code or 's' (string) / 'd' (domain);
        access 'ro', 'rw', or 'pre' (writable in PRE-OP only)."""
        od = {
            (cia402.OD_DEVICE_TYPE, 0): ["I", cia402.DEVICE_TYPE_SERVO, "ro"],
            (cia402.OD_ERROR_REGISTER, 0): ["B", 0, "ro"],
            (OD_DEVICE_NAME, 0): ["s", b"eBert CiA 402 servo (emulated EtherCAT slave)", "ro"],
            (0x100A, 0): ["s", b"ecat-emulator 1.0", "ro"],
            (OD_IDENTITY, 0): ["B", 4, "ro"],
            (OD_IDENTITY, 1): ["I", identity["vendor_id"], "ro"],
            (OD_IDENTITY, 2): ["I", identity["product_code"], "ro"],
            (OD_IDENTITY, 3): ["I", identity.get("revision", 1), "ro"],
            (OD_IDENTITY, 4): ["I", identity.get("serial", 1000 + self.pos), "ro"],
            (OD_SM_COMM_TYPE, 0): ["B", 4, "ro"],
            (OD_RXPDO_ASSIGN, 0): ["B", 1, "pre"], (OD_RXPDO_ASSIGN, 1): ["H", 0x1600, "pre"],
            (OD_TXPDO_ASSIGN, 0): ["B", 1, "pre"], (OD_TXPDO_ASSIGN, 1): ["H", 0x1A00, "pre"],
            (OD_ABORT_CONNECTION, 0): ["h", 0, "rw"],        # vendor default: no action
            (OD_QUICK_STOP_OPTION, 0): ["h", 6, "rw"],       # vendor default: stay in quick stop active
            (0x6502, 0): ["I", (1 << 7) | (1 << 8) | (1 << 9), "ro"],   # CSP, CSV, CST
            (OD_TUNING_TABLE, 0): ["d", bytes(range(256)) + bytes(TUNING_TABLE_SIZE - 256), "rw"],
        }
        for k in range(4):
            od[(OD_SM_COMM_TYPE, k + 1)] = ["B", k + 1, "ro"]
        for index, entries in ((0x1600, DEFAULT_RXPDO), (0x1A00, DEFAULT_TXPDO)):
            od[(index, 0)] = ["B", len(entries), "pre"]
            for k in range(8):
                od[(index, k + 1)] = ["I", entries[k] if k < len(entries) else 0, "pre"]
        for index, (code, direction) in MAPPABLE.items():
            od[(index, 0)] = [code, 0, "rw" if direction == "rx" else "ro"]
        return od

    def _live(self, index: int):
        """Process values read by SDO come from the drive, not the table."""
        d, drives = self.drive, self.segment.drives
        j = d.joint
        if index == cia402.OD_STATUSWORD:
            return d.statusword(d.sm.state is State.OPERATION_ENABLED and d.operation_mode == OperationMode.CSP)
        if index == cia402.OD_POSITION_ACTUAL:
            return pdo.rad_to_counts(drives.theta[j])
        if index == cia402.OD_VELOCITY_ACTUAL:
            return int(round(drives.thetad[j] / pdo.ETHERCAT_VELOCITY_UNIT))
        if index == cia402.OD_TORQUE_ACTUAL:
            return pdo.torque_to_raw(drives.torque[j])
        if index in (cia402.OD_MODES_OF_OPERATION, cia402.OD_MODES_DISPLAY):
            return d.operation_mode
        if index == cia402.OD_ERROR_CODE:
            return d.error_code
        return None

    def sdo_get(self, index: int, sub: int) -> tuple[bytes | None, int]:
        entry = self.od.get((index, sub))
        if entry is None:
            return None, ABORT_NO_SUBINDEX if any(k[0] == index for k in self.od) else ABORT_NO_OBJECT
        code, value, _access = entry
        live = self._live(index) if sub == 0 else None
        if live is not None:
            value = live
        if code in "sd":
            return bytes(value), 0
        return struct.pack("<" + code, value), 0

    def sdo_set(self, index: int, sub: int, data: bytes) -> int:
        entry = self.od.get((index, sub))
        if entry is None:
            return ABORT_NO_SUBINDEX if any(k[0] == index for k in self.od) else ABORT_NO_OBJECT
        code, _value, access = entry
        if access == "ro":
            return ABORT_READ_ONLY
        if access == "pre" and self.al_state != AL_PREOP:
            return ABORT_DEVICE_STATE
        if code == "d":
            if len(data) != TUNING_TABLE_SIZE:
                return ABORT_LENGTH
            entry[1] = bytes(data)
            return 0
        size = struct.calcsize(code)
        if len(data) < size or len(data) > 4:
            return ABORT_LENGTH
        value = struct.unpack("<" + code, data[:size])[0]
        abort = self._check(index, sub, value)
        if abort:
            return abort
        entry[1] = value
        d = self.drive
        if index == cia402.OD_MODES_OF_OPERATION:
            d.operation_mode = value
            self.segment.drives._mask_key = None
        elif index == cia402.OD_CONTROLWORD:
            self.segment.apply_controlword(d, value)
        return 0

    def _check(self, index: int, sub: int, value: int) -> int:
        if index == cia402.OD_MODES_OF_OPERATION and value not in (OperationMode.CSP, OperationMode.CSV,
                                                                   OperationMode.CST):
            return ABORT_VALUE_RANGE
        if index == OD_ABORT_CONNECTION and not 0 <= value <= 3:
            return ABORT_VALUE_RANGE
        if index == OD_QUICK_STOP_OPTION and value not in (0, 1, 2, 5, 6):
            return ABORT_VALUE_RANGE
        if index in (0x1600, 0x1A00):
            if sub == 0:
                if value > 8:
                    return ABORT_VALUE_RANGE
                entries = [self.od[(index, k + 1)][1] for k in range(value)]
                direction = "rx" if index == 0x1600 else "tx"
                for e in entries:
                    obj = MAPPABLE.get(e >> 16)
                    if obj is None or obj[1] != direction or (e >> 8) & 0xFF != 0 \
                            or e & 0xFF != 8 * struct.calcsize(obj[0]):
                        return ABORT_NOT_MAPPABLE
                if sum(e & 0xFF for e in entries) > 8 * 64:
                    return ABORT_PDO_LENGTH
            elif self.od[(index, 0)][1] != 0:
                return ABORT_DEVICE_STATE      # mapping entries are written while sub 0 is 0
        if index in (OD_RXPDO_ASSIGN, OD_TXPDO_ASSIGN):
            if sub == 0 and value > 1:
                return ABORT_VALUE_RANGE
            if sub == 1 and value != (0x1600 if index == OD_RXPDO_ASSIGN else 0x1A00):
                return ABORT_VALUE_RANGE
        return 0

    def _assigned(self, assign: int, mapping: int) -> list[int]:
        if self.od[(assign, 0)][1] == 0:
            return []
        return [self.od[(mapping, k + 1)][1] for k in range(self.od[(mapping, 0)][1])]

    # ---- AL state machine --------------------------------------------------------------------
    def _write_al(self) -> None:
        struct.pack_into("<HHH", self.mem, REG_ALSTAT, self.al_state | (AL_ERROR if self.al_error else 0), 0,
                         self.al_code)

    def _sm(self, n: int) -> tuple[int, int, int, int]:
        start, length, ctrl, _status, act = struct.unpack_from("<HHBBB", self.mem, REG_SM + 8 * n)
        return start, length, ctrl, act

    def _refuse(self, code: int) -> None:
        self.al_error, self.al_code = True, code
        self.events.append(f"slave {self.pos}: refused, AL status code 0x{code:04X}")

    def al_control(self, value: int) -> None:
        req, ack = value & 0x0F, bool(value & AL_ERROR)
        if ack:
            self.al_error, self.al_code = False, 0
        elif self.al_error and req > self.al_state:
            self._write_al()
            return                        # error indicated and not acknowledged: no way up
        if req not in AL_STATES:
            self._refuse(AL_CODE_BOOTSTRAP_UNSUPPORTED if req == AL_BOOT else AL_CODE_UNKNOWN_STATE)
        elif req == self.al_state:
            pass
        elif req < self.al_state:
            self._enter(req, "requested")
        elif (self.al_state, req) == (AL_INIT, AL_PREOP):
            ok = all(self._sm(n) == (start, MBX_SIZE, SM_CONTROL[n], self._sm(n)[3]) and self._sm(n)[3] & 1
                     for n, start in ((0, MBX_OUT), (1, MBX_IN)))
            if ok:
                self._enter(AL_PREOP, "requested")
            else:
                self._refuse(AL_CODE_INVALID_MAILBOX)
        elif (self.al_state, req) == (AL_PREOP, AL_SAFEOP):
            rx = self._assigned(OD_RXPDO_ASSIGN, 0x1600)
            tx = self._assigned(OD_TXPDO_ASSIGN, 0x1A00)
            out_len, in_len = sum(e & 0xFF for e in rx) // 8, sum(e & 0xFF for e in tx) // 8
            s2, s3 = self._sm(2), self._sm(3)
            if s2[0] != PD_OUT or s2[1] != out_len or not s2[3] & 1 or s2[2] & 0x0C != 0x04:
                self._refuse(AL_CODE_INVALID_OUTPUT_CONFIG)
            elif s3[0] != PD_IN or s3[1] != in_len or not s3[3] & 1 or s3[2] & 0x0C != 0x00:
                self._refuse(AL_CODE_INVALID_INPUT_CONFIG)
            else:
                self.rx_map, self.tx_map = rx, tx
                self._rx_struct = struct.Struct("<" + "".join(MAPPABLE[e >> 16][0] for e in rx))
                self._tx_struct = struct.Struct("<" + "".join(MAPPABLE[e >> 16][0] for e in tx))
                self.outputs_seen = False
                self._enter(AL_SAFEOP, "requested")
                self.update_inputs()
        elif (self.al_state, req) == (AL_SAFEOP, AL_OP):
            if self.outputs_seen:
                self.last_output = time.monotonic()
                self._enter(AL_OP, "requested")
            else:
                self._refuse(AL_CODE_NO_VALID_OUTPUTS)
        else:
            self._refuse(AL_CODE_INVALID_STATE_CHANGE)
        self._write_al()

    def _enter(self, state: int, why: str) -> None:
        was = self.al_state
        self.al_state = state
        if was == AL_OP:
            self.segment.connection_lost(self, why)
        if state <= AL_PREOP:
            self.fmmus = []
        if state == AL_INIT:
            self.mbx_out_full = self.mbx_in_full = False
            self.mbx_pending.clear()
            self.mbx_last_counter = 0
        self._write_al()
        self.events.append(f"slave {self.pos}: {al_name(was)} -> {al_name(state)} ({why})")

    def fault(self, state: int, code: int, why: str) -> None:
        """The slave leaves its state by itself (watchdog, application error)."""
        if state < self.al_state:
            self._enter(state, why)
        if code:
            self.al_error, self.al_code = True, code
        self._write_al()

    # ---- memory access ---------------------------------------------------------------------
    def read(self, ado: int, n: int) -> bytes:
        end = ado + n
        if end > MEM_SIZE:
            return bytes(n)
        if self.mbx_in_full and ado < MBX_IN + MBX_SIZE <= end:
            self.mbx_in_full = False            # the buffer's last byte read: mailbox empty
            self._mailbox_next()
        return bytes(self.mem[ado:end])

    def write(self, ado: int, data: bytes) -> None:
        n = len(data)
        end = ado + n
        if end > MEM_SIZE:
            return
        if ado < 0x1000:
            self._write_registers(ado, data)
            return
        self.mem[ado:end] = data
        if ado < MBX_OUT + MBX_SIZE <= end and self.al_state >= AL_PREOP:
            self._mailbox_request(bytes(self.mem[MBX_OUT:MBX_OUT + MBX_SIZE]))

    def _write_registers(self, ado: int, data: bytes) -> None:
        m = self.mem
        for k, b in enumerate(data):
            a = ado + k
            if a < 0x0010 or 0x0110 <= a < 0x0120 or 0x0130 <= a < 0x0140 or 0x0440 <= a < 0x0450 \
                    or (REG_SM <= a < REG_SM + 64 and (a - REG_SM) % 8 in (5, 7)) or a == 0x0141:
                continue                         # read-only for the master
            m[a] = b
        end = ado + len(data)
        if ado <= REG_ALCTL < end:
            self.al_control(struct.unpack_from("<H", m, REG_ALCTL)[0] if end > REG_ALCTL + 1 else m[REG_ALCTL])
        if ado <= REG_EEP_CTL + 1 < end:         # the command byte (bits 8-10 of 0x0502)
            self._eeprom_command()
        if ado < REG_FMMU + 0x100 and end > REG_FMMU:
            self._parse_fmmus()
        if ado < REG_SM + 64 and end > REG_SM:
            self._sm_written()

    def _eeprom_command(self) -> None:
        m = self.mem
        cmd = m[REG_EEP_CTL + 1] & 0x07
        status = 0x0040                          # 8-byte reads, not busy, no error
        if cmd == 0x01:                          # read
            addr = struct.unpack_from("<I", m, REG_EEP_ADR)[0]
            chunk = self.sii[2 * addr:2 * addr + 8]
            m[REG_EEP_DAT:REG_EEP_DAT + 8] = chunk + b"\xff" * (8 - len(chunk))
        elif cmd in (0x02, 0x04):
            status |= 0x2000                     # write / reload: not supported by this EEPROM (NACK)
        struct.pack_into("<H", m, REG_EEP_CTL, status)

    def _parse_fmmus(self) -> None:
        fm = []
        for n in range(8):
            fmmu = struct.unpack_from("<IHBBHBBB", self.mem, REG_FMMU + 16 * n)
            log, length, _lsb, _leb, phys, _psb, kind, act = fmmu
            if act & 1 and length:
                fm.append((log, length, phys, kind & 3))
        self.fmmus = fm

    def _sm_written(self) -> None:
        for n, full in ((0, self.mbx_out_full), (1, self.mbx_in_full)):
            status = 0x08 if full else 0x00
            self.mem[REG_SM + 8 * n + 5] = status

    # ---- mailbox -------------------------------------------------------------------------------
    def _mailbox_request(self, buf: bytes) -> None:
        length, _addr, _prio, kind = struct.unpack_from("<HHBB", buf, 0)
        counter = (kind >> 4) & 0x07
        if counter and counter == self.mbx_last_counter:
            return                       # a repeated request (the master resent a frame): served already
        self.mbx_last_counter = counter
        if kind & 0x0F != 0x03 or length < 2:
            self._mailbox_reply(struct.pack("<HH", 0x01, 0x02), kind_override=0x00)   # error: unsupported protocol
            return
        coe = struct.unpack_from("<H", buf, 6)[0]
        if coe >> 12 != 0x02:                    # only SDO requests
            self._mailbox_reply(struct.pack("<HH", 0x01, 0x03), kind_override=0x00)
            return
        body = buf[8:6 + length]
        self._sdo(body, length)

    def _mailbox_reply(self, coe_payload: bytes, kind_override: int | None = None, service: int = 0x03) -> None:
        """Queue a response: CoE with `service` (3: SDO response; an abort is an SDO request, 2)
        unless a mailbox error type is given."""
        if kind_override is None:
            payload = struct.pack("<H", service << 12) + coe_payload
            kind = 0x03
        else:
            payload, kind = coe_payload, kind_override
        self.segment.mbx_counter = self.segment.mbx_counter % 7 + 1
        frame = struct.pack("<HHBB", len(payload), 0, 0, kind | (self.segment.mbx_counter << 4)) + payload
        self.mbx_pending.append(frame)
        self._mailbox_next()

    def _mailbox_next(self) -> None:
        if not self.mbx_in_full and self.mbx_pending:
            frame = self.mbx_pending.pop(0)
            self.mem[MBX_IN:MBX_IN + MBX_SIZE] = frame + bytes(MBX_SIZE - len(frame))
            self.mbx_in_full = True
        self._sm_written()

    def _abort(self, index: int, sub: int, code: int) -> None:
        self.seg_upload = self.seg_download = None
        self._mailbox_reply(struct.pack("<BHBI", 0x80, index, sub, code), service=0x02)

    def _sdo(self, body: bytes, mbx_len: int) -> None:
        cmd = body[0]
        ccs = cmd >> 5
        index, sub = struct.unpack_from("<HB", body, 1)
        if cmd & 0x10 and ccs in (1, 2):
            self._abort(index, sub, ABORT_UNSUPPORTED_ACCESS)      # complete access: not announced in the SII
            return
        if ccs == 2:                              # initiate upload
            data, abort = self.sdo_get(index, sub)
            if abort:
                self._abort(index, sub, abort)
            elif len(data) <= 4 and self.od[(index, sub)][0] not in "sd":
                self._mailbox_reply(struct.pack("<BHB", 0x43 | ((4 - len(data)) << 2), index, sub)
                                    + data.ljust(4, b"\0"))
            else:
                room = MBX_SIZE - 16
                first = data[:room]
                self._mailbox_reply(struct.pack("<BHBI", 0x41, index, sub, len(data)) + first)
                self.seg_upload = (data, len(first), 0x00) if len(data) > room else None
        elif ccs == 3:                            # upload segment
            if self.seg_upload is None:
                self._abort(index, sub, ABORT_COMMAND)
                return
            data, offset, toggle = self.seg_upload
            if cmd & 0x10 != toggle:
                self._abort(0, 0, ABORT_TOGGLE)
                return
            room = MBX_SIZE - 9
            seg = data[offset:offset + room]
            last = offset + len(seg) >= len(data)
            if last and len(seg) < 7:
                reply = bytes([toggle | ((7 - len(seg)) << 1) | 1]) + seg.ljust(7, b"\0")
            else:
                reply = bytes([toggle | (1 if last else 0)]) + seg
            self.seg_upload = None if last else (data, offset + len(seg), toggle ^ 0x10)
            self._mailbox_reply(reply)
        elif ccs == 1:                            # initiate download
            if cmd & 0x02:                        # expedited
                size = 4 - ((cmd >> 2) & 3) if cmd & 0x01 else 4
                abort = self.sdo_set(index, sub, bytes(body[4:4 + size]))
                if abort:
                    self._abort(index, sub, abort)
                else:
                    self._mailbox_reply(struct.pack("<BHBI", 0x60, index, sub, 0))
                return
            total = struct.unpack_from("<I", body, 4)[0]
            chunk = bytes(body[8:8 + min(total, mbx_len - 10)])
            if (index, sub) not in self.od:
                self._abort(index, sub, ABORT_NO_OBJECT)
                return
            if len(chunk) >= total:
                abort = self.sdo_set(index, sub, chunk[:total])
                if abort:
                    self._abort(index, sub, abort)
                else:
                    self._mailbox_reply(struct.pack("<BHBI", 0x60, index, sub, 0))
            else:
                self.seg_download = (index, sub, total, bytearray(chunk), 0x00)
                self._mailbox_reply(struct.pack("<BHBI", 0x60, index, sub, 0))
        elif ccs == 0:                            # download segment
            if self.seg_download is None:
                self._abort(0, 0, ABORT_COMMAND)
                return
            index, sub, total, buf, toggle = self.seg_download
            if cmd & 0x10 != toggle:
                self._abort(index, sub, ABORT_TOGGLE)
                return
            n = mbx_len - 3
            if cmd & 0x01 and n == 7:
                n -= (cmd >> 1) & 0x07
            buf += body[1:1 + n]
            reply = struct.pack("<B7x", 0x20 | toggle)
            if cmd & 0x01:
                self.seg_download = None
                abort = self.sdo_set(index, sub, bytes(buf)) if len(buf) == total else ABORT_LENGTH
                if abort:
                    self._abort(index, sub, abort)
                    return
            else:
                self.seg_download = (index, sub, total, buf, toggle ^ 0x10)
            self._mailbox_reply(reply)
        else:
            self._abort(index, sub, ABORT_COMMAND)

    # ---- process data ---------------------------------------------------------------------------
    def outputs_written(self, now: float) -> None:
        """SM2's buffer was written: the watchdog restarts; in OP the drive takes the outputs."""
        self.outputs_seen = True
        self.last_output = now
        if self.al_state == AL_OP and self._rx_struct is not None:
            values = self._rx_struct.unpack_from(self.mem, PD_OUT)
            self.segment.apply_outputs(self, dict(zip((e >> 16 for e in self.rx_map), values, strict=True)))

    def update_inputs(self) -> None:
        if self.al_state >= AL_SAFEOP and self._tx_struct is not None:
            self._tx_struct.pack_into(self.mem, PD_IN, *(self._live(e >> 16) for e in self.tx_map))

    def watchdog_time(self) -> float:
        """The SM watchdog's time in s; 0 when off (time 0, or SM2 inactive or without watchdog trigger)."""
        div = struct.unpack_from("<H", self.mem, REG_WD_DIV)[0]
        t = struct.unpack_from("<H", self.mem, REG_WD_SM)[0]
        ctrl, act = self.mem[REG_SM + 16 + 4], self.mem[REG_SM + 16 + 6]
        return t * (div + 2) * 40e-9 if act & 1 and ctrl & 0x40 else 0.0


def al_name(state: int) -> str:
    return {AL_INIT: "INIT", AL_PREOP: "PRE-OP", AL_BOOT: "BOOT", AL_SAFEOP: "SAFE-OP", AL_OP: "OP"}.get(state & 0x0F,
                                                                                                   f"0x{state:X}")


class Segment:
    """The line of slaves one frame passes through, in order, and the drives behind them."""

    def __init__(self, robot, plant, identity: dict, n: int = N_JOINTS, board=None, dt: float = 0.001,
                 initial_theta=None):
        self.n = n
        theta0 = robot.theta0("standing") if initial_theta is None else np.asarray(initial_theta, float)
        self.drives = _Drives([], [(0, pos + 1, pos) for pos in range(n)], robot, plant, theta0, dt, board=board)
        self.identity = identity
        self.mbx_counter = 0
        self.slaves = [Slave(pos, self, identity) for pos in range(n)]
        self.dt = dt
        self.frames = 0
        self.pd_frames = 0
        self.last_pd = 0.0
        self._last_step = time.monotonic()
        self._dirty_drives = True
        self.log: list[str] = []

    # ---- drive side ----------------------------------------------------------------------------
    def apply_controlword(self, d, cw: int) -> None:
        if cw == d.sm._last_cw and d.sm.state is not State.FAULT:
            return
        before = d.sm.state
        d.sm.apply(cw)
        if d.sm.state is not before:
            self.drives._mask_key = None
            if d.sm.state is State.OPERATION_ENABLED:
                self.drives.target[d.joint] = self.drives.theta[d.joint]      # never jump on enable

    def apply_outputs(self, slave: Slave, values: dict) -> None:
        d = slave.drive
        operation_mode = values.get(cia402.OD_MODES_OF_OPERATION)
        if operation_mode is not None and operation_mode != d.operation_mode \
                and operation_mode in (OperationMode.CSP, OperationMode.CSV, OperationMode.CST):
            d.operation_mode = operation_mode
            self.drives._mask_key = None
        cw = values.get(cia402.OD_CONTROLWORD)
        if cw is not None:
            self.apply_controlword(d, cw)
        target = values.get(cia402.OD_TARGET_POSITION)
        if target is not None and d.sm.state is State.OPERATION_ENABLED:
            d.pending_target = target / pdo.COUNTS_PER_RAD

    def connection_lost(self, slave: Slave, why: str) -> None:
        """The drive lost its master's outputs: the abort connection option (0x6007) says what it does."""
        d = slave.drive
        option = slave.od[(OD_ABORT_CONNECTION, 0)][1]
        before = d.sm.state
        if option == 1:
            d.error_code = 0x8130 if d.error_code == 0 else d.error_code
            d.sm.fault()
        elif option == 2:
            d.sm._last_cw = -1
            d.sm.apply(int(cia402.Command.DISABLE_VOLTAGE))
        elif option == 3:
            d.sm._last_cw = -1
            d.sm.apply(int(cia402.Command.QUICK_STOP))
        self.drives._mask_key = None
        slave.events.append(f"slave {slave.pos}: connection lost ({why}): abort connection option {option}, "
                            f"drive {before.value} -> {d.sm.state.value}")

    def _quick_stop_done(self, now: float) -> None:
        """Quick stop options 1 and 2: once at rest (or after QUICK_STOP_TIME) the drive goes on
        to switch on disabled; options 5 and 6 stay in quick stop active."""
        for s in self.slaves:
            d = s.drive
            if d.sm.state is not State.QUICK_STOP_ACTIVE:
                s.quick_stop_since = None
                continue
            if s.quick_stop_since is None:
                s.quick_stop_since = now
            if s.od[(OD_QUICK_STOP_OPTION, 0)][1] in (1, 2) and (
                    abs(self.drives.thetad[d.joint]) < 1e-2 or now - s.quick_stop_since > QUICK_STOP_TIME):
                d.sm._last_cw = -1
                d.sm.apply(int(cia402.Command.DISABLE_VOLTAGE))
                self.drives._mask_key = None
                s.events.append(f"slave {s.pos}: quick stop done, drive {d.sm.state.value}")

    def step(self, now: float) -> None:
        """One period of the drives' physics; inputs of every slave refreshed."""
        drives = self.drives
        for d in drives.drives:
            if d.sm.state is State.FAULT_REACTION_ACTIVE:
                d.sm.step()
                drives._mask_key = None
        drives._step()
        self._quick_stop_done(now)
        for s in self.slaves:
            s.update_inputs()
        self._last_step = now

    def tick(self, now: float) -> None:
        """Between frames: watchdogs, and the drives' own clock while no process data come."""
        for s in self.slaves:
            if s.al_state == AL_OP:
                wd = s.watchdog_time()
                if wd and now - s.last_output > wd:
                    s.watchdog_expiries += 1
                    struct.pack_into("<H", s.mem, REG_WD_CNT, s.watchdog_expiries & 0xFF)
                    s.events.append(f"slave {s.pos}: SM watchdog expired after {(now - s.last_output) * 1e3:.1f} ms")
                    s.fault(AL_SAFEOP, AL_CODE_SM_WATCHDOG, "SM watchdog")
        if now - self._last_step >= 2 * self.dt:
            self.step(now)

    # ---- frames ---------------------------------------------------------------------------------
    @staticmethod
    def first_write_to(frame: bytes | bytearray) -> int | None:
        """The register address of the frame's first datagram when it is an FPWR, else None."""
        if len(frame) < 22 or frame[12] != 0x88 or frame[13] != 0xA4 or frame[16] != FPWR:
            return None
        return struct.unpack_from("<H", frame, 20)[0]

    def process(self, frame: bytearray, now: float) -> bytearray | None:
        """Pass one Ethernet frame (from the destination MAC on) through the line; returns it
        as the last slave sends it back, or None when it is not an EtherCAT frame."""
        if len(frame) < 16 or frame[12] != 0x88 or frame[13] != 0xA4:
            return None
        hdr = struct.unpack_from("<H", frame, 14)[0]
        if hdr >> 12 != 1:
            return None
        self.frames += 1
        pos, end = 16, 16 + (hdr & 0x07FF)
        pd = False
        while pos + 12 <= end:
            cmd, _idx, adp, ado, ln = struct.unpack_from("<BBhHH", frame, pos)
            n = ln & 0x07FF
            data_at, wkc_at = pos + 10, pos + 10 + n
            if wkc_at + 2 > len(frame):
                break
            wkc = struct.unpack_from("<H", frame, wkc_at)[0]
            wkc += self._datagram(cmd, frame, pos, data_at, n, now)
            struct.pack_into("<H", frame, wkc_at, wkc & 0xFFFF)
            pd = pd or cmd in (LRD, LWR, LRW)
            pos = wkc_at + 2
            if not ln & 0x8000:
                break
        frame[6] |= 0x02                           # the returned frame's source MAC: locally administered
        if pd:
            self.pd_frames += 1
            self.last_pd = now
            self.step(now)
        return frame

    def _datagram(self, cmd: int, frame: bytearray, pos: int, at: int, n: int, now: float) -> int:
        wkc = 0
        if cmd in (LRD, LWR, LRW):
            log = struct.unpack_from("<I", frame, pos + 2)[0]
            for s in self.slaves:
                if s.pd_fault or not s.fmmus:
                    continue
                did_read = did_write = False
                for flog, flen, phys, kind in s.fmmus:
                    lo, hi = max(log, flog), min(log + n, flog + flen)
                    if lo >= hi:
                        continue
                    off, p = lo - log, phys + (lo - flog)
                    if kind & 1 and cmd in (LRD, LRW) and s.al_state >= AL_SAFEOP and p >= PD_IN:
                        frame[at + off:at + off + hi - lo] = s.mem[p:p + hi - lo]
                        did_read = True
                    if kind & 2 and cmd in (LWR, LRW) and s.al_state >= AL_SAFEOP and PD_OUT <= p < PD_IN:
                        s.mem[p:p + hi - lo] = frame[at + off:at + off + hi - lo]
                        did_write = True
                if did_write:
                    s.outputs_written(now)
                wkc += (1 if did_read else 0) + ((2 if cmd == LRW else 1) if did_write else 0)
            return wkc
        adp, ado = struct.unpack_from("<hH", frame, pos + 2)
        if cmd in (APRD, APWR, APRW, ARMW):
            targets = []
            a = adp
            for s in self.slaves:                  # auto-increment: addressed where the position is 0
                if a == 0:
                    targets.append(s)
                a += 1
            struct.pack_into("<h", frame, pos + 2, a)
        elif cmd in (FPRD, FPWR, FPRW, FRMW):
            addr = adp & 0xFFFF
            targets = [s for s in self.slaves if struct.unpack_from("<H", s.mem, REG_STADR)[0] == addr]
        elif cmd in (BRD, BWR, BRW):
            targets = self.slaves
            struct.pack_into("<h", frame, pos + 2, adp + self.n)
        else:
            return 0
        for s in targets:
            if cmd in (BRD,):
                got = s.read(ado, n)
                frame[at:at + n] = bytes(a | b for a, b in zip(frame[at:at + n], got, strict=True))
                wkc += 1
            elif cmd in (APRD, FPRD):
                frame[at:at + n] = s.read(ado, n)
                wkc += 1
            elif cmd in (APWR, FPWR, BWR):
                s.write(ado, bytes(frame[at:at + n]))
                wkc += 1
            elif cmd in (APRW, FPRW, BRW):
                got = s.read(ado, n)
                s.write(ado, bytes(frame[at:at + n]))
                frame[at:at + n] = got
                wkc += 3
            elif cmd in (ARMW, FRMW):
                frame[at:at + n] = s.read(ado, n)
                wkc += 1
        return wkc

    def status(self) -> dict:
        out = []
        for s in self.slaves:
            d = s.drive
            out.append({"pos": s.pos, "al_state": al_name(s.al_state), "al_error": s.al_error,
                        "al_code": s.al_code, "drive": d.sm.state.value, "mode": d.operation_mode,
                        "theta": float(self.drives.theta[d.joint]), "thetad": float(self.drives.thetad[d.joint]),
                        "watchdog_ms": s.watchdog_time() * 1e3, "watchdog_expiries": s.watchdog_expiries,
                        "abort_connection_option": s.od[(OD_ABORT_CONNECTION, 0)][1],
                        "quick_stop_option": s.od[(OD_QUICK_STOP_OPTION, 0)][1],
                        "rx_map": [f"0x{e:08X}" for e in s.rx_map], "tx_map": [f"0x{e:08X}" for e in s.tx_map]})
        return {"frames": self.frames, "pd_frames": self.pd_frames, "slaves": out}

    def drain_events(self) -> list[str]:
        ev = []
        for s in self.slaves:
            ev += s.events
            s.events = []
        return ev
