"""Drives in states the bridge did not ask for, on both transports (docs/safety.md, "Drives
that move by themselves"): a drive that enables itself while the bridge is disabled, a drive
that falls back while enabling, a long safe hold at shutdown, a command that arrived while
enabling. One test per fault, and a seeded random test of forced drive states at random
cycles on the CANopen loopback (emulated drives on virtual buses) and on the EtherCAT master
against its stand-in at the pysoem boundary.

The oracle for "a word towards operation enabled" is the literal CiA 402 table of
test_bridge_events (TOWARD_ENABLED), not the bridge's own helpers."""
import numpy as np
import pytest
from test_bridge_events import TOWARD_ENABLED, FakeBoard
from test_bridge_loopback import StepClock, run, run_until
from test_ethercat import stand_in_pysoem

from ebert_control import config
from ebert_control.bridge.core import (
    DISABLED_STATES,
    QUICK_STOP_TIME,
    SHUTDOWN_MARGIN,
    STOP_TIMEOUT,
    Bridge,
    BridgeState,
)
from ebert_control.drives.canopen import RPDO2
from ebert_control.drives.cia402 import State
from ebert_control.drives.ethercat import EtherCatMaster
from ebert_control.robot import N_JOINTS
from ebert_emulation.loopback import make_loopback
from ebert_emulation.plants import RigidPlant

PATH = [State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON, State.SWITCHED_ON,
        State.OPERATION_ENABLED]
POWERED = (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)


class CanRig:
    """The bridge on the CANopen loopback; drive states are the emulated drives' own."""

    name = "can"

    def __init__(self, robot, settings=None):
        self.clock = StepClock()
        self.lb = make_loopback(robot, settings or config.load("bridge"), RigidPlant(), clock=self.clock,
                                sleep=self.clock.advance)
        self.lb.clock = self.clock
        self.bridge = self.lb.bridge
        self.drives = {d.joint: d for d in self.lb.emulator.drives}

    def state(self, j):
        return self.drives[j].sm.state

    def force(self, j, state):
        self.lb.emulator.drop_out(j, state)

    def deafen(self, j, on=True):
        self.lb.emulator.ignore_controlwords(j, on)

    def run(self, n, command=None):
        return run(self.lb, n, command)

    def ready(self):
        run_until(self.lb, lambda: self.bridge.sensors.have_sample and self.bridge.sensors.link_valid
                  and all(s is State.SWITCH_ON_DISABLED for s in self.bridge.transport.states()),
                  "a valid sample and every drive switch on disabled")

    def close(self):
        self.lb.close()


class EcatRig:
    """The bridge on the EtherCAT master, slaves standing in at the pysoem boundary (CiA 402
    state machines that apply the controlword of every frame), board from test_bridge_events."""

    name = "ethercat"

    def __init__(self, robot, settings=None):
        self.clock = StepClock()
        theta0 = robot.theta0("standing")
        self.master = EtherCatMaster("eth0", pysoem_module=stand_in_pysoem(), clock=self.clock)
        self.master.configure()
        self.slaves = {}
        for pos, s in enumerate(self.master.master.slaves):
            j = int(self.master.slave_joints[pos])
            s.theta = float(theta0[j])
            self.slaves[j] = s
        self.board = FakeBoard(theta0)
        self.bridge = Bridge(robot, settings or config.load("bridge"), self.master, self.board, clock=self.clock,
                             sleep=self.clock.advance)
        self.deaf = set()
        orig = {}
        for j, s in self.slaves.items():            # a deaf slave keeps its state whatever it is told
            orig[j] = s.cycle
            s.cycle = (lambda j=j: None if j in self.deaf else orig[j]())

    def state(self, j):
        return self.slaves[j].sm.state

    def force(self, j, state):
        self.slaves[j].sm.state = state

    def deafen(self, j, on=True):
        (self.deaf.add if on else self.deaf.discard)(j)

    def run(self, n, command=None):
        out = []
        for k in range(n):
            self.clock.advance(0.001)
            if command is not None and (c := command(k)) is not None:
                self.bridge.set_command(c)
            out.append(self.bridge.cycle())
        return out

    def ready(self):
        self.run(3)                                       # the images read at configure are gone
        for _ in range(50):
            self.run(1)
            states = self.bridge.transport.states()
            if self.bridge.sensors.have_sample and all(s is State.SWITCH_ON_DISABLED for s in states):
                return
        raise AssertionError(f"not ready: {self.bridge.transport.states()}")

    def close(self):
        self.bridge.shutdown()


RIGS = {"can": CanRig, "ethercat": EcatRig}


@pytest.fixture(params=list(RIGS))
def rig(request, robot):
    r = RIGS[request.param](robot)
    yield r
    r.close()


def own_states(r):
    return [r.state(j) for j in range(N_JOINTS)]


def enable(r):
    r.ready()
    ok, why = r.bridge.request_enable()
    assert ok, why
    for _ in range(100):
        r.run(1)
        if r.bridge.state is not BridgeState.ENABLING:
            break
    assert r.bridge.state is BridgeState.ACTIVE, (r.bridge.state, r.bridge.cause)


def record_words(r):
    """(bridge state, drive states the bridge knew, controlwords) of every exchange from now on."""
    sent = []
    t = r.bridge.transport
    orig = t.exchange

    def exchange(targets, cws):
        sent.append((r.bridge.state, list(t.states()), [int(c) for c in cws]))
        return orig(targets, cws)
    t.exchange = exchange
    return sent


@pytest.mark.parametrize("state", [State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON])
def test_a_drive_that_enables_itself_while_disabled_is_disabled_and_named(rig, state):
    rig.ready()
    rig.force(5, state)                                   # fl_knee, by its own logic
    rig.run(30)
    b = rig.bridge
    assert own_states(rig)[5] in DISABLED_STATES, own_states(rig)[5]
    assert "fl_knee" in b.cause and "powered while disabled" in b.cause, b.cause
    assert b.state is BridgeState.DISABLED
    assert all(s in DISABLED_STATES for s in own_states(rig))


def test_while_the_drive_stays_powered_the_bridge_is_in_error_naming_it_and_enable_is_refused(rig):
    rig.ready()
    rig.deafen(9)                                         # hl_shoulder: deaf and powered
    rig.force(9, State.OPERATION_ENABLED)
    sent = record_words(rig)
    rig.run(40)
    b = rig.bridge
    assert b.state is BridgeState.ERROR, b.state
    assert "hl_shoulder" in b.error and "hl_shoulder" in b.cause, (b.error, b.cause)
    ok, why = b.request_enable()
    assert not ok and "hl_shoulder" in why, why
    # every cycle tells it to stop: quick stop or disable voltage, never a word that holds it
    assert len(sent) >= 39 and all(cws[9] in (0x00, 0x02) for _, _, cws in sent[1:]), [c[9] for _, _, c in sent]
    rig.deafen(9, False)
    rig.run(30)
    assert b.state is BridgeState.DISABLED and own_states(rig)[9] in DISABLED_STATES


def test_the_can_master_repeats_a_disable_word_while_the_drive_is_powered(robot):
    """The CANopen master sends RPDO2 on change and in every cycle the drive is not where the
    word leads; a drive already there is not sent it again (the bus load of the steady state)."""
    r = CanRig(robot)
    try:
        r.ready()
        master = r.lb.transport
        frames = []
        send = master._send

        def recording(bus, cob, data):
            frames.append(cob)
            return send(bus, cob, data)
        master._send = recording
        node = next(s.node_id for s in master.slots if s.joint == 2)      # fr_knee
        r.run(20)
        assert frames.count(RPDO2 + node) == 0            # disabled and told to disable: nothing to repeat
        r.deafen(2)
        r.force(2, State.OPERATION_ENABLED)
        frames.clear()
        r.run(20)
        assert frames.count(RPDO2 + node) >= 19, frames.count(RPDO2 + node)
    finally:
        r.close()


def test_a_drive_falling_back_while_enabling_gets_no_enabling_word_and_enabling_ends_naming_it(rig):
    rig.ready()
    rig.deafen(0)                                         # fr_shoulder never follows: enabling lasts
    sent = record_words(rig)
    ok, why = rig.bridge.request_enable()
    assert ok, why
    for _ in range(20):
        rig.run(1)
        if rig.state(7) is State.OPERATION_ENABLED:
            break
    assert rig.state(7) is State.OPERATION_ENABLED and rig.bridge.state is BridgeState.ENABLING
    rig.force(7, State.SWITCH_ON_DISABLED)                # hr_hip drops out (its enable input)
    n = len(sent)
    rig.run(int((rig.bridge.safe_hold_time + STOP_TIMEOUT) * 1000) + 50)
    b = rig.bridge
    assert "hr_hip" in b.cause and "left the enabling path" in b.cause, b.cause
    after = [(st[7], cws[7]) for _, st, cws in sent[n + 1:]]
    assert not [w for w in after if w in TOWARD_ENABLED], after[:10]
    assert b.state is not BridgeState.ENABLING
    rig.deafen(0, False)
    rig.run(50)
    assert b.state is BridgeState.DISABLED and all(s in DISABLED_STATES for s in own_states(rig))


@pytest.mark.parametrize("safe_hold_time", [2.5, 5.0])
def test_shutdown_with_a_long_safe_hold_disables_every_drive_within_its_budget(robot, safe_hold_time):
    settings = config.with_values(config.load("bridge"), {"safety.safe_hold_time": safe_hold_time})
    r = CanRig(robot, settings)
    try:
        enable(r)
        t0 = r.clock.t
        assert r.bridge.shutdown() is True
        elapsed = r.clock.t - t0
        assert all(s in DISABLED_STATES for s in own_states(r)), own_states(r)
        assert safe_hold_time <= elapsed <= safe_hold_time + QUICK_STOP_TIME + STOP_TIMEOUT + SHUTDOWN_MARGIN + 0.01
        assert r.bridge.not_disabled == []
    finally:
        r.lb.emulator.close()


def test_shutdown_names_the_drive_it_cannot_disable_and_ends_within_its_budget(rig):
    enable(rig)
    rig.deafen(10)                                        # hl_hip ignores every word
    t0 = rig.clock.t
    assert rig.bridge.shutdown() is False
    elapsed = rig.clock.t - t0
    b = rig.bridge
    assert b.not_disabled == ["hl_hip"] and "hl_hip" in b.error, (b.not_disabled, b.error)
    assert elapsed <= b.safe_hold_time + QUICK_STOP_TIME + STOP_TIMEOUT + SHUTDOWN_MARGIN + 0.01, elapsed
    assert [j for j, s in enumerate(own_states(rig)) if s not in DISABLED_STATES] == [10]


def test_shutdown_of_a_disabled_bridge_disables_a_drive_that_enabled_itself(rig):
    rig.ready()
    rig.force(3, State.OPERATION_ENABLED)                 # fl_shoulder
    assert rig.bridge.shutdown() is True
    assert all(s in DISABLED_STATES for s in own_states(rig)), own_states(rig)


def test_a_command_that_arrived_while_enabling_does_not_move_the_motors_in_active(robot):
    r = CanRig(robot)
    try:
        r.ready()
        theta0 = r.lb.emulator.theta.copy()
        assert r.bridge.request_enable()[0]
        r.bridge.set_command(theta0 + 0.1)                # arrives while ENABLING, then nothing
        for _ in range(20):
            r.run(1)
            if r.bridge.state is BridgeState.ACTIVE:
                break
        assert r.bridge.state is BridgeState.ACTIVE
        moved = []
        for _ in range(30):
            r.run(1)
            moved.append(float(np.max(np.abs(r.lb.emulator.theta - theta0))))
        assert max(moved) < 1e-4, max(moved)      # the plant settling, not a step towards +0.1 rad
        # a command that arrives in ACTIVE is followed (through the limiter)
        r.run(20, lambda k: theta0 + 0.01)
        assert float(np.max(np.abs(r.lb.emulator.theta - theta0))) > 1e-3
    finally:
        r.close()


def _path_rank(state):
    return PATH.index(state) if state in PATH else -1


def run_random(robot, kind, seed, cycles=1500):
    """Forced drive states at random cycles; every cycle checks the invariants. Returns counts."""
    rng = np.random.default_rng(seed)
    r = RIGS[kind](robot)
    counts = {"forced": 0, "enables": 0, "unsolicited": 0, "left_path": 0, "toward_words": 0}
    try:
        r.ready()
        theta0 = robot.theta0("standing")
        sent = record_words(r)
        b = r.bridge
        rank_since_enable = None          # per drive: the furthest the bridge saw it get since the enable
        fell = set()                      # drives the bridge saw fall back since the accepted enable
        forced_at = {}                    # drive -> cycle it was forced powered outside the enabled modes
        for cycle in range(cycles):
            if b.state is BridgeState.DISABLED and rng.random() < 0.02:
                ok, _ = b.request_enable()
                if ok:
                    counts["enables"] += 1
                    rank_since_enable = [_path_rank(s) for s in b.transport.states()]
                    fell = set()
            elif b.state in (BridgeState.ACTIVE, BridgeState.ENABLING) and rng.random() < 0.003:
                b.request_disable("test: disable")
            p = 0.3 if b.state is BridgeState.ENABLING else 0.02
            if rng.random() < p:
                j = int(rng.integers(N_JOINTS))
                st = [State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON,
                      State.SWITCH_ON_DISABLED, State.QUICK_STOP_ACTIVE][int(rng.integers(5))]
                r.force(j, st)
                counts["forced"] += 1
                if st in POWERED and b.state not in (BridgeState.ENABLING, BridgeState.ACTIVE):
                    forced_at[j] = cycle
            n = len(sent)
            was_enabling = b.state is BridgeState.ENABLING
            was_unsolicited = b.state is BridgeState.ERROR and "powered while disabled" in b.cause
            r.run(1, lambda k, c=cycle: theta0 + 0.01 * np.sin(c * 0.01))
            for mode, known, cws in sent[n:]:
                for j in range(N_JOINTS):
                    if (known[j], cws[j]) in TOWARD_ENABLED:
                        counts["toward_words"] += 1
                        assert mode is BridgeState.ENABLING and rank_since_enable is not None, \
                            f"{kind} seed {seed} cycle {cycle}: 0x{cws[j]:02X} to joint {j} in {known[j]} while {mode}"
                        assert j not in fell, \
                            f"{kind} seed {seed} cycle {cycle}: enabling word to joint {j} after it fell back"
            known = list(b.transport.states())
            if was_enabling and rank_since_enable is not None:
                newly = set()
                for j, s in enumerate(known):
                    rk = _path_rank(s)
                    if (rk < rank_since_enable[j] or rk < 0) and j not in fell:
                        newly.add(j)
                    rank_since_enable[j] = max(rank_since_enable[j], rk)
                if newly:
                    # seen in this cycle: enabling ends in this cycle, naming the drive (or another fault)
                    counts["left_path"] += 1
                    assert b.state is not BridgeState.ENABLING, f"{kind} seed {seed} cycle {cycle}: still enabling"
                    assert any(b.names[j] in b.cause for j in newly) or "fault" in b.cause, (seed, cycle, b.cause)
                    fell |= newly
            if b.state is BridgeState.ERROR and "powered while disabled" in b.cause and not was_unsolicited:
                counts["unsolicited"] += 1
            # DISABLED is never shown with a drive the bridge knows to be powered
            if b.state is BridgeState.DISABLED:
                assert all(s in DISABLED_STATES for s in known), f"{kind} seed {seed} cycle {cycle}: {known}"
            # a drive forced powered outside the enabled modes is disabled (its own state) soon
            for j, at in list(forced_at.items()):
                if b.state in (BridgeState.ENABLING, BridgeState.ACTIVE):
                    del forced_at[j]
                elif r.state(j) in DISABLED_STATES:
                    del forced_at[j]
                else:
                    assert cycle - at <= 40 + int((b.safe_hold_time + STOP_TIMEOUT) * 1000), \
                        f"{kind} seed {seed}: joint {j} still {r.state(j)} {cycle - at} cycles after it powered itself"
        assert r.bridge.shutdown() is True
        assert all(s in DISABLED_STATES for s in own_states(r))
    finally:
        if kind == "can":
            r.lb.emulator.close()
    return counts


@pytest.mark.parametrize("kind", list(RIGS))
def test_forced_drive_states_at_random_cycles_keep_the_invariants(robot, kind):
    totals = {}
    for seed in range(6):
        for k, v in run_random(robot, kind, seed).items():
            totals[k] = totals.get(k, 0) + v
    print(kind, totals)
    assert totals["forced"] >= 80 and totals["enables"] >= 12
    assert totals["unsolicited"] >= 10 and totals["left_path"] >= 3 and totals["toward_words"] >= 30
