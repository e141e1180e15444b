"""Emulated CiA 402 drives on python-can buses: the loopback fake of the hardware.

Each drive is a real CiA 402 state machine answering NMT, SDO, RPDOs and SYNC with the
same frames as hardware, and a motor model: PD position tracking of the CSP target under
the 3 N m torque and 12 rad/s speed limits, loaded by the spring torque K (theta - q) of a
pluggable plant. One emulator serves all buses; the physics steps once per SYNC round.
The virtual bus is in-process, so the bridge gives the emulator its turn after sending
(`poll()`); on hardware the drives run by themselves.
"""
from __future__ import annotations

import struct

import can
import numpy as np

from ..plants import Plant
from . import cia402, pdo
from .canopen import (EMCY, HB_OPERATIONAL, HB_PRE_OPERATIONAL, HEARTBEAT, NMT, NMT_PRE_OPERATIONAL,
                      NMT_RESET_COMM, NMT_RESET_NODE, NMT_START, NMT_STOP, RPDO1, RPDO2, SDO_RX, SDO_TX, SYNC,
                      TPDO1, TPDO2)
from .cia402 import OpMode, State

SDO_ABORT_NO_OBJECT = 0x06020000
SDO_ABORT_VALUE_RANGE = 0x06090030
SDO_ABORT_READ_ONLY = 0x06010002

# Motor model (assumed values: the drives' real rotor inertia and gains are not published).
ROTOR_INERTIA = 2e-3     # kg m^2 reflected to the joint
KP, KD = 70.0, 0.75      # N m/rad, N m s/rad: about 30 Hz position bandwidth
FRICTION = 0.02          # N m s/rad viscous
SUBSTEPS = 1


class EmulatedDrive:
    def __init__(self, node_id: int, joint: int, bus: int):
        self.node_id, self.joint, self.bus = node_id, joint, bus
        self.sm = cia402.DriveStateMachine()
        self.sm.initialise()
        self.mode = 0
        self.heartbeat_ms = 0
        self.nmt = HB_PRE_OPERATIONAL
        self.error_code = 0
        self.pending_target: float | None = None
        self.silent = False               # injected: stops answering (dropout)
        self.deaf = False                 # injected: ignores controlwords (a drive that will not disable)
        self.last_status = -1
        self.dirty = True                 # statusword may have changed: re-evaluate and report

    def statusword(self, following: bool) -> int:
        extra = cia402.SW_FOLLOWING if following else 0
        return self.sm.statusword(extra)

    def read(self, index: int, sub: int) -> tuple[int, int] | None:
        """(value, size) of an object, None if absent."""
        table = {
            (cia402.OD_DEVICE_TYPE, 0): (cia402.DEVICE_TYPE_SERVO, 4),
            (cia402.OD_ERROR_REGISTER, 0): (1 if self.error_code else 0, 1),
            (cia402.OD_HEARTBEAT_PRODUCER, 0): (self.heartbeat_ms, 2),
            (cia402.OD_RPDO1_MAPPING, 0): (len(pdo.RPDO1_MAPPING), 1),
            (cia402.OD_TPDO1_MAPPING, 0): (len(pdo.TPDO1_MAPPING), 1),
            (cia402.OD_ERROR_CODE, 0): (self.error_code, 2),
            (cia402.OD_STATUSWORD, 0): (self.statusword(False), 2),
            (cia402.OD_MODES_OF_OPERATION, 0): (self.mode, 1),
            (cia402.OD_MODES_DISPLAY, 0): (self.mode, 1),
        }
        for k, m in enumerate(pdo.RPDO1_MAPPING):
            table[(cia402.OD_RPDO1_MAPPING, k + 1)] = (m, 4)
        for k, m in enumerate(pdo.TPDO1_MAPPING):
            table[(cia402.OD_TPDO1_MAPPING, k + 1)] = (m, 4)
        return table.get((index, sub))

    def write(self, index: int, sub: int, value: int) -> int:
        """0 on success, else an SDO abort code."""
        if (index, sub) == (cia402.OD_MODES_OF_OPERATION, 0):
            if value not in (OpMode.CSP, OpMode.CSV, OpMode.CST):
                return SDO_ABORT_VALUE_RANGE
            self.mode = value
            return 0
        if (index, sub) == (cia402.OD_HEARTBEAT_PRODUCER, 0):
            self.heartbeat_ms = value
            return 0
        if self.read(index, sub) is not None:
            return SDO_ABORT_READ_ONLY
        return SDO_ABORT_NO_OBJECT


class CanDriveEmulator:
    def __init__(self, buses: list[can.BusABC], assignment, robot, plant: Plant, initial_theta: np.ndarray,
                 dt: float = 0.001, board=None, clock=None):
        self.buses = buses
        self.drives = [EmulatedDrive(node, joint, b) for b, node, joint in assignment]
        self.by_node = [{d.node_id: d for d in self.drives if d.bus == b} for b in range(len(buses))]
        self.robot = robot
        self.k = robot.stiffness()
        self.plant = plant
        self.dt = dt
        self.board = board
        self.theta = np.array(initial_theta, dtype=float)
        self.thetad = np.zeros(12)
        self.torque = np.zeros(12)
        self.target = self.theta.copy()
        self.link = plant.reset(self.theta)
        self._msg = can.Message(is_extended_id=False)
        self._raw = np.zeros((3, 12))
        self._raw_lo = np.array([[-2.0 ** 31], [-32768.0], [-32768.0]])
        self._raw_hi = np.array([[2.0 ** 31 - 1], [32767.0], [32767.0]])
        self._mask_key = None
        self._all_active = False
        import time

        self.clock = clock or time.monotonic          # the drives' own clock: heartbeats run on it
        self._last_heartbeat = self.clock()
        self._heartbeat_period = 0.0                  # s, the longest producer time set over SDO
        self.cycles = 0
        self.t_us = 0
        for d in self.drives:                 # boot-up messages
            self._send(d.bus, HEARTBEAT + d.node_id, bytes([0x00]))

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
        d.error_code = code
        d.sm.fault()
        d.dirty = True
        self._mask_key = None
        self._send(d.bus, EMCY + d.node_id, struct.pack("<HB5x", code, 0x01))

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
        synced = set()
        rpdo1 = pdo.RPDO1.unpack
        for b, bus in enumerate(self.buses):
            by_node = self.by_node[b]
            while (msg := bus.recv(timeout=0.0)) is not None:
                # fast path for the cyclic target (12 of the 16 frames a cycle); everything
                # else, malformed RPDO1s included, goes through _handle
                cob = msg.arbitration_id
                if cob & 0x780 == RPDO1 and len(msg.data) == 4:
                    d = by_node.get(cob & 0x7F)
                    if d is not None and not d.silent and d.nmt == HB_OPERATIONAL:
                        d.pending_target = rpdo1(msg.data)[0] / pdo.COUNTS_PER_RAD
                        continue
                if self._handle(b, msg):
                    synced.add(b)
        if synced:
            self._step()
            # motor feedback in PDO units, all joints in one pass: position counts, velocity
            # mrad/s and torque per mille (both int16-saturated)
            raw = self._raw
            np.multiply(self.theta, pdo.COUNTS_PER_RAD, out=raw[0])
            np.multiply(self.thetad, 1.0 / pdo.VELOCITY_UNIT, out=raw[1])
            np.multiply(self.torque, 1000.0 / pdo.RATED_TORQUE, out=raw[2])
            np.rint(raw, out=raw)
            np.minimum(np.maximum(raw, self._raw_lo, out=raw), self._raw_hi, out=raw)
            pos, vel, tq = raw.astype(np.int64).tolist()
            pack = pdo.TPDO1.pack
            for d in self.drives:
                if d.bus in synced and d.nmt == HB_OPERATIONAL and not d.silent:
                    j = d.joint
                    self._send(d.bus, TPDO1 + d.node_id, pack(pos[j], vel[j], tq[j]))
        for d in self.drives:
            if d.silent:
                continue
            # Only a controlword, a fault or NMT start changes what a drive reports.
            if d.dirty or d.sm.state is State.FAULT_REACTION_ACTIVE:
                d.sm.step()
                self._mask_key = None
                following = d.sm.state is State.OPERATION_ENABLED and d.mode == OpMode.CSP
                sw = d.statusword(following)
                if d.nmt == HB_OPERATIONAL:
                    d.dirty = False
                    if sw != d.last_status:
                        self._send(d.bus, TPDO2 + d.node_id, pdo.pack_tpdo2(sw, d.mode, d.error_code))
                        d.last_status = sw
        now = self.clock()
        period = self._heartbeat_period
        if period and now - self._last_heartbeat >= period:
            self._last_heartbeat = now
            for d in self.drives:
                if d.heartbeat_ms and not d.silent:
                    self._send(d.bus, HEARTBEAT + d.node_id, bytes([d.nmt]))

    def _handle(self, b: int, msg: can.Message) -> bool:
        cob = msg.arbitration_id
        data = bytes(msg.data)
        if cob == SYNC:
            return True
        if cob == NMT:
            cmd, node = data[0], data[1]
            self._mask_key = None
            for d in self.drives:
                if d.bus == b and node in (0, d.node_id):
                    d.dirty = True
                    if cmd == NMT_START:
                        d.nmt = HB_OPERATIONAL
                        d.last_status = -1           # announce the statusword once operational
                    elif cmd == NMT_PRE_OPERATIONAL:
                        d.nmt = HB_PRE_OPERATIONAL
                    elif cmd == NMT_STOP:
                        d.nmt = 0x04
                    elif cmd in (NMT_RESET_NODE, NMT_RESET_COMM):
                        d.nmt = HB_PRE_OPERATIONAL
            return False
        func, node = cob & 0x780, cob & 0x7F
        d = self.by_node[b].get(node)
        if d is None or d.silent:
            return False
        if func == SDO_TX:
            self._sdo(d, data)
        elif func == RPDO1 and d.nmt == HB_OPERATIONAL and len(data) == pdo.RPDO1.size:
            d.pending_target = pdo.unpack_rpdo1(data)
        elif func == RPDO2 and d.nmt == HB_OPERATIONAL and len(data) == pdo.RPDO2.size:
            cw, mode = pdo.unpack_rpdo2(data)
            if d.deaf:
                return False
            d.dirty = True
            self._mask_key = None
            before = d.sm.state
            d.sm.apply(cw)
            if mode in (OpMode.CSP, OpMode.CSV, OpMode.CST):
                d.mode = mode
            if before is not State.OPERATION_ENABLED and d.sm.state is State.OPERATION_ENABLED:
                self.target[d.joint] = self.theta[d.joint]   # never jump on enable
        return False

    def _sdo(self, d: EmulatedDrive, data: bytes) -> None:
        ccs = data[0]
        index, sub = struct.unpack_from("<HB", data, 1)
        cob = SDO_RX + d.node_id
        if ccs == 0x40:
            found = d.read(index, sub)
            if found is None:
                self._send(d.bus, cob, struct.pack("<BHBI", 0x80, index, sub, SDO_ABORT_NO_OBJECT))
                return
            value, size = found
            scs = {1: 0x4F, 2: 0x4B, 4: 0x43}[size]
            self._send(d.bus, cob, struct.pack("<BHB", scs, index, sub) + value.to_bytes(4, "little"))
        elif ccs in (0x2F, 0x2B, 0x23):
            size = {0x2F: 1, 0x2B: 2, 0x23: 4}[ccs]
            value = int.from_bytes(data[4:4 + size], "little")
            abort = d.write(index, sub, value)
            self._mask_key = None                    # the mode of operation may have changed
            self._heartbeat_period = max(dr.heartbeat_ms for dr in self.drives) * 1e-3
            if abort:
                self._send(d.bus, cob, struct.pack("<BHBI", 0x80, index, sub, abort))
            else:
                self._send(d.bus, cob, struct.pack("<BHB4x", 0x60, index, sub))
        else:
            self._send(d.bus, cob, struct.pack("<BHBI", 0x80, index, sub, 0x05040001))

    # ---- physics ---------------------------------------------------------------------------------
    def _masks(self) -> None:
        """Which drives track their target (CSP, operation enabled), brake to rest (quick stop)
        or hold the shaft (anything else); re-derived only when a drive's state changes."""
        if self._mask_key is not None:       # cleared by anything that changes a state, mode or silence
            return
        self._mask_key = True
        active = np.zeros(12, dtype=bool)
        stopping = np.zeros(12, dtype=bool)
        for d in self.drives:
            if not d.silent:
                active[d.joint] = d.sm.state is State.OPERATION_ENABLED and d.mode == OpMode.CSP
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
