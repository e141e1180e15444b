"""The hardware bridge, one cycle at a time: drives + sensor board + safety (no ROS).

Modes and what the drives are told (docs/safety.md has the full table):
  DISABLED   every drive: disable voltage. Enabling happens only on request_enable(), accepted
             only with the e-stop released, valid sensor data, the motors within the position
             limits and no drive in fault. A drive that reports a powered state here (it enabled
             itself: its own logic, a local enable input, a second master) makes it ERROR at once,
             named in the cause and the error.
  ENABLING   every drive towards operation enabled; ACTIVE once all are, the safe state after 1 s.
             A drive that leaves the enabling path (falls back to an earlier state, quick stop,
             fault) sends the bridge to the safe state naming it, and gets no enabling word again.
  ACTIVE     the limited command (only commands that arrived in ACTIVE); a drive that leaves
             operation enabled sends the bridge to the safe state naming it, and is never driven
             back up.
  SAFE_HOLD  the drives that were operation enabled when it began hold the last safe position
             for safe_hold_time; every other drive is told to disable voltage (a safe state never
             enables anything).
  STOPPING   quick stop, then disable voltage. DISABLED once every drive reports disabled; after
             STOP_TIMEOUT with some still powered: ERROR.
  ERROR      drives still powered after the stop, or powered while disabled (named in `error`):
             quick stop / disable voltage every cycle, enabling refused; DISABLED once every drive
             reports disabled.

Events: the e-stop quick-stops at once (STOPPING); the command watchdog, a sensor dropout or
invalid sensor data, a drive fault or drop-out, a bus error, an exception in the cycle and a
disable request hold first (SAFE_HOLD). Fault reset is only reset_faults() (DISABLED).

Invariants (tested over random event sequences in test/test_bridge_events.py and, on both
transports, test/test_bridge_drive_states.py):
  - a controlword that takes a drive towards operation enabled (shutdown, switch on, enable
    operation from any state but operation enabled, fault reset) is sent only in ENABLING,
    which only an accepted request_enable() enters, and never to a drive that has left the
    enabling path since; or (fault reset) by reset_faults();
  - whatever the bridge's state, a drive in a powered state it should not be in is told to
    disable (or quick stop) in every cycle's controlwords; the transports never drop such a
    word as unchanged (drives/canopen.py repeats a controlword until the drive reports the
    state it leads to; EtherCAT sends the whole process image every cycle);
  - within safe_hold_time + STOP_TIMEOUT + 0.1 s of any fault every drive reports disabled,
    or the state is ERROR and `error` names every drive still powered;
  - shutdown() returns once no drive is powered, or after safe_hold_time + QUICK_STOP_TIME +
    STOP_TIMEOUT + SHUTDOWN_MARGIN of its clock naming the drives it could not disable
    (`not_disabled`), whatever those values are;
  - cycle() never raises: an exception is a fault (the safe state); EXCEPTION_LIMIT of them
    in a row is unrecoverable: disable what can be disabled, close the buses, `fatal` says why.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from ..drives.cia402 import PATH_RANK, Command, State, controlword_towards
from ..drives.interface import DriveError, DriveInterface, Feedback
from ..robot import N_JOINTS, Robot
from .calibration import calibrated
from .safety import CommandLimiter, validate_command
from .sensors import FeedbackWatchdog, SensorMonitor

STOP_TIMEOUT = 1.0            # s in STOPPING before drives still powered make it ERROR
QUICK_STOP_TIME = 0.05        # s in quick stop active before disable voltage
EXCEPTION_LIMIT = 5           # exceptions in consecutive cycles: unrecoverable
FAULT_RESET_CYCLES = 3        # low, high (the rising edge), low
DROP_OUT = "drive left operation enabled"
LEFT_ENABLING = "drive left the enabling path"
UNSOLICITED = "drive powered while disabled"
SHUTDOWN_MARGIN = 0.1          # s beyond the hold and the stop that shutdown() keeps trying
SHUTDOWN_MIN_CYCLES = 3        # cycles shutdown() always runs: fresh drive states before it decides
CAUSE_WINDOW = 0.02           # s after entering SAFE_HOLD in which further faults join the cause

DISABLED_STATES = (State.SWITCH_ON_DISABLED, State.NOT_READY_TO_SWITCH_ON, State.FAULT)
FAULT_STATES = (State.FAULT, State.FAULT_REACTION_ACTIVE)
_DISABLE = int(Command.DISABLE_VOLTAGE)
_ENABLE = int(Command.ENABLE_OPERATION)
_QUICK_STOP = int(Command.QUICK_STOP)
# ENABLING: the word for each state on the enabling path (cia402.TOWARDS); a drive anywhere
# else (quick stop, fault) is not taken up from there but told to disable voltage. A drive
# whose rank on the path (cia402.PATH_RANK) falls while ENABLING has left the path.
_ENABLING_WORD: dict[State, int] = {s: int(controlword_towards(s, State.OPERATION_ENABLED))
                                   for s in PATH_RANK if s is not State.NOT_READY_TO_SWITCH_ON}


class BridgeState(Enum):
    DISABLED = "disabled"
    ENABLING = "enabling"
    ACTIVE = "active"
    SAFE_HOLD = "safe hold"
    STOPPING = "stopping"
    ERROR = "error"


@dataclass
class Counters:
    cycles: int = 0
    commands_accepted: int = 0
    commands_rejected: int = 0
    feedback_frames_lost: int = 0
    watchdog_holds: int = 0
    invalid_link_samples: int = 0
    invalid_imu_samples: int = 0
    exceptions: int = 0
    limiter: dict = field(default_factory=lambda: {"position": 0, "deflection": 0, "velocity": 0})


def _floats(a: Any) -> tuple[float, ...]:
    """A copy of 12 values as a tuple of Python floats (what the 1 kHz streams carry)."""
    return tuple(a.tolist()) if type(a) is np.ndarray else tuple(a)


@dataclass
class CycleResult:
    state: BridgeState
    theta: tuple[float, ...]   # the drives' feedback of this cycle, floats
    thetad: tuple[float, ...]
    torque: tuple[float, ...]
    q: Sequence[float]         # the sensor monitor's latest valid sample (lists of floats, replaced, never
    qd: Sequence[float]        # changed in place: no copy needed)
    gyro: Sequence[float]
    accel: Sequence[float]
    imu_valid: bool
    command: np.ndarray        # what was sent to the drives this cycle
    holding: bool              # the watchdog holds the last safe command
    board_time_us: int = -1    # the sensor board's time stamp of the sample in q, gyro, accel
    link_valid: bool = True    # q, qd come from a sample the board marked valid (and finite)


@dataclass(frozen=True)
class BridgeStatus:
    """What the bridge reports (the node's diagnostics): its state and why, the sensors'
    validity, the drives' states as last seen, and a copy of the counters."""

    state: BridgeState
    cause: str
    error: str
    fatal: str
    estop_latched: bool
    closed: bool
    have_sample: bool
    link_valid: bool
    imu_valid: bool
    drive_states: tuple[State, ...]
    counters: Counters


class Bridge:
    def __init__(self, robot: Robot, settings: Any, transport: DriveInterface, board: Any,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep):
        self.robot = robot
        self.settings = settings
        safety = settings.safety
        self.dt = 1.0 / settings.rate_hz
        # the description's calibration (joint zeros, gyro bias) applied at the hardware's edge
        self.transport, self.board = calibrated(robot, transport, board)
        self.clock = clock
        self.sleep = sleep
        self._closed = False
        self._shutdown_ok = False
        self.limiter = CommandLimiter(robot, safety.position_limits, safety.velocity_limit,
                                      safety.deflection_limit, self.dt)
        self.command_timeout = safety.command_timeout
        self.disable_timeout = safety.disable_timeout
        self.sensor_timeout = safety.sensor_timeout
        self.safe_hold_time = safety.safe_hold_time
        self.state = BridgeState.DISABLED
        self.cause = ""                         # why the bridge last left ACTIVE or refused
        self.fatal = ""                         # set when an unrecoverable error closed the buses
        self.error = ""                         # ERROR: the drives still powered after the stop
        self.estop_latched = False
        self.counters = Counters()
        self.feedback = Feedback()
        self.names = list(robot.joint_names)
        self._raw_command: list[float] | None = None     # the last accepted command, floats
        self._command_time = 0.0
        self._output: Any = np.zeros(N_JOINTS)          # the last command out (array or list of floats)
        self._state_since = clock()
        self._reset_cycles = 0                  # > 0: reset_faults in progress
        self._reset_joints: list[int] = []
        self.events: list[str] = []             # human-readable log, drained by the node
        # the parts: what the sensor board says, and whether every drive's feedback comes
        self.sensors = SensorMonitor(N_JOINTS, self.dt, self.sensor_timeout, clock(), self.events, self.counters)
        self.feedback_watchdog = FeedbackWatchdog(self.names, self.dt, self.sensor_timeout, clock(), self.counters)
        self._exceptions_in_row = 0
        self._last_fault = ("", 0.0)
        self._states = [State.NOT_READY_TO_SWITCH_ON] * N_JOINTS
        self._cw_key: tuple | None = None
        self._cw_last = np.full(N_JOINTS, _DISABLE, dtype=np.int64)
        self._path_rank = [0] * N_JOINTS         # ENABLING: the furthest each drive got on the path
        self._held = [False] * N_JOINTS           # SAFE_HOLD: the drives enabled when it began
        self.not_disabled: list[str] = []         # shutdown(): the drives it could not disable
        self._error_what = "drives still powered after the stop"

    # ---- requests ------------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        """The buses and the board are closed (shutdown, or an unrecoverable error)."""
        return self._closed

    def status(self) -> BridgeStatus:
        """The bridge's state for a report; never raises (drive states as last seen once closed)."""
        sn = self.sensors
        counters = dataclasses.replace(self.counters, limiter=dict(self.counters.limiter))
        try:
            states = tuple(self._states if self._closed else self.transport.states())
        except Exception:                        # noqa: BLE001 - a report never fails: the last states seen
            states = tuple(self._states)
        return BridgeStatus(self.state, self.cause, self.error, self.fatal, self.estop_latched, self._closed,
                            sn.have_sample, sn.link_valid, sn.imu_valid, states, counters)

    def set_command(self, positions: Any, now: float | None = None) -> str | None:
        """Offer a motor command; returns the refusal reason or None. The last good one is kept."""
        reason = validate_command(positions)
        if reason is not None:
            self.counters.commands_rejected += 1
            return reason
        self._raw_command = positions.tolist() if isinstance(positions, np.ndarray) else list(positions)
        self._command_time = self.clock() if now is None else now
        self.counters.commands_accepted += 1
        return None

    def reject_command(self, reason: str) -> str:
        """Count a command refused before it reached set_command (undecodable); returns the reason."""
        self.counters.commands_rejected += 1
        return reason

    def enable_refusal(self) -> str | None:
        """Why request_enable would be refused now, or None."""
        if self.fatal:
            return f"unrecoverable error: {self.fatal}"
        if self.estop_latched:
            return f"e-stop latched ({self.cause}): reset it first"
        if self.state is BridgeState.ERROR:
            return f"error: {self.error} ({self.cause})"
        if self.state is not BridgeState.DISABLED:
            return f"cannot enable while {self.state.value}"
        states = self.transport.states()
        faulted = [j for j, st in enumerate(states) if st in FAULT_STATES]
        if faulted:
            return (f"drive in fault: {self._describe(faulted, show_error=True)}: "
                    "call reset_faults first")
        powered = [j for j, st in enumerate(states) if st not in DISABLED_STATES]
        if powered:
            return f"drives not disabled: {self._describe(powered)}"
        if self._reset_cycles:
            return "fault reset in progress"
        if not self.sensors.have_sample:
            return "no sensor-board data yet"
        if not self.sensors.link_valid:
            return "link sensors invalid (sensor-board flags)"
        if not self.sensors.imu_valid:
            return "IMU invalid (sensor-board flags)"
        if not self.limiter.within_position_limits(self.feedback.theta):
            return "motor positions outside the joint position limits"
        return None

    def request_enable(self) -> tuple[bool, str]:
        reason = self.enable_refusal()
        if reason is not None:
            return False, reason
        self.cause = ""
        self._path_rank = [PATH_RANK.get(s, -1) for s in self.transport.states()]
        self._set_state(BridgeState.ENABLING, "enable requested")
        self._output = self.feedback.theta.copy()
        self._raw_command = None
        self._command_time = self.clock()
        return True, "enabling"

    def request_disable(self, cause: str = "disable requested") -> None:
        if self.state in (BridgeState.ACTIVE, BridgeState.ENABLING):
            self._safe_state(cause)

    def e_stop(self, cause: str = "e-stop") -> None:
        """Latch the e-stop: quick stop at once (no hold) from any powered state."""
        self.estop_latched = True
        if self.state in (BridgeState.ACTIVE, BridgeState.ENABLING, BridgeState.SAFE_HOLD):
            self.cause = cause
            self._set_state(BridgeState.STOPPING, cause)
        else:
            if self.state is BridgeState.DISABLED:
                self.cause = cause
            self.events.append(f"{cause}: latched")

    def reset_e_stop(self) -> tuple[bool, str]:
        if self.state is not BridgeState.DISABLED:
            return False, f"cannot reset while {self.state.value}"
        self.estop_latched = False
        return True, "e-stop reset"

    def reset_faults(self) -> tuple[bool, str]:
        """The only fault reset: a rising edge of the fault-reset bit to every drive in FAULT,
        while DISABLED. The drives go to switch on disabled; nothing is enabled."""
        if self.state is not BridgeState.DISABLED:
            return False, f"cannot reset faults while {self.state.value}"
        faulted = [j for j, st in enumerate(self.transport.states()) if st is State.FAULT]
        if not faulted:
            return True, "no drive in fault"
        self._reset_joints = faulted
        self._reset_cycles = FAULT_RESET_CYCLES
        self._cw_key = None
        names = self._describe(faulted, show_error=True)
        self.events.append(f"fault reset requested: {names}")
        return True, f"fault reset sent to {names}"

    def set_velocity_limit(self, v: float) -> None:
        self.limiter.set_velocity_limit(v)

    # ---- the cycle -------------------------------------------------------------------------------
    def _describe(self, joints: list[int], show_error: bool = False) -> str:
        states = self.transport.states() if not self._closed else self._states
        out = []
        for j in joints:
            text = f"{self.names[j]} ({states[j].value}"
            if show_error:
                text += f", error 0x{int(self.feedback.error_code[j]):04X}"
            out.append(text + ")")
        return ", ".join(out)

    def _set_state(self, state: BridgeState, cause: str) -> None:
        self.state = state
        self._state_since = self.clock()
        self._cw_key = None
        self.events.append(f"{state.value}: {cause}")

    def _safe_state(self, cause: str) -> None:
        """Hold, then stop. Never raises (no I/O, no formatting of foreign objects)."""
        if self.state not in (BridgeState.ACTIVE, BridgeState.ENABLING):
            return
        self.cause = cause
        self._held = [s is State.OPERATION_ENABLED for s in self._states]
        self._set_state(BridgeState.SAFE_HOLD, cause)

    def _controlwords(self, states: list[State]) -> np.ndarray:
        # Steady state (all drives as they should be in this state): the same words as last cycle.
        key = (self.state, tuple(states))
        if key == self._cw_key and self.state in (BridgeState.ACTIVE, BridgeState.DISABLED) and not self._reset_cycles:
            return self._cw_last
        self._cw_key = key
        self._cw_last = self._controlwords_for(states)
        return self._cw_last

    def _controlwords_for(self, states: list[State]) -> np.ndarray:
        state = self.state
        if state is BridgeState.DISABLED:
            cw = [_DISABLE] * N_JOINTS
            if self._reset_cycles:
                high = self._reset_cycles == FAULT_RESET_CYCLES - 1
                for j in self._reset_joints:
                    cw[j] = int(Command.FAULT_RESET) if high else _DISABLE
            return np.array(cw, dtype=np.int64)
        if state is BridgeState.ENABLING:
            return np.array([_ENABLING_WORD.get(s, _DISABLE) for s in states], dtype=np.int64)
        if state is BridgeState.ACTIVE:
            # drives that are enabled stay enabled; any other is told to disable
            return np.array([_ENABLE if s is State.OPERATION_ENABLED else _DISABLE for s in states],
                            dtype=np.int64)
        if state is BridgeState.SAFE_HOLD:
            # the drives enabled when the hold began hold; any other (one that enabled itself
            # since included) is told to disable
            held = self._held
            return np.array([_ENABLE if s is State.OPERATION_ENABLED and held[j] else _DISABLE
                             for j, s in enumerate(states)], dtype=np.int64)
        if state is BridgeState.ERROR:
            # drives still powered: quick stop and disable voltage in turn, 10 cycles each, so
            # that a drive which missed one (event PDOs go out on change only) gets it again
            word = _QUICK_STOP if (self.counters.cycles // 10) % 2 else _DISABLE
            return np.array([_DISABLE if s in DISABLED_STATES else word for s in states], dtype=np.int64)
        # STOPPING: quick stop the enabled ones, disable voltage once at rest
        late = self.clock() - self._state_since > QUICK_STOP_TIME
        return np.array([_QUICK_STOP if s is State.OPERATION_ENABLED or (s is State.QUICK_STOP_ACTIVE and not late)
                         else _DISABLE for s in states], dtype=np.int64)

    def _target(self, now: float) -> tuple[Any, bool]:
        if self.state is BridgeState.ACTIVE:
            age = now - self._command_time
            if age > self.disable_timeout:
                self._safe_state(f"command watchdog: no fresh command for {age * 1e3:.0f} ms")
                return self._output, True
            if self._raw_command is None or age > self.command_timeout or not self.sensors.link_valid:
                self.counters.watchdog_holds += 1
                return self._output, True
            out, flags = self.limiter.limit_values(self._raw_command, self._output, self.sensors.q)
            for k in flags:
                self.counters.limiter[k] += 1
            return out, False
        if self.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING, BridgeState.ERROR):
            return self._output, True
        # disabled or enabling: follow the measured position so enabling never jumps
        return self.feedback.theta.copy(), False

    def cycle(self) -> CycleResult:
        """One cycle. Never raises: an exception is a fault, EXCEPTION_LIMIT in a row fatal."""
        if self._closed:
            return self._result(self._output, True)
        try:
            result = self._cycle()
            self._exceptions_in_row = 0
            return result
        except Exception as exc:                 # noqa: BLE001 - nothing may leave a drive powered
            return self._on_exception(exc)

    def _on_exception(self, exc: BaseException) -> CycleResult:
        self.counters.exceptions += 1
        self._exceptions_in_row += 1
        kind = type(exc).__qualname__
        if type(exc).__module__ not in ("builtins", None):
            kind = f"{type(exc).__module__}.{kind}"
        try:
            cause = f"exception in cycle: {kind}: {exc}"
        except Exception:                        # noqa: BLE001 - a str() that raises
            cause = f"exception in cycle: {kind}"
        if self._exceptions_in_row == 1:
            self.events.append(f"fault: {cause}")
        if self.state in (BridgeState.ACTIVE, BridgeState.ENABLING):
            self._safe_state(cause)
        if self._exceptions_in_row >= EXCEPTION_LIMIT:
            self.emergency_close(f"{cause} ({self._exceptions_in_row} cycles in a row)")
        return self._result(self._output, True)

    def emergency_close(self, cause: str, tries: int = 20) -> None:
        """Unrecoverable: tell every drive to disable voltage as long as the transport lets us
        (up to `tries` exchanges), then close the transport and the board. Never raises."""
        if self._closed:
            return
        self.fatal = cause
        self.cause = cause
        self.events.append(f"fatal: {cause}: disabling what can be disabled, closing the buses")
        disable = np.full(N_JOINTS, _DISABLE, dtype=np.int64)
        for _ in range(tries):
            try:
                self.transport.exchange(self._output, disable)
                states = self.transport.states()
                self._states = list(states)
                if all(st in DISABLED_STATES for st in states):
                    break
            except Exception:                    # noqa: BLE001 - a failed try is retried
                pass
            try:
                self.sleep(self.dt)
            except Exception:                    # noqa: BLE001 - a failed sleep only shortens the wait
                pass
        try:
            states = self.transport.states()
            self._states = list(states)
            powered = [j for j, st in enumerate(states) if st not in DISABLED_STATES]
        except Exception:                        # noqa: BLE001 - unreadable states count as powered
            powered = list(range(N_JOINTS))
        if powered:
            self.fatal = f"{cause}; drives not confirmed disabled: {', '.join(self.names[j] for j in powered)}"
        self._shutdown_ok = not powered
        self.state = BridgeState.ERROR
        self._close_io()

    def _close_io(self) -> None:
        self._closed = True
        for closer in (self.transport.close, self.board.close):
            try:
                closer()
            except Exception:                    # noqa: BLE001 - each closer runs whatever the other raised
                pass

    def _result(self, target: np.ndarray, holding: bool) -> CycleResult:
        fb, sn = self.feedback, self.sensors
        return CycleResult(self.state, _floats(fb.theta), _floats(fb.thetad), _floats(fb.torque), sn.q, sn.qd,
                           sn.gyro, sn.accel, sn.imu_valid, np.array(target, dtype=float), holding, sn.board_t_us,
                           sn.link_valid)

    def _cycle(self) -> CycleResult:
        now = self.clock()
        self.counters.cycles += 1
        target, holding = self._target(now)
        if self.state is not BridgeState.DISABLED:
            self._output = target
        states = self.transport.states()
        try:
            fb = self.transport.exchange(target, self._controlwords(states))
            self.feedback = fb
        except DriveError as exc:
            self._fault(f"bus: {exc.cause}")
            fb = self.feedback
        if self._reset_cycles:
            self._reset_cycles -= 1
            if not self._reset_cycles:
                self._cw_key = None
        self.feedback_watchdog.update(fb, now, self._fault)
        for cause in self.transport.faults():
            self._fault(cause)
        states = self.transport.states()
        self._states = states
        if self.state is BridgeState.DISABLED:
            powered = [j for j, s in enumerate(states) if s not in DISABLED_STATES]
            if powered:
                self._unsolicited(powered)
        elif self.state is BridgeState.ENABLING:
            self._check_enabling_path(states)
        if self.state in (BridgeState.ACTIVE, BridgeState.ENABLING) and State.FAULT in states:
            faulted = [j for j, s in enumerate(states) if s is State.FAULT]
            self._safe_state(f"drive fault: {self._describe(faulted, show_error=True)}")
        if self.state is BridgeState.ACTIVE and states.count(State.OPERATION_ENABLED) != len(states):
            out = [j for j, s in enumerate(states) if s is not State.OPERATION_ENABLED]
            self._safe_state(f"{DROP_OUT}: {self._describe(out)}")
        self._read_board(now)
        self._advance(now, states)
        return self._result(target, holding)

    def _unsolicited(self, powered: list[int]) -> None:
        """DISABLED, and drives report a powered state nobody asked for: ERROR, naming them (its
        controlwords quick stop and disable them every cycle; DISABLED again once they are)."""
        self._error_what = "drives powered while the bridge is disabled"
        names = self._describe(powered)
        self.cause = f"{UNSOLICITED}: {names}"
        self.error = f"{self._error_what}: {names}"
        self._set_state(BridgeState.ERROR, self.cause)

    def _check_enabling_path(self, states: list[State]) -> None:
        """ENABLING: a drive that fell back on the path (or left it) ends enabling, named."""
        ranks = self._path_rank
        left = []
        for j, s in enumerate(states):
            r = PATH_RANK.get(s, -1)
            if r < ranks[j] or r < 0:
                left.append(j)
            elif r > ranks[j]:
                ranks[j] = r
        if left:
            for j in left:
                ranks[j] = 99                    # never on the path again in this enabling
            self._safe_state(f"{LEFT_ENABLING}: {self._describe(left)}")

    def _fault(self, cause: str) -> None:
        now = self.clock()
        if cause != self._last_fault[0] or now - self._last_fault[1] > 1.0:
            self.events.append(f"fault: {cause}")        # the same fault every cycle: logged once a second
            self._last_fault = (cause, now)
        if self.state in (BridgeState.ACTIVE, BridgeState.ENABLING):
            self._safe_state(cause)
        elif cause not in self.cause and (
                (self.state is BridgeState.SAFE_HOLD and self.clock() - self._state_since < CAUSE_WINDOW)
                or (self.state in (BridgeState.SAFE_HOLD, BridgeState.STOPPING) and self.cause.startswith(DROP_OUT))):
            # reported a few cycles after what started the safe state (a drive's own reaction,
            # leaving operation enabled, shows before its master's diagnosis): part of the cause
            self.cause = f"{self.cause}; {cause}"

    def _read_board(self, now: float) -> None:
        try:
            samples = self.board.poll()
        except OSError as exc:
            samples = []
            self._fault(f"sensor board: {exc}")
        self.sensors.update(samples, now, self.state is not BridgeState.DISABLED, self._fault)

    def _advance(self, now: float, states: list[State]) -> None:
        state = self.state
        if state is BridgeState.ENABLING:
            if all(s is State.OPERATION_ENABLED for s in states):
                # a command that arrived while enabling is not fresh in ACTIVE: hold until one
                # arrives now (the watchdog counts from here)
                self._raw_command = None
                self._command_time = now
                self._set_state(BridgeState.ACTIVE, "all drives operation enabled")
            elif now - self._state_since > 1.0:
                bad = [j for j, s in enumerate(states) if s is not State.OPERATION_ENABLED]
                self._safe_state(f"enable timed out: {self._describe(bad)} not enabled")
        elif state is BridgeState.SAFE_HOLD:
            if now - self._state_since >= self.safe_hold_time or \
                    not any(s is State.OPERATION_ENABLED and h for s, h in zip(states, self._held, strict=True)):
                self._set_state(BridgeState.STOPPING, f"quick stop after holding ({self.cause})")
        elif state in (BridgeState.STOPPING, BridgeState.ERROR):
            powered = [j for j, s in enumerate(states) if s not in DISABLED_STATES]
            if not powered:
                self.error = ""
                self._set_state(BridgeState.DISABLED, f"drives disabled ({self.cause})")
            elif state is BridgeState.STOPPING and now - self._state_since > STOP_TIMEOUT:
                self._error_what = "drives still powered after the stop"
                self.error = f"{self._error_what}: {self._describe(powered)}"
                self._set_state(BridgeState.ERROR, f"{self.error} ({self.cause})")
            elif state is BridgeState.ERROR:
                error = f"{self._error_what}: {self._describe(powered)}"
                if error != self.error:
                    self.error = error
                    self.events.append(f"error: {error}")

    def shutdown(self) -> bool:
        """Disable the drives before the process exits; True when all report disabled. Never raises.

        Cycles (hold, quick stop, disable) until no drive is powered, or for at most
        safe_hold_time + QUICK_STOP_TIME + STOP_TIMEOUT + SHUTDOWN_MARGIN of the bridge's clock;
        then closes the buses. The drives still powered then are named in `not_disabled` (and
        `error`)."""
        if self._closed:
            return self._shutdown_ok
        budget = self.safe_hold_time + QUICK_STOP_TIME + STOP_TIMEOUT + SHUTDOWN_MARGIN
        # the clock ends the wait; the cycle count only guards against a clock that stands still
        max_cycles = 2 * int(math.ceil(budget / self.dt)) + 10
        self.request_disable("shutdown")
        start = self.clock()
        for k in range(max_cycles):
            if self._closed:
                break
            try:
                # the first cycles refresh what the drives report (a drive that enabled itself
                # since the last cycle shows in their feedback)
                at_rest = k >= SHUTDOWN_MIN_CYCLES and self.state in (BridgeState.DISABLED, BridgeState.ERROR) and \
                    all(s in DISABLED_STATES for s in self.transport.states())
                late = self.clock() - start > budget
            except Exception:                    # noqa: BLE001 - unreadable states: keep telling them to stop
                at_rest, late = False, False
            if at_rest or late:
                break
            self.cycle()
            try:
                self.sleep(self.dt)
            except Exception:                    # noqa: BLE001 - a failed sleep ends the wait
                break
        try:
            states = list(self.transport.states()) if not self._closed else list(self._states)
            powered = [j for j, s in enumerate(states) if s not in DISABLED_STATES]
        except Exception:                        # noqa: BLE001 - unreadable states are not confirmed disabled
            powered = list(range(N_JOINTS))
        if not self._closed:
            self._close_io()
        self.not_disabled = [self.names[j] for j in powered]
        if powered:
            self.error = f"drives not confirmed disabled at shutdown: {', '.join(self.not_disabled)}"
            self.events.append(f"error: {self.error}")
        self._shutdown_ok = not powered
        return self._shutdown_ok
