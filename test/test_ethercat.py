"""EtherCAT master against a stand-in at the pysoem API boundary (no EtherCAT hardware here)."""
import struct
import types

import numpy as np
import pytest

from ebert_control.drives import cia402, pdo
from ebert_control.drives.cia402 import DriveStateMachine, State
from ebert_control.drives.ethercat import RXPDO_ENTRIES, TXPDO_ENTRIES, EtherCatMaster
from ebert_control.drives.interface import DriveError
from ebert_control.robot import N_JOINTS

IDENTITY = {"vendor_id": 0x00000EBE, "product_code": 0x00402001}


class StandInSlave:
    """A CoE CiA 402 slave as pysoem exposes it: SII identity, config_func, sdo_read/sdo_write
    on an object store, ESC register access (_fprd/_fpwr), output/input images."""

    def __init__(self, pos, product=IDENTITY["product_code"]):
        self.name = f"ebert-drive-{pos}"
        self.man, self.id = IDENTITY["vendor_id"], product
        self.config_func = None
        self.sdo_writes = []
        self.sm = DriveStateMachine()
        self.sm.initialise()
        self.output = bytes(pdo.ECAT_RX.size)
        self.theta = 0.1 * pos
        self.mode = 0
        self.state, self.al_status = 2, 0
        self.objects = {(cia402.OD_DEVICE_TYPE, 0): struct.pack("<I", cia402.DEVICE_TYPE_SERVO),
                        (0x1018, 1): struct.pack("<I", self.man), (0x1018, 2): struct.pack("<I", product)}
        self.registers = {0x0400: struct.pack("<H", 0x09C2), 0x0420: struct.pack("<H", 1000)}

    def sdo_read(self, index, sub):
        if (index, sub) not in self.objects:
            raise AssertionError(f"unexpected SDO read 0x{index:04X}:{sub}")
        return self.objects[(index, sub)]

    def sdo_write(self, index, sub, data):
        self.sdo_writes.append((index, sub, bytes(data)))
        self.objects[(index, sub)] = bytes(data)
        if index == cia402.OD_MODES_OF_OPERATION:
            self.mode = struct.unpack("<b", data)[0]

    def state_check(self, state, timeout):
        return self.state

    def write_state(self):
        pass

    def _fprd(self, address, size, timeout_us=2000):
        return self.registers[address][:size]

    def _fpwr(self, address, data, timeout_us=2000):
        self.registers[address] = bytes(data)

    def cycle(self):
        cw, target, _v, _t, _m = pdo.ECAT_RX.unpack(self.output)
        self.sm.apply(cw)
        if self.sm.state is State.OPERATION_ENABLED:
            self.theta = pdo.counts_to_rad(target)

    @property
    def input(self):
        return pdo.ECAT_TX.pack(self.sm.statusword(), pdo.rad_to_counts(self.theta), 0, 0, self.mode, 0)


def stand_in_pysoem(n_slaves=N_JOINTS, products=None):
    mod = types.SimpleNamespace(INIT_STATE=1, PREOP_STATE=2, SAFEOP_STATE=4, OP_STATE=8)

    class Master:
        def __init__(self):
            self.slaves = []
            self.expected_wkc = 3 * n_slaves
            self.state = mod.INIT_STATE
            self.drop = 0                      # next cycles whose frame is lost
            self.opened = None

        def open(self, ifname):
            self.opened = ifname

        def config_init(self):
            self.slaves = [StandInSlave(i, *(products[i:i + 1] if products else ())) for i in range(n_slaves)]
            return n_slaves

        def config_map(self):
            for pos, s in enumerate(self.slaves):
                s.config_func(pos)
            return 28 * n_slaves

        def state_check(self, state, timeout):
            return state

        def read_state(self):
            return min(s.state for s in self.slaves)

        def write_state(self):
            for s in self.slaves:
                s.state = self.state

        def send_processdata(self):
            if self.drop == 0:
                for s in self.slaves:
                    s.cycle()

        def receive_processdata(self, timeout):
            if self.drop:
                self.drop -= 1
                return -1
            return self.expected_wkc

        def close(self):
            self.opened = None

    mod.Master = Master
    return mod


def test_configure_maps_pdos_byte_exact_and_sets_csp():
    m = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem())
    m.configure()
    slave = m.master.slaves[3]
    rx_writes = [w for w in slave.sdo_writes if w[0] == 0x1600]
    assert rx_writes[0] == (0x1600, 0, b"\x00")
    assert [w[2] for w in rx_writes[1:-1]] == [struct.pack("<I", e) for e in RXPDO_ENTRIES]
    assert rx_writes[-1] == (0x1600, 0, bytes([len(RXPDO_ENTRIES)]))
    tx_entries = [w[2] for w in slave.sdo_writes if w[0] == 0x1A00][1:-1]
    assert tx_entries == [struct.pack("<I", e) for e in TXPDO_ENTRIES]
    assert (0x1C12, 1, struct.pack("<H", 0x1600)) in slave.sdo_writes
    assert slave.mode == cia402.OperationMode.CSP
    # mapping sizes agree with the process image layouts
    assert sum(e & 0xFF for e in RXPDO_ENTRIES) // 8 == pdo.ECAT_RX.size
    assert sum(e & 0xFF for e in TXPDO_ENTRIES) // 8 == pdo.ECAT_TX.size
    np.testing.assert_allclose(m._feedback.theta[:3], [0.0, 0.1, 0.2], atol=1e-3)


def test_wrong_slave_count_refused():
    with pytest.raises(DriveError, match="found 11 slaves"):
        EtherCatMaster("eth0", N_JOINTS, pysoem_module=stand_in_pysoem(N_JOINTS - 1)).configure()


def test_config_func_sets_abort_connection_quick_stop_and_the_sm_watchdog():
    m = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem(), identity=IDENTITY, sm_watchdog=0.05,
                       abort_connection_option=3, quick_stop_option=2)
    m.configure()
    assert m.master.state != 8                   # the first cycles request OP
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    for slave in m.master.slaves:
        assert (0x6007, 0, struct.pack("<h", 3)) in slave.sdo_writes
        assert (0x605A, 0, struct.pack("<h", 2)) in slave.sdo_writes
        assert slave.registers[0x0420] == struct.pack("<H", 500)     # 50 ms in 100 us units (divider 0x09C2)
    assert m.configured_watchdog_s == [pytest.approx(0.05)] * N_JOINTS
    assert m.master.state == 8


@pytest.mark.parametrize("where", ["SII", "CoE"])
def test_a_slave_with_another_identity_is_refused_before_anything_is_mapped(where):
    mod = stand_in_pysoem(products=[IDENTITY["product_code"]] * 4 + [0x1234] + [IDENTITY["product_code"]] * 7)
    m = EtherCatMaster("eth0", pysoem_module=mod, identity=IDENTITY, joint_names=[f"j{k}" for k in range(N_JOINTS)])
    if where == "CoE":                      # SII as configured, the object dictionary differs
        orig = mod.Master.config_init

        def config_init(self):
            n = orig(self)
            self.slaves[4].man = IDENTITY["vendor_id"]
            self.slaves[4].id = IDENTITY["product_code"]
            return n
        mod.Master.config_init = config_init
    with pytest.raises(DriveError, match=rf"EtherCAT slave 4, j4 'ebert-drive-4': {where}.* identity vendor "
                                         r"0x00000EBE product 0x00001234 does not match"):
        m.configure()
    assert m.master.state != 8                   # never reached OP


class WkcError(Exception):
    """pysoem's: no frame came back with a working counter."""


class SdoError(Exception):
    """pysoem's: the slave answered with an SDO abort."""

    abort_code = 0x06090030


def _flaky(mod, seed: int, abort_at: tuple[int, int] | None = None):
    """Every slave's SDO and register accesses go unanswered 0-3 times (random) before each
    answer; with `abort_at` (slave, index), that object's write is answered with an abort."""
    rng = np.random.default_rng(seed)
    calls = {"unanswered": 0, "aborts": 0}

    def unanswered(slave):
        if slave.misses_left is None:
            slave.misses_left = int(rng.integers(0, 4))
        if slave.misses_left:
            slave.misses_left -= 1
            calls["unanswered"] += 1
            raise WkcError()
        slave.misses_left = None

    class Flaky(StandInSlave):
        misses_left = None

        def sdo_read(self, index, sub):
            unanswered(self)
            return super().sdo_read(index, sub)

        def sdo_write(self, index, sub, data):
            unanswered(self)
            if abort_at == (self.pos, index):
                calls["aborts"] += 1
                raise SdoError()
            super().sdo_write(index, sub, data)

        def _fprd(self, address, size, timeout_us=2000):
            assert timeout_us >= 20_000
            unanswered(self)
            return super()._fprd(address, size)

        def _fpwr(self, address, data, timeout_us=2000):
            assert timeout_us >= 20_000
            unanswered(self)
            super()._fpwr(address, data)

    orig = mod.Master.config_init

    def config_init(self):
        n = orig(self)
        self.slaves = [Flaky(k) for k in range(n)]
        for k, sl in enumerate(self.slaves):
            sl.pos = k
        return n
    mod.Master.config_init = config_init
    return calls


@pytest.mark.parametrize("seed", range(20))
def test_configuration_repeats_unanswered_accesses_and_ends_as_without_them(seed):
    """Invariant: accesses that go unanswered a few times are repeated until answered, and
    the configuration written is what it is without them."""
    clean = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem(), identity=IDENTITY)
    clean.configure()
    mod = stand_in_pysoem()
    calls = _flaky(mod, seed)
    m = EtherCatMaster("eth0", pysoem_module=mod, identity=IDENTITY)
    m.configure()
    assert m.config_repeats == calls["unanswered"] > 0
    for a, b in zip(clean.master.slaves, m.master.slaves, strict=True):
        assert a.sdo_writes == b.sdo_writes and a.registers == b.registers
    assert m.configured_watchdog_s == clean.configured_watchdog_s


def test_a_slave_that_never_answers_stops_the_configuration_after_one_more_start():
    mod = stand_in_pysoem()
    _flaky(mod, 0)
    orig = mod.Master.config_init

    def config_init(self):
        n = orig(self)
        def silent(*_a, **_k):
            raise WkcError()
        self.slaves[6].sdo_read = silent
        return n
    mod.Master.config_init = config_init
    m = EtherCatMaster("eth0", pysoem_module=mod, identity=IDENTITY, joint_names=[f"j{k}" for k in range(N_JOINTS)])
    who = r"EtherCAT slave 6, j6 'ebert-drive-6': SDO read 0x1000:0 failed: no answer for 0\.5 s"
    with pytest.raises(DriveError, match=rf"^{who} \(started again after: {who}\)$"):
        m.configure()
    assert m.config_restarts == 1


def test_an_sdo_abort_is_not_repeated_and_stops_the_configuration_naming_it():
    mod = stand_in_pysoem()
    calls = _flaky(mod, 0, abort_at=(6, 0x605A))
    m = EtherCatMaster("eth0", pysoem_module=mod, identity=IDENTITY, joint_names=[f"j{k}" for k in range(N_JOINTS)])
    with pytest.raises(DriveError, match=r"^EtherCAT slave 6, j6 'ebert-drive-6': SDO write 0x605A:0 failed: "
                                         r"abort 0x06090030$"):
        m.configure()
    assert calls["aborts"] == 1 and m.config_restarts == 0


def test_cyclic_enable_and_position_exchange():
    m = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem())
    m.configure()
    targets = np.full(N_JOINTS, 0.25)
    for _ in range(6):
        cw = np.array([cia402.controlword_towards(s, State.OPERATION_ENABLED) for s in m.states()])
        fb = m.exchange(targets, cw)
    assert all(s is State.OPERATION_ENABLED for s in m.states())
    assert fb.fresh.all()
    np.testing.assert_allclose(fb.theta, 0.25, atol=1e-3)
    assert m.master.slaves[0].output[2:6] == struct.pack("<i", pdo.rad_to_counts(0.25))


def test_working_counter_misses():
    m = EtherCatMaster("eth0", wkc_misses=3, pysoem_module=stand_in_pysoem())
    m.configure()
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))                      # first frame out
    m.master.drop = 2
    for _ in range(2):
        fb = m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
        assert not fb.fresh.any() and fb.lost_frames == N_JOINTS
    fb = m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))                 # frame back: counter reset
    assert fb.fresh.all()
    m.master.drop = 5
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    with pytest.raises(DriveError, match=r"no frame returned for 3 cycles .*; every slave reports OP"):
        m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))
    fb = m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS))                 # reported once, not every cycle
    assert fb.lost_frames == N_JOINTS


@pytest.mark.parametrize("order", ["identity", "permuted"])
def test_process_images_equal_the_scalar_codec_over_random_values(order):
    """The cycle builds and decodes all twelve images at once (numpy records): byte for byte
    what drives/pdo.py packs and unpacks, for any slave-to-joint order (seeded, 500 cycles)."""
    rng = np.random.default_rng(7)
    joints = list(range(N_JOINTS)) if order == "identity" else list(rng.permutation(N_JOINTS))
    m = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem(), slave_joints=joints)
    m.master = types.SimpleNamespace(slaves=[types.SimpleNamespace(output=b"", input=b"", name=f"s{k}")
                                             for k in range(N_JOINTS)], send_processdata=lambda: None)
    words = [int(cia402.STATUS_BITS[s]) | 0x0200 for s in cia402.STATUS_BITS]
    for _ in range(500):
        targets = rng.uniform(-3.0, 3.0, N_JOINTS)
        cws = rng.choice([0, 6, 7, 15, 2, 128], N_JOINTS)
        m._send(targets, cws)
        for pos, slave in enumerate(m.master.slaves):
            j = joints[pos]
            assert slave.output == pdo.pack_ecat_rx(int(cws[j]), targets[j], 0.0, 0.0, int(cia402.OperationMode.CSP))
        raw = [(int(rng.choice(words)), int(rng.integers(-2**31, 2**31)), int(rng.integers(-2**31, 2**31)),
                int(rng.integers(-2**15, 2**15)), 8, int(rng.integers(0, 2**16))) for _ in range(N_JOINTS)]
        for slave, r in zip(m.master.slaves, raw, strict=True):
            slave.input = pdo.ECAT_TX.pack(*r)
        m._read_inputs()
        fb = m._feedback
        for pos, r in enumerate(raw):
            j = joints[pos]
            sw, theta, vel, tq, _mode, err = pdo.unpack_ecat_tx(pdo.ECAT_TX.pack(*r))
            assert (fb.theta[j], fb.thetad[j], fb.torque[j]) == pytest.approx((theta, vel, tq), rel=1e-12)
            assert (fb.statusword[j], fb.error_code[j]) == (sw, err)
            assert m.states()[j] is cia402.decode_statusword(sw)
