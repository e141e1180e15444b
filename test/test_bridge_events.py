"""The bridge's safe-state invariants (bridge/core.py docstring, docs/safety.md) over seeded
random sequences of events: enable/disable requests, e-stops and their resets, fault
resets, drive faults, drives dropping out of operation enabled or ignoring controlwords,
sensor-board dropouts and invalid flags, exceptions, good, NaN and missing commands.

The drives are CiA 402 state machines behind an in-memory transport (no CAN), so every
controlword the bridge sends is seen with the state it was sent to. The oracles are the
test's own: which controlwords move a drive towards operation enabled is decided by the
command bits CiA 402 defines (TOWARD_ENABLED), and whether an enable request must be
accepted or refused by the rules of docs/safety.md applied to what the test injected and to
the drives' own states (EnableRules), never by the bridge's answer."""
from pathlib import Path

import numpy as np
import yaml

from ebert_control import config
from ebert_control.boards.protocol import Sample
from ebert_control.bridge.core import (
    DISABLED_STATES,
    EXCEPTION_LIMIT,
    FAULT_RESET_CYCLES,
    STOP_TIMEOUT,
    Bridge,
    BridgeState,
)
from ebert_control.drives.cia402 import DriveStateMachine, State
from ebert_control.drives.interface import DriveInterface, Feedback
from ebert_control.robot import N_JOINTS

# CiA 402 device control commands, by the controlword bits that select them (bit 7 fault
# reset, bit 3 enable operation, bit 2 quick stop (0 = active), bit 1 enable voltage, bit 0
# switch on): (mask, value)
SHUTDOWN = (0x87, 0x06)               # 0xxx x110
SWITCH_ON = (0x8F, 0x07)              # 0xxx 0111
ENABLE_OPERATION = (0x8F, 0x0F)       # 0xxx 1111
# the transitions towards operation enabled: (from state, command); a fault reset is a rising
# edge of bit 7 from FAULT (transition 15)
TRANSITIONS = {(State.SWITCH_ON_DISABLED, SHUTDOWN),              # 2
               (State.READY_TO_SWITCH_ON, SWITCH_ON),             # 3
               (State.READY_TO_SWITCH_ON, ENABLE_OPERATION),      # 3 + 4
               (State.SWITCHED_ON, ENABLE_OPERATION),             # 4
               (State.QUICK_STOP_ACTIVE, ENABLE_OPERATION)}       # 16


class _TowardEnabled:
    """`(state, controlword) in TOWARD_ENABLED`: the word takes a drive in that state towards
    operation enabled (a transition above, or the fault-reset bit to a drive in fault)."""

    def __contains__(self, pair) -> bool:
        state, cw = pair
        if cw & 0x80:
            return state in (State.FAULT, State.FAULT_REACTION_ACTIVE)
        return any(state is st and cw & mask == value for st, (mask, value) in TRANSITIONS)


TOWARD_ENABLED = _TowardEnabled()

LIMITS = yaml.safe_load((Path(__file__).resolve().parent.parent / "config" / "bridge.yaml").read_text()
                        )["safety"]["position_limits"]
OFF = (State.SWITCH_ON_DISABLED, State.NOT_READY_TO_SWITCH_ON, State.FAULT)      # power stage off
IN_FAULT = (State.FAULT, State.FAULT_REACTION_ACTIVE)


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class FakeDrives(DriveInterface):
    def __init__(self, theta0):
        self.sms = [DriveStateMachine() for _ in range(N_JOINTS)]
        for sm in self.sms:
            sm.initialise()
        self.theta = np.array(theta0, dtype=float)
        self.deaf = set()
        self.pending_faults = []
        self.raise_next = None
        self.sent = []                       # (bridge mode, states before, controlwords) per exchange
        self.bridge = None
        self.closed = False

    def exchange(self, targets, controlwords):
        if self.closed:
            raise OSError("transport closed")
        if self.raise_next is not None:
            exc, self.raise_next = self.raise_next, None
            raise exc
        before = [sm.state for sm in self.sms]
        cws = [int(c) for c in controlwords]
        self.sent.append((self.bridge.state, before, cws))
        for j, sm in enumerate(self.sms):
            if j not in self.deaf:
                sm.apply(cws[j])
            sm.step()
            if sm.state is State.OPERATION_ENABLED:
                self.theta[j] = targets[j]
        fb = Feedback()
        fb.theta[:] = self.theta
        fb.fresh[:] = True
        return fb

    def states(self):
        return [sm.state for sm in self.sms]

    def configure(self):
        pass

    def faults(self):
        out, self.pending_faults = self.pending_faults, []
        return out

    def close(self):
        self.closed = True


class FakeBoard:
    def __init__(self, q):
        self.q = np.array(q, dtype=float)
        self.alive = True
        self.flags = 0x03
        self.nan = False
        self.raising = 0                     # cycles left that raise
        self.t_us = 0

    def poll(self):
        if self.raising:
            self.raising -= 1
            raise RuntimeError("board parser bug")
        self.t_us += 1000
        if not self.alive:
            return []
        q = self.q.copy()
        if self.nan:
            q[3] = np.nan
        return [Sample(0, self.t_us, q, np.zeros(3), np.array([0.0, 0.0, 9.81]), self.flags)]

    def close(self):
        pass


class EnableRules:
    """Whether an enable request must be refused, and why, by docs/safety.md's rules applied to
    what the test knows: the e-stop it latched and released, the fault reset it started, the
    drives' own states and positions, the last sample the board delivered. The bridge's mode
    is its output the rules name (refused unless DISABLED)."""

    def __init__(self, robot, bridge, drives, board):
        self.bridge, self.drives, self.board = bridge, drives, board
        self.lower = np.array([LIMITS[n.split("_", 1)[1]][0] for n in robot.joint_names])
        self.upper = np.array([LIMITS[n.split("_", 1)[1]][1] for n in robot.joint_names])
        self.estop = False
        self.resetting = 0                    # exchanges of a fault reset still to come
        self.sample = None                    # the last sample the board delivered
        self.fresh = False                    # the last poll delivered one
        poll = board.poll

        def watched_poll():
            self.fresh = False
            out = poll()
            if out:
                self.sample, self.fresh = out[-1], True
            return out

        board.poll = watched_poll

    def reasons(self) -> tuple[list[str], bool]:
        """(the refusals the rules require, as the starts of the bridge's messages; whether the
        sensor data is known valid: a valid sample delivered by the last poll)."""
        out = []
        if self.estop:
            out.append("e-stop latched")
        if self.bridge.state is BridgeState.ERROR:
            out.append("error: ")
        elif self.bridge.state is not BridgeState.DISABLED:
            out.append("cannot enable while")
        own = self.drives.states()
        if any(s in IN_FAULT for s in own):
            out.append("drive in fault: ")
        if any(s not in OFF for s in own):
            out.append("drives not disabled: ")
        if self.resetting:
            out.append("fault reset in progress")
        s = self.sample
        link_ok = s is not None and bool(s.flags & 0x02) and bool(np.isfinite(s.q).all())
        imu_ok = s is not None and bool(s.flags & 0x01)
        if s is None:
            out.append("no sensor-board data yet")
        elif not link_ok:
            out.append("link sensors invalid")
        elif not imu_ok:
            out.append("IMU invalid")
        theta = self.drives.theta
        if np.any(theta < self.lower) or np.any(theta > self.upper):
            out.append("motor positions outside the joint position limits")
        return out, self.fresh and link_ok and imu_ok

    def request(self, seed) -> bool:
        """request_enable(), checked against the rules; returns whether it was accepted."""
        must_refuse, sensors_known = self.reasons()
        ok, why = self.bridge.request_enable()
        if must_refuse:
            assert not ok and why.startswith(tuple(must_refuse)), \
                f"seed {seed}: enable {'accepted' if ok else f'refused for {why!r}'}; the rules refuse: {must_refuse}"
        elif sensors_known:
            assert ok, f"seed {seed}: enable refused ({why}) though no rule refuses it"
        else:                                  # the board is silent: a dropout may have invalidated its data
            assert ok or why.startswith(("link sensors invalid", "IMU invalid")), f"seed {seed}: {why}"
        return ok


FAULT_EVENTS = ("e_stop", "disable", "drive_fault", "drop_out", "deaf", "deaf_and_disable", "board_dropout",
                "link_invalid", "imu_invalid", "nan_link", "exchange_exception", "board_exception")
OTHER_EVENTS = ("enable", "enable", "enable", "enable", "reset_e_stop", "reset_faults", "heal", "heal", "commands_on",
                "commands_off", "nan_command", "short_command")


def run_sequence(robot, seed, cycles):
    rng = np.random.default_rng(seed)
    settings = config.load("bridge")
    theta0 = robot.theta0("standing")
    clock = Clock()
    drives = FakeDrives(theta0)
    board = FakeBoard(theta0)
    bridge = Bridge(robot, settings, drives, board, clock=clock, sleep=lambda dt: None)
    drives.bridge = bridge
    rules = EnableRules(robot, bridge, drives, board)
    T = bridge.safe_hold_time + STOP_TIMEOUT + bridge.sensor_timeout + 0.1
    last_fault_at = None                      # time of the first fault since the bridge was last DISABLED
    enable_accepted = False                   # since the bridge last was DISABLED
    reset_window = 0                          # exchanges in which a fault reset may be sent
    commanding = True
    counts = {"cycles": 0, "events": 0, "enables": 0, "checks_after_fault": 0, "toward_enabled_words": 0,
              "checks_in_error": 0, "checks_disabled": 0, "enables_refused": 0}
    for _ in range(cycles):
        clock.t += 0.001
        if bridge.state is BridgeState.DISABLED and rng.random() < 0.01:
            # an operator: clear what is wrong, release the e-stop, reset faults, enable
            drives.deaf.clear()
            board.alive, board.flags, board.nan = True, 0x03, False
            rules.estop = rules.estop and bridge.state is not BridgeState.DISABLED
            bridge.reset_e_stop()
            faulted = any(st is State.FAULT for st in drives.states())
            if bridge.reset_faults()[0]:
                reset_window = FAULT_RESET_CYCLES
                rules.resetting = FAULT_RESET_CYCLES if faulted else 0
            ok = rules.request(seed)
            counts["enables_refused"] += not ok
            if ok:
                enable_accepted = True
                last_fault_at = None
                counts["enables"] += 1
        elif rng.random() < 0.008:
            kind = rng.choice(FAULT_EVENTS) if rng.random() < 0.4 else rng.choice(OTHER_EVENTS)
            counts["events"] += 1
            j = int(rng.integers(N_JOINTS))
            if kind == "enable":
                ok = rules.request(seed)
                counts["enables_refused"] += not ok
                if ok:
                    enable_accepted = True
                    last_fault_at = None
                    counts["enables"] += 1
            elif kind == "reset_e_stop":
                rules.estop = rules.estop and bridge.state is not BridgeState.DISABLED   # only while DISABLED
                bridge.reset_e_stop()
            elif kind == "reset_faults":
                faulted = any(st is State.FAULT for st in drives.states())
                if bridge.reset_faults()[0]:
                    reset_window = FAULT_RESET_CYCLES
                    rules.resetting = FAULT_RESET_CYCLES if faulted else 0
            elif kind == "heal":
                drives.deaf.clear()
                board.alive, board.flags, board.nan = True, 0x03, False
            elif kind == "commands_on":
                commanding = True
            elif kind == "commands_off":
                commanding = False
            elif kind == "nan_command":
                bridge.set_command([np.nan] * N_JOINTS)
            elif kind == "short_command":
                bridge.set_command(theta0[:5])
            else:
                fault_now = True
                if kind == "e_stop":
                    bridge.e_stop("e-stop (test)")
                    rules.estop = True
                elif kind == "disable":
                    bridge.request_disable()
                elif kind == "drive_fault":
                    drives.sms[j].fault()
                    drives.pending_faults.append(f"drive {j}: emergency 0x2310")
                elif kind == "drop_out":
                    if drives.sms[j].state is State.OPERATION_ENABLED:
                        drives.sms[j].state = State.SWITCH_ON_DISABLED
                elif kind == "deaf":
                    on = [k for k, sm in enumerate(drives.sms) if sm.state is State.OPERATION_ENABLED]
                    drives.deaf.add(int(rng.choice(on)) if on else j)
                    fault_now = False             # not a fault by itself: only a stop shows it
                elif kind == "deaf_and_disable":          # a drive that will not disable
                    on = [k for k, sm in enumerate(drives.sms) if sm.state is State.OPERATION_ENABLED]
                    drives.deaf.add(int(rng.choice(on)) if on else j)
                    bridge.request_disable()
                elif kind == "board_dropout":
                    board.alive = False
                elif kind == "link_invalid":
                    board.flags &= ~0x02
                elif kind == "imu_invalid":
                    board.flags &= ~0x01
                elif kind == "nan_link":
                    board.nan = True
                elif kind == "exchange_exception":
                    drives.raise_next = ValueError("bad plant value")
                elif kind == "board_exception":
                    board.raising = int(rng.choice([1, 2, EXCEPTION_LIMIT + 1]))
                if fault_now and bridge.state is not BridgeState.DISABLED and last_fault_at is None:
                    last_fault_at = clock.t       # the first fault the bridge has not yet come to rest from
        if commanding and rng.random() < 0.95:
            bridge.set_command(theta0 + rng.normal(0, 0.05, N_JOINTS))
        n_sent = len(drives.sent)
        bridge.cycle()                                        # never raises
        counts["cycles"] += 1
        for mode, before, cws in drives.sent[n_sent:]:
            for j, (st, cw) in enumerate(zip(before, cws, strict=True)):
                if (st, cw) in TOWARD_ENABLED:
                    counts["toward_enabled_words"] += 1
                    if cw & 0x80:
                        assert reset_window > 0, f"seed {seed}: fault reset of {j} without reset_faults"
                    else:
                        assert mode is BridgeState.ENABLING and enable_accepted, \
                            f"seed {seed}: controlword 0x{cw:02X} to drive {j} in {st} while {mode}"
            if reset_window:
                reset_window -= 1
            if rules.resetting:
                rules.resetting -= 1
        if bridge.state is BridgeState.DISABLED:
            enable_accepted = False
            last_fault_at = None
            # DISABLED is what the drives themselves are in, not what the bridge believes
            assert all(st in DISABLED_STATES for st in drives.states()), (seed, drives.states())
            counts["checks_disabled"] += 1
        if bridge.fatal:
            # unrecoverable: what could be disabled was, and the bridge let go of the hardware
            assert drives.closed
            powered = [j for j, st in enumerate(drives.states()) if st not in DISABLED_STATES]
            assert all(bridge.names[j] in bridge.fatal for j in powered), (seed, bridge.fatal)
            break
        if last_fault_at is not None and clock.t - last_fault_at >= T:
            counts["checks_after_fault"] += 1
            powered = [j for j, st in enumerate(drives.states()) if st not in DISABLED_STATES]
            if powered:
                counts["checks_in_error"] += 1
                assert bridge.state is BridgeState.ERROR, \
                    f"seed {seed}: {T:.2f} s after a fault: {bridge.state}, powered {powered}, cause {bridge.cause}"
                assert all(bridge.names[j] in bridge.error for j in powered), (seed, bridge.error)
    return counts


def test_safe_state_invariants_over_random_event_sequences(robot):
    totals = {}
    for seed in range(24):
        for k, v in run_sequence(robot, seed, 2500).items():
            totals[k] = totals.get(k, 0) + v
    print(totals)
    # the sequences did exercise what they check
    assert totals["cycles"] >= 55_000
    assert totals["enables"] >= 50 and totals["checks_after_fault"] >= 500 and totals["checks_disabled"] >= 5000
    assert totals["toward_enabled_words"] >= 100 and totals["checks_in_error"] >= 100
    assert totals["enables_refused"] >= 50                     # the rules' refusals were exercised too


def test_the_controlword_oracle_is_cia402s_command_bits():
    """TOWARD_ENABLED against words the standard lists (and bits it ignores for the command)."""
    assert (State.SWITCH_ON_DISABLED, 0x06) in TOWARD_ENABLED
    assert (State.SWITCH_ON_DISABLED, 0x0E) in TOWARD_ENABLED            # shutdown ignores bit 3
    assert (State.READY_TO_SWITCH_ON, 0x07) in TOWARD_ENABLED
    assert (State.SWITCHED_ON, 0x1F) in TOWARD_ENABLED                   # enable operation, bit 4 set
    assert (State.QUICK_STOP_ACTIVE, 0x0F) in TOWARD_ENABLED
    assert (State.FAULT, 0x80) in TOWARD_ENABLED
    for state in State:
        assert (state, 0x00) not in TOWARD_ENABLED                        # disable voltage
        assert (state, 0x02) not in TOWARD_ENABLED                        # quick stop
    assert (State.OPERATION_ENABLED, 0x0F) not in TOWARD_ENABLED          # stays: not towards
    assert (State.SWITCHED_ON, 0x07) not in TOWARD_ENABLED                # disable operation from switched on
    assert (State.SWITCH_ON_DISABLED, 0x0F) not in TOWARD_ENABLED         # no transition from there
    assert (State.OPERATION_ENABLED, 0x80) not in TOWARD_ENABLED
