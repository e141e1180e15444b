"""Byte-exact PDO layouts, unit scaling, and the CAN bus-load budget."""
import math
from pathlib import Path

import numpy as np
import pytest

from ebert_control import config
from ebert_control.drives import pdo
from ebert_control.drives.canopen import check_bus_load
from ebert_control.schema import ConfigError


def test_rpdo1_target_position_bytes():
    # 1 rad = 16384 / 2 pi = 2607.59 -> 2608 counts = 0x00000A30, little endian
    assert pdo.pack_rpdo1(1.0) == bytes([0x30, 0x0A, 0x00, 0x00])
    assert pdo.pack_rpdo1(-1.0) == bytes([0xD0, 0xF5, 0xFF, 0xFF])
    assert pdo.unpack_rpdo1(pdo.pack_rpdo1(0.4)) == pytest.approx(0.4, abs=0.5 / pdo.COUNTS_PER_RAD)


def test_rpdo2_controlword_and_mode_bytes():
    assert pdo.pack_rpdo2(0x000F, 8) == bytes([0x0F, 0x00, 0x08])
    assert pdo.unpack_rpdo2(bytes([0x86, 0x00, 0x08])) == (0x0086, 8)


def test_tpdo1_layout():
    # position 16384 counts (2 pi rad), velocity -1.5 rad/s = -1500000 urad/s (int32, as 0x606C is)
    data = pdo.pack_tpdo1(2 * math.pi, -1.5)
    assert data == bytes([0x00, 0x40, 0x00, 0x00]) + (-1500000).to_bytes(4, "little", signed=True)
    theta, vel = pdo.unpack_tpdo1(data)
    assert theta == pytest.approx(2 * math.pi) and vel == pytest.approx(-1.5)
    assert len(data) == 8


def test_tpdo1_velocity_saturates_instead_of_wrapping():
    _, vel = pdo.unpack_tpdo1(pdo.pack_tpdo1(0.0, 1e4))
    assert vel == pytest.approx((2 ** 31 - 1) * 1e-6)


def test_tpdo2_layout():
    # statusword, modes display, error code, torque 1.5 N m = 500 per mille of the 3 N m rating
    assert pdo.pack_tpdo2(0x0237, 8, 0x2310, 1.5) == bytes([0x37, 0x02, 0x08, 0x10, 0x23, 0xF4, 0x01])
    assert pdo.unpack_tpdo2(pdo.pack_tpdo2(0x0237, 8, 0, -1e3))[3] == pytest.approx(-32.768 * 3.0)


def test_mapping_entries_match_layouts():
    # index << 16 | subindex << 8 | bits; the byte sizes add up to the struct sizes
    for plan, layout in zip(pdo.CAN_PDOS, (pdo.RPDO1, pdo.RPDO2, pdo.TPDO1, pdo.TPDO2), strict=True):
        assert plan.bits // 8 == layout.size <= 8
    assert [e >> 16 for e in pdo.TPDO1_MAPPING] == [0x6064, 0x606C]
    assert [e >> 16 for e in pdo.TPDO2_MAPPING] == [0x6041, 0x6061, 0x603F, 0x6077]


def test_the_map_fits_the_shipped_eds():
    from ebert_control.drives import drive_config

    od = drive_config.load_od(drive_config.from_settings(config.load("bridge")).eds, 1)
    for plan in pdo.CAN_PDOS:
        drive_config.check_mapping(od, plan.name, plan.mapping, plan.receive)


def test_ethercat_process_image():
    rx = pdo.pack_ecat_rx(0x000F, 1.0, 0.5, 0.3, 8)
    assert len(rx) == 13
    assert rx == bytes([0x0F, 0x00, 0x30, 0x0A, 0, 0, 0x20, 0xA1, 0x07, 0x00, 0x64, 0x00, 0x08])
    tx = pdo.ECAT_TX.pack(0x0237, 2608, -500000, -100, 8, 0)
    sw, theta, vel, tq, mode, err = pdo.unpack_ecat_tx(tx)
    assert (sw, mode, err) == (0x0237, 8, 0) and len(tx) == 15
    assert theta == pytest.approx(1.0, abs=1e-3) and vel == pytest.approx(-0.5) and tq == pytest.approx(-0.3)


def test_frame_bits():
    assert pdo.can_frame_bits(0) == 55            # SYNC: 47 + 8 worst-case stuff bits
    assert pdo.can_frame_bits(8) == 135
    with pytest.raises(ValueError):
        pdo.can_frame_bits(9)


def test_one_bus_per_leg_fits_and_one_bus_for_all_is_refused():
    settings = config.load("bridge")
    loads = check_bus_load(settings)
    assert len(loads) == 4
    for load in loads:
        # SYNC + 3 x (RPDO1 95 bits + TPDO1 135 bits), TPDO2 (125 bits) every 10 ms, the drives'
        # heartbeats at 10 Hz and the master's at 100 Hz (65 bits), per millisecond at 1 Mbit/s: 79.1 %
        assert load.load == pytest.approx((55 + 3 * (95 + 135) + 3 * 125 * 0.1 + (3 * 0.01 + 0.1) * 65) / 1000,
                                          rel=1e-3)
        assert load.load < 0.8
    settings = config.with_values(settings, {"can.buses": [{"channel": "can0", "legs": ["fr", "fl", "hr", "hl"]}]})
    with pytest.raises(ConfigError) as exc:
        check_bus_load(settings)
    assert "can.buses[0]" in str(exc.value) and "above the 80% limit" in str(exc.value)
    # CAN FD's fast data phase shortens the same frames
    classic = loads[0].load
    settings = config.with_values(config.load("bridge"), {"can.fd": True})
    assert all(ld.load < classic for ld in check_bus_load(settings))


# the CiA 402 objects and CoE mapping entries of each process image, stated here
MAPPINGS = {
    "RPDO1": (0x607A0020,),
    "RPDO2": (0x60400010, 0x60600008),
    "TPDO1": (0x60640020, 0x606C0020),
    "TPDO2": (0x60410010, 0x60610008, 0x603F0010, 0x60770010),
    "RxPDO": (0x60400010, 0x607A0020, 0x60FF0020, 0x60710010, 0x60600008),
    "TxPDO": (0x60410010, 0x60640020, 0x606C0020, 0x60770010, 0x60610008, 0x603F0010),
}


def test_each_process_image_table_gives_its_mapping_struct_and_dtype():
    from ebert_control.drives import ethercat

    assert {i.name: i.mapping for i in pdo.PROCESS_IMAGES} == MAPPINGS
    for image in pdo.PROCESS_IMAGES:
        assert image.size == sum(m & 0xFF for m in MAPPINGS[image.name]) // 8
        assert image.dtype.itemsize == image.struct.size == image.size
    assert [p.mapping for p in pdo.CAN_PDOS] == [MAPPINGS[n] for n in ("RPDO1", "RPDO2", "TPDO1", "TPDO2")]
    assert ethercat.RXPDO_ENTRIES == MAPPINGS["RxPDO"] and ethercat.TXPDO_ENTRIES == MAPPINGS["TxPDO"]


def test_the_hot_paths_record_dtype_and_the_struct_agree_over_random_images():
    """The EtherCAT master reads and writes images through the record dtype; the emulators and
    the CAN master through the struct: both from one table, the same bytes."""
    rng = np.random.default_rng(5)
    for image in (pdo.ECAT_RX_IMAGE, pdo.ECAT_TX_IMAGE, pdo.TPDO2_IMAGE):
        for _ in range(200):
            values = []
            for e in image.entries:
                info = np.iinfo(np.dtype(pdo._NUMPY[e.code]))
                values.append(int(rng.integers(info.min, info.max, endpoint=True)))
            packed = image.struct.pack(*values)
            rec = np.frombuffer(packed, dtype=image.dtype)[0]
            assert [int(rec[e.name]) for e in image.entries] == values
            out = np.zeros(1, dtype=image.dtype)
            for e, v in zip(image.entries, values, strict=True):
                out[e.name] = v
            assert out.tobytes() == packed


def test_the_docs_tables_are_the_generators_output():
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    proc = subprocess.run([sys.executable, str(root / "tools" / "pdo_tables.py"), "--check"], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
