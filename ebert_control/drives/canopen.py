"""CANopen master for CiA 402 drives over python-can: NMT, SYNC, PDOs, expedited SDO,
heartbeat consumer and EMCY decoding. One python-can bus per CAN channel.

COB-IDs (pre-defined connection set): NMT 0x000, SYNC 0x080, EMCY 0x080+id,
TPDO1 0x180+id, RPDO1 0x200+id, TPDO2 0x280+id, RPDO2 0x300+id, SDO server->client
0x580+id, client->server 0x600+id, heartbeat 0x700+id.
"""
from __future__ import annotations

import struct
import time
from dataclasses import dataclass, field
from typing import Callable

import can
import numpy as np

from . import cia402, pdo
from .cia402 import State
from ..robot import JOINT_NAMES
from .interface import DriveError, DriveInterface, Feedback

NMT, SYNC = 0x000, 0x080
EMCY, TPDO1, RPDO1, TPDO2, RPDO2 = 0x080, 0x180, 0x200, 0x280, 0x300
SDO_RX, SDO_TX, HEARTBEAT = 0x580, 0x600, 0x700       # named from the master's side: RX = responses

NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82
HB_OPERATIONAL, HB_PRE_OPERATIONAL, HB_BOOTUP = 0x05, 0x7F, 0x00


class SdoError(DriveError):
    pass


@dataclass
class DriveSlot:
    node_id: int
    joint: int                       # canonical joint index
    bus: int                         # index into the master's buses
    state: State = State.NOT_READY_TO_SWITCH_ON
    statusword: int = 0
    error_code: int = 0
    last_controlword: int = -1
    last_heartbeat: float = field(default=0.0)
    nmt_state: int = -1


def assign_nodes(buses_cfg: list[dict], node_id_base: int, legs=("fr", "fl", "hr", "hl")) -> list[tuple[int, int, int]]:
    """(bus index, node id, joint index) for every joint from the bridge's bus list."""
    seen, out = set(), []
    for b, bus in enumerate(buses_cfg):
        for k, leg in enumerate(bus["legs"]):
            if leg in seen:
                raise ValueError(f"leg {leg} is on more than one CAN bus")
            seen.add(leg)
            for j in range(3):
                out.append((b, node_id_base + 3 * k + j, 3 * legs.index(leg) + j))
    if len(seen) != 4:
        raise ValueError(f"CAN buses cover legs {sorted(seen)}, not all four")
    return out


class CanOpenMaster(DriveInterface):
    def __init__(self, buses: list[can.BusABC], assignment: list[tuple[int, int, int]], rate_hz: float = 1000.0,
                 heartbeat_timeout: float = 0.1, feedback_timeout: float = 0.0008,
                 after_send: Callable[[], None] | None = None, clock=time.monotonic):
        self.buses = buses
        self.slots = [DriveSlot(node, joint, b) for b, node, joint in assignment]
        self.by_node = [{s.node_id: s for s in self.slots if s.bus == b} for b in range(len(buses))]
        self.rate_hz = rate_hz
        self.heartbeat_timeout = heartbeat_timeout
        self.feedback_timeout = feedback_timeout
        self.after_send = after_send      # loopback only: gives the in-process emulator its turn
        self.clock = clock
        self._faults: list[str] = []
        self._feedback = Feedback()
        self.frames_sent = 0
        self.frames_received = 0
        self._msg = can.Message(is_extended_id=False)
        self._bus_slots = [[s for s in self.slots if s.bus == b] for b in range(len(buses))]
        self._raw: list = [None] * 12              # this cycle's TPDO1 tuples per joint
        self._pending = [0] * len(buses)           # TPDO1s still expected per bus this cycle
        self._rpdo2_mode = int(cia402.OpMode.CSP)

    # ---- low level -----------------------------------------------------------------------
    def _send(self, bus: int, cob_id: int, data: bytes) -> None:
        msg = self._msg
        msg.arbitration_id, msg.data, msg.dlc = cob_id, data, len(data)
        try:
            self.buses[bus].send(msg)       # python-can copies the frame: one Message object suffices
        except can.CanError as exc:
            raise DriveError(f"CAN bus {self.buses[bus].channel_info}: send failed (bus-off?): {exc}") from exc
        self.frames_sent += 1

    def _drain(self, bus: int, handler, until: Callable[[], bool] | None = None, timeout: float = 0.0) -> None:
        deadline = self.clock() + timeout
        b = self.buses[bus]
        while True:
            msg = b.recv(timeout=0.0)
            if msg is None:
                if until is None or until() or self.clock() >= deadline:
                    return
                if self.after_send is not None:
                    self.after_send()
                    continue
                msg = b.recv(timeout=max(0.0, deadline - self.clock()))
                if msg is None:
                    return
            self.frames_received += 1
            if msg.is_error_frame:
                self._faults.append(f"CAN bus {b.channel_info}: error frame")
                continue
            handler(bus, msg)

    def _handle(self, bus: int, msg: can.Message) -> None:
        cob = msg.arbitration_id
        func, node = cob & 0x780, cob & 0x07F
        slot = self.by_node[bus].get(node)
        if slot is None:
            return
        if func == TPDO1:
            if len(msg.data) != pdo.TPDO1.size:
                self._faults.append(f"node {node}: TPDO1 of {len(msg.data)} bytes, expected {pdo.TPDO1.size}")
                return
            j = slot.joint
            if self._raw[j] is None:
                self._pending[bus] -= 1
            self._raw[j] = pdo.TPDO1.unpack(msg.data)      # scaled to SI once per cycle, vectorised
        elif func == TPDO2:
            if len(msg.data) != pdo.TPDO2.size:
                self._faults.append(f"node {node}: TPDO2 of {len(msg.data)} bytes, expected {pdo.TPDO2.size}")
                return
            sw, _mode, err = pdo.unpack_tpdo2(bytes(msg.data))
            slot.statusword, slot.error_code = sw, err
            self._feedback.statusword[slot.joint], self._feedback.error_code[slot.joint] = sw, err
            try:
                slot.state = cia402.decode_statusword(sw)
            except ValueError as exc:
                self._faults.append(f"node {node}: {exc}")
        elif func == HEARTBEAT:
            slot.last_heartbeat = self.clock()
            slot.nmt_state = msg.data[0] if msg.data else -1
        elif func == EMCY and node != 0:
            code, reg = struct.unpack_from("<HB", bytes(msg.data).ljust(3, b"\0"))
            if code != 0:
                self._faults.append(f"drive {JOINT_NAMES[slot.joint]} (node {node}): emergency 0x{code:04X}, error register 0x{reg:02X}")

    # ---- SDO (expedited) -----------------------------------------------------------------------
    def _sdo(self, slot: DriveSlot, request: bytes, timeout: float = 0.1) -> bytes:
        reply: list[bytes] = []

        def handler(bus, msg):
            if msg.arbitration_id == SDO_RX + slot.node_id:
                reply.append(bytes(msg.data))
            else:
                self._handle(bus, msg)

        self._send(slot.bus, SDO_TX + slot.node_id, request)
        self._drain(slot.bus, handler, until=lambda: bool(reply), timeout=timeout)
        if not reply:
            raise SdoError(f"node {slot.node_id}: no SDO response (drive absent?)")
        data = reply[0]
        if data[0] == 0x80:
            abort = struct.unpack_from("<I", data, 4)[0]
            raise SdoError(f"node {slot.node_id}: SDO abort 0x{abort:08X} for 0x{request[2]:02X}{request[1]:02X}")
        return data

    def sdo_write(self, slot: DriveSlot, index: int, sub: int, value: int, size: int) -> None:
        ccs = {1: 0x2F, 2: 0x2B, 4: 0x23}[size]
        raw = value.to_bytes(size, "little", signed=value < 0).ljust(4, b"\0")
        data = self._sdo(slot, struct.pack("<BHB", ccs, index, sub) + raw)
        if data[0] != 0x60:
            raise SdoError(f"node {slot.node_id}: unexpected SDO download response 0x{data[0]:02X}")

    def sdo_read(self, slot: DriveSlot, index: int, sub: int) -> int:
        data = self._sdo(slot, struct.pack("<BHB", 0x40, index, sub) + b"\0\0\0\0")
        size = {0x4F: 1, 0x4B: 2, 0x47: 3, 0x43: 4}.get(data[0])
        if size is None:
            raise SdoError(f"node {slot.node_id}: unexpected SDO upload response 0x{data[0]:02X}")
        return int.from_bytes(data[4:4 + size], "little")

    # ---- DriveInterface -------------------------------------------------------------------------
    def configure(self) -> None:
        for b in range(len(self.buses)):
            self._send(b, NMT, bytes([NMT_PRE_OPERATIONAL, 0]))
        for slot in self.slots:
            dev = self.sdo_read(slot, cia402.OD_DEVICE_TYPE, 0)
            if dev & 0xFFFF != cia402.DEVICE_TYPE_SERVO & 0xFFFF:
                raise DriveError(f"node {slot.node_id}: device type 0x{dev:08X} is not a CiA 402 drive")
            mapping = tuple(self.sdo_read(slot, cia402.OD_TPDO1_MAPPING, k + 1) for k in range(3))
            if mapping != pdo.TPDO1_MAPPING:
                raise DriveError(f"node {slot.node_id}: TPDO1 mapping {[hex(m) for m in mapping]} "
                                 f"differs from {[hex(m) for m in pdo.TPDO1_MAPPING]}")
            rpdo = self.sdo_read(slot, cia402.OD_RPDO1_MAPPING, 1)
            if rpdo != pdo.RPDO1_MAPPING[0]:
                raise DriveError(f"node {slot.node_id}: RPDO1 mapping 0x{rpdo:08X} differs")
            self.sdo_write(slot, cia402.OD_MODES_OF_OPERATION, 0, int(cia402.OpMode.CSP), 1)
            mode = self.sdo_read(slot, cia402.OD_MODES_DISPLAY, 0)
            if mode != cia402.OpMode.CSP:
                raise DriveError(f"node {slot.node_id}: refuses cyclic synchronous position mode (shows {mode})")
            self.sdo_write(slot, cia402.OD_HEARTBEAT_PRODUCER, 0, 100, 2)
            slot.statusword = self.sdo_read(slot, cia402.OD_STATUSWORD, 0)
            slot.state = cia402.decode_statusword(slot.statusword)
            self._feedback.statusword[slot.joint] = slot.statusword
            slot.last_heartbeat = self.clock()
        for b in range(len(self.buses)):
            self._send(b, NMT, bytes([NMT_START, 0]))

    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        fb = self._feedback
        raw = self._raw
        for j in range(12):
            raw[j] = None
        counts = np.rint(np.asarray(targets) * pdo.COUNTS_PER_RAD).astype(np.int64).tolist()
        cws = np.asarray(controlwords).tolist()
        pack1, pack2 = pdo.RPDO1.pack, pdo.RPDO2.pack
        for b, slots in enumerate(self._bus_slots):
            self._pending[b] = len(slots)
            for slot in slots:
                cw = cws[slot.joint]
                if cw != slot.last_controlword:
                    self._send(b, RPDO2 + slot.node_id, pack2(cw, self._rpdo2_mode))
                    slot.last_controlword = cw
                self._send(b, RPDO1 + slot.node_id, pack1(counts[slot.joint]))
            self._send(b, SYNC, b"")
        if self.after_send is not None:
            self.after_send()
        pending = self._pending
        for b in range(len(self.buses)):
            self._drain(b, self._handle, until=lambda b=b: pending[b] <= 0, timeout=self.feedback_timeout)
        fresh = [r is not None for r in raw]
        fb.fresh[:] = fresh
        if all(fresh):
            arr = np.array(raw, dtype=float)
            fb.theta[:] = arr[:, 0] / pdo.COUNTS_PER_RAD
            fb.thetad[:] = arr[:, 1] * pdo.VELOCITY_UNIT
            fb.torque[:] = arr[:, 2] * (pdo.RATED_TORQUE / 1000.0)
        else:
            for j, r in enumerate(raw):
                if r is not None:
                    fb.theta[j], fb.thetad[j], fb.torque[j] = (r[0] / pdo.COUNTS_PER_RAD, r[1] * pdo.VELOCITY_UNIT,
                                                               r[2] * pdo.RATED_TORQUE / 1000.0)
        fb.lost_frames = 12 - sum(fresh)
        now = self.clock()
        for slot in self.slots:                    # (statusword and error code: set when TPDO2 arrives)
            if now - slot.last_heartbeat > self.heartbeat_timeout:
                self._faults.append(f"drive {JOINT_NAMES[slot.joint]} (node {slot.node_id}): heartbeat lost "
                                    f"({(now - slot.last_heartbeat) * 1e3:.0f} ms)")
                slot.last_heartbeat = now           # report once per timeout period
        return fb

    def states(self) -> list[State]:
        out = [State.NOT_READY_TO_SWITCH_ON] * 12
        for s in self.slots:
            out[s.joint] = s.state
        return out

    def faults(self) -> list[str]:
        out, self._faults = self._faults, []
        return out

    def close(self) -> None:
        for b in range(len(self.buses)):
            try:
                self._send(b, NMT, bytes([NMT_PRE_OPERATIONAL, 0]))
            except DriveError:
                pass
        for bus in self.buses:
            bus.shutdown()
