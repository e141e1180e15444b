"""The project's CANopen master against a CANopen stack nobody here wrote: `canopen`'s
LocalNode (its SDO server, NMT slave and heartbeat producer) on python-can's virtual bus,
with the shipped EDS as its object dictionary. The LocalNode runs on its own notifier
thread, as an independent device would.

A LocalNode has no application behind its object dictionary: the few lines marked GLUE
below stand in for one (0x6061 follows 0x6060; on SYNC the node sends TPDO1 from its own
0x1A00 mapping, which the master wrote; an RPDO1 lands in the mapped object).
"""
import struct
import time
import uuid

import can
import canopen
import numpy as np
import pytest
from waiting import EVENT, wait_for

from ebert_control import config
from ebert_control.drives import canopen as master_mod
from ebert_control.drives import drive_config, pdo
from ebert_control.drives.canopen import CanOpenMaster, CanSettings
from ebert_control.drives.interface import DriveError
from ebert_control.robot import N_JOINTS

NODE = 1           # joint 0, fr_shoulder


@pytest.fixture
def settings():
    return CanSettings.from_settings(config.load("bridge"))


def make_od(settings, edit=None):
    od = canopen.objectdictionary.import_od(str(settings.drives.eds), NODE)
    if edit is not None:
        edit(od)
    return od


class Rig:
    def __init__(self, settings, od):
        self.channel = f"interop-{uuid.uuid4().hex[:8]}"
        self.net = canopen.Network()
        self.net.connect(interface="virtual", channel=self.channel)
        self.node = self.net.create_node(NODE, od)
        self.frames: list[tuple[float, int, bytes]] = []
        self.net.subscribe(master_mod.HEARTBEAT + settings.master_node_id,
                           lambda can_id, data, ts: self.frames.append((time.monotonic(), can_id, bytes(data))))
        # ---- GLUE: the drive application a LocalNode does not have ----------------------
        self.node.add_write_callback(self._on_write)
        self.node.data_store.setdefault(0x6041, {})[0] = struct.pack("<H", 0x0250)   # switch on disabled
        self.net.subscribe(master_mod.SYNC, self._on_sync)
        self.net.subscribe(master_mod.RPDO1 + NODE, self._on_rpdo1)
        # ---- end of GLUE -------------------------------------------------------------------
        self.master_bus = can.Bus(interface="virtual", channel=self.channel)
        self.master = CanOpenMaster([self.master_bus], [(0, NODE, 0)], heartbeat_timeout=0.3,
                                    feedback_timeout=0.2, settings=settings)

    # GLUE: 0x6061 (display) follows 0x6060 (modes of operation)
    def _on_write(self, index, subindex, od, data):
        if index == 0x6060:
            self.node.data_store.setdefault(0x6061, {})[0] = bytes(data)

    # GLUE: on SYNC, send TPDO1 as the node's own 0x1800/0x1A00 now say (written by the master)
    def _on_sync(self, can_id, data, timestamp):
        cob = int.from_bytes(self.node.get_data(0x1800, 1), "little")
        if cob & pdo.COB_ID_INVALID or self.node.nmt.state != "OPERATIONAL":
            return
        payload = b""
        for k in range(self.node.get_data(0x1A00, 0)[0]):
            entry = int.from_bytes(self.node.get_data(0x1A00, k + 1), "little")
            payload += self.node.get_data(entry >> 16, (entry >> 8) & 0xFF)[:(entry & 0xFF) // 8]
        self.net.send_message(cob & 0x7FF, payload)

    # GLUE: an RPDO1 writes its mapped object (0x1600 as the master wrote it)
    def _on_rpdo1(self, can_id, data, timestamp):
        entry = int.from_bytes(self.node.get_data(0x1600, 1), "little")
        self.node.data_store.setdefault(entry >> 16, {})[(entry >> 8) & 0xFF] = bytes(data[:(entry & 0xFF) // 8])

    def read(self, index, sub=0):
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def close(self):
        self.master.close()
        self.net.disconnect()


@pytest.fixture
def rig(settings):
    r = Rig(settings, make_od(settings))
    yield r
    r.close()


def test_configure_rewrites_the_vendor_default_map_and_reads_back_as_intended(rig, settings):
    # the vendor's defaults (the shipped EDS) are not the bridge's map
    assert rig.read(0x1A00, 1) >> 16 == 0x6041 and rig.read(0x1802, 1) & pdo.COB_ID_INVALID == 0
    rig.master.configure()
    for plan in pdo.CAN_PDOS:
        assert rig.read(plan.map_index, 0) == len(plan.mapping), plan.name
        assert tuple(rig.read(plan.map_index, k + 1) for k in range(len(plan.mapping))) == plan.mapping
        assert rig.read(plan.comm_index, 1) == plan.cob_base + NODE, plan.name       # valid, its COB-ID
        assert rig.read(plan.comm_index, 2) == plan.transmission_type, plan.name
    assert rig.read(0x1400, 2) == 1 and rig.read(0x1800, 2) == 1                    # SYNC 1
    assert rig.read(0x1801, 5) == pdo.STATUS_EVENT_TIMER_MS
    for comm in (0x1402, 0x1403, 0x1802, 0x1803):                                   # the rest disabled
        assert rig.read(comm, 1) & pdo.COB_ID_INVALID, hex(comm)
    assert rig.read(0x1017) == settings.heartbeat_producer_ms
    assert rig.read(0x1016, 1) == (settings.master_node_id << 16) | settings.consumer_heartbeat_ms
    assert rig.read(0x6007) == settings.drives.abort_connection_option == 3
    assert rig.read(0x605A) == settings.drives.quick_stop_option == 2
    assert rig.read(0x6060) == 8
    assert (rig.read(0x60C2, 1), struct.unpack("b", rig.node.get_data(0x60C2, 2))[0]) == (1, -3)
    # 0x1008 is a 39-character string: the segmented SDO upload
    assert rig.master.slots[0].device_name == "eBert SEA servo (CiA 402 example drive)"
    assert rig.node.nmt.state == "OPERATIONAL"


def test_cyclic_exchange_with_the_map_the_master_wrote(rig):
    rig.master.configure()
    rig.node.data_store.setdefault(0x6064, {})[0] = struct.pack("<i", 2608)        # 1 rad
    rig.node.data_store.setdefault(0x606C, {})[0] = struct.pack("<i", -250000)     # -0.25 rad/s
    targets = np.zeros(N_JOINTS)
    targets[0] = -0.5
    fb = rig.master.exchange(targets, np.zeros(N_JOINTS, dtype=np.int64))
    assert fb.fresh[0] and fb.theta[0] == pytest.approx(1.0, abs=1e-3) and fb.thetad[0] == pytest.approx(-0.25)
    assert struct.unpack("<i", rig.node.get_data(0x607A, 0))[0] == pdo.rad_to_counts(-0.5)


def test_nmt_and_heartbeat_both_ways(rig, settings):
    rig.master.configure()
    master_hb = master_mod.HEARTBEAT + settings.master_node_id
    t0 = time.monotonic()
    slot = rig.master.slots[0]

    def beats():
        return [f for f in rig.frames if f[1] == master_hb]

    def cycle():                                        # the bridge cycling (slowly)
        rig.master.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
        time.sleep(0.001)

    # the master's heartbeat goes out periodically while it cycles, saying operational
    wait_for(lambda: len(beats()) >= 3, EVENT, "three master heartbeats", step=cycle, observe=lambda: beats()[-3:])
    assert all(data == b"\x05" for _, _, data in beats())                   # operational
    # the drive's heartbeat (0x1017 as written) reaches the master with its NMT state
    wait_for(lambda: slot.last_heartbeat is not None and slot.last_heartbeat > t0, EVENT,
             "a drive heartbeat received while cycling", step=cycle, observe=lambda: slot.last_heartbeat)
    assert rig.master.faults() == []
    assert slot.nmt_state == master_mod.HB_OPERATIONAL
    # a drive that leaves operational is reported by its heartbeat
    rig.node.nmt.state = "PRE-OPERATIONAL"
    seen = []
    wait_for(lambda: (rig.master.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64)),
                      seen.extend(rig.master.faults()), any("NMT state pre-operational" in f for f in seen))[-1],
             EVENT, "the master to report the pre-operational heartbeat", observe=lambda: seen[-5:], interval=0.002)
    # a silent drive: heartbeat lost
    rig.node.nmt.stop_heartbeat()
    seen.clear()
    wait_for(lambda: (rig.master.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64)),
                      seen.extend(rig.master.faults()), any("heartbeat lost" in f for f in seen))[-1],
             EVENT, "the master to report the lost heartbeat", observe=lambda: seen[-5:], interval=0.002)
    assert any(f.startswith("drive fr_shoulder (node 1): heartbeat lost") for f in seen), seen
    rig.master.close()
    wait_for(lambda: rig.node.nmt.state == "PRE-OPERATIONAL", EVENT, "NMT pre-operational after close",
             observe=lambda: rig.node.nmt.state)


def _refused(settings, edit, *expected):
    r = Rig(settings, make_od(settings, edit))
    try:
        with pytest.raises(DriveError) as exc:
            r.master.configure()
        text = str(exc.value)
        for part in ("drive fr_shoulder (node 1)",) + expected:
            assert part in text, text
        assert r.node.nmt.state != "OPERATIONAL"          # never started half-configured
        return text
    finally:
        r.close()


def test_sdo_abort_no_object_is_named(settings):
    # the device lacks an object its EDS promises
    _refused(settings, lambda od: od.__delitem__(0x60C2), "0x60C2:01", "0x06020000", "Object does not exist")


def test_sdo_abort_wrong_length_is_named(settings):
    def edit(od):
        od[0x6007].data_type = canopen.objectdictionary.INTEGER32      # the firmware's idea of it
    _refused(settings, edit, "0x6007:00", "0x06070010", "length")


def test_sdo_abort_read_only_is_named(settings):
    def edit(od):
        od[0x605A].access_type = "ro"
    _refused(settings, edit, "0x605A:00", "0x06010002", "read only")


def test_identity_mismatch_is_refused_and_named(settings):
    def edit(od):
        od[0x1018][2].default = 0x00000999
    text = _refused(settings, edit, "identity mismatch", "product code", "0x1018:02", "0x00000999", "0x00000402")
    assert "write" not in text


def test_sdo_timeout_is_refused(settings):
    """A silent node: configure() gives up after the SDO timeout, named. Its time follows the
    timeout: at least the timeout, and shorter than with a timeout 20 times as long measured
    here (a load that slows one run does not make it wrong)."""
    def refused(timeout):
        bus = can.Bus(interface="virtual", channel=f"silent-{uuid.uuid4().hex[:8]}")
        m = CanOpenMaster([bus], [(0, NODE, 0)], settings=CanSettings(settings.drives, sdo_timeout=timeout))
        t0 = time.monotonic()
        try:
            with pytest.raises(DriveError) as exc:
                m.configure()
            return time.monotonic() - t0, str(exc.value)
        finally:
            m.close()

    fast, text = refused(0.05)
    assert "drive fr_shoulder (node 1)" in text and "0x1000:00" in text and "timeout 0.05 s" in text, text
    slow, text = refused(1.0)
    assert "timeout 1 s" in text or "timeout 1.0 s" in text, text
    assert 0.05 <= fast < slow and slow >= 1.0, (fast, slow)


@pytest.mark.parametrize("body,expected", [
    ("[FileInfo\nnot an eds", "does not parse"),
    ("[FileInfo]\nFileName=x.eds\n[DeviceInfo]\nVendorName=x\n", "has no object 0x1000"),
])
def test_a_broken_eds_is_refused_before_any_frame(tmp_path, settings, body, expected):
    eds = tmp_path / "broken.eds"
    eds.write_text(body)
    channel = f"eds-{uuid.uuid4().hex[:8]}"
    bus = can.Bus(interface="virtual", channel=channel)
    probe = can.Bus(interface="virtual", channel=channel)
    cfg = CanSettings(drive_config.DriveConfig(eds, 0, 0, None, 3, 2))
    m = CanOpenMaster([bus], [(0, NODE, 0)], settings=cfg)
    with pytest.raises(DriveError) as exc:
        m.configure()
    assert str(eds) in str(exc.value) and expected in str(exc.value) and "node 1" in str(exc.value)
    assert probe.recv(timeout=0.05) is None                     # nothing was sent
    m.close()
    probe.shutdown()


def test_a_mapping_longer_than_64_bits_and_a_missing_object_are_refused(settings):
    od = make_od(settings)
    with pytest.raises(DriveError, match=r"TPDO1 mapping is 80 bits long, more than the 64"):
        drive_config.check_mapping(od, "TPDO1", (0x60640020, 0x606C0020, 0x60770010), False, "drive x")
    with pytest.raises(DriveError, match=r"0x606C:00 \(Velocity actual value\) with 16 bits; the object has 32"):
        drive_config.check_mapping(od, "TPDO1", (0x60640020, 0x606C0010), False, "drive x")
    with pytest.raises(DriveError, match=r"object 0x6099 is not in the drive's EDS"):
        drive_config.check_mapping(od, "RPDO1", (0x60990020,), True, "drive x")
    with pytest.raises(DriveError, match=r"read-only: an RPDO cannot write it"):
        drive_config.check_mapping(od, "RPDO1", (0x60640020,), True, "drive x")


def test_configure_refuses_an_eds_without_the_objects_the_map_needs(tmp_path, settings):
    # the master's own EDS lacks 0x6077: refused at configure, naming drive, object and reason
    text = settings.drives.eds.read_text()
    start = text.index("[6077]")
    end = text.index("[607A]")
    eds = tmp_path / "no_torque.eds"
    eds.write_text(text[:start] + text[end:])
    r = Rig(settings, make_od(settings))
    r.master.settings = CanSettings(drive_config.DriveConfig(eds, settings.drives.vendor_id,
                                                             settings.drives.product_code, None, 3, 2))
    try:
        with pytest.raises(DriveError, match=r"drive fr_shoulder \(node 1\): object 0x6077 is not in the drive's EDS"):
            r.master.configure()
    finally:
        r.close()
