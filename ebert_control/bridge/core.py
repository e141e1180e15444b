"""The hardware bridge, one cycle at a time: drives + sensor board + safety (no ROS).

Modes: DISABLED -> (enable) ENABLING -> ACTIVE; any fault, the e-stop, the command
watchdog or a disable request -> SAFE_HOLD (hold the last safe position for
safe_hold_time) -> STOPPING (quick stop, then disable voltage) -> DISABLED. Enabling
happens only on an explicit request, never by itself.
"""
from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from ..drives import cia402
from ..drives.cia402 import Command, State
from ..drives.interface import DriveError, DriveInterface, Feedback
from ..robot import Robot
from .safety import CommandLimiter, validate_command


class Mode(Enum):
    DISABLED = "disabled"
    ENABLING = "enabling"
    ACTIVE = "active"
    SAFE_HOLD = "safe hold"
    STOPPING = "stopping"


@dataclass
class Counters:
    cycles: int = 0
    commands_accepted: int = 0
    commands_rejected: int = 0
    feedback_frames_lost: int = 0
    watchdog_holds: int = 0
    limiter: dict = field(default_factory=lambda: {"position": 0, "deflection": 0, "velocity": 0})


@dataclass
class CycleResult:
    mode: Mode
    theta: np.ndarray
    thetad: np.ndarray
    torque: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    imu_valid: bool
    command: np.ndarray        # what was sent to the drives this cycle
    holding: bool              # the watchdog holds the last safe command
    board_time_us: int = -1    # the sensor board's time stamp of the sample in q, gyro, accel


class Bridge:
    def __init__(self, robot: Robot, settings: dict, transport: DriveInterface, board, clock=time.monotonic,
                 sleep=time.sleep):
        self.robot = robot
        self.settings = settings
        safety = settings["safety"]
        self.dt = 1.0 / settings["rate_hz"]
        self.transport = transport
        self.board = board
        self.clock = clock
        self.sleep = sleep
        self._closed = False
        self.limiter = CommandLimiter(robot, safety["position_limits"], safety["velocity_limit"],
                                      safety["deflection_limit"], self.dt)
        self.command_timeout = safety["command_timeout"]
        self.disable_timeout = safety["disable_timeout"]
        self.sensor_timeout = safety["sensor_timeout"]
        self.safe_hold_time = safety["safe_hold_time"]
        self.mode = Mode.DISABLED
        self.cause = ""                         # why the bridge last left ACTIVE or refused
        self.estop_latched = False
        self.counters = Counters()
        self.feedback = Feedback()
        self._raw_command: np.ndarray | None = None
        self._command_time = 0.0
        self._output = np.zeros(12)
        self._mode_since = clock()
        self._reset_toggle = False
        self._q = np.zeros(12)
        self._qd = np.zeros(12)
        self._gyro = np.zeros(3)
        self._accel = np.zeros(3)
        self._imu_valid = False
        self._board_t_us = -1
        self._last_sample_time = clock()
        self._last_feedback = np.full(12, clock())
        self._have_sample = False
        self._missed_samples = 0
        self._missed_feedback = np.zeros(12, dtype=np.int64)
        self._timeout_cycles = max(1, int(round(self.sensor_timeout / self.dt)))
        self._cw_key = None
        self._cw_last = np.zeros(12, dtype=np.int64)
        self.events: list[str] = []             # human-readable log, drained by the node

    # ---- requests ------------------------------------------------------------------------------
    def set_command(self, positions, now: float | None = None) -> str | None:
        """Offer a motor command; returns the refusal reason or None. The last good one is kept."""
        reason = validate_command(positions)
        if reason is not None:
            self.counters.commands_rejected += 1
            return reason
        self._raw_command = np.array(positions, dtype=float)
        self._command_time = self.clock() if now is None else now
        self.counters.commands_accepted += 1
        return None

    def reject_command(self, reason: str) -> str:
        """Count a command refused before it reached set_command (undecodable); returns the reason."""
        self.counters.commands_rejected += 1
        return reason

    def request_enable(self) -> tuple[bool, str]:
        if self.estop_latched:
            return False, f"e-stop latched ({self.cause}): reset it first"
        if self.mode is not Mode.DISABLED:
            return False, f"cannot enable while {self.mode.value}"
        if not self._have_sample:
            return False, "no sensor-board data yet"
        if not self.limiter.within_position_limits(self.feedback.theta):
            return False, "motor positions outside the joint position limits"
        self._set_mode(Mode.ENABLING, "enable requested")
        self._output = self.feedback.theta.copy()
        self._raw_command = None
        self._command_time = self.clock()
        return True, "enabling"

    def request_disable(self, cause: str = "disable requested") -> None:
        if self.mode in (Mode.ACTIVE, Mode.ENABLING):
            self._safe_state(cause)

    def e_stop(self, cause: str = "e-stop") -> None:
        self.estop_latched = True
        if self.mode in (Mode.ACTIVE, Mode.ENABLING):
            self._safe_state(cause)
        else:
            self.cause = cause
            self.events.append(f"{cause}: latched")

    def reset_e_stop(self) -> tuple[bool, str]:
        if self.mode is not Mode.DISABLED:
            return False, f"cannot reset while {self.mode.value}"
        self.estop_latched = False
        return True, "e-stop reset"

    def set_velocity_limit(self, v: float) -> None:
        self.limiter.set_velocity_limit(v)

    # ---- the cycle -------------------------------------------------------------------------------
    def _set_mode(self, mode: Mode, cause: str) -> None:
        self.mode = mode
        self._mode_since = self.clock()
        self.events.append(f"{mode.value}: {cause}")

    def _safe_state(self, cause: str) -> None:
        if self.mode in (Mode.SAFE_HOLD, Mode.STOPPING, Mode.DISABLED):
            return
        self.cause = cause
        self._set_mode(Mode.SAFE_HOLD, cause)

    def _controlwords(self, states: list[State]) -> np.ndarray:
        # Steady state (all drives as they should be in this mode): the same words as last cycle.
        key = (self.mode, tuple(states))
        if key == self._cw_key and self.mode in (Mode.ACTIVE, Mode.DISABLED) and State.FAULT not in states:
            return self._cw_last
        self._cw_key = key
        self._cw_last = self._controlwords_for(states)
        return self._cw_last

    def _controlwords_for(self, states: list[State]) -> np.ndarray:
        self._reset_toggle = not self._reset_toggle
        if self.mode is Mode.ENABLING:
            goal = State.OPERATION_ENABLED
        elif self.mode in (Mode.ACTIVE, Mode.SAFE_HOLD):
            goal = State.OPERATION_ENABLED
        elif self.mode is Mode.STOPPING:
            goal = State.QUICK_STOP_ACTIVE
        else:
            return np.full(12, int(Command.DISABLE_VOLTAGE))
        cw = [cia402.controlword_towards(s, goal, self._reset_toggle) for s in states]
        if self.mode is Mode.STOPPING:
            # quick stop done (drive at rest): disable voltage
            cw = [int(Command.DISABLE_VOLTAGE) if s is State.QUICK_STOP_ACTIVE and
                  self.clock() - self._mode_since > 0.05 else c for s, c in zip(states, cw)]
        if self.mode in (Mode.ACTIVE, Mode.SAFE_HOLD):
            # never fault-reset or re-enable a faulted drive while running: it stays off
            cw = [int(Command.DISABLE_VOLTAGE) if s in (State.FAULT, State.FAULT_REACTION_ACTIVE) else c
                  for s, c in zip(states, cw)]
        return np.array(cw, dtype=np.int64)

    def _target(self, now: float) -> tuple[np.ndarray, bool]:
        if self.mode is Mode.ACTIVE:
            age = now - self._command_time
            if age > self.disable_timeout:
                self._safe_state(f"command watchdog: no fresh command for {age * 1e3:.0f} ms")
                return self._output, True
            if self._raw_command is None or age > self.command_timeout:
                self.counters.watchdog_holds += 1
                return self._output, True
            out, flags = self.limiter.limit(self._raw_command, self._output, self._q)
            for k in flags:
                self.counters.limiter[k] += 1
            return out, False
        if self.mode in (Mode.SAFE_HOLD, Mode.STOPPING):
            return self._output, True
        # disabled or enabling: follow the measured position so enabling never jumps
        return self.feedback.theta.copy(), False

    def cycle(self) -> CycleResult:
        now = self.clock()
        self.counters.cycles += 1
        target, holding = self._target(now)
        if self.mode in (Mode.ACTIVE, Mode.SAFE_HOLD, Mode.STOPPING, Mode.ENABLING):
            self._output = target
        states = self.transport.states()
        try:
            fb = self.transport.exchange(target, self._controlwords(states))
            self.feedback = fb
        except DriveError as exc:
            self._fault(f"bus: {exc.cause}")
            fb = self.feedback
        if fb.lost_frames == 0:                  # the usual cycle: every drive answered
            self._last_feedback.fill(now)
            self._missed_feedback.fill(0)
        else:
            self._missing_feedback(fb, now)
        for cause in self.transport.faults():
            self._fault(cause)
        states = self.transport.states()
        faulted = [self.robot.joint_names[j] for j, s in enumerate(states) if s is State.FAULT] \
            if State.FAULT in states else None
        if faulted and self.mode in (Mode.ACTIVE, Mode.ENABLING):
            self._safe_state(f"drive fault: {', '.join(faulted)} "
                             f"(error 0x{int(fb.error_code[self.robot.joint_names.index(faulted[0])]):04X})")
        self._read_board(now)
        self._advance(now, states)
        return CycleResult(self.mode, fb.theta.copy(), fb.thetad.copy(), fb.torque.copy(), self._q.copy(),
                           self._qd.copy(), self._gyro.copy(), self._accel.copy(), self._imu_valid,
                           target.copy(), holding, self._board_t_us)

    def _missing_feedback(self, fb: Feedback, now: float) -> None:
        self.counters.feedback_frames_lost += fb.lost_frames
        self._last_feedback[fb.fresh] = now
        self._missed_feedback[fb.fresh] = 0
        self._missed_feedback[~fb.fresh] += 1
        # A dropout is timeout seconds *and* as many cycles without data: a late cycle of our
        # own (the process was not scheduled) is not a lost frame.
        stale = (now - self._last_feedback > self.sensor_timeout) & (self._missed_feedback >= self._timeout_cycles)
        if stale.any():
            j = int(np.argmax(stale))
            self._fault(f"drive {self.robot.joint_names[j]}: no feedback for "
                        f"{(now - self._last_feedback[j]) * 1e3:.0f} ms")
            self._last_feedback[stale] = now     # report once per timeout period
            self._missed_feedback[stale] = 0

    def _fault(self, cause: str) -> None:
        self.events.append(f"fault: {cause}")
        if self.mode in (Mode.ACTIVE, Mode.ENABLING):
            self._safe_state(cause)

    def _read_board(self, now: float) -> None:
        try:
            samples = self.board.poll()
        except OSError as exc:
            samples = []
            self._fault(f"sensor board: {exc}")
        if samples:
            s = samples[-1]
            if self._have_sample:
                # differentiate over the board's own time stamps: free of the host's scheduling
                # jitter, and right when the host runs slower than the board's time (the
                # simulation plant on sim time: host time had scaled qd by the graph's rate)
                dt_us = (s.t_us - self._board_t_us) & 0xFFFFFFFF
                if 0 < dt_us <= 100_000:
                    dt = dt_us * 1e-6
                else:                                          # no usable board time: the host's
                    dt = max(self.dt, now - self._last_sample_time) if len(samples) == 1 else self.dt * len(samples)
                raw = (s.q - self._q) / dt
                self._qd = 0.5 * self._qd + 0.5 * raw         # light low-pass on the hall-sensor difference
            self._q = s.q
            self._board_t_us = s.t_us
            self._gyro, self._accel = s.gyro, s.accel
            self._imu_valid = bool(s.flags & 0x01)
            self._last_sample_time = now
            self._missed_samples = 0
            self._have_sample = True
        else:
            self._missed_samples += 1
            if now - self._last_sample_time > self.sensor_timeout and self._missed_samples >= self._timeout_cycles:
                self._fault(f"sensor board dropout: no frame for {(now - self._last_sample_time) * 1e3:.0f} ms")
                self._last_sample_time = now
                self._missed_samples = 0

    def _advance(self, now: float, states: list[State]) -> None:
        if self.mode is Mode.ENABLING:
            if all(s is State.OPERATION_ENABLED for s in states):
                self._command_time = now
                self._set_mode(Mode.ACTIVE, "all drives operation enabled")
            elif now - self._mode_since > 1.0:
                bad = [self.robot.joint_names[j] for j, s in enumerate(states) if s is not State.OPERATION_ENABLED]
                self._safe_state(f"enable timed out: {', '.join(bad)} not enabled")
        elif self.mode is Mode.SAFE_HOLD and now - self._mode_since >= self.safe_hold_time:
            self._set_mode(Mode.STOPPING, f"quick stop after holding ({self.cause})")
        elif self.mode is Mode.STOPPING:
            if all(s in (State.SWITCH_ON_DISABLED, State.FAULT, State.NOT_READY_TO_SWITCH_ON) for s in states) \
                    or now - self._mode_since > 1.0:
                self._set_mode(Mode.DISABLED, f"drives disabled ({self.cause})")

    def shutdown(self, max_cycles: int = 2000) -> bool:
        """Disable the drives before the process exits; True when all report disabled."""
        if self._closed:
            return self._shutdown_ok
        self.request_disable("shutdown")
        for _ in range(max_cycles):
            if self.mode is Mode.DISABLED:
                break
            self.cycle()
            self.sleep(self.dt)
        ok = all(s in (State.SWITCH_ON_DISABLED, State.FAULT) for s in self.transport.states())
        self.transport.close()
        self.board.close()
        self._closed, self._shutdown_ok = True, ok
        return ok


def check_bus_load(settings: dict, source: str = "bridge.yaml") -> list:
    """Bus load of every CAN bus from the PDO map; refuses a configuration above max_bus_load."""
    from ..drives.pdo import cyclic_bus_load
    from ..schema import ConfigError

    cfg = settings["can"]
    loads = []
    for k, bus in enumerate(cfg["buses"]):
        load = cyclic_bus_load(bus["channel"], 3 * len(bus["legs"]), cfg["bitrate"], settings["rate_hz"],
                               cfg["fd"], cfg["data_bitrate"])
        if load.load > cfg["max_bus_load"]:
            raise ConfigError(source, f"can.buses[{k}]",
                              f"bus {bus['channel']} with {load.drives} drives at {settings['rate_hz']:g} Hz needs "
                              f"{load.load:.0%} of {cfg['bitrate']} bit/s, above the {cfg['max_bus_load']:.0%} limit: "
                              "use one bus per leg or CAN FD")
        loads.append(load)
    return loads


# ---- the loopback fake --------------------------------------------------------------------------

@dataclass
class Loopback:
    bridge: Bridge
    emulator: object
    board: object
    transport: object

    def close(self) -> None:
        """Disable the drives, then take the emulated hardware down."""
        self.bridge.shutdown()
        self.emulator.close()


def make_loopback(robot: Robot, settings: dict, plant, initial_theta=None, clock=time.monotonic,
                  sleep=time.sleep) -> Loopback:
    """Bridge + 12 emulated drives on python-can virtual buses + an emulated board on a pty."""
    from ..boards.serial_link import BoardEmulator, BoardReader
    from ..drives.canopen import CanOpenMaster, assign_nodes
    from ..drives.emulator import CanDriveEmulator

    check_bus_load(settings)
    cfg = settings["can"]
    tag = uuid.uuid4().hex[:8]           # private channels: parallel fakes never meet
    channels = [f"{b['channel']}-{tag}" for b in cfg["buses"]]
    assignment = assign_nodes(cfg["buses"], cfg["node_id_base"])
    from ..drives.loopback_bus import LoopbackBus

    master_buses = [LoopbackBus(channel=c) for c in channels]
    drive_buses = [LoopbackBus(channel=c) for c in channels]
    theta0 = robot.theta0("standing") if initial_theta is None else np.asarray(initial_theta, float)
    board_emu = BoardEmulator()
    emulator = CanDriveEmulator(drive_buses, assignment, robot, plant, theta0, 1.0 / settings["rate_hz"],
                                board=board_emu, clock=clock)
    transport = CanOpenMaster(master_buses, assignment, settings["rate_hz"], cfg["heartbeat_timeout"],
                              after_send=emulator.poll, clock=clock)
    transport.configure()
    reader = BoardReader(board_emu.port, settings["sensor_board"]["baudrate"])
    return Loopback(Bridge(robot, settings, transport, reader, clock, sleep), emulator, board_emu, transport)
