"""Emulated CiA 402 drives on python-can buses: the loopback fake of the hardware.

Each drive is an object dictionary built from the drive's EDS (config/drives/*.eds, its
vendor defaults: PDO map, options) with a CiA 301 SDO server (expedited and segmented),
NMT, heartbeat producer, consumer heartbeat (0x1016) with the abort connection option
(0x6007) and EMCY 0x8130 on a lost heartbeat, PDOs laid out by whatever the master mapped
into 0x14xx-0x1Bxx (CiA 301 rules: a mapping changes only while its PDO is invalid and its
count is 0), a CiA 402 power state machine with the quick stop option (0x605A), and a motor
model: PD position tracking of the CSP target under the 3 N m torque and 12 rad/s speed
limits, loaded by the spring torque K (theta - q) of a pluggable plant. One emulator serves
all buses; the physics steps once per SYNC round. In the bridge's process the virtual bus is
in-process, so the bridge gives the emulator its turn after sending (`poll()`); in a process
of its own (drives/remote.py) the emulator polls its buses by itself.
"""
from __future__ import annotations

import struct
import time

import can
import numpy as np
from canopen import objectdictionary as cod

from ebert_control.drives import cia402, drive_config, pdo
from ebert_control.drives.canopen import (
    EMCY,
    EMCY_HEARTBEAT,
    HB_OPERATIONAL,
    HB_PRE_OPERATIONAL,
    HEARTBEAT,
    NMT,
    NMT_PRE_OPERATIONAL,
    NMT_RESET_COMM,
    NMT_RESET_NODE,
    NMT_START,
    NMT_STOP,
    SDO_RX,
    SDO_TX,
    SYNC,
)
from ebert_control.drives.cia402 import OperationMode, State
from ebert_control.robot import N_JOINTS
from ebert_emulation.plants import Plant

SDO_ABORT_TOGGLE = 0x05030000
SDO_ABORT_COMMAND = 0x05040001
SDO_ABORT_WRITE_ONLY = 0x06010001
SDO_ABORT_READ_ONLY = 0x06010002
SDO_ABORT_NO_OBJECT = 0x06020000
SDO_ABORT_NOT_MAPPABLE = 0x06040041
SDO_ABORT_PDO_LENGTH = 0x06040042
SDO_ABORT_INCOMPATIBLE = 0x06040043
SDO_ABORT_LENGTH = 0x06070010
SDO_ABORT_NO_SUBINDEX = 0x06090011
SDO_ABORT_VALUE_RANGE = 0x06090030
SDO_ABORT_DEVICE_STATE = 0x08000022

# Motor model (assumed values: the drives' real rotor inertia and gains are not published).
ROTOR_INERTIA = 2e-3     # kg m^2 reflected to the joint
KP, KD = 70.0, 0.75      # N m/rad, N m s/rad: about 30 Hz position bandwidth
FRICTION = 0.02          # N m s/rad viscous
SUBSTEPS = 1
STANDSTILL = 1e-3        # rad/s: a quick stop is over below this speed

_DYNAMIC = (cia402.OD_STATUSWORD, cia402.OD_MODES_DISPLAY, cia402.OD_POSITION_ACTUAL, cia402.OD_VELOCITY_ACTUAL,
            cia402.OD_TORQUE_ACTUAL, cia402.OD_ERROR_CODE, cia402.OD_ERROR_REGISTER)
_RPDO_TYPES = set(range(0, 241)) | {254, 255}
_TPDO_TYPES = set(range(0, 241)) | {252, 253, 254, 255}
_FMT = {8: "b", 16: "h", 32: "i"}


class _Pdo:
    """A valid PDO as the drive runs it: COB-ID, type, layout and what each entry is."""

    __slots__ = ("cob", "type", "event_timer", "struct", "indices", "sync_count", "next_event", "target_only")

    def __init__(self, cob, ttype, event_timer, fmt, indices):
        self.cob, self.type, self.event_timer = cob, ttype, event_timer
        self.struct, self.indices = struct.Struct(fmt), indices
        self.sync_count, self.next_event = 0, 0.0
        self.target_only = indices == (cia402.OD_TARGET_POSITION,) and fmt == "<i"   # the bridge's RPDO1


class EmulatedDrive:
    def __init__(self, node_id: int, joint: int, bus: int, od: cod.ObjectDictionary):
        self.node_id, self.joint, self.bus = node_id, joint, bus
        self.od = od
        self.sm = cia402.DriveStateMachine()
        self.sm.initialise()
        self.nmt = HB_PRE_OPERATIONAL
        self.error_code = 0
        self.error_register = 0
        self.pending_target: float | None = None
        self.silent = False               # injected: stops answering (dropout)
        self.deaf = False                 # injected: ignores controlwords (a drive that will not disable)
        self.last_status = -1
        self.dirty = True                 # statusword may have changed: re-evaluate and report
        self.values: dict[tuple[int, int], object] = {}
        self.sdo_transfer = None          # segmented transfer in progress
        self.feedback = None              # set by the emulator: (index) -> current value
        self.events: list[tuple[float, str]] = []   # (time, what): state changes, EMCYs (for logs)
        self.noted = self.sm.state                   # the state the events last reported
        self.on_compile = None                       # the emulator's hook: its receive map is stale
        self._pdo_comms = [(i, i < 0x1800) for i in sorted(od) if 0x1400 <= i <= 0x15FF or 0x1800 <= i <= 0x19FF]
        self.reset(communication_only=False)

    # ---- object dictionary ---------------------------------------------------------------
    def reset(self, communication_only: bool) -> None:
        """Power-on values of the EDS (reset node: all; reset communication: 0x1000-0x1FFF)."""
        for index in self.od:
            if communication_only and not 0x1000 <= index <= 0x1FFF:
                continue
            obj = self.od[index]
            variables = [obj] if isinstance(obj, cod.ODVariable) else [obj[s] for s in obj]
            for var in variables:
                value = var.value if var.value is not None else var.default
                if value is None:
                    value = "" if var.data_type in (cod.VISIBLE_STRING, cod.UNICODE_STRING) else \
                        b"" if var.data_type == cod.OCTET_STRING else 0
                self.values[(index, var.subindex)] = value
        self.compile()

    @property
    def operation_mode(self) -> int:
        return int(self.values.get((cia402.OD_MODES_OF_OPERATION, 0), 0))

    @operation_mode.setter
    def operation_mode(self, value: int) -> None:
        self.values[(cia402.OD_MODES_OF_OPERATION, 0)] = int(value)

    @property
    def heartbeat_ms(self) -> int:
        return int(self.values.get((cia402.OD_HEARTBEAT_PRODUCER, 0), 0))

    def option(self, index: int, default: int) -> int:
        return int(self.values.get((index, 0), default))

    def consumers(self) -> list[tuple[int, float]]:
        """(node id, timeout s) of the active consumer heartbeat entries of 0x1016."""
        out = []
        obj = self.od.get(drive_config.OD_CONSUMER_HEARTBEAT)
        if obj is None:
            return out
        for sub in obj:
            if sub == 0:
                continue
            v = int(self.values.get((drive_config.OD_CONSUMER_HEARTBEAT, sub), 0))
            node, ms = (v >> 16) & 0xFF, v & 0xFFFF
            if node and ms:
                out.append((node, ms * 1e-3))
        return out

    def find(self, index: int, sub: int):
        """(variable, None) or (None, abort code)."""
        obj = self.od.get(index)
        if obj is None:
            return None, SDO_ABORT_NO_OBJECT
        if isinstance(obj, cod.ODVariable):
            return (obj, None) if sub == 0 else (None, SDO_ABORT_NO_SUBINDEX)
        if sub not in obj:
            return None, SDO_ABORT_NO_SUBINDEX
        return obj[sub], None

    def read(self, index: int, sub: int):
        """(value bytes, None) or (None, abort code)."""
        var, abort = self.find(index, sub)
        if abort:
            return None, abort
        if not var.readable:
            return None, SDO_ABORT_WRITE_ONLY
        value = self.dynamic(index) if index in _DYNAMIC and sub == 0 else self.values[(index, sub)]
        return var.encode_raw(value), None

    def dynamic(self, index: int):
        if index == cia402.OD_STATUSWORD:
            return self.statusword()
        if index == cia402.OD_MODES_DISPLAY:
            return self.operation_mode
        if index == cia402.OD_ERROR_CODE:
            return self.error_code
        if index == cia402.OD_ERROR_REGISTER:
            return self.error_register
        return self.feedback(index) if self.feedback is not None else 0

    def statusword(self, following: bool | None = None) -> int:
        if following is None:
            following = self.sm.state is State.OPERATION_ENABLED and self.operation_mode == OperationMode.CSP
        return self.sm.statusword(cia402.SW_FOLLOWING if following else 0)

    def write(self, index: int, sub: int, data: bytes) -> int:
        """Store an SDO download; 0 on success, else the abort code (nothing changed)."""
        var, abort = self.find(index, sub)
        if abort:
            return abort
        if not var.writable:
            return SDO_ABORT_READ_ONLY
        if var.fixed_size and len(data) * 8 != len(var):
            return SDO_ABORT_LENGTH
        try:
            value = var.decode_raw(bytes(data))
        except Exception:  # noqa: BLE001 - undecodable payload
            return SDO_ABORT_LENGTH
        abort = self._check(index, sub, value)
        if abort:
            return abort
        self.values[(index, sub)] = value
        self._applied(index, sub, value)
        return 0

    def _check(self, index: int, sub: int, value) -> int:
        """The device's own rules for a write (CiA 301 PDO rules, CiA 402 value ranges)."""
        if index == cia402.OD_MODES_OF_OPERATION and value not in (0, OperationMode.CSP, OperationMode.CSV,
                                                                   OperationMode.CST):
            return SDO_ABORT_VALUE_RANGE
        if index == drive_config.OD_ABORT_CONNECTION and value not in (0, 1, 2, 3):
            return SDO_ABORT_VALUE_RANGE
        if index == drive_config.OD_QUICK_STOP_OPTION and value not in (0, 1, 2, 5, 6):
            return SDO_ABORT_VALUE_RANGE
        if 0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF:
            receive = index < 0x1800
            cob = int(self.values.get((index, 1), 0))
            if sub == 1 and not cob & pdo.COB_ID_INVALID and not value & pdo.COB_ID_INVALID \
                    and value & 0x7FF != cob & 0x7FF:
                return SDO_ABORT_VALUE_RANGE       # a valid PDO's COB-ID changes only through invalid
            if sub == 2 and value not in (_RPDO_TYPES if receive else _TPDO_TYPES):
                return SDO_ABORT_VALUE_RANGE
            if sub == 1 and not value & pdo.COB_ID_INVALID:
                mapi = index + 0x200
                count = int(self.values.get((mapi, 0), 0))
                entries = [int(self.values.get((mapi, k + 1), 0)) for k in range(count)]
                return self._mapping_abort(entries, receive)
        if 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            receive = index < 0x1A00
            comm = index - 0x200
            if not int(self.values.get((comm, 1), pdo.COB_ID_INVALID)) & pdo.COB_ID_INVALID:
                return SDO_ABORT_DEVICE_STATE      # the PDO is valid: invalidate it first
            if sub == 0:
                if value > 8 * 8:
                    return SDO_ABORT_VALUE_RANGE
                entries = [int(self.values.get((index, k + 1), 0)) for k in range(value)]
                return self._mapping_abort(entries, receive)
            if int(self.values.get((index, 0), 0)) != 0:
                return SDO_ABORT_DEVICE_STATE      # the mapping is in use: set sub 0 to 0 first
            return self._mapping_abort([value], receive, length_only=False) if value else 0
        return 0

    def _mapping_abort(self, entries: list[int], receive: bool, length_only: bool = False) -> int:
        total = 0
        for e in entries:
            var, abort = self.find(e >> 16, (e >> 8) & 0xFF)
            if abort:
                return SDO_ABORT_NO_OBJECT
            if not var.pdo_mappable or (receive and not var.writable) or (not receive and not var.readable):
                return SDO_ABORT_NOT_MAPPABLE
            if len(var) != e & 0xFF:
                return SDO_ABORT_INCOMPATIBLE
            total += e & 0xFF
        return SDO_ABORT_PDO_LENGTH if total > 64 else 0

    def _applied(self, index: int, sub: int, value) -> None:
        if index == cia402.OD_CONTROLWORD:
            self.sm.apply(int(value))
            self.dirty = True
        elif index == drive_config.OD_QUICK_STOP_OPTION:
            self.sm.quick_stop_option = int(value)
        elif 0x1400 <= index <= 0x1BFF:
            self.compile()
        if index == cia402.OD_MODES_OF_OPERATION:
            self.dirty = True

    def compile(self) -> None:
        """The valid PDOs' layouts from the mapping parameters."""
        self.rpdos: dict[int, _Pdo] = {}
        self.tpdos: list[_Pdo] = []
        for comm, receive in self._pdo_comms:
            cob = int(self.values.get((comm, 1), pdo.COB_ID_INVALID))
            if cob & pdo.COB_ID_INVALID:
                continue
            mapi = comm + 0x200
            count = int(self.values.get((mapi, 0), 0))
            entries = [int(self.values.get((mapi, k + 1), 0)) for k in range(count)]
            fmt = "<"
            for e in entries:
                var, _ = self.find(e >> 16, (e >> 8) & 0xFF)
                code = _FMT[e & 0xFF]
                fmt += code if var is not None and var.data_type in cod.SIGNED_TYPES else code.upper()
            ttype = int(self.values.get((comm, 2), 255))
            timer = 0 if receive else int(self.values.get((comm, 5), 0)) * 1e-3
            p = _Pdo(cob & 0x7FF, ttype, timer, fmt, tuple(e >> 16 for e in entries))
            if receive:
                self.rpdos[p.cob] = p
            else:
                self.tpdos.append(p)
        self.sync_tpdos = [p for p in self.tpdos if 1 <= p.type <= 240]
        self.event_tpdos = [p for p in self.tpdos if p.type in (254, 255)]
        self.timed_tpdos = [p for p in self.event_tpdos if p.event_timer]
        # the bridge's TPDO1 (position, velocity every SYNC) goes out from the vectorised feedback
        if self.on_compile is not None:
            self.on_compile()
        self.fast_tpdo = next((p for p in self.sync_tpdos if p.type == 1 and p.indices ==
                               (cia402.OD_POSITION_ACTUAL, cia402.OD_VELOCITY_ACTUAL)), None)
        self.slow_sync_tpdos = [p for p in self.sync_tpdos if p is not self.fast_tpdo]

    def note(self, now: float, what: str) -> None:
        self.events.append((now, what))

    def track(self, now: float) -> None:
        """An event for each state change since the last look."""
        if self.sm.state is not self.noted:
            self.noted = self.sm.state
            self.note(now, self.sm.state.value)


class CanDriveEmulator:
    def __init__(self, buses: list[can.BusABC], assignment, robot, plant: Plant, initial_theta: np.ndarray,
                 dt: float = 0.001, board=None, clock=None, eds=None):
        if eds is None:
            from ebert_control import config

            eds = drive_config.from_settings(config.load("bridge")).eds
        self.buses = buses
        self.drives = [EmulatedDrive(node, joint, b, drive_config.load_od(eds, node, f"emulated drive {node}"))
                       for b, node, joint in assignment]
        self.by_node = [{d.node_id: d for d in self.drives if d.bus == b} for b in range(len(buses))]
        self.robot = robot
        self.k = robot.stiffness()
        self.plant = plant
        self.dt = dt
        self.board = board
        self.theta = np.array(initial_theta, dtype=float)
        self.thetad = np.zeros(N_JOINTS)
        self.torque = np.zeros(N_JOINTS)
        self.target = self.theta.copy()
        self.link = plant.reset(self.theta)
        self._msg = can.Message(is_extended_id=False)
        self._raw = np.zeros((3, N_JOINTS))
        self._raw_lo = np.array([[-2.0 ** 31], [-2.0 ** 31], [-32768.0]])
        self._raw_hi = np.array([[2.0 ** 31 - 1], [2.0 ** 31 - 1], [32767.0]])
        self._feedback_raw = ([0] * N_JOINTS, [0] * N_JOINTS, [0] * N_JOINTS)
        self._mask_key = None
        self._all_active = False
        self.clock = clock or time.monotonic          # the drives' own clock: heartbeats run on it
        now = self.clock()
        self._hb_next = [now] * len(self.drives)      # next heartbeat per drive
        self._hb_due = now
        self._consumer_seen: dict[tuple[int, int], float] = {}   # (drive index, node) -> last heartbeat
        self._consumer_deadline = float("inf")
        self.cycles = 0
        self.t_us = 0
        self._rx_map = None                           # per bus: RPDO COB-ID -> (drive, PDO)
        # a SYNC round: the buses whose SYNC came since the physics last stepped; the physics
        # steps once the round has every bus with drives on it (a process of its own sees the
        # buses' SYNCs one by one, and stepping on each would run the plant up to 4x fast)
        self._round: set = set()
        self._round_of = frozenset(d.bus for d in self.drives)
        for d in self.drives:
            d.feedback = self._feedback_of(d)
            d.on_compile = self._stale_rx_map
            self._send(d.bus, HEARTBEAT + d.node_id, bytes([0x00]))     # boot-up

    def drive_states(self) -> list[State]:
        """Every drive's own CiA 402 state, by joint (what the drives are in, not what a master
        decodes from their statuswords)."""
        out: list = [None] * len(self.drives)
        for d in self.drives:
            out[d.joint] = d.sm.state
        return out

    def _stale_rx_map(self) -> None:
        self._rx_map = None

    def _rx(self) -> list[dict]:
        m = [{} for _ in self.buses]
        for d in self.drives:
            for cob, p in d.rpdos.items():
                m[d.bus][cob] = (d, p)
        self._rx_map = m
        return m

    def _feedback_of(self, d: EmulatedDrive):
        j = d.joint

        def value(index: int) -> int:
            if index == cia402.OD_POSITION_ACTUAL:
                return pdo.rad_to_counts(self.theta[j])
            if index == cia402.OD_VELOCITY_ACTUAL:
                return pdo._sat32(self.thetad[j] / pdo.VELOCITY_UNIT)
            if index == cia402.OD_TORQUE_ACTUAL:
                return pdo.torque_to_raw(self.torque[j])
            return 0
        return value

    def _send(self, bus: int, cob: int, data: bytes) -> None:
        msg = self._msg
        msg.arbitration_id, msg.data, msg.dlc = cob, data, len(data)
        self.buses[bus].send(msg)                   # python-can copies the frame

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()
        if self.board is not None:
            self.board.close()

    # ---- test hooks ------------------------------------------------------------------------
    def inject_fault(self, joint: int, code: int = 0x2310) -> None:
        """A drive fault (default 0x2310: continuous over-current), with its EMCY message."""
        d = next(d for d in self.drives if d.joint == joint)
        self._fault(d, code, 0x01)

    def _fault(self, d: EmulatedDrive, code: int, register: int) -> None:
        d.error_code = code
        d.error_register |= register
        d.sm.fault()
        d.dirty = True
        self._mask_key = None
        self._send(d.bus, EMCY + d.node_id, struct.pack("<HB5x", code, d.error_register))

    def silence(self, joint: int, reaction: bool = False) -> None:
        """The drive stops answering. reaction: it also hears nothing and performs the
        communication-loss reaction real drives are configured for (fault, 0x8130), unseen."""
        d = next(d for d in self.drives if d.joint == joint)
        d.silent = True
        if reaction:
            d.error_code = 0x8130
            d.sm.fault()
            d.sm.step()
        self._mask_key = None

    def drop_out(self, joint: int, state: State = State.SWITCH_ON_DISABLED) -> None:
        """The drive leaves operation enabled by itself, without a fault (e.g. its enable input
        dropped, or it went to quick stop active)."""
        d = next(d for d in self.drives if d.joint == joint)
        d.sm.state = state
        d.dirty = True
        self._mask_key = None

    def ignore_controlwords(self, joint: int, ignore: bool = True) -> None:
        """The drive keeps its state whatever it is told (a drive that ignores disable)."""
        next(d for d in self.drives if d.joint == joint).deaf = ignore

    # ---- frame handling -----------------------------------------------------------------------
    def poll(self) -> None:
        synced = self._round
        rx_map = self._rx_map or self._rx()
        counts = pdo.COUNTS_PER_RAD
        for b, bus in enumerate(self.buses):
            rx = rx_map[b]
            while (msg := bus.recv(timeout=0.0)) is not None:
                # fast path for the cyclic PDOs (12 of the 16 frames a cycle); everything
                # else goes through _handle
                hit = rx.get(msg.arbitration_id)
                if hit is not None:
                    d, p = hit
                    if d.nmt == HB_OPERATIONAL and not d.silent:
                        if p.target_only and len(msg.data) == 4:
                            d.pending_target = p.struct.unpack(msg.data)[0] / counts
                        else:
                            self._rpdo(d, p, msg.data)
                        continue
                if self._handle(b, msg):
                    if b in synced:              # its next SYNC before the round was whole: a bus
                        self._step()             # is silent; the round so far steps, a new one begins
                        self._sync_tpdos(synced, self.clock())
                        synced.clear()
                    synced.add(b)
        now = self.clock()
        if synced >= self._round_of:
            self._step()
            self._sync_tpdos(synced, now)
            synced.clear()
        for d in self.drives:
            if d.silent:
                continue
            # Only a controlword, a fault or NMT start changes what a drive reports.
            if d.dirty or d.sm.state is State.FAULT_REACTION_ACTIVE or d.sm.state is State.QUICK_STOP_ACTIVE:
                d.track(now)
                d.sm.step()
                d.track(now)
                if d.sm.state is State.QUICK_STOP_ACTIVE and abs(self.thetad[d.joint]) < STANDSTILL:
                    d.sm.standstill()
                    d.track(now)
                self._mask_key = None
                sw = d.statusword()
                if d.nmt == HB_OPERATIONAL:
                    d.dirty = d.sm.state is State.QUICK_STOP_ACTIVE
                    if sw != d.last_status:
                        d.last_status = sw
                        for p in d.event_tpdos:
                            self._send_tpdo(d, p, now)
        if now >= self._consumer_deadline:
            self._check_consumers(now)
        if now >= self._hb_due:
            for i, d in enumerate(self.drives):
                if now >= self._hb_next[i]:
                    ms = d.heartbeat_ms
                    self._hb_next[i] = now + (ms * 1e-3 if ms else 0.05)
                    if ms and not d.silent:
                        self._send(d.bus, HEARTBEAT + d.node_id, bytes([d.nmt]))
            self._hb_due = min(self._hb_next)

    def _rpdo(self, d: EmulatedDrive, p: _Pdo, data) -> None:
        if len(data) != p.struct.size:
            self._send(d.bus, EMCY + d.node_id, struct.pack("<HB5x", 0x8210, d.error_register))  # PDO length
            return
        for index, value in zip(p.indices, p.struct.unpack(data), strict=True):
            if index == cia402.OD_TARGET_POSITION:
                d.pending_target = value / pdo.COUNTS_PER_RAD
            elif index == cia402.OD_CONTROLWORD:
                self._controlword(d, value)
            elif index == cia402.OD_MODES_OF_OPERATION:
                if value in (OperationMode.CSP, OperationMode.CSV, OperationMode.CST) and value != d.operation_mode:
                    d.values[(index, 0)] = value
                    d.dirty = True
                    self._mask_key = None
            else:
                d.values[(index, 0)] = value

    def _controlword(self, d: EmulatedDrive, cw: int) -> None:
        if d.deaf:
            return
        d.values[(cia402.OD_CONTROLWORD, 0)] = cw
        before = d.sm.state
        d.sm.apply(cw)
        if d.sm.state is not before:
            d.dirty = True
            self._mask_key = None
            if d.sm.state is State.OPERATION_ENABLED:
                self.target[d.joint] = self.theta[d.joint]   # never jump on enable
        if cw & cia402.CW_FAULT_RESET and before is State.FAULT and d.sm.state is not State.FAULT:
            d.error_code, d.error_register = 0, 0
        d.dirty = True

    def _sync_tpdos(self, synced: set, now: float) -> None:
        # motor feedback in PDO units, all joints in one pass: position counts, velocity
        # urad/s (int32-saturated), torque per mille (int16-saturated)
        raw = self._raw
        np.multiply(self.theta, pdo.COUNTS_PER_RAD, out=raw[0])
        np.multiply(self.thetad, 1.0 / pdo.VELOCITY_UNIT, out=raw[1])
        np.multiply(self.torque, 1000.0 / pdo.RATED_TORQUE, out=raw[2])
        np.rint(raw, out=raw)
        np.minimum(np.maximum(raw, self._raw_lo, out=raw), self._raw_hi, out=raw)
        self._feedback_raw = pos, vel, tq = raw.astype(np.int64).tolist()
        send = self._send
        for d in self.drives:
            if d.bus not in synced or d.nmt != HB_OPERATIONAL or d.silent:
                continue
            p = d.fast_tpdo
            if p is not None:
                j = d.joint
                send(d.bus, p.cob, p.struct.pack(pos[j], vel[j]))
            for p in d.slow_sync_tpdos:
                p.sync_count += 1
                if p.sync_count >= p.type:
                    p.sync_count = 0
                    self._send_tpdo(d, p, now)
            for p in d.timed_tpdos:
                if now >= p.next_event:
                    self._send_tpdo(d, p, now)

    def _value(self, d: EmulatedDrive, index: int) -> int:
        j = d.joint
        pos, vel, tq = self._feedback_raw
        if index == cia402.OD_POSITION_ACTUAL:
            return pos[j]
        if index == cia402.OD_VELOCITY_ACTUAL:
            return vel[j]
        if index == cia402.OD_TORQUE_ACTUAL:
            return tq[j]
        if index in _DYNAMIC:
            return d.dynamic(index)
        return int(d.values.get((index, 0), 0))

    def _send_tpdo(self, d: EmulatedDrive, p: _Pdo, now: float) -> None:
        if d.nmt != HB_OPERATIONAL or d.silent:
            return
        self._send(d.bus, p.cob, p.struct.pack(*[self._value(d, i) for i in p.indices]))
        if p.event_timer:
            p.next_event = now + p.event_timer

    # ---- consumer heartbeat ------------------------------------------------------------------------
    def _heard(self, b: int, node: int, now: float) -> None:
        for i, d in enumerate(self.drives):
            if d.bus == b and not d.silent:
                for n, timeout in d.consumers():
                    if n == node:
                        self._consumer_seen[(i, n)] = now    # armed by the first heartbeat (CiA 301)
                        self._consumer_deadline = min(self._consumer_deadline, now + timeout)

    def _check_consumers(self, now: float) -> None:
        deadline = float("inf")
        for (i, node), seen in list(self._consumer_seen.items()):
            d = self.drives[i]
            timeout = dict(d.consumers()).get(node)
            if timeout is None:
                del self._consumer_seen[(i, node)]
                continue
            if now - seen > timeout:
                del self._consumer_seen[(i, node)]          # disarmed until the next heartbeat
                self._heartbeat_lost(d, node, now, now - seen)
            else:
                deadline = min(deadline, seen + timeout)
        self._consumer_deadline = deadline

    def _heartbeat_lost(self, d: EmulatedDrive, node: int, now: float, silence: float) -> None:
        """CiA 301 heartbeat event: EMCY 0x8130; CiA 402: the abort connection option (0x6007)."""
        d.note(now, f"heartbeat of node {node} lost after {silence * 1e3:.1f} ms")
        d.error_code = EMCY_HEARTBEAT
        d.error_register |= 0x11                          # generic + communication error
        if not d.silent:
            self._send(d.bus, EMCY + d.node_id, struct.pack("<HB5x", EMCY_HEARTBEAT, d.error_register))
        option = d.option(drive_config.OD_ABORT_CONNECTION, 1)
        if option == 1:
            d.sm.fault()
        elif option == 2:
            d.sm.apply(int(cia402.Command.DISABLE_VOLTAGE))
        elif option == 3:
            d.sm.apply(int(cia402.Command.QUICK_STOP))
        d.track(now)
        d.dirty = True
        self._mask_key = None

    # ---- NMT, SDO ------------------------------------------------------------------------------------
    def _handle(self, b: int, msg: can.Message) -> bool:
        cob = msg.arbitration_id
        data = bytes(msg.data)
        if cob == SYNC:
            return True
        if cob == NMT:
            if len(data) < 2:
                return False
            cmd, node = data[0], data[1]
            self._mask_key = None
            for d in self.drives:
                if d.bus == b and node in (0, d.node_id) and not d.silent:
                    d.dirty = True
                    if cmd == NMT_START:
                        d.nmt = HB_OPERATIONAL
                        d.last_status = -1           # announce the statusword once operational
                    elif cmd == NMT_PRE_OPERATIONAL:
                        d.nmt = HB_PRE_OPERATIONAL
                    elif cmd == NMT_STOP:
                        d.nmt = 0x04
                    elif cmd in (NMT_RESET_NODE, NMT_RESET_COMM):
                        d.reset(communication_only=cmd == NMT_RESET_COMM)
                        d.nmt = HB_PRE_OPERATIONAL
                        self._send(d.bus, HEARTBEAT + d.node_id, b"\x00")
            return False
        func, node = cob & 0x780, cob & 0x7F
        if func == HEARTBEAT:
            self._heard(b, node, self.clock())
            return False
        d = self.by_node[b].get(node)
        if d is None or d.silent:
            return False
        if cob == SDO_TX + node and d.nmt != 0x04:
            self._sdo(d, data)
        return False

    def _sdo_abort(self, d: EmulatedDrive, index: int, sub: int, code: int) -> None:
        d.sdo_transfer = None
        self._send(d.bus, SDO_RX + d.node_id, struct.pack("<BHBI", 0x80, index, sub, code))

    def _sdo(self, d: EmulatedDrive, data: bytes) -> None:
        """CiA 301 SDO server: expedited and segmented upload and download (no block transfer)."""
        if len(data) != 8:
            return
        ccs = data[0] >> 5
        cob = SDO_RX + d.node_id
        index, sub = struct.unpack_from("<HB", data, 1)
        if ccs == 4:                                   # abort from the client
            d.sdo_transfer = None
            return
        if ccs == 2:                                   # initiate upload
            value, abort = d.read(index, sub)
            if abort:
                return self._sdo_abort(d, index, sub, abort)
            if len(value) <= 4:
                scs = 0x43 | ((4 - len(value)) << 2)
                self._send(d.bus, cob, struct.pack("<BHB", scs, index, sub) + value.ljust(4, b"\0"))
            else:
                d.sdo_transfer = ("upload", index, sub, value, 0)
                self._send(d.bus, cob, struct.pack("<BHBI", 0x41, index, sub, len(value)))
            return
        if ccs == 3:                                   # upload segment
            t = d.sdo_transfer
            if t is None or t[0] != "upload":
                return self._sdo_abort(d, 0, 0, SDO_ABORT_COMMAND)
            _, index, sub, rest, toggle = t
            if (data[0] >> 4) & 1 != toggle:
                return self._sdo_abort(d, index, sub, SDO_ABORT_TOGGLE)
            chunk, rest = rest[:7], rest[7:]
            last = not rest
            self._send(d.bus, cob, bytes([(toggle << 4) | ((7 - len(chunk)) << 1) | int(last)]) + chunk.ljust(7, b"\0"))
            d.sdo_transfer = None if last else ("upload", index, sub, rest, toggle ^ 1)
            return
        if ccs == 1:                                   # initiate download
            expedited, sized = bool(data[0] & 0x02), bool(data[0] & 0x01)
            if expedited:
                n = 4 - ((data[0] >> 2) & 3) if sized else 4
                abort = d.write(index, sub, data[4:4 + n])
                self._mask_key = None
                if abort:
                    return self._sdo_abort(d, index, sub, abort)
                self._send(d.bus, cob, struct.pack("<BHB4x", 0x60, index, sub))
                return
            var, abort = d.find(index, sub)
            if abort:
                return self._sdo_abort(d, index, sub, abort)
            size = struct.unpack_from("<I", data, 4)[0] if sized else None
            d.sdo_transfer = ("download", index, sub, b"", 0, size)
            self._send(d.bus, cob, struct.pack("<BHB4x", 0x60, index, sub))
            return
        if ccs == 0:                                   # download segment
            t = d.sdo_transfer
            if t is None or t[0] != "download":
                return self._sdo_abort(d, 0, 0, SDO_ABORT_COMMAND)
            _, index, sub, buf, toggle, size = t
            if (data[0] >> 4) & 1 != toggle:
                return self._sdo_abort(d, index, sub, SDO_ABORT_TOGGLE)
            n = 7 - ((data[0] >> 1) & 7)
            buf += data[1:1 + n]
            self._send(d.bus, cob, bytes([0x20 | (toggle << 4)]) + bytes(7))
            if data[0] & 0x01:                         # last segment
                d.sdo_transfer = None
                if size is not None and len(buf) != size:
                    return self._sdo_abort(d, index, sub, SDO_ABORT_LENGTH)
                abort = d.write(index, sub, buf)
                if abort:
                    # the segment was acknowledged; the write itself fails: abort it
                    return self._sdo_abort(d, index, sub, abort)
            else:
                d.sdo_transfer = ("download", index, sub, buf, toggle ^ 1, size)
            return
        self._sdo_abort(d, index, sub, SDO_ABORT_COMMAND)

    # ---- physics ---------------------------------------------------------------------------------
    def _masks(self) -> None:
        """Which drives track their target (CSP, operation enabled), brake to rest (quick stop)
        or hold the shaft (anything else); re-derived only when a drive's state changes."""
        if self._mask_key is not None:       # cleared by anything that changes a state, mode or silence
            return
        self._mask_key = True
        active = np.zeros(N_JOINTS, dtype=bool)
        stopping = np.zeros(N_JOINTS, dtype=bool)
        for d in self.drives:
            if not d.silent:
                active[d.joint] = d.sm.state is State.OPERATION_ENABLED and d.operation_mode == OperationMode.CSP
                stopping[d.joint] = d.sm.state is State.QUICK_STOP_ACTIVE
        self._active, self._stopping, self._braked = active, stopping, ~(active | stopping)
        self._all_active = bool(active.all())

    def _step(self) -> None:
        for d in self.drives:
            if d.pending_target is not None:
                if d.sm.state is State.OPERATION_ENABLED and not d.silent:
                    self.target[d.joint] = d.pending_target
                d.pending_target = None
        self._masks()
        h = self.dt / SUBSTEPS
        vmax, tmax = self.robot.motor_max_velocity, self.robot.motor_max_torque
        for _ in range(SUBSTEPS):
            load = self.k.dot(self.theta - self.link.q)     # .dot: half the cost of `@` on 12 values
            u = KP * (self.target - self.theta) - KD * self.thetad
            if not self._all_active:
                u = np.where(self._active, u, 0.0)
                u = np.where(self._stopping, -KD * 4 * self.thetad, u)       # quick stop: brake to rest
            u = np.minimum(np.maximum(u, -tmax), tmax)
            acc = (u - load - FRICTION * self.thetad) / ROTOR_INERTIA
            thetad = np.minimum(np.maximum(self.thetad + h * acc, -vmax), vmax)
            if not self._all_active:
                # Disabled drives hold their shaft with the holding brake (assumed: the real
                # drives' brake behaviour is not documented); the spring load acts on the brake.
                thetad[self._braked] = 0.0
            self.thetad = thetad
            self.theta = self.theta + h * thetad
            self.torque = u
        self.link = self.plant.step(self.theta, self.thetad, self.dt)
        self.cycles += 1
        self.t_us += int(round(self.dt * 1e6))
        if self.board is not None:
            self.board.send(self.t_us, self.link.q, self.link.gyro, self.link.accel)
