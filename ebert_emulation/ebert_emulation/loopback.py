"""The bridge's loopback fake: transport `loopback` of bridge.yaml (entry point of group
ebert_control.transports).

12 emulated CiA 402 drives and an emulated sensor board on a pseudo-terminal behind the
product's CanOpenMaster. can.emulator: in_process puts the drives on python-can virtual
(loopback) buses in this process, each send giving them their turn; process puts them in a
drive process of their own behind pseudo-terminal CAN wires (drives/remote.py).
`make_loopback` assembles a Bridge on it for in-process use (tests, ebert-bench, tools).
"""
from __future__ import annotations

import time
import uuid
from dataclasses import dataclass

import numpy as np

from ebert_control.bridge.core import Bridge
from ebert_control.drives.canopen import CanOpenMaster, CanSettings, assign_nodes, check_bus_load
from ebert_control.drives.transports import open_board
from ebert_control.robot import Robot

from .plants import PLANTS, make_plant


class LoopbackTransport(CanOpenMaster):
    """The CANopen master on loopback buses with the emulated drives on their other end.
    `emulator`: the drives (in process: CanDriveEmulator; process: RemoteDrives); `board`:
    the emulated sensor board in process (None with the drive process, which runs its own);
    closing the transport closes them too."""

    emulator: object = None
    board: object = None
    _closed = False

    @classmethod
    def from_settings(cls, settings: dict, robot=None, *, plant="rigid", initial_theta=None,
                      clock=time.monotonic, **options) -> LoopbackTransport:
        """`plant`: a link-side plant or its name (ebert_emulation.plants; a name with the drive
        process); `initial_theta`: the motors' start (default: the standing posture)."""
        from ebert_control.robot import default

        robot = robot if robot is not None else default()
        check_bus_load(settings)             # before anything is started
        cfg = settings.can
        theta0 = robot.theta0("standing") if initial_theta is None else np.asarray(initial_theta, float)
        if cfg.emulator == "process":
            from .drives import remote
            from .drives.pty_bus import SerialCanBus

            name = plant if isinstance(plant, str) else next(k for k, v in PLANTS.items() if isinstance(plant, v))
            drives = remote.spawn(robot, settings, name, theta0)
            buses = []
            try:
                buses = [SerialCanBus(port) for port in drives.ports]
                master = super().from_settings(settings, robot, buses=buses, clock=clock)
            except BaseException:
                for bus in buses:
                    bus.shutdown()
                drives.close()
                raise
            master.emulator, master.board_port = drives, drives.board_port
            return master
        from .board import BoardEmulator
        from .drives.emulator import CanDriveEmulator
        from .drives.loopback_bus import LoopbackBus

        if isinstance(plant, str):
            plant = make_plant(plant, robot)
        tag = uuid.uuid4().hex[:8]           # private channels: parallel fakes never meet
        channels = [f"{b.channel}-{tag}" for b in cfg.buses]
        master_buses = [LoopbackBus(channel=c) for c in channels]
        drive_buses = [LoopbackBus(channel=c) for c in channels]
        board = BoardEmulator()
        emulator = CanDriveEmulator(drive_buses, assign_nodes(cfg.buses, cfg.node_id_base), robot, plant,
                                    theta0, 1.0 / settings.rate_hz, board=board, clock=clock,
                                    eds=CanSettings.from_settings(settings).drives.eds)
        master = super().from_settings(settings, robot, buses=master_buses, after_send=emulator.poll, clock=clock)
        master.emulator, master.board, master.board_port = emulator, board, board.port
        return master

    def close(self) -> None:
        """The master lets its buses go, then the emulated drives (and board) stop; once."""
        if self._closed:
            return
        self._closed = True
        try:
            super().close()
        finally:
            if self.emulator is not None:
                self.emulator.close()


@dataclass
class Loopback:
    bridge: Bridge
    emulator: object
    board: object
    transport: LoopbackTransport

    def close(self) -> None:
        """Disable the drives, then take the emulated hardware down."""
        self.bridge.shutdown()
        self.transport.close()


def make_loopback(robot: Robot, settings: dict, plant, initial_theta=None, clock=time.monotonic,
                  sleep=time.sleep) -> Loopback:
    """Bridge + the loopback transport (configured) + a reader on its emulated board."""
    transport = LoopbackTransport.from_settings(settings, robot, plant=plant, initial_theta=initial_theta,
                                                clock=clock)
    try:
        transport.configure()
        reader = open_board(settings, transport)
    except BaseException:
        transport.close()
        raise
    return Loopback(Bridge(robot, settings, transport, reader, clock, sleep), transport.emulator,
                    transport.board, transport)
