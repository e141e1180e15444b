"""Every refusal and fault branch of the bridge, the controller, the CANopen and EtherCAT
masters and the command limiter that no other test reaches, one test each: the outcome
(refused or the safe state, with the drives' own states read from the emulated drives, the
CiA 402 state machines behind the in-memory transport or the stand-in slaves) and the
message naming the cause.

Expected values come from outside the code under test: the position limits from
config/bridge.yaml read here, the joint names from the robot description, the CiA 402
states and statuswords as the standard has them."""
import re
import struct
from pathlib import Path
from types import SimpleNamespace

import can
import numpy as np
import pytest
import yaml
from test_bridge_events import FakeBoard, FakeDrives
from test_bridge_loopback import StepClock, run, run_until
from test_ethercat import stand_in_pysoem

from ebert_control import config
from ebert_control.bridge.core import Bridge, BridgeState
from ebert_control.bridge.safety import CommandLimiter
from ebert_control.control.controller import Controller, Params
from ebert_control.control.laws import SwitchState
from ebert_control.drives import pdo
from ebert_control.drives.cia402 import State
from ebert_control.drives.ethercat import EtherCatMaster
from ebert_control.drives.interface import DriveError
from ebert_control.robot import N_JOINTS
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant

REPO = Path(__file__).resolve().parent.parent
LIMITS = yaml.safe_load((REPO / "config" / "bridge.yaml").read_text())["safety"]["position_limits"]
# CiA 402: the states in which a drive's power stage is off
OFF = {State.SWITCH_ON_DISABLED, State.NOT_READY_TO_SWITCH_ON, State.FAULT}


# ---- rigs ----------------------------------------------------------------------------------------

def loopback(robot, initial_theta=None):
    clock = StepClock()
    lb = make_loopback(robot, config.load("bridge"), RigidPlant(), initial_theta=initial_theta, clock=clock,
                       sleep=clock.advance)
    lb.clock = clock
    return lb


@pytest.fixture
def rig(robot):
    lb = loopback(robot)
    yield lb
    lb.close()


def own_states(lb):
    """What the emulated drives themselves are in (not the master's decoding of their words)."""
    return lb.emulator.drive_states()


def ready(lb):
    run_until(lb, lambda: lb.bridge.sensors.have_sample and lb.bridge.sensors.link_valid
              and all(s is State.SWITCH_ON_DISABLED for s in own_states(lb)),
              "a valid sensor-board sample and every drive switch on disabled")


def active(lb, robot):
    ready(lb)
    ok, why = lb.bridge.request_enable()
    assert ok, why
    theta0 = robot.theta0("standing")
    run_until(lb, lambda: lb.bridge.state is not BridgeState.ENABLING, "the bridge to leave ENABLING",
              command=lambda k: theta0)
    assert lb.bridge.state is BridgeState.ACTIVE, lb.bridge.cause


def at_rest(lb, robot):
    """Cycles until the bridge is DISABLED or ERROR, commands flowing; then the drives' own states."""
    theta0 = robot.theta0("standing")
    run_until(lb, lambda: lb.bridge.state in (BridgeState.DISABLED, BridgeState.ERROR),
              "the bridge at rest", command=lambda k: theta0)
    return own_states(lb)


class Memory:
    """The bridge on CiA 402 state machines behind an in-memory transport (test_bridge_events):
    a drive's state is set between cycles, where the bridge has not seen it yet."""

    def __init__(self, robot):
        theta0 = robot.theta0("standing")
        self.clock = SimpleNamespace(t=100.0)
        self.drives = FakeDrives(theta0)
        self.board = FakeBoard(theta0)
        self.bridge = Bridge(robot, config.load("bridge"), self.drives, self.board, clock=lambda: self.clock.t,
                             sleep=lambda dt: None)
        self.drives.bridge = self.bridge

    def run(self, n=1):
        for _ in range(n):
            self.clock.t += 0.001
            self.bridge.cycle()


# ---- bridge/core.py: enabling refused ------------------------------------------------------------

def test_enable_is_refused_with_a_motor_outside_its_position_limits_and_nothing_powers(robot):
    theta = robot.theta0("standing").copy()
    hip = robot.joint_names.index("fr_hip")
    theta[hip] = LIMITS["hip"][1] + 0.05                     # above config/bridge.yaml's upper hip limit
    lb = loopback(robot, initial_theta=theta)
    try:
        ready(lb)
        ok, why = lb.bridge.request_enable()
        assert not ok and why == "motor positions outside the joint position limits", why
        run(lb, 200)
        assert lb.bridge.state is BridgeState.DISABLED
        assert all(s is State.SWITCH_ON_DISABLED for s in own_states(lb)), own_states(lb)
    finally:
        lb.close()


def test_enable_is_refused_while_a_drive_is_powered_that_the_bridge_has_not_seen_yet(robot):
    m = Memory(robot)
    m.run(5)
    assert m.bridge.enable_refusal() is None      # nothing else in the way
    knee = robot.joint_names.index("hl_knee")
    m.drives.sms[knee].state = State.SWITCHED_ON                            # a second master switched it on
    ok, why = m.bridge.request_enable()
    assert not ok and why == "drives not disabled: hl_knee (switched on)", why
    m.run(30)                                                               # told to disable voltage
    assert m.bridge.state is BridgeState.DISABLED and all(s in OFF for s in m.drives.states())


def test_enable_is_refused_until_the_fault_reset_has_ended(robot):
    m = Memory(robot)
    m.run(5)
    j = robot.joint_names.index("fl_hip")
    m.drives.sms[j].fault()
    m.run(2)
    ok, why = m.bridge.request_enable()
    assert not ok and why.startswith("drive in fault: fl_hip (fault"), why
    assert m.bridge.reset_faults()[0]
    # the reset's words are low, high (the rising edge: the drive leaves FAULT), low
    m.run(2)
    assert m.drives.sms[j].state is State.SWITCH_ON_DISABLED
    ok, why = m.bridge.request_enable()
    assert not ok and why == "fault reset in progress", why
    assert m.bridge.state is BridgeState.DISABLED
    m.run(1)
    ok, why = m.bridge.request_enable()                                     # the reset has ended
    assert ok, why


def test_enabling_that_does_not_complete_within_a_second_ends_in_the_safe_state_naming_the_drive(rig, robot):
    knee = robot.joint_names.index("fr_knee")
    ready(rig)
    rig.emulator.ignore_controlwords(knee)                 # stays switch on disabled: on the path, not moving
    ok, why = rig.bridge.request_enable()
    assert ok, why
    theta0 = robot.theta0("standing")
    run(rig, 1100, lambda k: theta0)                        # 1.1 s of the bridge's step clock
    assert rig.bridge.state is not BridgeState.ENABLING, rig.bridge.cause
    assert rig.bridge.cause == "enable timed out: fr_knee (switch on disabled) not enabled", rig.bridge.cause
    rig.emulator.ignore_controlwords(knee, False)
    states = at_rest(rig, robot)
    assert rig.bridge.state is BridgeState.DISABLED and all(s in OFF for s in states), states


# ---- bridge/core.py: faults in the cycle ---------------------------------------------------------

def test_an_oserror_of_the_sensor_board_is_a_fault_naming_it_not_an_exception(rig, robot):
    active(rig, robot)

    def unplugged():
        raise OSError(5, "Input/output error")

    rig.bridge.board.poll = unplugged
    states = at_rest(rig, robot)
    assert rig.bridge.cause.startswith("sensor board: [Errno 5] Input/output error"), rig.bridge.cause
    assert rig.bridge.counters.exceptions == 0 and not rig.bridge.fatal
    assert rig.bridge.state is BridgeState.DISABLED and all(s in OFF for s in states), states


def test_the_error_state_names_the_drives_still_powered_as_they_change(rig, robot):
    active(rig, robot)
    a, b = robot.joint_names.index("fl_knee"), robot.joint_names.index("hr_shoulder")
    rig.emulator.ignore_controlwords(a)
    rig.emulator.ignore_controlwords(b)
    rig.bridge.request_disable("test: disable")
    at_rest(rig, robot)
    assert rig.bridge.state is BridgeState.ERROR
    assert rig.bridge.error == ("drives still powered after the stop: fl_knee (operation enabled), "
                                "hr_shoulder (operation enabled)"), rig.bridge.error
    rig.emulator.ignore_controlwords(a, False)             # fl_knee takes the quick stop and disable now
    run_until(rig, lambda: own_states(rig)[a] in OFF, "fl_knee disabled by the ERROR state's words")
    run(rig, 3)
    assert rig.bridge.state is BridgeState.ERROR
    assert rig.bridge.error == "drives still powered after the stop: hr_shoulder (operation enabled)", \
        rig.bridge.error
    assert "error: drives still powered after the stop: hr_shoulder (operation enabled)" in rig.bridge.events
    rig.emulator.ignore_controlwords(b, False)
    run_until(rig, lambda: rig.bridge.state is BridgeState.DISABLED, "DISABLED once hr_shoulder is off too")
    assert rig.bridge.error == "" and all(s in OFF for s in own_states(rig))


# ---- drives/canopen.py: what arrives on the bus --------------------------------------------------

def _slot(lb, joint):
    return next(s for s in lb.transport.slots if s.joint == joint)


CAN_FAULTS = {
    "error_frame": (lambda slot: can.Message(is_error_frame=True, arbitration_id=0x20000080, dlc=8,
                                             is_extended_id=True),
                    r"CAN bus .*: error frame"),
    "tpdo2_of_3_bytes": (lambda slot: can.Message(arbitration_id=0x280 + slot.node_id, data=b"\x27\x02\x08",
                                                  is_extended_id=False),
                         r"drive hl_hip \(node \d+\): TPDO2 of 3 bytes, expected 7"),   # 2+1+2+2 bytes
    "undecodable_statusword": (lambda slot: can.Message(arbitration_id=0x280 + slot.node_id,
                                                        data=pdo.TPDO2.pack(0x0001, 8, 0, 0), is_extended_id=False),
                               r"drive hl_hip \(node \d+\): statusword 0x0001 matches no CiA 402 state"),
}


@pytest.mark.parametrize("fault", sorted(CAN_FAULTS))
def test_a_bad_can_frame_brings_the_bridge_to_its_safe_state_naming_it(rig, robot, fault):
    make, cause = CAN_FAULTS[fault]
    active(rig, robot)
    slot = _slot(rig, robot.joint_names.index("hl_hip"))
    rig.emulator.buses[slot.bus].send(make(slot))          # from the wire, as a drive or the controller sent it
    states = at_rest(rig, robot)
    assert re.search(cause, rig.bridge.cause), rig.bridge.cause
    assert rig.bridge.state is BridgeState.DISABLED and all(s in OFF for s in states), states


# ---- drives/ethercat.py: configuration refused, cycle faults (slaves at the pysoem boundary) -----

def _master(**kw):
    return EtherCatMaster("eth0", pysoem_module=stand_in_pysoem(**kw))


def _patch_slaves(mod, patch):
    """Every slave the stand-in's config_init creates is passed to patch(pos, slave)."""
    init = mod.Master.config_init

    def config_init(self):
        n = init(self)
        for pos, s in enumerate(self.slaves):
            patch(pos, s)
        return n

    mod.Master.config_init = config_init
    return mod


def test_a_slave_that_is_not_a_cia402_drive_is_refused_before_anything_is_mapped():
    def io_module(pos, s):
        if pos == 4:
            s.objects[(0x1000, 0)] = struct.pack("<I", 0x00020191)     # CiA 401: generic I/O

    m = EtherCatMaster("eth0", pysoem_module=_patch_slaves(stand_in_pysoem(), io_module))
    with pytest.raises(DriveError, match=r"slave 4 'ebert-drive-4': device type 0x00020191 is not CiA 402"):
        m.configure()
    slave = m.master.slaves[4]
    assert not [w for w in slave.sdo_writes if w[0] in (0x1600, 0x1A00, 0x1C12, 0x1C13)]
    assert all(s.sm.state is State.SWITCH_ON_DISABLED for s in m.master.slaves)


# the refusal when slave 2 keeps another value than the one written
READ_BACK = {
    "pdo_mapping": r"slave 2 'ebert-drive-2': PDO mapping 0x1600 reads back \['0x60410010'",
    "abort_connection_option": r"slave 2 'ebert-drive-2': abort connection option \(0x6007:0\) reads back 0, wrote 3",
    "sm_watchdog": r"slave 2 'ebert-drive-2': SM watchdog 0x0420 reads back 7, wrote 1000",   # 0.1 s in 100 us units
}


@pytest.mark.parametrize("what", sorted(READ_BACK))
def test_a_value_that_does_not_read_back_refuses_the_configuration(what):
    def stubborn(pos, s):
        if pos != 2:
            return
        if what == "sm_watchdog":
            s._fpwr = lambda address, data, timeout_us=2000: s.registers.__setitem__(address, struct.pack("<H", 7))
            return
        write = s.sdo_write

        def sdo_write(index, sub, data):
            write(index, sub, data)
            if what == "pdo_mapping" and (index, sub) == (0x1600, 1):
                s.objects[(index, sub)] = struct.pack("<I", 0x60410010)   # the statusword kept
            if what == "abort_connection_option" and index == 0x6007:
                s.objects[(index, sub)] = struct.pack("<h", 0)

        s.sdo_write = sdo_write

    m = EtherCatMaster("eth0", pysoem_module=_patch_slaves(stand_in_pysoem(), stubborn), abort_connection_option=3,
                       sm_watchdog=0.1)
    with pytest.raises(DriveError, match=READ_BACK[what]):
        m.configure()
    assert all(s.sm.state is State.SWITCH_ON_DISABLED for s in m.master.slaves)


def test_slaves_that_do_not_reach_safe_op_refuse_the_configuration_naming_them():
    mod = stand_in_pysoem()
    check = mod.Master.state_check

    def state_check(self, state, timeout):
        if state == mod.SAFEOP_STATE:
            for s in self.slaves[7:]:
                s.state, s.al_status = 0x12, 0x001D                       # PRE-OP + ERROR: invalid output config
            return 0x12
        return check(self, state, timeout)

    mod.Master.state_check = state_check
    m = EtherCatMaster("eth0", pysoem_module=mod)
    with pytest.raises(DriveError, match=r"slaves did not reach SAFE-OP: .*slave 7 'ebert-drive-7' in PRE-OP \+ ERROR"):
        m.configure()
    assert m.config_restarts == 1                          # started once more, as for a lost frame, then refused


def test_slaves_that_do_not_reach_op_are_a_bus_fault_naming_them():
    clock = StepClock()
    mod = stand_in_pysoem()
    mod.Master.write_state = lambda self: [setattr(s, "state", min(self.state, mod.SAFEOP_STATE))
                                           for s in self.slaves]            # OP requested, SAFE-OP kept
    m = EtherCatMaster("eth0", pysoem_module=mod, clock=clock)
    m.configure()
    with pytest.raises(DriveError, match=r"EtherCAT: slaves did not reach OP: .*slave 0 'ebert-drive-0' in SAFE-OP"):
        for _ in range(1200):                              # 1.2 s of the master's clock
            clock.advance(0.001)
            m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
    assert clock.t - 1000.0 > 1.0                          # not before the OP timeout (1 s)
    assert all(s.sm.state is State.SWITCH_ON_DISABLED for s in m.master.slaves)


def test_a_process_image_of_the_wrong_size_refuses_the_configuration():
    def short(pos, s):
        if pos == 9:
            type(s).input = property(lambda self: bytes(pdo.ECAT_TX.size - 2) if self is s else
                                     pdo.ECAT_TX.pack(self.sm.statusword(), pdo.rad_to_counts(self.theta), 0, 0,
                                                      self.mode, 0))

    m = EtherCatMaster("eth0", pysoem_module=_patch_slaves(stand_in_pysoem(), short))
    want = rf"slave 9 'ebert-drive-9': process image {pdo.ECAT_RX.size}/{pdo.ECAT_TX.size - 2} bytes, " \
           rf"expected {pdo.ECAT_RX.size}/{pdo.ECAT_TX.size}"
    with pytest.raises(DriveError, match=want):
        m.configure()


def test_input_images_of_the_wrong_size_in_the_cycle_are_a_bus_fault():
    m = _master()
    m.configure()
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
    s = m.master.slaves[3]
    s.__class__ = type("ShortSlave", (type(s),), {"input": property(lambda self: bytes(pdo.ECAT_TX.size - 1))})
    with pytest.raises(DriveError, match=rf"EtherCAT: input images of {N_JOINTS * pdo.ECAT_TX.size - 1} bytes, "
                                         rf"expected {N_JOINTS * pdo.ECAT_TX.size}"):
        m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))


def test_an_undecodable_statusword_is_a_fault_naming_the_slave():
    m = _master()
    m.configure()
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
    assert m.faults() == []
    s = m.master.slaves[6]
    s.sm.statusword = lambda: 0x0001                       # no CiA 402 state has bits 0-3, 5, 6 so
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
    m.exchange(np.zeros(N_JOINTS), np.zeros(N_JOINTS, dtype=np.int64))
    faults = m.faults()
    assert any("slave 6 'ebert-drive-6'" in f and "statusword 0x0001 matches no CiA 402 state" in f for f in faults), \
        faults


# ---- control/controller.py -----------------------------------------------------------------------

def _w():
    modes = config.load("modes").postures
    return {p: {m: e.w for m, e in s.modes.items()} for p, s in modes.items()}


def _controller(robot, **params):
    return Controller(_w(), {p: robot.theta0(p) for p in robot.postures}, Params(**params), 0.001)


@pytest.mark.parametrize("bad", [(np.nan, 0.0), (0.0, np.inf), (-np.inf, np.nan)])
def test_an_input_that_is_not_finite_holds_and_returns_at_the_stop_rate(robot, bad):
    c = _controller(robot, theta_hat=0.1, velocity_limit=1.0, stop_rate=0.5)
    c.set(operating_mode="excite")
    theta0 = robot.theta0("standing")
    k, o = 0, None
    # an oscillating tau_z until the law is past its kick and the output away from theta0
    while o is None or o.switch_state is SwitchState.KICK or np.abs(o.theta - theta0).max() < 0.02:
        t = k * 0.001
        o = c.update(0.2 * np.sin(6 * np.pi * t), 0.2 * np.cos(6 * np.pi * t), now=t)
        k += 1
        assert k < 2000, o
    prev = o.theta.copy()
    for n in range(k, k + 20):
        o = c.update(*bad, now=n * 0.001)
        assert o.hold_reason == "input not finite" and np.isfinite(o.theta).all()
        assert o.theta_z == 0.0 and o.switch_state is SwitchState.DISARMED
        step = np.abs(o.theta - prev).max()
        assert step == pytest.approx(0.5 * 0.001, rel=1e-6)            # towards theta0 at stop_rate
        assert np.abs(o.theta - theta0).max() < np.abs(prev - theta0).max()
        prev = o.theta.copy()


def test_ramp_time_zero_is_the_full_amplitude_at_once(robot):
    c = _controller(robot)
    c.set(operating_mode="ramp", theta_hat=0.08, ramp_time=0.0)
    hats = [c.update(0.0, 0.0, now=k * 0.001).theta_hat_now for k in range(5)]
    assert hats == [0.08] * 5


def test_tau_eq_back_to_model_drops_the_measured_offset(robot):
    c = _controller(robot, theta_hat=0.05, eps_tau=0.05, tau_eq="measured", tau_eq_settle=0.2)
    c.set(operating_mode="excite")
    for _ in range(300):
        c.update(0.13, 0.0)
    assert c.tau_offset == pytest.approx(0.13)
    c.set(tau_eq="model")                                    # the same operating mode: no new start
    assert c.tau_offset == 0.0
    for _ in range(5):
        c.update(0.13, 0.0)
    assert c.tau_offset == 0.0


# ---- bridge/safety.py ----------------------------------------------------------------------------

@pytest.mark.parametrize("hip", [(0.5, 0.5), (1.4, -0.6)])
def test_position_limits_with_lower_not_below_upper_are_refused(robot, hip):
    limits = SimpleNamespace(shoulder=tuple(LIMITS["shoulder"]), hip=hip, knee=tuple(LIMITS["knee"]))
    with pytest.raises(ValueError, match="position limits: lower must be below upper for every joint"):
        CommandLimiter(robot, limits, 1.0, 0.3, 0.001)
    ok = SimpleNamespace(shoulder=tuple(LIMITS["shoulder"]), hip=tuple(LIMITS["hip"]), knee=tuple(LIMITS["knee"]))
    assert CommandLimiter(robot, ok, 1.0, 0.3, 0.001).within_position_limits(robot.theta0("standing"))
