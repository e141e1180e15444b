"""What the bridge expects of its drives, read from bridge.yaml's `drives` section and the
drive's EDS/DCF: shared by the CANopen master (SDO at configure), the EtherCAT master (CoE
SDO in config_func) and the emulated drives. No I/O but reading the EDS.

Every refusal is a DriveError naming the drive, the object and the reason.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from canopen import objectdictionary as cod

from .interface import DriveError

OD_ABORT_CONNECTION = 0x6007
OD_QUICK_STOP_OPTION = 0x605A
OD_IDENTITY = 0x1018
OD_CONSUMER_HEARTBEAT = 0x1016
OD_DEVICE_NAME = 0x1008
OD_INTERPOLATION_PERIOD = 0x60C2
MAX_PDO_BITS = 64                  # classic CAN: 8 data bytes


@dataclass(frozen=True)
class DriveConfig:
    eds: Path
    vendor_id: int
    product_code: int
    revision: int | None
    abort_connection_option: int   # 0x6007: 0 none, 1 fault, 2 disable voltage, 3 quick stop
    quick_stop_option: int         # 0x605A


def resolve_eds(name: str, config_root: str | os.PathLike | None = None) -> Path:
    path = Path(name)
    if path.is_absolute():
        return path
    if config_root is None:
        from ..config import config_dir

        config_root = config_dir()
    return Path(config_root) / path


def from_settings(settings: Any, config_root: str | os.PathLike | None = None) -> DriveConfig:
    """The drive expectations of a validated bridge.yaml (EDS path resolved against config_root)."""
    d = settings.drives
    ident = d.identity
    return DriveConfig(resolve_eds(d.eds, config_root), ident.vendor_id, ident.product_code,
                       ident.revision, d.abort_connection_option, d.quick_stop_option)


_OD_CACHE: dict[tuple[str, float, int | None], cod.ObjectDictionary] = {}


def load_od(path: str | os.PathLike, node_id: int | None, who: str = "drive") -> cod.ObjectDictionary:
    """The object dictionary of an EDS/DCF file ($NODEID resolved for node_id); DriveError if it
    cannot be read or parsed, or lacks what every CiA 301 device has."""
    path = Path(path)
    try:
        key = (str(path.resolve()), path.stat().st_mtime, node_id)
    except OSError as exc:
        raise DriveError(f"{who}: EDS {path}: cannot read: {exc.strerror}") from None
    od = _OD_CACHE.get(key)
    if od is None:
        try:
            od = cod.import_od(str(path), node_id)
        except Exception as exc:  # noqa: BLE001 - configparser, ValueError, KeyError...: any parse failure
            raise DriveError(f"{who}: EDS {path} does not parse: {type(exc).__name__}: {exc}") from None
        for index, what in ((0x1000, "device type"), (OD_IDENTITY, "identity object")):
            if index not in od:
                raise DriveError(f"{who}: EDS {path} has no object 0x{index:04X} ({what})")
        _OD_CACHE[key] = od
    return od


def variable(od: cod.ObjectDictionary, index: int, sub: int, who: str = "drive") -> cod.ODVariable:
    """The OD variable at index:sub (a plain variable at sub 0); DriveError naming it if absent."""
    if index not in od:
        raise DriveError(f"{who}: object 0x{index:04X} is not in the drive's EDS")
    obj = od[index]
    if isinstance(obj, cod.ODVariable):
        if sub != 0:
            raise DriveError(f"{who}: object 0x{index:04X} has no sub-index {sub} in the drive's EDS")
        return obj
    if sub not in obj:
        raise DriveError(f"{who}: object 0x{index:04X} ({obj.name}) has no sub-index {sub} in the drive's EDS")
    return obj[sub]


def check_mapping(od: cod.ObjectDictionary, pdo_name: str, mapping: tuple[int, ...], receive: bool,
                  who: str = "drive") -> None:
    """A PDO mapping the drive can take: every object present and PDO-mappable in the direction,
    each entry's bit length the object's own, at most 64 bits in all."""
    total = 0
    for entry in mapping:
        index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        var = variable(od, index, sub, who)
        name = f"0x{index:04X}:{sub:02X} ({var.name})"
        if not var.pdo_mappable:
            raise DriveError(f"{who}: {pdo_name} maps {name}, which the EDS marks not PDO-mappable")
        if receive and not var.writable:
            raise DriveError(f"{who}: {pdo_name} maps {name}, which is read-only: an RPDO cannot write it")
        if not receive and not var.readable:
            raise DriveError(f"{who}: {pdo_name} maps {name}, which is write-only: a TPDO cannot read it")
        if len(var) != bits:
            raise DriveError(f"{who}: {pdo_name} maps {name} with {bits} bits; the object has {len(var)}")
        total += bits
    if total > MAX_PDO_BITS:
        raise DriveError(f"{who}: {pdo_name} mapping is {total} bits long, more than the {MAX_PDO_BITS} "
                         "of a CAN frame")


def pdo_numbers(od: cod.ObjectDictionary, receive: bool) -> list[int]:
    """The PDO numbers (1-based) whose communication parameter the EDS has."""
    base = 0x1400 if receive else 0x1800
    return [i - base + 1 for i in range(base, base + 512) if i in od]


def interpolation_period(period_s: float) -> tuple[int, int]:
    """0x60C2 (value, index) with value * 10**index s == period_s, value in 1..255."""
    for index in range(0, -7, -1):
        value = period_s / 10.0 ** index
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return int(round(value)), index
    raise ValueError(f"cycle period {period_s} s has no 0x60C2 representation")
