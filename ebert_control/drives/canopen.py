"""CANopen master for CiA 402 drives over python-can.

Configuration goes through the `canopen` library (its SDO client, expedited and segmented,
on its notifier thread), against each drive's EDS/DCF: identity, the PDO map written and read
back, heartbeats both ways, the abort-connection and quick-stop options, CSP mode. Then the
notifier stops and the bus belongs to the single-threaded cyclic path of this module: the
master's heartbeat, SYNC, RPDO packing and TPDO parsing on the bridge's own thread (the
library's per-message callbacks cost several times more per frame and take the interpreter
lock from a second thread).

Invariant: configure() either leaves every drive configured, verified and NMT-operational,
or raises DriveError (drive, object, reason) with every drive it reached sent back to
pre-operational; the drives stay disabled either way (configure never sends a controlword).

Invariant of the cycle: a drive's controlword (RPDO2) goes out when it changes and in every
cycle in which the drive does not report the state the word leads to (cia402.settled), so a
disable or quick stop is never lost as "unchanged" while the drive is still powered; the
drive's state is refreshed by TPDO2 on change and at least every STATUS_EVENT_TIMER_MS.

COB-IDs (pre-defined connection set): NMT 0x000, SYNC 0x080, EMCY 0x080+id,
TPDO1 0x180+id, RPDO1 0x200+id, TPDO2 0x280+id, RPDO2 0x300+id, SDO server->client
0x580+id, client->server 0x600+id, heartbeat 0x700+id.
"""
from __future__ import annotations

import logging
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import can
import canopen as co
import numpy as np
from canopen.sdo.exceptions import SdoError as _LibrarySdoError

from ..robot import JOINT_NAMES, N_JOINTS
from ..schema import ConfigError
from . import cia402, drive_config, pdo
from .cia402 import State, settled
from .interface import DriveError, DriveInterface, Feedback

HB_CHECK_PERIOD = 0.01    # s between looks at the drives' heartbeat times (their timeout: can.heartbeat_timeout)
NMT, SYNC = 0x000, 0x080
EMCY, TPDO1, RPDO1, TPDO2, RPDO2 = 0x080, 0x180, 0x200, 0x280, 0x300
SDO_RX, SDO_TX, HEARTBEAT = 0x580, 0x600, 0x700       # named from the master's side: RX = responses

NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82
HB_OPERATIONAL, HB_PRE_OPERATIONAL, HB_BOOTUP, HB_STOPPED = 0x05, 0x7F, 0x00, 0x04
NMT_STATE_NAMES = {HB_BOOTUP: "boot-up", HB_STOPPED: "stopped", HB_OPERATIONAL: "operational",
                   HB_PRE_OPERATIONAL: "pre-operational"}
EMCY_HEARTBEAT = 0x8130           # CiA 301: life guard or heartbeat error
SDO_ATTEMPTS = 2                  # a request that times out is sent once more (idempotent: same value)

# The library logs what it then raises ("Transfer aborted by client ..."); our DriveError says
# it with the drive and object. Without a handler of its own Python's last resort printed it.
logging.getLogger("canopen").addHandler(logging.NullHandler())


@dataclass(frozen=True)
class CanSettings:
    """The CAN-side values the master writes into the drives (bridge.yaml `can` + `drives`)."""

    drives: drive_config.DriveConfig
    master_node_id: int = 127
    master_heartbeat_ms: int = 10
    heartbeat_producer_ms: int = 100
    consumer_heartbeat_ms: int = 100
    sdo_timeout: float = 0.3

    @classmethod
    def from_settings(cls, settings: Any, config_root: Any = None) -> CanSettings:
        c = settings.can
        return cls(drive_config.from_settings(settings, config_root), c.master_node_id,
                   c.master_heartbeat_ms, c.heartbeat_producer_ms, c.consumer_heartbeat_ms,
                   c.sdo_timeout)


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
    device_name: str = ""

    @property
    def name(self) -> str:
        return f"drive {JOINT_NAMES[self.joint]} (node {self.node_id})"


def assign_nodes(buses_cfg: Sequence[Any], node_id_base: int,
                 legs: tuple[str, ...] = ("fr", "fl", "hr", "hl")) -> list[tuple[int, int, int]]:
    """(bus index, node id, joint index) for every joint from the bridge's bus list."""
    seen, out = set(), []
    for b, bus in enumerate(buses_cfg):
        for k, leg in enumerate(bus.legs):
            if leg in seen:
                raise ValueError(f"leg {leg} is on more than one CAN bus")
            seen.add(leg)
            for j in range(3):
                out.append((b, node_id_base + 3 * k + j, 3 * legs.index(leg) + j))
    if len(seen) != 4:
        raise ValueError(f"CAN buses cover legs {sorted(seen)}, not all four")
    return out


def check_bus_load(settings: Any, source: str = "bridge.yaml") -> list:
    """Bus load of every CAN bus from the PDO map; refuses a configuration above max_bus_load."""
    cfg = settings.can
    loads = []
    for k, bus in enumerate(cfg.buses):
        load = pdo.cyclic_bus_load(bus.channel, 3 * len(bus.legs), cfg.bitrate, settings.rate_hz,
                               cfg.fd, cfg.data_bitrate, 1000.0 / cfg.heartbeat_producer_ms,
                               1000.0 / cfg.master_heartbeat_ms)
        if load.load > cfg.max_bus_load:
            raise ConfigError(source, f"can.buses[{k}]",
                              f"bus {bus.channel} with {load.drives} drives at {settings.rate_hz:g} Hz needs "
                              f"{load.load:.0%} of {cfg.bitrate} bit/s, above the {cfg.max_bus_load:.0%} limit: "
                              "use one bus per leg or CAN FD")
        loads.append(load)
    return loads


def _done(pending: list[int], bus: int) -> bool:
    """Every TPDO1 this bus owes this cycle has come."""
    return pending[bus] <= 0


class CanOpenMaster(DriveInterface):
    def __init__(self, buses: Sequence[can.BusABC], assignment: list[tuple[int, int, int]], rate_hz: float = 1000.0,
                 heartbeat_timeout: float = 0.1, feedback_timeout: float = 0.0008,
                 after_send: Callable[[], None] | None = None, clock: Callable[[], float] = time.monotonic,
                 settings: CanSettings | None = None):
        self.buses = list(buses)
        self.slots = [DriveSlot(node, joint, b) for b, node, joint in assignment]
        self.by_node = [{s.node_id: s for s in self.slots if s.bus == b} for b in range(len(buses))]
        self.rate_hz = rate_hz
        self.heartbeat_timeout = heartbeat_timeout
        self.feedback_timeout = feedback_timeout
        self.after_send = after_send      # loopback only: gives the in-process emulator its turn
        self.clock = clock
        if settings is None:
            from .. import config

            settings = CanSettings.from_settings(config.load("bridge"))
        self.settings = settings
        self._faults: list[str] = []
        self._feedback = Feedback()
        self.frames_sent = 0
        self.frames_received = 0
        self._msg = can.Message(is_extended_id=False)
        self._bus_slots = [[s for s in self.slots if s.bus == b] for b in range(len(buses))]
        # per bus, what the cycle sends each drive: (slot, joint, RPDO1 COB-ID, RPDO2 COB-ID)
        self._bus_plan = [[(s, s.joint, RPDO1 + s.node_id, RPDO2 + s.node_id) for s in slots]
                          for slots in self._bus_slots]
        self._raw: list = [None] * N_JOINTS              # this cycle's TPDO1 tuples per joint
        self._nones = [None] * N_JOINTS
        self._state_list = [State.NOT_READY_TO_SWITCH_ON] * N_JOINTS   # each drive's slot.state, by joint
        for s in self.slots:
            self._state_list[s.joint] = s.state
        self._pending = [0] * len(buses)           # TPDO1s still expected per bus this cycle
        self._until = [partial(_done, self._pending, b) for b in range(len(buses))]
        self._hb_check_at = 0.0                    # the drives' heartbeats are looked at every HB_CHECK_PERIOD
        self._rpdo2_mode = int(cia402.OperationMode.CSP)
        self.configured = False
        self._hb_cob = HEARTBEAT + settings.master_node_id
        self._hb_period = settings.master_heartbeat_ms * 1e-3
        self._hb_next = 0.0
        self.master_heartbeats = 0

    @classmethod
    def from_settings(cls, settings: Any, robot: Any = None, *, buses: Sequence[can.BusABC] | None = None,
                      after_send: Callable[[], None] | None = None, clock: Callable[[], float] = time.monotonic,
                      **options: Any) -> CanOpenMaster:
        """The master of bridge.yaml's `can` section: its bus load checked (check_bus_load), the
        nodes assigned per bus, a python-can bus opened per `can.buses` entry unless `buses`
        are given (a loopback's), the drives not yet configured."""
        check_bus_load(settings)
        cfg = settings.can
        if buses is None:
            kwargs = {"fd": True, "data_bitrate": cfg.data_bitrate} if cfg.fd else {}
            buses = [can.Bus(interface=cfg.interface, channel=b.channel, bitrate=cfg.bitrate, **kwargs)
                     for b in cfg.buses]
        return cls(buses, assign_nodes(cfg.buses, cfg.node_id_base), settings.rate_hz,
                   cfg.heartbeat_timeout, after_send=after_send, clock=clock,
                   settings=CanSettings.from_settings(settings))

    # ---- low level -----------------------------------------------------------------------
    def _send(self, bus: int, cob_id: int, data: bytes) -> None:
        msg = self._msg
        msg.arbitration_id, msg.dlc = cob_id, len(data)
        msg.data = data                     # type: ignore[assignment]  # python-can takes bytes as they are
        try:
            self.buses[bus].send(msg)       # python-can copies the frame: one Message object suffices
        except can.CanError as exc:
            raise DriveError(f"CAN bus {self.buses[bus].channel_info}: send failed (bus-off?): {exc}") from exc
        self.frames_sent += 1

    def _drain(self, bus: int, handler: Callable[[int, can.Message], None], until: Callable[[], bool] | None = None,
               timeout: float = 0.0) -> None:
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
                self._faults.append(f"{slot.name}: TPDO1 of {len(msg.data)} bytes, expected {pdo.TPDO1.size}")
                return
            j = slot.joint
            if self._raw[j] is None:
                self._pending[bus] -= 1
            self._raw[j] = pdo.TPDO1.unpack(msg.data)      # scaled to SI once per cycle, vectorised
        elif func == TPDO2:
            if len(msg.data) != pdo.TPDO2.size:
                self._faults.append(f"{slot.name}: TPDO2 of {len(msg.data)} bytes, expected {pdo.TPDO2.size}")
                return
            sw, _mode, err, tq = pdo.TPDO2.unpack(msg.data)
            slot.statusword, slot.error_code = sw, err
            fb, j = self._feedback, slot.joint
            fb.statusword[j], fb.error_code[j] = sw, err
            fb.torque[j] = tq * (pdo.RATED_TORQUE / 1000.0)
            try:
                slot.state = self._state_list[slot.joint] = cia402.decode_statusword(sw)
            except ValueError as exc:
                self._faults.append(f"{slot.name}: {exc}")
        elif func == HEARTBEAT:
            slot.last_heartbeat = self.clock()
            state = msg.data[0] & 0x7F if msg.data else -1
            if self.configured and state != HB_OPERATIONAL and state != slot.nmt_state:
                self._faults.append(f"{slot.name}: heartbeat reports NMT state "
                                    f"{NMT_STATE_NAMES.get(state, hex(state))}, not operational")
            slot.nmt_state = state
        elif func == EMCY and node != 0:
            code, reg = struct.unpack_from("<HB", bytes(msg.data).ljust(3, b"\0"))
            if code != 0:
                what = " (heartbeat lost: the drive stopped hearing the master)" if code == EMCY_HEARTBEAT else ""
                self._faults.append(f"{slot.name}: emergency 0x{code:04X}{what}, error register 0x{reg:02X}")

    # ---- configuration (canopen) ---------------------------------------------------------------
    def configure(self) -> None:
        """Configure every drive over SDO with `canopen`; see the module docstring's invariant.

        Per drive: device type (CiA 402) and identity (0x1018 vendor-ID, product code, optional
        revision) against bridge.yaml; the PDO map of pdo.CAN_PDOS checked against the EDS
        (objects present, mappable, lengths, <= 64 bits), then per PDO: disable (COB-ID bit 31),
        clear the mapping, map, transmission type (and event timer), enable, read everything
        back; every other PDO the EDS has is disabled. Heartbeat producer time (0x1017), a
        consumer heartbeat entry for the master (0x1016), 0x6007, 0x605A, the interpolation
        period (0x60C2) where the EDS has it, CSP mode (0x6060, checked in 0x6061). Then NMT
        start. Raises DriveError naming drive, object and reason."""
        self.configured = False
        cfg = self.settings
        ods = {}
        for slot in self.slots:           # every EDS problem before the first frame
            od = drive_config.load_od(cfg.drives.eds, slot.node_id, slot.name)
            for plan in pdo.CAN_PDOS:
                if plan.comm_index not in od or plan.map_index not in od:
                    raise DriveError(f"{slot.name}: EDS {cfg.drives.eds} has no {plan.name} "
                                     f"(0x{plan.comm_index:04X}/0x{plan.map_index:04X})")
                drive_config.check_mapping(od, plan.name, plan.mapping, plan.receive, slot.name)
            ods[slot.node_id, slot.bus] = od
        networks = []
        try:
            for bus in self.buses:
                net: co.Network
                if self.after_send is not None:
                    net = _InProcessNetwork(bus, self.after_send)
                else:
                    net = co.Network(bus)
                    net.NOTIFIER_CYCLE = 0.01           # stop() returns within 10 ms
                net.connect()
                networks.append(net)
            for net in networks:
                net.nmt.send_command(NMT_PRE_OPERATIONAL)
            for slot in self.slots:
                node = co.RemoteNode(slot.node_id, ods[slot.node_id, slot.bus])
                node.sdo.RESPONSE_TIMEOUT = cfg.sdo_timeout
                node.sdo.MAX_RETRIES = SDO_ATTEMPTS  # (canopen: 0 would retry for ever)
                networks[slot.bus].add_node(node)
                self._configure_drive(slot, node)
            for net in networks:
                net.nmt.send_command(NMT_START)
        except BaseException:
            for net in networks:
                try:
                    net.nmt.send_command(NMT_PRE_OPERATIONAL)
                except Exception:  # noqa: BLE001 - the bus itself may be the problem
                    pass
            raise
        finally:
            for net in networks:
                if net.notifier is not None:
                    net.notifier.stop(1.0)   # the bus is ours again: the cyclic path reads it alone
                    net.notifier = None
                net.bus = None               # never shut down by the library
        now = self.clock()
        for slot in self.slots:
            slot.last_heartbeat = now
            slot.nmt_state = HB_OPERATIONAL
        self._hb_next = now
        self.configured = True

    def _sdo_error(self, slot: DriveSlot, what: str, index: int, sub: int, exc: Exception) -> DriveError:
        where = f"0x{index:04X}:{sub:02X}"
        if isinstance(exc, co.SdoAbortedError):
            text = co.SdoAbortedError.CODES.get(exc.code, "unknown abort code")
            return SdoError(f"{slot.name}: SDO {what} {where} aborted by the drive: 0x{exc.code:08X} {text}")
        if isinstance(exc, co.SdoCommunicationError):
            return SdoError(f"{slot.name}: SDO {what} {where}: {exc} (timeout {self.settings.sdo_timeout} s, "
                            f"{SDO_ATTEMPTS} attempts; drive absent or not answering?)")
        return SdoError(f"{slot.name}: SDO {what} {where}: {type(exc).__name__}: {exc}")

    def _read(self, slot: DriveSlot, node: co.RemoteNode, index: int, sub: int = 0) -> Any:
        var = drive_config.variable(node.object_dictionary, index, sub, slot.name)
        try:
            data = node.sdo.upload(index, sub)
        except (_LibrarySdoError, can.CanError) as exc:
            raise self._sdo_error(slot, "read", index, sub, exc) from None
        if var.fixed_size and len(data) * 8 < len(var):
            raise SdoError(f"{slot.name}: SDO read 0x{index:04X}:{sub:02X}: {len(data)} bytes, "
                           f"the object has {len(var) // 8}")
        return var.decode_raw(data)

    def _write(self, slot: DriveSlot, node: co.RemoteNode, index: int, sub: int, value: Any,
               verify: bool = True) -> None:
        var = drive_config.variable(node.object_dictionary, index, sub, slot.name)
        try:
            data = var.encode_raw(value)
        except Exception as exc:  # noqa: BLE001 - struct.error, ValueError, OverflowError
            raise DriveError(f"{slot.name}: value {value!r} does not fit 0x{index:04X}:{sub:02X} "
                             f"({var.name}): {exc}") from None
        try:
            node.sdo.download(index, sub, data)
        except (_LibrarySdoError, can.CanError) as exc:
            raise self._sdo_error(slot, f"write {value!r} to", index, sub, exc) from None
        if verify:
            back = self._read(slot, node, index, sub)
            if back != value:
                raise DriveError(f"{slot.name}: 0x{index:04X}:{sub:02X} ({var.name}) reads back "
                                 f"{back!r} after writing {value!r}")

    def _configure_drive(self, slot: DriveSlot, node: co.RemoteNode) -> None:
        cfg = self.settings
        od = node.object_dictionary
        dev = self._read(slot, node, cia402.OD_DEVICE_TYPE)
        if dev & 0xFFFF != cia402.DEVICE_TYPE_SERVO & 0xFFFF:
            raise DriveError(f"{slot.name}: device type 0x{dev:08X} (0x1000) is not a CiA 402 drive")
        ident = cfg.drives
        for sub, want, what in ((1, ident.vendor_id, "vendor-ID"), (2, ident.product_code, "product code"),
                                (3, ident.revision, "revision number")):
            if want is None:
                continue
            got = self._read(slot, node, drive_config.OD_IDENTITY, sub)
            if got != want:
                raise DriveError(f"{slot.name}: identity mismatch: {what} (0x1018:{sub:02X}) is 0x{got:08X}, "
                                 f"bridge.yaml drives.identity expects 0x{want:08X}")
        if drive_config.OD_DEVICE_NAME in od:          # a visible string: segmented SDO
            slot.device_name = str(self._read(slot, node, drive_config.OD_DEVICE_NAME))
        for plan in pdo.CAN_PDOS:
            self._write_pdo(slot, node, plan)
        used = {(p.receive, p.number) for p in pdo.CAN_PDOS}
        for receive in (True, False):
            for number in drive_config.pdo_numbers(od, receive):
                if (receive, number) not in used:
                    self._disable_pdo(slot, node, (0x1400 if receive else 0x1800) + number - 1)
        self._write(slot, node, cia402.OD_HEARTBEAT_PRODUCER, 0, cfg.heartbeat_producer_ms)
        self._write_consumer_heartbeat(slot, node)
        self._write(slot, node, drive_config.OD_ABORT_CONNECTION, 0, ident.abort_connection_option)
        self._write(slot, node, drive_config.OD_QUICK_STOP_OPTION, 0, ident.quick_stop_option)
        if drive_config.OD_INTERPOLATION_PERIOD in od:
            value, index = drive_config.interpolation_period(1.0 / self.rate_hz)
            self._write(slot, node, drive_config.OD_INTERPOLATION_PERIOD, 1, value)
            self._write(slot, node, drive_config.OD_INTERPOLATION_PERIOD, 2, index)
        self._write(slot, node, cia402.OD_MODES_OF_OPERATION, 0, int(cia402.OperationMode.CSP))
        deadline = time.monotonic() + cfg.sdo_timeout
        while (operation_mode := self._read(slot, node, cia402.OD_MODES_DISPLAY)) != cia402.OperationMode.CSP:
            if time.monotonic() > deadline:
                raise DriveError(f"{slot.name}: refuses cyclic synchronous position mode "
                                 f"(0x6061 shows {operation_mode} after 0x6060 = {int(cia402.OperationMode.CSP)})")
            time.sleep(0.005)
        slot.statusword = self._read(slot, node, cia402.OD_STATUSWORD)
        try:
            slot.state = self._state_list[slot.joint] = cia402.decode_statusword(slot.statusword)
        except ValueError as exc:
            raise DriveError(f"{slot.name}: 0x6041: {exc}") from None
        self._feedback.statusword[slot.joint] = slot.statusword

    def _disable_pdo(self, slot: DriveSlot, node: co.RemoteNode, comm_index: int) -> None:
        cob = self._read(slot, node, comm_index, 1)
        if not cob & pdo.COB_ID_INVALID:
            self._write(slot, node, comm_index, 1, cob | pdo.COB_ID_INVALID)

    def _write_pdo(self, slot: DriveSlot, node: co.RemoteNode, plan: pdo.PdoPlan) -> None:
        """CiA 301 PDO set-up: invalidate, clear the mapping, map, count, type, validate; verified."""
        comm, mapi = plan.comm_index, plan.map_index
        self._disable_pdo(slot, node, comm)
        self._write(slot, node, mapi, 0, 0)
        for k, entry in enumerate(plan.mapping):
            self._write(slot, node, mapi, k + 1, entry)
        self._write(slot, node, mapi, 0, len(plan.mapping))
        self._write(slot, node, comm, 2, plan.transmission_type)
        if not plan.receive:
            comm_obj: Any = node.object_dictionary[comm]          # a record: its subindices
            if 3 in comm_obj:
                self._write(slot, node, comm, 3, 0)                     # no inhibit time
            if 5 in comm_obj:
                self._write(slot, node, comm, 5, plan.event_timer_ms)
            elif plan.event_timer_ms:
                raise DriveError(f"{slot.name}: {plan.name} needs an event timer (0x{comm:04X}:05), "
                                 "which the EDS does not have")
        cob = plan.cob_base + slot.node_id
        self._write(slot, node, comm, 1, cob)
        mapped = tuple(self._read(slot, node, mapi, k + 1) for k in range(len(plan.mapping)))
        if mapped != plan.mapping:
            raise DriveError(f"{slot.name}: {plan.name} mapping 0x{mapi:04X} reads back "
                             f"{[hex(m) for m in mapped]}, written {[hex(m) for m in plan.mapping]}")

    def _write_consumer_heartbeat(self, slot: DriveSlot, node: co.RemoteNode) -> None:
        od = node.object_dictionary
        if drive_config.OD_CONSUMER_HEARTBEAT not in od:
            raise DriveError(f"{slot.name}: the EDS has no consumer heartbeat 0x1016: the drive could "
                             "not stop on a dead master; refused")
        master = self.settings.master_node_id
        heartbeats: Any = od[drive_config.OD_CONSUMER_HEARTBEAT]        # an array: its subindices
        subs = [s for s in heartbeats if s != 0]
        free = None
        for sub in subs:
            entry = self._read(slot, node, drive_config.OD_CONSUMER_HEARTBEAT, sub)
            node_of = (entry >> 16) & 0xFF
            if node_of == master:
                free = sub
                break
            if free is None and (node_of == 0 or entry & 0xFFFF == 0):
                free = sub
        if free is None:
            raise DriveError(f"{slot.name}: every consumer heartbeat entry (0x1016) watches another node; "
                             f"none free for the master (node {master})")
        value = (master << 16) | self.settings.consumer_heartbeat_ms
        self._write(slot, node, drive_config.OD_CONSUMER_HEARTBEAT, free, value)

    # ---- DriveInterface -------------------------------------------------------------------------
    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        fb = self._feedback
        raw = self._raw
        raw[:] = self._nones
        counts = np.rint(np.multiply(targets, pdo.COUNTS_PER_RAD)).astype(np.int64).tolist()
        cws = np.asarray(controlwords).tolist()
        pack1, pack2, mode = pdo.RPDO1.pack, pdo.RPDO2.pack, self._rpdo2_mode
        send = self._send
        now = self.clock()
        heartbeat = now >= self._hb_next
        if heartbeat:
            # the master's own heartbeat, before this cycle's PDOs: the drives' consumer
            # heartbeat (0x1016) sees it as long as the bridge cycles
            self._hb_next = max(self._hb_next + self._hb_period, now)
            self.master_heartbeats += 1
        pending = self._pending
        for b, plan in enumerate(self._bus_plan):
            pending[b] = len(plan)
            try:
                if heartbeat:
                    send(b, self._hb_cob, b"\x05")
                for slot, j, cob1, cob2 in plan:
                    cw = cws[j]
                    # RPDO2 on change, and every cycle while the drive is not where the word
                    # leads (a drive that enabled itself hears disable voltage every cycle)
                    if cw != slot.last_controlword or not settled(cw, slot.state):
                        send(b, cob2, pack2(cw, mode))
                        slot.last_controlword = cw
                    send(b, cob1, pack1(counts[j]))
                send(b, SYNC, b"")
            except DriveError as exc:
                # this bus is done for the cycle (its drives' feedback counts as lost); the
                # others still get theirs: their drives keep hearing the master and obey its stop
                self._faults.append(exc.cause)
                pending[b] = 0
                for slot, *_ in plan:
                    slot.last_controlword = -1      # sent again once the bus takes frames
        if self.after_send is not None:
            self.after_send()
        until = self._until
        for b in range(len(self.buses)):
            self._drain(b, self._handle, until=until[b], timeout=self.feedback_timeout)
        missing = raw.count(None)
        if missing == 0:
            fb.fresh.fill(True)
            arr = np.array(raw, dtype=float)
            np.multiply(arr[:, 0], 1.0 / pdo.COUNTS_PER_RAD, out=fb.theta)
            np.multiply(arr[:, 1], pdo.VELOCITY_UNIT, out=fb.thetad)
        else:
            fb.fresh[:] = [r is not None for r in raw]
            for j, r in enumerate(raw):
                if r is not None:
                    fb.theta[j], fb.thetad[j] = r[0] / pdo.COUNTS_PER_RAD, r[1] * pdo.VELOCITY_UNIT
        fb.lost_frames = missing
        now = self.clock()
        if now >= self._hb_check_at:                # (statusword, error code, torque: set when TPDO2 arrives)
            self._hb_check_at = now + HB_CHECK_PERIOD
            for slot in self.slots:
                if now - slot.last_heartbeat > self.heartbeat_timeout:
                    self._faults.append(f"{slot.name}: heartbeat lost "
                                        f"({(now - slot.last_heartbeat) * 1e3:.0f} ms)")
                    slot.last_heartbeat = now       # report once per timeout period
        return fb

    def states(self) -> list[State]:
        return list(self._state_list)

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


class _InProcessNetwork(co.Network):
    """Loopback only: a `canopen` network without a notifier thread. Every frame the library
    sends gives the in-process emulator its turn (`after_send`), and the answers are fed to
    the library before send returns, so its SDO client finds them waiting: the same library
    code as on a real bus, single-threaded and without thread hand-overs."""

    def __init__(self, bus: can.BusABC, turn: Callable[[], None]):
        super().__init__(bus)
        self._turn = turn

    def connect(self, *args: Any, **kwargs: Any) -> _InProcessNetwork:
        return self

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        super().send_message(can_id, data, remote)
        self._turn()
        bus = self.bus
        assert bus is not None                    # given at construction
        while (msg := bus.recv(timeout=0.0)) is not None:
            if not msg.is_error_frame:
                self.notify(msg.arbitration_id, msg.data, msg.timestamp)
