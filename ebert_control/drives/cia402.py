"""CiA 402 (DS402) power state machine: statusword decoding, controlword commands, and a
drive-side state machine for the emulator. No I/O here.

Statusword bits: 0 ready to switch on, 1 switched on, 2 operation enabled, 3 fault,
4 voltage enabled, 5 quick stop (active low), 6 switch on disabled, 7 warning,
9 remote, 10 target reached, 12 set-point acknowledge (CSP: drive follows the target).
"""
from __future__ import annotations

import functools
from enum import Enum, IntEnum

# Object dictionary entries used by the bridge.
OD_DEVICE_TYPE = 0x1000
OD_ERROR_REGISTER = 0x1001
OD_HEARTBEAT_PRODUCER = 0x1017
OD_RPDO1_MAPPING = 0x1600
OD_TPDO1_MAPPING = 0x1A00
OD_ERROR_CODE = 0x603F
OD_CONTROLWORD = 0x6040
OD_STATUSWORD = 0x6041
OD_MODES_OF_OPERATION = 0x6060
OD_MODES_DISPLAY = 0x6061
OD_POSITION_ACTUAL = 0x6064
OD_VELOCITY_ACTUAL = 0x606C
OD_TARGET_TORQUE = 0x6071
OD_TORQUE_ACTUAL = 0x6077
OD_TARGET_POSITION = 0x607A
OD_TARGET_VELOCITY = 0x60FF

DEVICE_TYPE_SERVO = 0x00020192   # CiA 402 profile (0x0192), servo drive type


class OperationMode(IntEnum):
    """Modes of operation (0x6060 / 0x6061) used by the bridge."""

    CSP = 8    # cyclic synchronous position
    CSV = 9    # cyclic synchronous velocity
    CST = 10   # cyclic synchronous torque


class State(Enum):
    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"


# (mask, value) per state, from the CiA 402 statusword table.
_STATUS_PATTERNS = [
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
]

# The bits each state sets in the statusword (quick stop bit 5 is high when not active).
STATUS_BITS = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}

SW_VOLTAGE_ENABLED = 1 << 4
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_FOLLOWING = 1 << 12


def decode_statusword(sw: int) -> State:
    for mask, value, state in _STATUS_PATTERNS:
        if sw & mask == value:
            return state
    raise ValueError(f"statusword 0x{sw:04X} matches no CiA 402 state")


class Command(IntEnum):
    """Controlword values of the device control commands."""

    SHUTDOWN = 0x0006
    SWITCH_ON = 0x0007
    DISABLE_VOLTAGE = 0x0000
    QUICK_STOP = 0x0002
    DISABLE_OPERATION = 0x0007
    ENABLE_OPERATION = 0x000F
    FAULT_RESET = 0x0080


CW_FAULT_RESET = 0x0080


def _is(cw: int, mask: int, value: int) -> bool:
    return cw & mask == value


class DriveStateMachine:
    """Drive-side state machine: what a CiA 402 drive does with each controlword.

    Transition numbers follow the CiA 402 power state machine figure (0-16).
    """

    def __init__(self, quick_stop_option: int = 6):
        self.state = State.NOT_READY_TO_SWITCH_ON      # transition 0 at power-on
        self._last_cw = 0
        self.last_transition: int | None = 0
        # 0x605A: 0 disable at once; 1, 2 stop, then switch on disabled (transition 12 at
        # standstill); 5, 6 stop and stay in quick stop active until commanded
        self.quick_stop_option = quick_stop_option

    def initialise(self) -> None:
        """Transition 1: self-test done."""
        if self.state is State.NOT_READY_TO_SWITCH_ON:
            self._go(State.SWITCH_ON_DISABLED, 1)

    def fault(self) -> None:
        """Transition 13: a fault occurs in any state (but fault handling states)."""
        if self.state not in (State.FAULT_REACTION_ACTIVE, State.FAULT):
            self._go(State.FAULT_REACTION_ACTIVE, 13)

    def step(self) -> None:
        """Automatic transitions: 14 (fault reaction done) and 12 (quick stop done is not
        automatic here: quick stop option code 6, stay in quick stop active until commanded)."""
        if self.state is State.FAULT_REACTION_ACTIVE:
            self._go(State.FAULT, 14)

    def standstill(self) -> None:
        """The motor is at rest: a quick stop with option 0, 1 or 2 ends (transition 12)."""
        if self.state is State.QUICK_STOP_ACTIVE and self.quick_stop_option in (0, 1, 2):
            self._go(State.SWITCH_ON_DISABLED, 12)

    def _go(self, state: State, transition: int) -> None:
        self.state = state
        self.last_transition = transition

    def apply(self, cw: int) -> State:
        """Apply a controlword; returns the new state."""
        rising_reset = bool(cw & CW_FAULT_RESET) and not (self._last_cw & CW_FAULT_RESET)
        self._last_cw = cw
        s = self.state
        self.last_transition = None
        if s is State.FAULT:
            if rising_reset:
                self._go(State.SWITCH_ON_DISABLED, 15)
            return self.state
        if s in (State.NOT_READY_TO_SWITCH_ON, State.FAULT_REACTION_ACTIVE):
            return s
        if cw & CW_FAULT_RESET:
            return s   # bit 7 set outside fault: no device control command is evaluated
        shutdown = _is(cw, 0x87, 0x06)
        switch_on = _is(cw, 0x8F, 0x07)
        enable_op = _is(cw, 0x8F, 0x0F)
        disable_voltage = _is(cw, 0x82, 0x00)
        quick_stop = _is(cw, 0x86, 0x02)
        if s is State.SWITCH_ON_DISABLED:
            if shutdown:
                self._go(State.READY_TO_SWITCH_ON, 2)
        elif s is State.READY_TO_SWITCH_ON:
            if switch_on:
                self._go(State.SWITCHED_ON, 3)
            elif enable_op:
                self._go(State.OPERATION_ENABLED, 4)   # 3 then 4 in one command
            elif disable_voltage or quick_stop:
                self._go(State.SWITCH_ON_DISABLED, 7)
        elif s is State.SWITCHED_ON:
            if enable_op:
                self._go(State.OPERATION_ENABLED, 4)
            elif shutdown:
                self._go(State.READY_TO_SWITCH_ON, 6)
            elif disable_voltage or quick_stop:
                self._go(State.SWITCH_ON_DISABLED, 10)
        elif s is State.OPERATION_ENABLED:
            if switch_on:                               # disable operation
                self._go(State.SWITCHED_ON, 5)
            elif shutdown:
                self._go(State.READY_TO_SWITCH_ON, 8)
            elif disable_voltage:
                self._go(State.SWITCH_ON_DISABLED, 9)
            elif quick_stop:
                if self.quick_stop_option == 0:
                    self._go(State.SWITCH_ON_DISABLED, 9)   # option 0: disable drive function
                else:
                    self._go(State.QUICK_STOP_ACTIVE, 11)
        elif s is State.QUICK_STOP_ACTIVE:
            if disable_voltage:
                self._go(State.SWITCH_ON_DISABLED, 12)
            elif enable_op:
                self._go(State.OPERATION_ENABLED, 16)
        return self.state

    def statusword(self, extra: int = 0) -> int:
        sw = STATUS_BITS[self.state] | SW_REMOTE | extra
        if self.state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON, State.OPERATION_ENABLED,
                          State.QUICK_STOP_ACTIVE):
            sw |= SW_VOLTAGE_ENABLED
        return sw


_RESTING = (State.SWITCH_ON_DISABLED, State.NOT_READY_TO_SWITCH_ON, State.FAULT, State.FAULT_REACTION_ACTIVE)


@functools.cache
def settled(cw: int, state: State) -> bool:
    """Whether a drive in `state` is where controlword `cw` leads, so that sending `cw` again
    changes nothing: disable voltage in a disabled or fault state, quick stop in quick stop
    active or disabled, shutdown in ready to switch on, switch on in switched on, enable
    operation in operation enabled. A fault reset is never settled (it acts on its edge)."""
    if cw & CW_FAULT_RESET:
        return False
    if _is(cw, 0x82, 0x00):                           # disable voltage
        return state in _RESTING
    if _is(cw, 0x86, 0x02):                           # quick stop
        return state in _RESTING or state is State.QUICK_STOP_ACTIVE
    if _is(cw, 0x87, 0x06):                           # shutdown
        return state is State.READY_TO_SWITCH_ON
    if _is(cw, 0x8F, 0x07):                           # switch on (disable operation)
        return state is State.SWITCHED_ON
    if _is(cw, 0x8F, 0x0F):                           # enable operation
        return state is State.OPERATION_ENABLED
    return False


# The master's side of the power state machine, one table: for each goal, the controlword
# that takes a drive one transition towards it from each state (CiA 402 transitions 2, 3, 4
# and 16 towards operation enabled; 11 towards quick stop active); every other state is told
# to disable voltage (transitions 7, 9, 10, 12). A drive in fault needs a rising edge of the
# fault-reset bit (15): controlword_towards alternates it.
TOWARDS: dict[State, dict[State, Command]] = {
    State.OPERATION_ENABLED: {
        State.SWITCH_ON_DISABLED: Command.SHUTDOWN,
        State.READY_TO_SWITCH_ON: Command.SWITCH_ON,
        State.SWITCHED_ON: Command.ENABLE_OPERATION,
        State.OPERATION_ENABLED: Command.ENABLE_OPERATION,
        State.QUICK_STOP_ACTIVE: Command.ENABLE_OPERATION,
    },
    State.QUICK_STOP_ACTIVE: {
        State.OPERATION_ENABLED: Command.QUICK_STOP,
        State.QUICK_STOP_ACTIVE: Command.QUICK_STOP,
    },
    State.SWITCH_ON_DISABLED: {},
}

# the enabling path, in order (transitions 1, 2, 3, 4)
ENABLING_PATH: tuple[State, ...] = (State.NOT_READY_TO_SWITCH_ON, State.SWITCH_ON_DISABLED, State.READY_TO_SWITCH_ON,
                                    State.SWITCHED_ON, State.OPERATION_ENABLED)
PATH_RANK: dict[State, int] = {s: k for k, s in enumerate(ENABLING_PATH)}


def controlword_towards(state: State, goal: State, reset_toggle: bool = False) -> int:
    """Master side: the next controlword that moves a drive from `state` towards `goal`
    (OPERATION_ENABLED, QUICK_STOP_ACTIVE or SWITCH_ON_DISABLED), from TOWARDS.
    In FAULT the reset bit must see a rising edge: alternate reset_toggle between calls.
    """
    if goal is State.OPERATION_ENABLED and state is State.FAULT:
        return Command.FAULT_RESET if reset_toggle else 0
    return TOWARDS[goal].get(state, Command.DISABLE_VOLTAGE)

