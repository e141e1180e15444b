"""CiA 402 power state machine: every transition of the table, statusword bit patterns."""
import pytest

from ebert_control.drives.cia402 import Command, DriveStateMachine, State, controlword_towards, decode_statusword

S = State

# (from, controlword, to, transition number) for every commanded transition of CiA 402.
TRANSITIONS = [
    (S.SWITCH_ON_DISABLED, 0x06, S.READY_TO_SWITCH_ON, 2),
    (S.READY_TO_SWITCH_ON, 0x07, S.SWITCHED_ON, 3),
    (S.SWITCHED_ON, 0x0F, S.OPERATION_ENABLED, 4),
    (S.OPERATION_ENABLED, 0x07, S.SWITCHED_ON, 5),
    (S.SWITCHED_ON, 0x06, S.READY_TO_SWITCH_ON, 6),
    (S.READY_TO_SWITCH_ON, 0x00, S.SWITCH_ON_DISABLED, 7),
    (S.READY_TO_SWITCH_ON, 0x02, S.SWITCH_ON_DISABLED, 7),
    (S.OPERATION_ENABLED, 0x06, S.READY_TO_SWITCH_ON, 8),
    (S.OPERATION_ENABLED, 0x00, S.SWITCH_ON_DISABLED, 9),
    (S.SWITCHED_ON, 0x00, S.SWITCH_ON_DISABLED, 10),
    (S.SWITCHED_ON, 0x02, S.SWITCH_ON_DISABLED, 10),
    (S.OPERATION_ENABLED, 0x02, S.QUICK_STOP_ACTIVE, 11),
    (S.QUICK_STOP_ACTIVE, 0x00, S.SWITCH_ON_DISABLED, 12),
    (S.QUICK_STOP_ACTIVE, 0x0F, S.OPERATION_ENABLED, 16),
]

# Statusword of each state as the emulated drive reports it (bit 9 remote always set,
# bit 4 voltage enabled once the power stage may be on).
STATUSWORDS = {
    S.NOT_READY_TO_SWITCH_ON: 0x0200,
    S.SWITCH_ON_DISABLED: 0x0240,
    S.READY_TO_SWITCH_ON: 0x0231,
    S.SWITCHED_ON: 0x0233,
    S.OPERATION_ENABLED: 0x0237,
    S.QUICK_STOP_ACTIVE: 0x0217,
    S.FAULT_REACTION_ACTIVE: 0x020F,
    S.FAULT: 0x0208,
}


def machine_in(state: State) -> DriveStateMachine:
    sm = DriveStateMachine()
    sm.initialise()
    path = {S.SWITCH_ON_DISABLED: [], S.READY_TO_SWITCH_ON: [0x06], S.SWITCHED_ON: [0x06, 0x07],
            S.OPERATION_ENABLED: [0x06, 0x07, 0x0F], S.QUICK_STOP_ACTIVE: [0x06, 0x07, 0x0F, 0x02]}
    for cw in path[state]:
        sm.apply(cw)
    assert sm.state is state
    return sm


def test_power_on_transitions_0_and_1():
    sm = DriveStateMachine()
    assert sm.state is S.NOT_READY_TO_SWITCH_ON and sm.last_transition == 0
    sm.apply(0x06)                                  # commands are ignored before self-test
    assert sm.state is S.NOT_READY_TO_SWITCH_ON
    sm.initialise()
    assert sm.state is S.SWITCH_ON_DISABLED and sm.last_transition == 1


@pytest.mark.parametrize("start,cw,end,number", TRANSITIONS)
def test_commanded_transition(start, cw, end, number):
    sm = machine_in(start)
    assert sm.apply(cw) is end
    assert sm.last_transition == number
    assert decode_statusword(sm.statusword()) is end


def test_enable_operation_from_ready_does_3_and_4():
    sm = machine_in(S.READY_TO_SWITCH_ON)
    assert sm.apply(0x0F) is S.OPERATION_ENABLED


def test_fault_transitions_13_14_15():
    for start in (S.SWITCH_ON_DISABLED, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE):
        sm = machine_in(start)
        sm.fault()
        assert sm.state is S.FAULT_REACTION_ACTIVE and sm.last_transition == 13
        sm.apply(0x0F)                              # ignored during the fault reaction
        assert sm.state is S.FAULT_REACTION_ACTIVE
        sm.step()
        assert sm.state is S.FAULT and sm.last_transition == 14
        sm.apply(0x0F)                              # enable is refused in fault
        assert sm.state is S.FAULT
        sm.apply(0x80)                              # rising edge of bit 7
        assert sm.state is S.SWITCH_ON_DISABLED and sm.last_transition == 15


def test_fault_reset_needs_a_rising_edge():
    sm = machine_in(S.OPERATION_ENABLED)
    sm.apply(0x80)                                  # bit 7 high before the fault
    sm.fault()
    sm.step()
    sm.apply(0x80)                                  # still high: no edge
    assert sm.state is S.FAULT
    sm.apply(0x00)
    sm.apply(0x80)
    assert sm.state is S.SWITCH_ON_DISABLED


@pytest.mark.parametrize("state,sw", list(STATUSWORDS.items()))
def test_statusword_patterns(state, sw):
    assert decode_statusword(sw) is state
    # the don't-care bits (warning, remote, target reached, following) do not change the state
    assert decode_statusword(sw | 0x1480) is state


def test_emulated_statusword_values():
    sm = machine_in(S.OPERATION_ENABLED)
    assert sm.statusword() == STATUSWORDS[S.OPERATION_ENABLED]
    sm.apply(0x02)
    assert sm.statusword() == STATUSWORDS[S.QUICK_STOP_ACTIVE]


def test_invalid_statusword_refused():
    with pytest.raises(ValueError, match="0x0001"):
        decode_statusword(0x0001)


def test_master_enable_sequence_reaches_operation_enabled():
    sm = machine_in(S.SWITCH_ON_DISABLED)
    sent = []
    for _ in range(5):
        cw = controlword_towards(sm.state, S.OPERATION_ENABLED)
        sent.append(cw)
        sm.apply(cw)
    assert sent[:3] == [Command.SHUTDOWN, Command.SWITCH_ON, Command.ENABLE_OPERATION]
    assert sm.state is S.OPERATION_ENABLED


def test_master_fault_reset_toggles():
    assert controlword_towards(S.FAULT, S.OPERATION_ENABLED, reset_toggle=True) == 0x80
    assert controlword_towards(S.FAULT, S.OPERATION_ENABLED, reset_toggle=False) == 0x00
    assert controlword_towards(S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE) == Command.QUICK_STOP
    assert controlword_towards(S.QUICK_STOP_ACTIVE, S.SWITCH_ON_DISABLED) == Command.DISABLE_VOLTAGE
