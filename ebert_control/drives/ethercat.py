"""EtherCAT (CoE) master for the 12 CiA 402 drives, on pysoem (the SOEM master binding).

Untested on hardware: no EtherCAT hardware exists where this was written. The process-image
packing is byte-exact (drives/pdo.py) and the cyclic logic is tested against a stand-in at
the pysoem API boundary (test/test_ethercat.py).

Sequence: open(ifname) -> config_init() finds the slaves -> check their count -> per slave,
in PRE-OP, SDO configuration (PDO assignment 0x1C12/0x1C13 to the fixed RxPDO 0x1600 and
TxPDO 0x1A00 layouts, mode of operation CSP) -> config_map() -> SAFE-OP -> OP. Every cycle:
write each slave's output image, send_processdata(), receive_processdata() and compare
the working counter with the expected one; consecutive misses over the limit raise.
"""
from __future__ import annotations

import struct

import numpy as np

from . import cia402, pdo
from .cia402 import State
from .interface import DriveError, DriveInterface, Feedback

RXPDO_ENTRIES = (0x60400010, 0x607A0020, 0x60FF0020, 0x60710010, 0x60600008)
TXPDO_ENTRIES = (0x60410010, 0x60640020, 0x606C0020, 0x60770010, 0x60610008, 0x603F0010)


class EtherCatMaster(DriveInterface):
    def __init__(self, ifname: str, expected_slaves: int = 12, wkc_misses: int = 3, pysoem_module=None,
                 slave_joints: list[int] | None = None, timeout_us: int = 1000):
        if pysoem_module is None:
            import pysoem as pysoem_module
        self.soem = pysoem_module
        self.ifname = ifname
        self.expected_slaves = expected_slaves
        self.wkc_misses = wkc_misses
        self.timeout_us = timeout_us
        self.slave_joints = list(range(expected_slaves)) if slave_joints is None else slave_joints
        self.master = None
        self._misses = 0
        self._states = [State.NOT_READY_TO_SWITCH_ON] * 12
        self._faults: list[str] = []
        self._feedback = Feedback()

    def _configure_slave(self, pos: int) -> None:
        slave = self.master.slaves[pos]
        # PDO assignment: clear, map entries, assign (standard CoE sequence)
        for index, entries in ((0x1600, RXPDO_ENTRIES), (0x1A00, TXPDO_ENTRIES)):
            slave.sdo_write(index, 0, struct.pack("<B", 0))
            for k, e in enumerate(entries):
                slave.sdo_write(index, k + 1, struct.pack("<I", e))
            slave.sdo_write(index, 0, struct.pack("<B", len(entries)))
        for assign, pdo_index in ((0x1C12, 0x1600), (0x1C13, 0x1A00)):
            slave.sdo_write(assign, 0, struct.pack("<B", 0))
            slave.sdo_write(assign, 1, struct.pack("<H", pdo_index))
            slave.sdo_write(assign, 0, struct.pack("<B", 1))
        slave.sdo_write(cia402.OD_MODES_OF_OPERATION, 0, struct.pack("<b", int(cia402.OpMode.CSP)))

    def configure(self) -> None:
        soem = self.soem
        self.master = soem.Master()
        try:
            self.master.open(self.ifname)
        except Exception as exc:  # pysoem raises ConnectionError or plain exceptions by version
            raise DriveError(f"EtherCAT: cannot open interface {self.ifname}: {exc}") from exc
        found = self.master.config_init()
        if found != self.expected_slaves:
            raise DriveError(f"EtherCAT: found {found} slaves on {self.ifname}, expected {self.expected_slaves}")
        for pos, slave in enumerate(self.master.slaves):
            dev = struct.unpack("<I", slave.sdo_read(cia402.OD_DEVICE_TYPE, 0))[0]
            if dev & 0xFFFF != cia402.DEVICE_TYPE_SERVO & 0xFFFF:
                raise DriveError(f"EtherCAT slave {pos} ({slave.name}): device type 0x{dev:08X} is not CiA 402")
            self._configure_slave(pos)
        self.master.config_map()
        if self.master.state_check(soem.SAFEOP_STATE, 50_000) != soem.SAFEOP_STATE:
            raise DriveError("EtherCAT: slaves did not reach SAFE-OP")
        for slave in self.master.slaves:
            if len(slave.output) != pdo.ECAT_RX.size or len(slave.input) != pdo.ECAT_TX.size:
                raise DriveError(f"EtherCAT slave {slave.name}: process image {len(slave.output)}/{len(slave.input)} "
                                 f"bytes, expected {pdo.ECAT_RX.size}/{pdo.ECAT_TX.size}")
            slave.output = pdo.pack_ecat_rx(int(cia402.Command.DISABLE_VOLTAGE), 0.0, 0.0, 0.0, int(cia402.OpMode.CSP))
        self.master.send_processdata()
        self.master.receive_processdata(self.timeout_us)
        self.master.state = soem.OP_STATE
        self.master.write_state()
        if self.master.state_check(soem.OP_STATE, 50_000) != soem.OP_STATE:
            raise DriveError("EtherCAT: slaves did not reach OP")
        # CSP: the target must equal the actual position before enabling
        self._read_inputs()

    def _read_inputs(self) -> None:
        fb = self._feedback
        for pos, slave in enumerate(self.master.slaves):
            j = self.slave_joints[pos]
            sw, theta, vel, tq, _mode, err = pdo.unpack_ecat_tx(bytes(slave.input))
            fb.theta[j], fb.thetad[j], fb.torque[j] = theta, vel, tq
            fb.statusword[j], fb.error_code[j] = sw, err
            try:
                self._states[j] = cia402.decode_statusword(sw)
            except ValueError as exc:
                self._faults.append(f"EtherCAT slave {pos}: {exc}")

    def exchange(self, targets: np.ndarray, controlwords: np.ndarray) -> Feedback:
        for pos, slave in enumerate(self.master.slaves):
            j = self.slave_joints[pos]
            slave.output = pdo.pack_ecat_rx(int(controlwords[j]), float(targets[j]), 0.0, 0.0, int(cia402.OpMode.CSP))
        self.master.send_processdata()
        wkc = self.master.receive_processdata(self.timeout_us)
        fb = self._feedback
        if wkc != self.master.expected_wkc:
            self._misses += 1
            fb.fresh[:] = False
            fb.lost_frames = 12
            if self._misses >= self.wkc_misses:
                raise DriveError(f"EtherCAT: working counter {wkc} != expected {self.master.expected_wkc} "
                                 f"for {self._misses} cycles")
            return fb
        self._misses = 0
        self._read_inputs()
        fb.fresh[:] = True
        fb.lost_frames = 0
        return fb

    def states(self) -> list[State]:
        return list(self._states)

    def faults(self) -> list[str]:
        out, self._faults = self._faults, []
        return out

    def close(self) -> None:
        if self.master is not None:
            self.master.state = self.soem.INIT_STATE
            self.master.write_state()
            self.master.close()
