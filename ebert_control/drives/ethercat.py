"""EtherCAT (CoE) master for the 12 CiA 402 drives, on pysoem (the SOEM master binding).

Tested end to end through SOEM against the emulated segment (drives/ecat_slaves.py on a veth
pair in a network namespace, test/test_ethercat_segment.py) and at the pysoem API boundary
(test/test_ethercat.py). Untested on hardware: no real EtherCAT slave has been connected.

Configuration: open(ifname) (inside `netns` when given: only the master's socket is created
there) -> config_init() finds the slaves -> their count and SII identity (vendor, product)
are checked -> config_map(), which calls `config_func` per slave in PRE-OP: device type and
CoE identity (0x1018) checked, PDO mapping 0x1600/0x1A00 written (disable, entries, count),
assignment 0x1C12/0x1C13, mode of operation CSP, abort connection option 0x6007 and quick
stop option 0x605A, each read back and compared; the sync-manager watchdog time (ESC 0x0420
in units of the divider 0x0400) written and read back -> SAFE-OP -> one cycle of outputs.
An access that gets no answer (SOEM's WkcError: the frame was lost or not answered within
SOEM's own repeats of 2-20 ms) is repeated for CONFIG_PATIENCE before the configuration stops
naming it; an answer, an SDO abort included, is never repeated. A state request (PRE-OP per
slave before its configuration, SAFE-OP for all after the mapping) is repeated while the
state is not reached, for as long. A configuration that failed for want of answers anyway
(SOEM's own writes of sync managers and FMMUs are not checked: a frame lost among them shows
as a slave missing from SAFE-OP or from the first process-data frame) starts once more from
INIT; a refusal does not. The register accesses wait for SOEM's EC_TIMEOUTSAFE (20 ms)
each instead of pysoem's default 2 ms.
The first cycle requests OP (so a pause between configuration and the cycle cannot trip the
slaves' watchdogs); the states are read every cycle until all slaves are in OP (OP_TIMEOUT).
A slave that differs from the configuration stops the configuration with its position, joint
and what differs; the drives stay disabled.

Cyclic exchange, pipelined as a free-running SOEM master: at the start of a cycle the frame
sent in the previous cycle is received (it came back long ago: no busy wait for the round
trip), its working counter is compared with the expected one, the inputs are decoded, then
this cycle's outputs go out. Every `state_check_period` the AL states are read (one BRD when
all slaves agree): a slave that left OP by itself (watchdog, application error) is named with
its AL status code. A missing frame or a wrong working counter for `wkc_misses` consecutive
cycles and `wkc_timeout` seconds raises DriveError once, naming the link state, the slaves'
states or the working counter; the cause is not repeated while the fault lasts.
"""
from __future__ import annotations

import ctypes
import fcntl
import os
import socket
import struct
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..robot import N_JOINTS
from . import cia402, pdo
from .cia402 import State
from .interface import DriveError, DriveInterface, Feedback

RXPDO_ENTRIES = pdo.ECAT_RX_IMAGE.mapping
TXPDO_ENTRIES = pdo.ECAT_TX_IMAGE.mapping

REG_WD_DIV = 0x0400
REG_WD_SM = 0x0420
OD_IDENTITY = 0x1018
OD_ABORT_CONNECTION = 0x6007
OD_QUICK_STOP_OPTION = 0x605A

INIT, PREOP, SAFEOP, OP = 1, 2, 4, 8
AL_ERROR = 0x10

# ETG.1000.6 AL status codes (the ones a drive reports)
AL_STATUS_CODES = {
    0x0000: "no error", 0x0001: "unspecified error", 0x0002: "no memory", 0x0011: "invalid requested state change",
    0x0012: "unknown requested state", 0x0013: "bootstrap not supported", 0x0014: "no valid firmware",
    0x0015: "invalid mailbox configuration (bootstrap)", 0x0016: "invalid mailbox configuration",
    0x0017: "invalid sync manager configuration", 0x0018: "no valid inputs available",
    0x0019: "no valid outputs", 0x001A: "synchronization error", 0x001B: "sync manager watchdog",
    0x001C: "invalid sync manager types", 0x001D: "invalid output configuration",
    0x001E: "invalid input configuration", 0x001F: "invalid watchdog configuration",
    0x0020: "slave needs cold start", 0x0021: "slave needs INIT", 0x0022: "slave needs PREOP",
    0x0023: "slave needs SAFEOP", 0x0024: "invalid input mapping", 0x0025: "invalid output mapping",
    0x0026: "inconsistent settings", 0x0027: "freerun not supported", 0x0028: "synchronization not supported",
    0x0029: "freerun needs 3-buffer mode", 0x002A: "background watchdog", 0x002B: "no valid inputs and outputs",
    0x002C: "fatal sync error", 0x002D: "no sync error", 0x0030: "invalid DC SYNC configuration",
    0x0031: "invalid DC latch configuration", 0x0032: "PLL error", 0x0033: "DC sync IO error",
    0x0034: "DC sync timeout error", 0x0035: "DC invalid sync cycle time",
}

_CLONE_NEWNET = 0x40000000
_SIOCGIFFLAGS = 0x8913
_IFF_UP, _IFF_RUNNING = 0x1, 0x40
OP_TIMEOUT = 1.0          # s from the OP request to every slave in OP
CONFIG_PATIENCE = 0.5     # s an unanswered configuration access is repeated
REGISTER_TIMEOUT_US = 20_000   # per register access during configuration (SOEM's EC_TIMEOUTSAFE)
_STATE_OF: dict = {}      # statusword -> CiA 402 state, filled as words are seen
# the process images as packed numpy records (drives/pdo.py's tables)
_TX_DTYPE = pdo.ECAT_TX_IMAGE.dtype


def state_name(state: int) -> str:
    base = {INIT: "INIT", PREOP: "PRE-OP", 3: "BOOT", SAFEOP: "SAFE-OP", OP: "OP"}.get(state & 0x0F,
                                                                                       f"state 0x{state & 0x0F:X}")
    return base + (" + ERROR" if state & AL_ERROR else "")


def al_code_text(code: int) -> str:
    return f"AL status code 0x{code:04X} ({AL_STATUS_CODES.get(code, 'vendor specific')})"


class _NetNs:
    """Run a few calls with the calling thread in another network namespace (setns(2))."""

    def __init__(self, name: str):
        self.name = name

    def __enter__(self) -> _NetNs:
        libc = ctypes.CDLL(None, use_errno=True)
        self._setns = libc.setns
        try:
            self._own = os.open("/proc/thread-self/ns/net", os.O_RDONLY)
            target = os.open(f"/run/netns/{self.name}", os.O_RDONLY)
        except OSError as exc:
            raise DriveError(f"EtherCAT: network namespace {self.name!r}: {exc.strerror}") from None
        try:
            if self._setns(target, _CLONE_NEWNET) != 0:
                err = ctypes.get_errno()
                os.close(self._own)
                raise DriveError(f"EtherCAT: cannot enter network namespace {self.name!r}: {os.strerror(err)}")
        finally:
            os.close(target)
        return self

    def __exit__(self, *exc: object) -> None:
        ok = self._setns(self._own, _CLONE_NEWNET) == 0
        os.close(self._own)
        if not ok:
            raise DriveError("EtherCAT: cannot return to the process's network namespace")


class EtherCatMaster(DriveInterface):
    def __init__(self, ifname: str, expected_slaves: int = N_JOINTS, wkc_misses: int = 3, pysoem_module: Any = None,
                 slave_joints: list[int] | None = None, timeout_us: int = 500, netns: str = "",
                 identity: dict | None = None, sm_watchdog: float = 0.05, abort_connection_option: int = 3,
                 quick_stop_option: int = 2, wkc_timeout: float = 0.0, state_check_period: float = 0.01,
                 joint_names: list[str] | None = None, clock: Callable[[], float] = time.monotonic):
        if pysoem_module is None:
            import pysoem

            pysoem_module = pysoem
        self.soem: Any = pysoem_module
        self.ifname = ifname
        self.netns = netns
        self.expected_slaves = expected_slaves
        self.wkc_misses = wkc_misses
        self.wkc_timeout = wkc_timeout
        self.timeout_us = timeout_us
        self.identity = identity
        self.sm_watchdog = sm_watchdog
        self.abort_connection_option = abort_connection_option
        self.quick_stop_option = quick_stop_option
        self.state_check_period = state_check_period
        self.clock = clock
        self.slave_joints = list(range(expected_slaves)) if slave_joints is None else slave_joints
        self.joint_names = joint_names
        self.master: Any = None                  # pysoem.Master once configure() runs
        self._misses = 0
        self._wkc_reported = False
        self._state_reported = False
        self._op_requested: float | None = None
        self._op_reached = False
        self._last_good = clock()
        self._next_state_check = 0.0
        self._in_flight = False
        self._states = [State.NOT_READY_TO_SWITCH_ON] * N_JOINTS
        self._faults: list[str] = []
        self._feedback = Feedback()
        self._rx_order = np.asarray(self.slave_joints, dtype=np.int64)    # slave position -> joint
        self._in_joint_order = list(self.slave_joints) == list(range(len(self.slave_joints)))
        self._sw_key: bytes | None = None
        self._joint_of = [int(j) for j in self.slave_joints]           # slave position -> joint, ints
        self._mode = int(cia402.OperationMode.CSP)
        # the input images, joined into one buffer each cycle, and views of its fields made once
        n = len(self.slave_joints)
        self._in_buf = bytearray(n * _TX_DTYPE.itemsize)
        rec = np.frombuffer(self._in_buf, dtype=_TX_DTYPE)
        self._in_fields = tuple(rec[name] for name in ("position", "velocity", "torque", "statusword", "error_code"))
        self._config_error: DriveError | None = None      # the first slave's, collected in config_func
        self._link: socket.socket | None = None
        self.configured_watchdog_s: list[float] = []
        self.config_repeats = 0                  # unanswered configuration accesses repeated
        self.config_restarts = 0                 # configurations started again for want of answers
        self.cycles = 0

    @classmethod
    def from_settings(cls, settings: Any, robot: Any = None, *, joint_names: list[str] | None = None,
                      pysoem_module: Any = None, **options: Any) -> EtherCatMaster:
        """The master of bridge.yaml's `ethercat` section; joints named as the robot's unless
        `joint_names` are given."""
        from .. import config

        cfg = settings.ethercat
        if joint_names is None and robot is not None:
            joint_names = list(robot.joint_names)
        return cls(cfg.ifname, cfg.expected_slaves, cfg.working_counter_misses, pysoem_module,
                   timeout_us=int(round(cfg.receive_timeout * 1e6)), netns=cfg.netns,
                   identity=config.as_dict(cfg.identity), sm_watchdog=cfg.sm_watchdog,
                   abort_connection_option=cfg.abort_connection_option,
                   quick_stop_option=cfg.quick_stop_option, wkc_timeout=cfg.working_counter_timeout,
                   state_check_period=cfg.state_check_period, joint_names=joint_names)

    # ---- naming ------------------------------------------------------------------------------------
    def _who(self, pos: int) -> str:
        j = self.slave_joints[pos] if pos < len(self.slave_joints) else None
        joint = f", {self.joint_names[j]}" if self.joint_names and j is not None else ""
        name = ""
        if self.master is not None and pos < len(self.master.slaves):
            name = f" '{self.master.slaves[pos].name}'"
        return f"EtherCAT slave {pos}{joint}{name}"

    # ---- configuration ----------------------------------------------------------------------------
    def _patiently(self, access: Callable[[], Any]) -> Any:
        """access(), repeated while it gets no answer (WkcError) for up to CONFIG_PATIENCE."""
        start = time.monotonic()
        while True:
            try:
                return access()
            except Exception as exc:
                if not _unanswered(exc):
                    raise
                if time.monotonic() - start >= CONFIG_PATIENCE:
                    raise _Unanswered(f"no answer for {CONFIG_PATIENCE:g} s") from None
                self.config_repeats += 1

    def _sdo_write(self, pos: int, index: int, sub: int, data: bytes) -> None:
        try:
            self._patiently(lambda: self.master.slaves[pos].sdo_write(index, sub, data))
        except Exception as exc:  # noqa: BLE001 - pysoem: SdoError (abort code), WkcError, MailboxError, PacketError
            raise _failure(exc)(f"{self._who(pos)}: SDO write 0x{index:04X}:{sub} failed: {_sdo_reason(exc)}") from None

    def _sdo_read(self, pos: int, index: int, sub: int, fmt: str) -> Any:
        try:
            raw = self._patiently(lambda: self.master.slaves[pos].sdo_read(index, sub))
        except Exception as exc:  # noqa: BLE001 - pysoem's errors, as for the write
            raise _failure(exc)(f"{self._who(pos)}: SDO read 0x{index:04X}:{sub} failed: {_sdo_reason(exc)}") from None
        size = struct.calcsize(fmt)
        if len(raw) < size:
            raise DriveError(f"{self._who(pos)}: 0x{index:04X}:{sub} answered {len(raw)} bytes, expected {size}")
        return struct.unpack(fmt, raw[:size])[0]

    def _set(self, pos: int, index: int, sub: int, fmt: str, value: int, what: str) -> None:
        """Write an object by SDO and read it back."""
        self._sdo_write(pos, index, sub, struct.pack(fmt, value))
        back = self._sdo_read(pos, index, sub, fmt)
        if back != value:
            raise DriveError(f"{self._who(pos)}: {what} (0x{index:04X}:{sub}) reads back {back}, wrote {value}")

    def _check_identity(self, pos: int, vendor: int, product: int, source: str) -> None:
        want = self.identity
        if want is None:
            return
        if (vendor, product) != (want["vendor_id"], want["product_code"]):
            raise DriveError(f"{self._who(pos)}: {source} identity vendor 0x{vendor:08X} product 0x{product:08X} "
                             f"does not match the configured vendor_id 0x{want['vendor_id']:08X} "
                             f"product_code 0x{want['product_code']:08X}: refused")

    def _in_state(self, slave: Any, state: int, request: Callable[[], None]) -> bool:
        """Whether `slave` (one, or the master for all) reaches `state`, requesting it again
        while it does not for up to CONFIG_PATIENCE: SOEM sends each state request once and
        does not look at its working counter, so a request lost on the wire is lost for good."""
        start = time.monotonic()
        while slave.state_check(state, 50_000) & 0x0F != state:
            if time.monotonic() - start >= CONFIG_PATIENCE:
                return False
            self.config_repeats += 1
            request()
        return True

    def _configure_slave(self, pos: int) -> None:
        """PRE-OP configuration of one slave (SOEM calls it from config_map)."""
        slave = self.master.slaves[pos]

        def preop() -> None:
            slave.state = PREOP
            slave.write_state()

        if not self._in_state(slave, PREOP, preop):
            raise _Lost(f"{self._who(pos)}: not in PRE-OP for the configuration: {state_name(slave.state)}"
                        + (f", {al_code_text(slave.al_status)}" if slave.al_status else ""))
        dev = self._sdo_read(pos, cia402.OD_DEVICE_TYPE, 0, "<I")
        if dev & 0xFFFF != cia402.DEVICE_TYPE_SERVO & 0xFFFF:
            raise DriveError(f"{self._who(pos)}: device type 0x{dev:08X} is not CiA 402")
        vendor = self._sdo_read(pos, OD_IDENTITY, 1, "<I")
        product = self._sdo_read(pos, OD_IDENTITY, 2, "<I")
        self._check_identity(pos, vendor, product, "CoE 0x1018")
        # PDO mapping (disable, entries, enable), then the assignment
        for index, entries in ((cia402.OD_RPDO1_MAPPING, RXPDO_ENTRIES), (cia402.OD_TPDO1_MAPPING, TXPDO_ENTRIES)):
            self._sdo_write(pos, index, 0, struct.pack("<B", 0))
            for k, e in enumerate(entries):
                self._sdo_write(pos, index, k + 1, struct.pack("<I", e))
            self._sdo_write(pos, index, 0, struct.pack("<B", len(entries)))
        for assign, pdo_index in ((0x1C12, cia402.OD_RPDO1_MAPPING), (0x1C13, cia402.OD_TPDO1_MAPPING)):
            self._sdo_write(pos, assign, 0, struct.pack("<B", 0))
            self._sdo_write(pos, assign, 1, struct.pack("<H", pdo_index))
            self._sdo_write(pos, assign, 0, struct.pack("<B", 1))
        for index, entries in ((cia402.OD_RPDO1_MAPPING, RXPDO_ENTRIES), (cia402.OD_TPDO1_MAPPING, TXPDO_ENTRIES)):
            got = [self._sdo_read(pos, index, k + 1, "<I") for k in range(self._sdo_read(pos, index, 0, "<B"))]
            if got != list(entries):
                raise DriveError(f"{self._who(pos)}: PDO mapping 0x{index:04X} reads back "
                                 f"{[hex(e) for e in got]}, wrote {[hex(e) for e in entries]}")
        for assign, pdo_index in ((0x1C12, cia402.OD_RPDO1_MAPPING), (0x1C13, cia402.OD_TPDO1_MAPPING)):
            if self._sdo_read(pos, assign, 0, "<B") != 1 or self._sdo_read(pos, assign, 1, "<H") != pdo_index:
                raise DriveError(f"{self._who(pos)}: PDO assignment 0x{assign:04X} "
                                 f"does not read back 0x{pdo_index:04X}")
        self._set(pos, cia402.OD_MODES_OF_OPERATION, 0, "<b", int(cia402.OperationMode.CSP), "mode of operation")
        self._set(pos, OD_ABORT_CONNECTION, 0, "<h", self.abort_connection_option, "abort connection option")
        self._set(pos, OD_QUICK_STOP_OPTION, 0, "<h", self.quick_stop_option, "quick stop option")
        self._set_watchdog(pos)

    def _set_watchdog(self, pos: int) -> None:
        """SM watchdog time (0x0420) in units of the watchdog divider (0x0400): (div + 2) x 40 ns."""
        slave = self.master.slaves[pos]
        t = REGISTER_TIMEOUT_US
        try:
            div = struct.unpack("<H", self._patiently(lambda: slave._fprd(REG_WD_DIV, 2, t)))[0]
            unit = (div + 2) * 40e-9
            ticks = int(round(self.sm_watchdog / unit))
            if not 1 <= ticks <= 0xFFFF:
                raise DriveError(f"{self._who(pos)}: SM watchdog {self.sm_watchdog} s is outside 1..65535 "
                                 f"units of {unit * 1e6:.1f} us (divider {div})")
            self._patiently(lambda: slave._fpwr(REG_WD_SM, struct.pack("<H", ticks), t))
            back = struct.unpack("<H", self._patiently(lambda: slave._fprd(REG_WD_SM, 2, t)))[0]
        except DriveError:
            raise
        except _Unanswered as exc:
            raise _Lost(f"{self._who(pos)}: SM watchdog registers 0x0400/0x0420: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - any failure of the register access is the slave's
            raise DriveError(f"{self._who(pos)}: SM watchdog registers 0x0400/0x0420: {exc!r}") from None
        if back != ticks:
            raise DriveError(f"{self._who(pos)}: SM watchdog 0x0420 reads back {back}, wrote {ticks}")
        self.configured_watchdog_s.append(back * unit)

    def _config_func(self, pos: int) -> None:
        if self._config_error is not None:
            # SOEM calls this for every slave even after one failed; the configuration stops
            # at the first (the others would each wait CONFIG_PATIENCE on a silent segment)
            return
        try:
            self._configure_slave(pos)
        except DriveError as exc:
            self._config_error = exc
            raise

    def _open(self) -> None:
        try:
            if self.netns:
                with _NetNs(self.netns):
                    self.master.open(self.ifname)
                    self._link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            else:
                self.master.open(self.ifname)
                self._link = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except DriveError:
            raise
        except Exception as exc:  # pysoem raises ConnectionError or plain exceptions by version
            where = f" in network namespace {self.netns}" if self.netns else ""
            raise DriveError(f"EtherCAT: cannot open interface {self.ifname}{where}: {exc}") from exc

    def link_state(self) -> str | None:
        """'down' (administratively), 'no carrier', 'up', or None when unknown."""
        if self._link is None:
            return None
        try:
            res = fcntl.ioctl(self._link.fileno(), _SIOCGIFFLAGS, struct.pack("16sH14x", self.ifname.encode(), 0))
        except OSError:
            return None
        flags = struct.unpack_from("<H", res, 16)[0]
        if not flags & _IFF_UP:
            return "down"
        return "up" if flags & _IFF_RUNNING else "no carrier"

    def configure(self) -> None:
        """The configuration above; once more from the start (INIT, scan) when it failed for
        want of answers: SOEM does not check every write of its own (sync managers, FMMUs),
        so a frame lost among them shows only later, as a slave missing from SAFE-OP or from
        the first process-data frame. A refusal (identity, SDO abort, a value read back
        different) is not repeated."""
        try:
            self._configure_once()
        except _Lost as first:
            self.config_restarts += 1
            self.close()
            try:
                self._configure_once()
            except DriveError as second:
                raise DriveError(f"{second.cause} (started again after: {first.cause})") from None

    def _configure_once(self) -> None:
        soem = self.soem
        self._config_error = None
        self.configured_watchdog_s = []
        self.master = soem.Master()
        self._open()
        found = self.master.config_init()
        if found != self.expected_slaves:
            raise _Lost(f"EtherCAT: found {found if found > 0 else 'no'} slaves on {self.ifname}, "
                        f"expected {self.expected_slaves}")
        for pos, slave in enumerate(self.master.slaves):
            if hasattr(slave, "man"):             # the identity in the slave's SII EEPROM
                self._check_identity(pos, slave.man, slave.id, "SII")
            slave.config_func = self._config_func
        try:
            self.master.config_map()
        except DriveError:
            pass                                  # collected per slave below
        except Exception as exc:  # noqa: BLE001 - pysoem's ConfigMapError (mailbox errors during mapping)
            if self._config_error is None:
                raise DriveError(f"EtherCAT: mapping the process data failed: {exc}") from None
        if self._config_error is not None:
            raise self._config_error from None

        def safeop() -> None:
            self.master.state = soem.SAFEOP_STATE
            self.master.write_state()

        if not self._in_state(self.master, soem.SAFEOP_STATE, safeop):
            raise _Lost("EtherCAT: slaves did not reach SAFE-OP: " + self._describe_states(SAFEOP))
        for pos, slave in enumerate(self.master.slaves):
            if len(slave.output) != pdo.ECAT_RX.size or len(slave.input) != pdo.ECAT_TX.size:
                raise DriveError(f"{self._who(pos)}: process image {len(slave.output)}/{len(slave.input)} "
                                 f"bytes, expected {pdo.ECAT_RX.size}/{pdo.ECAT_TX.size}")
            slave.output = pdo.pack_ecat_rx(int(cia402.Command.DISABLE_VOLTAGE), 0.0, 0.0, 0.0,
                                            int(cia402.OperationMode.CSP))
        start = time.monotonic()
        while True:                               # a frame lost or unanswered is sent again
            self.master.send_processdata()
            wkc = self.master.receive_processdata(20_000)
            if wkc >= 0 or time.monotonic() - start >= CONFIG_PATIENCE:
                break
            self.config_repeats += 1
        if wkc != self.master.expected_wkc:
            raise _Lost(f"EtherCAT: the first process-data frame in SAFE-OP came back with working counter {wkc} "
                        f"!= {self.master.expected_wkc}: " + self._describe_states(SAFEOP))
        # CSP: the target must equal the actual position before enabling
        self._read_inputs()
        # OP is requested by the first cycles, with outputs flowing: the slaves' SM watchdogs
        # run from then on, so a pause between configuration and the cycle cannot trip them
        self._op_requested = None
        self._last_good = self.clock()
        self._next_state_check = self._last_good

    def _describe_states(self, wanted: int) -> str:
        """The slaves not in `wanted`, with their AL states and status codes."""
        try:
            self.master.read_state()
        except Exception as exc:  # noqa: BLE001 - a report of the states must not raise
            return f"AL states unreadable ({exc})"
        slaves = self.master.slaves
        if slaves and all(s.state == 0 for s in slaves):
            link = self.link_state()
            if link in ("down", "no carrier"):
                return f"link {link} on {self.ifname}"
            return f"no slave answers on {self.ifname} (link {link or 'state unknown'})"
        bad = [f"{self._who(p)} in {state_name(s.state)}" + (f", {al_code_text(s.al_status)}" if s.al_status else "")
               for p, s in enumerate(slaves) if s.state & 0x0F != wanted or s.state & AL_ERROR]
        return "; ".join(bad) if bad else f"every slave reports {state_name(wanted)}"

    # ---- cycle -------------------------------------------------------------------------------------
    def _read_inputs(self) -> None:
        """Every slave's TxPDO into the feedback: the twelve images joined and decoded as one
        numpy record array; statuswords decoded only when one changed."""
        fb = self._feedback
        raw = b"".join([slave.input for slave in self.master.slaves])
        if len(raw) != len(self._in_buf):
            raise DriveError(f"EtherCAT: input images of {len(raw)} bytes, expected {len(self._in_buf)}")
        self._in_buf[:] = raw
        position, velocity, torque, statusword, error_code = self._in_fields
        order = self._rx_order
        if self._in_joint_order:                 # slave k drives joint k: no reordering
            np.multiply(position, 1.0 / pdo.COUNTS_PER_RAD, out=fb.theta)
            np.multiply(velocity, pdo.ETHERCAT_VELOCITY_UNIT, out=fb.thetad)
            np.multiply(torque, pdo.RATED_TORQUE / 1000.0, out=fb.torque)
            fb.statusword[:] = statusword
            fb.error_code[:] = error_code
        else:
            fb.theta[order] = position * (1.0 / pdo.COUNTS_PER_RAD)
            fb.thetad[order] = velocity * pdo.ETHERCAT_VELOCITY_UNIT
            fb.torque[order] = torque * (pdo.RATED_TORQUE / 1000.0)
            fb.statusword[order] = statusword
            fb.error_code[order] = error_code
        key = statusword.tobytes()
        if key == self._sw_key:
            return
        self._sw_key = key
        states, decoded = self._states, _STATE_OF
        for pos, sw in enumerate(statusword.tolist()):
            state = decoded.get(sw)
            if state is None:
                try:
                    state = decoded[sw] = cia402.decode_statusword(sw)
                except ValueError as exc:
                    self._faults.append(f"{self._who(pos)}: {exc}")
                    self._sw_key = None
                    continue
            states[order[pos]] = state

    def _miss(self, cause: str, now: float) -> None:
        self._misses += 1
        fb = self._feedback
        fb.fresh[:] = False
        fb.lost_frames = N_JOINTS
        if self._misses >= self.wkc_misses and now - self._last_good >= self.wkc_timeout and not self._wkc_reported:
            self._wkc_reported = True
            raise DriveError(f"EtherCAT: {cause} for {self._misses} cycles "
                             f"({(now - self._last_good) * 1e3:.0f} ms); {self._diagnose()}")

    def _diagnose(self) -> str:
        link = self.link_state()
        if link in ("down", "no carrier"):
            return f"link {link} on {self.ifname}"
        return self._describe_states(OP)

    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        master = self.master
        now = self.clock()
        self.cycles += 1
        fb = self._feedback
        if self._in_flight:
            wkc = master.receive_processdata(self.timeout_us)
            self._in_flight = False
            expected = master.expected_wkc
            try:
                if wkc == expected:
                    self._misses = 0
                    self._wkc_reported = False
                    self._last_good = now
                    self._read_inputs()
                    fb.fresh[:] = True
                    fb.lost_frames = 0
                elif wkc < 0:
                    self._miss("no frame returned", now)
                else:
                    self._miss(f"working counter {wkc} != expected {expected}", now)
                if self._misses == 0 and (self._op_requested is None or now >= self._next_state_check):
                    self._next_state_check = now + self.state_check_period
                    self._check_states(now)
            finally:
                self._send(targets, controlwords)
            return fb
        self._send(targets, controlwords)
        return fb

    def _send(self, targets: np.ndarray, controlwords: np.ndarray) -> None:
        """Every slave's RxPDO (controlword, target position; velocity and torque offsets 0, CSP),
        packed per slave from Python numbers (a numpy record array costs more at 12 rows), then
        the frame."""
        if type(targets) is np.ndarray:
            targets = targets.tolist()
        if type(controlwords) is np.ndarray:
            controlwords = controlwords.astype(np.int64, copy=False).tolist()
        pack, k, mode = pdo.ECAT_RX.pack, pdo.COUNTS_PER_RAD, self._mode
        for slave, j in zip(self.master.slaves, self._joint_of, strict=True):
            # round(): half to even, as np.rint
            slave.output = pack(controlwords[j], round(targets[j] * k), 0, 0, mode)
        self.master.send_processdata()
        self._in_flight = True

    def _check_states(self, now: float) -> None:
        """OP requested on the first cycle and awaited for OP_TIMEOUT; then a slave that left OP
        by itself is reported once, naming slave, state and AL status code."""
        if self._op_requested is None:
            self.master.state = self.soem.OP_STATE
            self.master.write_state()
            self._op_requested = now
            self._op_reached = False
            self._next_state_check = now             # from the next cycle on, every cycle until OP
            return
        lowest = self.master.read_state()
        if lowest == OP and not any(s.state & AL_ERROR for s in self.master.slaves):
            self._op_reached = True
            self._state_reported = False
            return
        if not self._op_reached:
            if now - self._op_requested > OP_TIMEOUT and not self._state_reported:
                self._state_reported = True
                raise DriveError("EtherCAT: slaves did not reach OP: " + self._describe_states(OP))
            self._next_state_check = now             # keep looking every cycle until OP
            return
        if self._state_reported:
            return
        self._state_reported = True
        raise DriveError("EtherCAT: " + self._describe_states(OP))

    @property
    def operational(self) -> bool:
        """Every slave has reached OP (the first cycles request it)."""
        return bool(getattr(self, "_op_reached", False))

    def states(self) -> list[State]:
        return list(self._states)

    def faults(self) -> list[str]:
        out, self._faults = self._faults, []
        return out

    def close(self) -> None:
        if self.master is not None:
            try:
                self.master.state = self.soem.INIT_STATE
                self.master.write_state()
            finally:
                self.master.close()
                self.master = None
        if self._link is not None:
            self._link.close()
            self._link = None


class _Unanswered(Exception):
    """A configuration access that got no answer for CONFIG_PATIENCE."""


class _Lost(DriveError):
    """The configuration failed for want of answers (not a refusal): worth one more start."""


def _failure(exc: Exception) -> type[DriveError]:
    return _Lost if isinstance(exc, _Unanswered) else DriveError


def _unanswered(exc: Exception) -> bool:
    """pysoem's WkcError: no frame came back, or none with a working counter (no slave took it)."""
    return type(exc).__name__ == "WkcError"


def _sdo_reason(exc: Exception) -> str:
    if isinstance(exc, _Unanswered):
        return str(exc)
    code = getattr(exc, "abort_code", None)
    desc = getattr(exc, "desc", None)
    if code is not None:
        return f"abort 0x{code:08X}" + (f" ({desc})" if desc else "")
    return f"{type(exc).__name__}: {exc}"
