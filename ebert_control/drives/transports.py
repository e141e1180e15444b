"""The transport table: bridge.yaml's `transport` name -> a DriveInterface class.

Filled from the entry points of group `ebert_control.transports` (importlib.metadata), as
python-can finds its bus backends and ros2_control its hardware components: ebert_control
registers `can` (CanOpenMaster) and `ethercat` (EtherCatMaster); ebert_emulation registers
`loopback` (emulated drives behind a CanOpenMaster). Each class builds itself with
`from_settings(settings, robot, **options)`.
"""
from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any

from ..schema import ConfigError
from .interface import DriveError, DriveInterface

if TYPE_CHECKING:
    from ..boards.serial_link import BoardReader

GROUP = "ebert_control.transports"


def installed() -> dict[str, EntryPoint]:
    """The transports the installed packages provide, by name."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def transport_class(name: str, source: str = "bridge.yaml") -> type[DriveInterface]:
    """The class registered as `name`; a ConfigError on key `transport` naming the installed ones."""
    table = installed()
    if name not in table:
        have = ", ".join(sorted(table)) or "none"
        raise ConfigError(source, "transport", f"{name!r}: no installed package provides this transport "
                                               f"(installed: {have})")
    cls = table[name].load()
    if not (isinstance(cls, type) and issubclass(cls, DriveInterface)):
        raise ConfigError(source, "transport", f"{name!r}: {table[name].value} is not a DriveInterface")
    return cls


def open_transport(name: str, settings: Any, robot: object = None, source: str = "bridge.yaml",
                   **options: object) -> DriveInterface:
    """The transport `name` built from `settings` and configured (the drives found, checked and
    left disabled); closed again when configuring fails."""
    transport = transport_class(name, source).from_settings(settings, robot, **options)
    try:
        transport.configure()
    except BaseException:
        try:
            transport.close()                # no drive was enabled: just let the buses go
        except (DriveError, OSError):
            pass
        raise
    return transport


def open_board(settings: Any, transport: DriveInterface) -> BoardReader:
    """The sensor board's reader: at the transport's board port (an emulated board), else at
    bridge.yaml's sensor_board.port."""
    from ..boards.serial_link import BoardReader

    board = settings.sensor_board
    return BoardReader(transport.board_port or board.port, board.baudrate)
