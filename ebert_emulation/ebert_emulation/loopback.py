"""The bridge's loopback fake: the bridge core, 12 emulated CiA 402 drives and an emulated
sensor board on a pseudo-terminal, on python-can virtual buses in this process or behind
pty CAN wires in a drive process of their own."""
from __future__ import annotations

import time
import uuid
from dataclasses import dataclass

import numpy as np

from ebert_control.bridge.core import Bridge, check_bus_load
from ebert_control.robot import Robot


@dataclass
class Loopback:
    bridge: Bridge
    emulator: object
    board: object
    transport: object

    def close(self) -> None:
        """Disable the drives, then take the emulated hardware down."""
        self.bridge.shutdown()
        self.emulator.close()


def make_loopback(robot: Robot, settings: dict, plant, initial_theta=None, clock=time.monotonic,
                  sleep=time.sleep) -> Loopback:
    """Bridge + 12 emulated drives + an emulated board on a pty. can.emulator: in_process puts the
    drives on python-can virtual buses in this process; process puts them in their own process
    behind pseudo-terminal CAN wires (drives/remote.py; `plant` is then its name)."""
    from ebert_control.boards.serial_link import BoardEmulator, BoardReader
    from ebert_control.drives.canopen import CanOpenMaster, CanSettings, assign_nodes
    from ebert_control.drives.emulator import CanDriveEmulator

    check_bus_load(settings)
    can_settings = CanSettings.from_settings(settings)
    cfg = settings["can"]
    assignment = assign_nodes(cfg["buses"], cfg["node_id_base"])
    theta0 = robot.theta0("standing") if initial_theta is None else np.asarray(initial_theta, float)
    if cfg["emulator"] == "process":
        from ebert_control.drives import remote
        from ebert_control.drives.pty_bus import SerialCanBus
        from ebert_control.plants import PLANTS

        name = plant if isinstance(plant, str) else next(k for k, v in PLANTS.items() if isinstance(plant, v))
        drives = remote.spawn(robot, settings, name, theta0)
        buses = []
        try:
            buses = [SerialCanBus(port) for port in drives.ports]
            transport = CanOpenMaster(buses, assignment, settings["rate_hz"], cfg["heartbeat_timeout"],
                                      clock=clock, settings=can_settings)
            transport.configure()
            reader = BoardReader(drives.board_port, settings["sensor_board"]["baudrate"])
        except BaseException:
            for bus in buses:
                bus.shutdown()
            drives.close()
            raise
        return Loopback(Bridge(robot, settings, transport, reader, clock, sleep), drives, None, transport)
    if isinstance(plant, str):
        from ebert_control.plants import make_plant

        plant = make_plant(plant, robot)
    tag = uuid.uuid4().hex[:8]           # private channels: parallel fakes never meet
    channels = [f"{b['channel']}-{tag}" for b in cfg["buses"]]
    from ebert_control.drives.loopback_bus import LoopbackBus

    master_buses = [LoopbackBus(channel=c) for c in channels]
    drive_buses = [LoopbackBus(channel=c) for c in channels]
    board_emu = BoardEmulator()
    emulator = CanDriveEmulator(drive_buses, assignment, robot, plant, theta0, 1.0 / settings["rate_hz"],
                                board=board_emu, clock=clock, eds=can_settings.drives.eds)
    transport = CanOpenMaster(master_buses, assignment, settings["rate_hz"], cfg["heartbeat_timeout"],
                              after_send=emulator.poll, clock=clock, settings=can_settings)
    transport.configure()
    reader = BoardReader(board_emu.port, settings["sensor_board"]["baudrate"])
    return Loopback(Bridge(robot, settings, transport, reader, clock, sleep), emulator, board_emu, transport)
