"""Safe-state semantics of the bridge on its loopback fake (docs/safety.md), one test per
defect: a safe state never enables a drive, a drive leaving operation enabled is never
re-enabled behind anyone's back, STOPPING reports disabled only when every drive is,
faulted drives are reset only on request, no exception leaves a drive powered, the sensor
board's validity flags are honoured."""
import struct

import can
import numpy as np
import pytest
from test_bridge_loopback import StepClock, run
from waiting import EVENT, wait_for

from ebert_control import config
from ebert_control.boards.protocol import FLAG_IMU_VALID, FLAG_LINK_VALID, encode_sample
from ebert_control.bridge.core import EXCEPTION_LIMIT, STOP_TIMEOUT, BridgeState
from ebert_control.drives.cia402 import State
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant


@pytest.fixture
def rig(robot):
    clock = StepClock()
    lb = make_loopback(robot, config.load("bridge"), RigidPlant(), clock=clock, sleep=clock.advance)
    lb.clock = clock
    yield lb
    lb.close()


def drive_states(lb):
    """What the emulated drives themselves are in (not the master's decoding of their words)."""
    return lb.emulator.drive_states()


def _seen(lb):
    return {"mode": lb.bridge.state.value, "cause": lb.bridge.cause, "cycles": lb.bridge.counters.cycles,
            "board_frames": lb.bridge.board.parser.frames}


def wait_for_sample(lb):
    wait_for(lambda: lb.bridge.sensors.have_sample and lb.bridge.sensors.link_valid, EVENT,
             "a valid sensor-board sample", observe=lambda: _seen(lb), step=lambda: run(lb, 1))


def enable(lb):
    """Enable once a valid sample is in; return when ACTIVE."""
    wait_for_sample(lb)
    ok, msg = lb.bridge.request_enable()
    assert ok, msg
    wait_for(lambda: lb.bridge.state is not BridgeState.ENABLING, EVENT, "the bridge to leave ENABLING",
             observe=lambda: _seen(lb), step=lambda: run(lb, 1))
    assert lb.bridge.state is BridgeState.ACTIVE, _seen(lb)


def test_safe_state_during_enabling_never_enables_a_drive(rig, robot):
    """A disable request one cycle after request_enable: the drives that were not yet on stay
    off (SAFE_HOLD aimed at operation enabled and powered them for safe_hold_time)."""
    wait_for_sample(rig)
    assert rig.bridge.request_enable()[0]
    run(rig, 1)
    rig.bridge.request_disable("test: disable while enabling")
    seen = set()
    for _ in range(int((rig.bridge.safe_hold_time + STOP_TIMEOUT) * 1000) + 50):
        run(rig, 1)
        seen.update(drive_states(rig))
    assert State.OPERATION_ENABLED not in seen and State.SWITCHED_ON not in seen, seen
    assert rig.bridge.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))


def test_e_stop_quick_stops_at_once_without_holding(rig, robot):
    enable(rig)
    rig.bridge.e_stop("e-stop (test)")
    assert rig.bridge.state is BridgeState.STOPPING
    run(rig, 5)
    assert all(s in (State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED) for s in drive_states(rig))


@pytest.mark.parametrize("state", [State.SWITCH_ON_DISABLED, State.QUICK_STOP_ACTIVE])
def test_drive_leaving_operation_enabled_sends_the_bridge_to_the_safe_state_naming_it(rig, robot, state):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.emulator.drop_out(4, state)                       # fl_hip
    seen = []
    for _ in range(int((rig.bridge.safe_hold_time + STOP_TIMEOUT) * 1000)):
        run(rig, 1, lambda k: theta0)
        seen.append(drive_states(rig)[4])
    assert "fl_hip" in rig.bridge.cause and "left operation enabled" in rig.bridge.cause, rig.bridge.cause
    assert State.OPERATION_ENABLED not in seen            # never driven back up
    assert rig.bridge.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))


def test_stop_with_a_drive_that_ignores_disable_ends_in_error_naming_it(rig, robot):
    enable(rig)
    rig.emulator.ignore_controlwords(7)                   # hr_hip
    rig.bridge.request_disable("test")
    run(rig, int((rig.bridge.safe_hold_time + STOP_TIMEOUT) * 1000) + 50)
    b = rig.bridge
    assert b.state is BridgeState.ERROR, b.state
    assert "hr_hip" in b.error and "still powered" in b.error and "fl_hip" not in b.error
    assert b.cause == "test"
    assert drive_states(rig)[7] is State.OPERATION_ENABLED
    ok, why = b.request_enable()
    assert not ok and "hr_hip" in why
    rig.emulator.ignore_controlwords(7, False)            # it listens again: the error clears
    run(rig, 100)
    assert b.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))


@pytest.mark.parametrize("cycles_before", [1, 2, 3])
def test_enable_with_a_faulted_drive_is_refused_until_reset_faults(rig, robot, cycles_before):
    """Whatever the cycle count (the old fault-reset toggle's parity), enabling with a
    faulted drive is refused with the drive and its error code; only reset_faults resets it."""
    wait_for_sample(rig)
    rig.emulator.inject_fault(4, 0x2310)
    run(rig, 3 + cycles_before)
    ok, why = rig.bridge.request_enable()
    assert not ok and "fl_hip" in why and "0x2310" in why and "reset_faults" in why
    run(rig, 50)
    assert drive_states(rig)[4] is State.FAULT                 # no silent reset
    assert all(s is State.SWITCH_ON_DISABLED for j, s in enumerate(drive_states(rig)) if j != 4)
    ok, msg = rig.bridge.reset_faults()
    assert ok and "fl_hip" in msg
    run(rig, 10)
    assert drive_states(rig)[4] is State.SWITCH_ON_DISABLED    # reset, not enabled
    enable(rig)


def test_reset_faults_is_refused_while_active(rig, robot):
    enable(rig)
    ok, why = rig.bridge.reset_faults()
    assert not ok and "active" in why


def test_exception_in_the_cycle_is_a_fault_and_the_drives_disable(rig, robot, monkeypatch):
    enable(rig)
    poll = rig.bridge.board.poll
    calls = {"n": 0}

    def bad_poll():
        calls["n"] += 1
        if calls["n"] == 1:
            raise struct.error("unpack requires a buffer of 41 bytes")
        return poll()

    monkeypatch.setattr(rig.bridge.board, "poll", bad_poll)
    run(rig, 1)                                               # must not raise
    assert rig.bridge.state is BridgeState.SAFE_HOLD and "struct.error" in rig.bridge.cause
    run(rig, int((rig.bridge.safe_hold_time + STOP_TIMEOUT) * 1000))
    assert rig.bridge.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))


def test_persistent_exception_disables_what_it_can_and_closes_the_buses(rig, robot, monkeypatch):
    enable(rig)

    def broken():
        raise can.CanError("receive failed")

    monkeypatch.setattr(rig.bridge.board, "poll", broken)
    run(rig, EXCEPTION_LIMIT + 2)
    b = rig.bridge
    assert b.fatal and "CanError" in b.fatal and "receive failed" in b.fatal
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))
    assert b._closed
    with pytest.raises(can.CanOperationError, match="closed bus"):
        rig.transport.buses[0].send(can.Message(arbitration_id=0x80))   # let go
    assert b.shutdown()                                      # disabled and confirmed before closing
    ok, why = b.request_enable()
    assert not ok and "unrecoverable" in why


def test_shutdown_after_an_exception_in_every_cycle_does_not_raise(rig, robot, monkeypatch):
    enable(rig)
    monkeypatch.setattr(rig.transport, "exchange", lambda *a: (_ for _ in ()).throw(can.CanError("bus gone")))
    assert rig.bridge.shutdown() is False
    assert rig.bridge.fatal and "bus gone" in rig.bridge.fatal


def _board_flags(lb, flags_of):
    """Make the emulated board send frames with other flags (and q) from now on."""
    board = lb.board

    def send(t_us, q, gyro, accel):
        flags, qq = flags_of(np.array(q))
        board.write_raw(encode_sample(board.seq, t_us, qq, gyro, accel, flags))
        board.seq = (board.seq + 1) & 0xFFFF

    board.send = send


def test_invalid_link_flag_holds_the_command_then_safe_state(rig, robot):
    enable(rig)
    start = rig.bridge._output.copy()
    _board_flags(rig, lambda q: (FLAG_IMU_VALID, q))       # link sensors invalid
    res = run(rig, 20, lambda k: start + 0.3)
    assert not res[-1].link_valid
    first = next(i for i, r in enumerate(res) if not r.link_valid)
    held = res[first + 1:]                        # every cycle after the first invalid sample
    assert held and all(r.holding and not r.link_valid for r in held)
    np.testing.assert_array_equal(held[-1].command, held[0].command)   # nothing computed from it
    run(rig, int(rig.bridge.sensor_timeout * 1000) + 10, lambda k: start + 0.3)
    assert rig.bridge.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING)
    assert "link sensors invalid" in rig.bridge.cause


def test_invalid_imu_flag_is_published_and_sustained_means_safe_state(rig, robot):
    enable(rig)
    _board_flags(rig, lambda q: (FLAG_LINK_VALID, q))
    res = run(rig, 10)
    assert not res[-1].imu_valid and res[-1].link_valid
    run(rig, int(rig.bridge.sensor_timeout * 1000) + 10)
    assert rig.bridge.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING) and "IMU invalid" in rig.bridge.cause


def test_non_finite_link_position_is_invalid(rig, robot, monkeypatch):
    enable(rig)
    poll = rig.bridge.board.poll

    def nan_poll():
        out = poll()
        for s in out:
            s.q = s.q.copy()
            s.q[5] = np.nan
        return out

    monkeypatch.setattr(rig.bridge.board, "poll", nan_poll)
    res = run(rig, 10, lambda k: robot.theta0("standing") + 0.1)
    for _ in range(2000):                         # the first NaN sample may come late through the pty
        if not res[-1].link_valid:
            break
        res = run(rig, 1, lambda k: robot.theta0("standing") + 0.1)
    assert not res[-1].link_valid and np.all(np.isfinite(res[-1].command)) and res[-1].holding
    run(rig, int(rig.bridge.sensor_timeout * 1000) + 10)
    assert rig.bridge.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING) and "not finite" in rig.bridge.cause


def test_enable_refused_while_link_data_is_invalid(rig, robot):
    wait_for_sample(rig)
    _board_flags(rig, lambda q: (FLAG_IMU_VALID, q))
    run(rig, 10)
    ok, why = rig.bridge.request_enable()
    assert not ok and "link sensors invalid" in why
