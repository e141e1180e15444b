"""The bridge on its loopback fake: 12 emulated CiA 402 drives on python-can virtual buses
and an emulated sensor board on a pty. Time is a step clock: deterministic, no sleeping;
what the bridge needs before a step (the first sensor frame, the drives enabled) is waited
for, cycle by cycle, never assumed after a number of cycles. A drive's state is what the
emulated drive itself is in (drive_states), not the master's decoding of its statusword."""
import can
import numpy as np
import pytest
from waiting import EVENT, wait_for

from ebert_control import config
from ebert_control.bridge.core import BridgeState
from ebert_control.drives.cia402 import State
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant


class StepClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        self.t += 1e-6                 # every look at the clock costs a microsecond
        return self.t

    def advance(self, dt):
        self.t += dt


@pytest.fixture
def rig(robot):
    clock = StepClock()
    settings = config.load("bridge")
    lb = make_loopback(robot, settings, RigidPlant(), clock=clock, sleep=clock.advance)
    lb.clock = clock
    yield lb
    lb.close()


def run(lb, n, command=None):
    results = []
    for k in range(n):
        lb.clock.advance(0.001)
        if command is not None:
            c = command(k)
            if c is not None:
                lb.bridge.set_command(c)
        results.append(lb.bridge.cycle())
    return results


def run_until(lb, predicate, what, command=None):
    """Cycles (each 1 ms of the step clock) until predicate(); fails with the bridge's mode,
    cause and cycle count when it does not come."""
    return wait_for(predicate, EVENT, what, step=lambda: run(lb, 1, command),
                    observe=lambda: {"mode": lb.bridge.state.value, "cause": lb.bridge.cause,
                                     "cycles": lb.bridge.counters.cycles, "board_frames": lb.bridge.board.parser.frames,
                                     "drives": [s.value for s in drive_states(lb)],
                                     "master_sees": [s.value for s in lb.transport.states()]})


def drive_states(lb):
    """What the emulated drives themselves are in (not the master's decoding of their words)."""
    return lb.emulator.drive_states()


def enable(lb):
    """Enable once the first sensor frame is in and every drive reports switch-on disabled;
    return when the bridge is ACTIVE."""
    run_until(lb, lambda: lb.bridge.board.parser.frames > 0
              and all(s is State.SWITCH_ON_DISABLED for s in drive_states(lb)),
              "a sensor-board frame and every drive switch-on disabled")
    ok, msg = lb.bridge.request_enable()
    assert ok, msg
    run_until(lb, lambda: lb.bridge.state is not BridgeState.ENABLING, "the bridge to leave ENABLING")
    assert lb.bridge.state is BridgeState.ACTIVE, lb.bridge.cause


def test_drives_stay_disabled_until_enable_is_requested(rig, robot):
    theta0 = robot.theta0("standing")
    res = run(rig, 100, lambda k: theta0 + 0.2)
    assert rig.bridge.state is BridgeState.DISABLED
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))
    np.testing.assert_allclose(res[-1].theta, theta0, atol=2e-3)     # commands did not move anything
    np.testing.assert_allclose(res[-1].q, theta0, atol=2e-3)
    assert rig.bridge.counters.feedback_frames_lost == 0


def test_trajectory_is_followed_within_limits(rig, robot):
    sent = {}                                    # board time stamp -> the link positions the board sent
    board_send = rig.board.send
    rig.board.send = lambda t_us, q, gyro, accel: (sent.__setitem__(t_us, np.array(q)),
                                                   board_send(t_us, q, gyro, accel))
    enable(rig)
    theta0 = robot.theta0("standing")
    amp, f = 0.2, 0.5                                                # peak 0.63 rad/s < 1 rad/s
    def cmd(k):
        return theta0 + amp * np.sin(2 * np.pi * f * k * 1e-3)
    res = run(rig, 2000, cmd)
    sent_cmd = np.array([r.command for r in res])
    theta = np.array([r.theta for r in res])
    assert np.abs(np.diff(sent_cmd, axis=0)).max() <= 1.0 * 1e-3 + 1e-12   # velocity limiter
    assert np.abs(theta[200:] - sent_cmd[200:]).max() < 0.02                # motors track the target
    # the links (rigid plant: the motors themselves) arrive through the board's pty: each q is
    # what the board sent at its time stamp, to within half a 14-bit count
    for r in res[200:]:
        np.testing.assert_allclose(r.q, sent[r.board_time_us], atol=0.5 * 2 * np.pi / 16384 + 1e-9)
    moved = np.ptp([sent[r.board_time_us] for r in res], axis=0)
    assert moved.min() > 0.3                                          # and they followed the motors
    assert np.abs(np.array([r.thetad for r in res])).max() <= 1.05      # motor speed within the limit
    assert rig.bridge.counters.feedback_frames_lost == 0
    assert rig.bridge.board.parser.crc_errors == 0 and rig.bridge.board.parser.lost == 0


def test_step_command_is_rate_limited(rig, robot):
    enable(rig)
    rig.bridge.set_velocity_limit(1.0)              # as the controller's excitation rows ask
    start = rig.bridge.feedback.theta.copy()
    res = run(rig, 100, lambda k: start + 0.3)
    np.testing.assert_allclose(res[-1].command - start, 0.1, atol=1.5e-3)
    assert rig.bridge.counters.limiter["velocity"] >= 99


def test_nan_and_wrong_length_commands_rejected_last_safe_kept(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    run(rig, 50, lambda k: theta0)
    bad = theta0.copy()
    bad[4] = np.nan
    assert "non-finite" in rig.bridge.set_command(bad)
    assert "expected 12" in rig.bridge.set_command(theta0[:6])
    res = run(rig, 5)
    assert rig.bridge.counters.commands_rejected == 2
    assert rig.bridge.state is BridgeState.ACTIVE
    assert np.all(np.isfinite(res[-1].command))
    np.testing.assert_allclose(res[-1].command, theta0, atol=1e-9)


def test_watchdog_holds_then_disables(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    run(rig, 50, lambda k: theta0 + 0.02)
    held = rig.bridge._output.copy()
    s = rig.bridge.settings.safety
    res = run(rig, int(s.command_timeout * 1000) + 5)
    assert res[-1].holding and rig.bridge.state is BridgeState.ACTIVE
    np.testing.assert_allclose(res[-1].command, held)
    run(rig, int((s.disable_timeout - s.command_timeout) * 1000) + 5)
    assert rig.bridge.state is BridgeState.SAFE_HOLD
    assert "command watchdog" in rig.bridge.cause
    run(rig, int(s.safe_hold_time * 1000) + 200)
    assert rig.bridge.state is BridgeState.DISABLED
    assert all(st is State.SWITCH_ON_DISABLED for st in drive_states(rig))


def test_drive_fault_leads_to_safe_state_with_cause(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.emulator.inject_fault(4, 0x2310)                       # fl_hip over-current
    run(rig, 5, lambda k: theta0)
    assert rig.bridge.state is BridgeState.SAFE_HOLD
    assert "fl_hip" in rig.bridge.cause and "0x2310" in rig.bridge.cause
    run(rig, 500, lambda k: theta0)
    assert rig.bridge.state is BridgeState.DISABLED
    states = drive_states(rig)
    assert states[4] is State.FAULT
    assert all(s is State.SWITCH_ON_DISABLED for j, s in enumerate(states) if j != 4)


def test_e_stop_latches_and_disables(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.bridge.e_stop("e-stop (test)")
    t0 = rig.clock.t
    run_until(rig, lambda: rig.bridge.state is BridgeState.DISABLED, "the drives disabled after the e-stop",
              lambda k: theta0)
    assert rig.clock.t - t0 < 0.5                          # hold 0.2 s, then quick stop and disable
    assert rig.bridge.estop_latched
    assert all(s is State.SWITCH_ON_DISABLED for s in drive_states(rig))
    ok, msg = rig.bridge.request_enable()
    assert not ok and "e-stop latched" in msg
    assert rig.bridge.reset_e_stop()[0]
    enable(rig)


def test_one_corrupted_serial_frame_is_counted_not_fatal(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.board.corrupt_next = True
    run_until(rig, lambda: rig.bridge.board.parser.crc_errors > 0, "the corrupted frame read", lambda k: theta0)
    run(rig, 20, lambda k: theta0)
    assert rig.bridge.board.parser.crc_errors == 1
    assert rig.bridge.state is BridgeState.ACTIVE


def test_sensor_board_dropout_leads_to_safe_state(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.board.alive = False
    run(rig, int(rig.bridge.sensor_timeout * 1000) + 3, lambda k: theta0)
    assert rig.bridge.state is BridgeState.SAFE_HOLD and "sensor board dropout" in rig.bridge.cause


def test_silent_drive_leads_to_safe_state(rig, robot):
    enable(rig)
    theta0 = robot.theta0("standing")
    rig.emulator.silence(7)
    run(rig, int(rig.bridge.sensor_timeout * 1000) + 3, lambda k: theta0)
    assert rig.bridge.state is BridgeState.SAFE_HOLD
    assert "hr_hip" in rig.bridge.cause and "no feedback" in rig.bridge.cause
    assert rig.bridge.counters.feedback_frames_lost > 0


def test_bus_off_leads_to_safe_state(rig, robot, monkeypatch):
    enable(rig)
    theta0 = robot.theta0("standing")

    def bus_off(*_a, **_k):
        raise can.CanOperationError("bus-off")

    monkeypatch.setattr(rig.transport.buses[2], "send", bus_off)
    res = run(rig, 3, lambda k: theta0)
    assert rig.bridge.state is BridgeState.SAFE_HOLD and "bus-off" in rig.bridge.cause
    assert np.all(np.isfinite(res[-1].command))


def test_permanent_bus_off_on_one_bus_leaves_the_other_buses_cycling(rig, robot, monkeypatch):
    """The fr leg's bus (the first) goes bus-off for good. The other three buses keep getting
    their frames every cycle (master heartbeat, PDOs, SYNC): their drives never see the master
    go silent, and they stop by the bridge's own quick stop and disable, not by their
    lost-heartbeat reaction. The cause names the bus-off."""
    enable(rig)
    theta0 = robot.theta0("standing")

    def bus_off(*_a, **_k):
        raise can.CanOperationError("bus-off")

    monkeypatch.setattr(rig.transport.buses[0], "send", bus_off)
    sent = {b: [] for b in (1, 2, 3)}
    for b in sent:
        real = rig.transport.buses[b].send
        monkeypatch.setattr(rig.transport.buses[b], "send",
                            lambda msg, *a, _b=b, _real=real, **k: (sent[_b].append(msg.arbitration_id),
                                                                    _real(msg, *a, **k)))
    syncs = {b: [] for b in sent}
    for _ in range(400):                                  # 0.4 s: four consumer-heartbeat periods
        for b in sent:
            sent[b].clear()
        run(rig, 1, lambda k: theta0)
        for b in sent:
            syncs[b].append(sent[b].count(0x080))
    for b in sent:
        assert min(syncs[b]) == 1, f"bus {b}: cycles without a SYNC: {syncs[b].count(0)} of 400"
    assert "bus-off" in rig.bridge.cause and "can0" in rig.bridge.cause, rig.bridge.cause
    others = [d for d in rig.emulator.drives if d.bus != 0]
    assert not [d.node_id for d in others if d.error_code == 0x8130], "a drive lost the master's heartbeat"
    states = drive_states(rig)
    assert all(states[d.joint] is State.SWITCH_ON_DISABLED for d in others), [s.value for s in states]


def test_shutdown_disables_every_drive(rig, robot):
    enable(rig)
    run(rig, 20, lambda k: robot.theta0("standing"))
    assert rig.bridge.shutdown()
    assert rig.bridge.state is BridgeState.DISABLED


def test_link_velocity_follows_board_time_not_host_time(rig, robot):
    """The host's cycles take 2 ms each while the board samples every 1 ms of its own time
    (the simulation plant on sim time, a graph at half real time): qd is the links' velocity
    all the same. Differentiated over host time it came out at half."""
    enable(rig)
    start = rig.bridge.feedback.theta.copy()
    rate = 0.5                                              # rad/s per board second, under the 1 rad/s limit
    res = []
    for k in range(600):
        rig.clock.advance(0.002)
        rig.bridge.set_command(start + rate * (k + 1) * 1e-3)
        res.append(rig.bridge.cycle())
    qd = np.array([r.qd for r in res[300:]])
    np.testing.assert_allclose(qd.mean(axis=0), rate, rtol=0.03)


def test_board_frames_reach_the_bridge_in_the_cycle_that_sent_them_on_a_busy_host(rig, robot, busy_core):
    """The emulated board keeps its own time as a real one does: the frame it sends in a cycle
    is read in that cycle, whatever the host's scheduler does meanwhile (one core kept busy,
    cycles back to back, the host stalling 200 ms now and then), so the bridge never sees a
    dropout while the board sends. (A pty hands bytes over from a kernel worker that a busy
    host keeps waiting: frames arrived up to 50 cycles late, a dropout on this clock.)"""
    enable(rig)
    theta0 = robot.theta0("standing")
    late = []
    for k in range(1500):
        if k % 500 == 499:
            rig.clock.advance(0.2)                          # the host stalls: no cycle for 200 ms
        rig.clock.advance(0.001)
        rig.bridge.set_command(theta0)
        r = rig.bridge.cycle()
        if r.board_time_us != rig.emulator.t_us:
            late.append((k, r.board_time_us, rig.emulator.t_us))
    assert not late, f"{len(late)} of 1500 cycles read an older frame than they sent (cycle, read, sent): {late[:8]}"
    assert rig.bridge.state is BridgeState.ACTIVE, rig.bridge.cause
    assert not [e for e in rig.bridge.events if e.startswith("fault: sensor board")]
    assert rig.bridge.board.parser.lost == 0
