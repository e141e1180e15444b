"""The bridge's parts alone (bridge/sensors.py, the CiA 402 master-side table in
drives/cia402.py, Bridge.status): each against figures stated here."""
import numpy as np
import pytest

from ebert_control.boards.protocol import Sample
from ebert_control.bridge.sensors import FeedbackWatchdog, SensorMonitor
from ebert_control.drives import cia402
from ebert_control.drives.cia402 import State
from ebert_control.drives.interface import Feedback

DT, TIMEOUT = 0.001, 0.05


def sample(t_us, q, flags=0x03):
    return Sample(0, t_us, np.asarray(q, dtype=float), np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 9.81]), flags)


def test_link_velocity_comes_from_the_boards_time_stamps():
    m = SensorMonitor(2, DT, TIMEOUT, 0.0)
    faults = []
    m.update([sample(1000, [0.0, 0.0])], 0.001, True, faults.append)
    # the host ran 7 ms late; the board's stamps say 2 ms: qd from 2 ms, then halved by the low-pass
    m.update([sample(3000, [0.002, -0.004])], 0.008, True, faults.append)
    np.testing.assert_allclose(m.qd, [0.5, -1.0])
    assert m.link_valid and m.imu_valid and m.have_sample and not faults
    assert m.board_t_us == 3000


def test_a_silent_board_is_a_fault_after_the_timeout_and_as_many_cycles():
    m = SensorMonitor(2, DT, TIMEOUT, 0.0)
    faults = []
    m.update([sample(1000, [0.0, 0.0])], 0.0, True, faults.append)
    # 0.2 s of time in 10 cycles: time alone is not a dropout (the host was late)
    for k in range(10):
        m.update([], 0.02 * (k + 1), True, faults.append)
    assert faults == []
    for k in range(45):                       # 55 cycles in all: now it is
        m.update([], 0.2 + 0.001 * (k + 1), True, faults.append)
    assert len(faults) == 1 and faults[0].startswith("sensor board dropout: no frame for")
    assert not m.link_valid and not m.imu_valid


def test_sustained_invalid_flags_are_faults_naming_the_flag():
    m = SensorMonitor(2, DT, TIMEOUT, 0.0)
    faults = []
    m.update([sample(1000, [0.0, 0.0])], 0.0, True, faults.append)
    for k in range(1, 60):
        m.update([sample(1000 + 1000 * k, [0.0, 0.0], flags=0x01)], 0.001 * k, True, faults.append)
    assert faults == ["sensor board: link sensors invalid (flag bit 1 clear) for 51 ms"]
    assert m.counts.invalid_link_samples == 59 and m.counts.invalid_imu_samples == 0
    assert any("link sensors INVALID" in e for e in m.events)


def test_the_feedback_watchdog_names_the_silent_drive_once_per_timeout():
    w = FeedbackWatchdog(["a", "b", "c"], DT, TIMEOUT, 0.0)
    faults = []
    fb = Feedback()
    fb.fresh = np.array([True, False, True])
    fb.lost_frames = 1
    for k in range(1, 110):
        w.update(fb, 0.001 * k, faults.append)
    assert faults == ["drive b: no feedback for 51 ms", "drive b: no feedback for 51 ms"]
    assert w.counts.feedback_frames_lost == 109


# where repeated master-side words take a drive (quick stop option 6: quick stop active stays)
REACHED = {
    State.OPERATION_ENABLED: {State.SWITCH_ON_DISABLED: State.OPERATION_ENABLED,
                              State.READY_TO_SWITCH_ON: State.OPERATION_ENABLED,
                              State.SWITCHED_ON: State.OPERATION_ENABLED,
                              State.OPERATION_ENABLED: State.OPERATION_ENABLED,
                              State.QUICK_STOP_ACTIVE: State.OPERATION_ENABLED,
                              State.FAULT: State.OPERATION_ENABLED},
    State.QUICK_STOP_ACTIVE: {State.SWITCH_ON_DISABLED: State.SWITCH_ON_DISABLED,
                              State.READY_TO_SWITCH_ON: State.SWITCH_ON_DISABLED,
                              State.SWITCHED_ON: State.SWITCH_ON_DISABLED,
                              State.OPERATION_ENABLED: State.QUICK_STOP_ACTIVE,
                              State.QUICK_STOP_ACTIVE: State.QUICK_STOP_ACTIVE,
                              State.FAULT: State.FAULT},
    State.SWITCH_ON_DISABLED: {State.SWITCH_ON_DISABLED: State.SWITCH_ON_DISABLED,
                               State.READY_TO_SWITCH_ON: State.SWITCH_ON_DISABLED,
                               State.SWITCHED_ON: State.SWITCH_ON_DISABLED,
                               State.OPERATION_ENABLED: State.SWITCH_ON_DISABLED,
                               State.QUICK_STOP_ACTIVE: State.SWITCH_ON_DISABLED,
                               State.FAULT: State.FAULT},
}


@pytest.mark.parametrize("goal", list(REACHED))
def test_the_master_side_table_takes_every_state_towards_its_goal(goal):
    for start, want in REACHED[goal].items():
        sm = cia402.DriveStateMachine(quick_stop_option=6)
        sm.state = start
        for k in range(6):
            sm.apply(cia402.controlword_towards(sm.state, goal, reset_toggle=k % 2 == 0))
        assert sm.state is want, (start, goal, sm.state)


def test_status_is_a_snapshot_of_the_bridge(robot):
    from test_bridge_events import Clock, FakeBoard, FakeDrives

    from ebert_control import config
    from ebert_control.bridge.core import Bridge, BridgeState

    theta0 = robot.theta0("standing")
    drives = FakeDrives(theta0)
    bridge = Bridge(robot, config.load("bridge"), drives, FakeBoard(theta0), clock=Clock(), sleep=lambda dt: None)
    drives.bridge = bridge
    st0 = bridge.status()
    assert st0.state is BridgeState.DISABLED and not st0.have_sample and not st0.closed
    bridge.cycle()
    st = bridge.status()
    assert st.have_sample and st.link_valid and st.imu_valid and st.counters.cycles == 1
    assert st.drive_states == tuple(drives.states()) and st0.counters.cycles == 0
    bridge.shutdown()
    assert bridge.status().closed and bridge.closed
