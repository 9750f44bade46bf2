"""CiA 402 state machine: decoding against DS402 bit patterns, walks against a reference drive."""
import itertools
import random

import pytest

from exo_hardware.cia402 import Cia402Stepper, Command, State, decode_state, next_command
from exo_hardware.errors import DriveTimeoutError

# CiA DS402 table 27 as printed ('x' = don't care), bits 7..0 of the statusword.
PATTERNS = {
    State.NOT_READY_TO_SWITCH_ON: 'x0xx0000',
    State.SWITCH_ON_DISABLED: 'x1xx0000',
    State.READY_TO_SWITCH_ON: 'x01x0001',
    State.SWITCHED_ON: 'x01x0011',
    State.OPERATION_ENABLED: 'x01x0111',
    State.QUICK_STOP_ACTIVE: 'x00x0111',
    State.FAULT_REACTION_ACTIVE: 'x0xx1111',
    State.FAULT: 'x0xx1000',
}


def matches(word: int, pattern: str) -> bool:
    for bit, char in zip(range(7, -1, -1), pattern):
        if char != 'x' and ((word >> bit) & 1) != int(char):
            return False
    return True


def test_decode_state_matches_ds402_patterns_for_every_low_byte_and_random_high_bytes():
    rng = random.Random(3)
    for low in range(256):
        expected = [s for s, p in PATTERNS.items() if matches(low, p)]
        assert len(expected) <= 1
        for high in [0, 0xFF] + [rng.randrange(256) for _ in range(4)]:
            got = decode_state(low | high << 8)
            assert got == (expected[0] if expected else State.UNKNOWN), hex(low | high << 8)


def test_decode_state_of_epos_trace():
    # maxon EPOS trace (reference sheet §1.2)
    assert decode_state(0x0740) == State.SWITCH_ON_DISABLED
    assert decode_state(0x0721) == State.READY_TO_SWITCH_ON
    assert decode_state(0x0723) == State.SWITCHED_ON
    assert decode_state(0x0737) == State.OPERATION_ENABLED
    # bit 5 set in Fault / Switch on disabled must not break decoding (mask 0x4F)
    assert decode_state(0x0028) == State.FAULT
    assert decode_state(0x0060) == State.SWITCH_ON_DISABLED


class ReferenceDrive:
    """Independent drive model written from the DS402 command table (mask, value) per command."""

    WORDS = {State.SWITCH_ON_DISABLED: 0x40, State.READY_TO_SWITCH_ON: 0x21,
             State.SWITCHED_ON: 0x23, State.OPERATION_ENABLED: 0x27,
             State.QUICK_STOP_ACTIVE: 0x07, State.FAULT: 0x08}

    def __init__(self, state: State) -> None:
        self.state = state
        self.last = 0
        self.resets = 0

    def apply(self, cw: int) -> None:
        s = self.state
        rising = cw & 0x80 and not self.last & 0x80
        self.last = cw
        if s == State.FAULT:
            if rising:
                self.resets += 1
                self.state = State.SWITCH_ON_DISABLED
            return
        if cw & 0x82 == 0x00:
            self.state = State.SWITCH_ON_DISABLED
        elif cw & 0x86 == 0x02:
            self.state = State.QUICK_STOP_ACTIVE if s == State.OPERATION_ENABLED else \
                State.SWITCH_ON_DISABLED if s != State.QUICK_STOP_ACTIVE else s
        elif cw & 0x87 == 0x06 and s in (State.SWITCH_ON_DISABLED, State.SWITCHED_ON,
                                         State.OPERATION_ENABLED):
            self.state = State.READY_TO_SWITCH_ON
        elif cw & 0x8F == 0x07 and s in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
            self.state = State.SWITCHED_ON
        elif cw & 0x8F == 0x0F and s in (State.SWITCHED_ON, State.QUICK_STOP_ACTIVE):
            self.state = State.OPERATION_ENABLED

    @property
    def statusword(self) -> int:
        return self.WORDS[self.state] | 0x0200


TARGETS = [State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON,
           State.SWITCH_ON_DISABLED]


@pytest.mark.parametrize('start,target', list(itertools.product(
    list(ReferenceDrive.WORDS), TARGETS)))
def test_stepper_walks_reference_drive_from_any_state(start, target):
    drive = ReferenceDrive(start)
    stepper = Cia402Stepper('j1', timeout_s=1.0)
    stepper.set_target(target, 0.0, reset_fault=True)
    for k in range(12):
        drive.apply(stepper.step(drive.statusword, k * 0.01))
        if drive.state == target:
            break
    assert drive.state == target
    stepper.step(drive.statusword, 0.5)
    assert stepper.reached and not stepper.busy
    for k in range(5):   # holding the target keeps the drive there
        drive.apply(stepper.step(drive.statusword, 0.6 + k * 0.01))
    assert drive.state == target


def test_quick_stop_from_enabled_then_back_by_enable_operation():
    drive = ReferenceDrive(State.OPERATION_ENABLED)
    stepper = Cia402Stepper('j1')
    stepper.set_target(State.QUICK_STOP_ACTIVE, 0.0)
    drive.apply(stepper.step(drive.statusword, 0.0))
    assert drive.state == State.QUICK_STOP_ACTIVE
    stepper.set_target(State.OPERATION_ENABLED, 0.1)
    drive.apply(stepper.step(drive.statusword, 0.1))
    assert drive.state == State.OPERATION_ENABLED   # transition 16


def test_fault_reset_is_a_rising_edge_and_only_when_asked():
    drive = ReferenceDrive(State.FAULT)
    stepper = Cia402Stepper('j2', timeout_s=0.05)
    stepper.set_target(State.OPERATION_ENABLED, 0.0)       # no reset_fault: must stay in FAULT
    words = []
    with pytest.raises(DriveTimeoutError, match=r'j2.*OPERATION_ENABLED.*stuck in FAULT'):
        for k in range(20):
            word = stepper.step(drive.statusword, k * 0.01)
            words.append(word)
            drive.apply(word)
    assert all(not w & 0x80 for w in words) and drive.resets == 0
    stepper.set_target(State.SWITCH_ON_DISABLED, 1.0, reset_fault=True)
    first = stepper.step(drive.statusword, 1.0)
    second = stepper.step(drive.statusword, 1.01)
    assert first & 0x80 == 0 and second & 0x80 == 0x80
    drive.apply(first)
    drive.apply(second)
    assert drive.state == State.SWITCH_ON_DISABLED and drive.resets == 1


def test_timeout_names_drive_target_and_stuck_state_once():
    stepper = Cia402Stepper('elbow_flexion', timeout_s=0.1)
    stepper.set_target(State.OPERATION_ENABLED, 10.0)
    stuck = ReferenceDrive.WORDS[State.READY_TO_SWITCH_ON]   # drive ignores every command
    stepper.step(stuck, 10.05)
    with pytest.raises(DriveTimeoutError) as err:
        stepper.step(stuck, 10.2)
    assert err.value.drive == 'elbow_flexion' and err.value.state == 'READY_TO_SWITCH_ON'
    assert isinstance(err.value, TimeoutError)
    stepper.step(stuck, 10.3)   # abandoned walk does not raise again


def test_next_command_table_and_bad_target():
    assert next_command(State.SWITCH_ON_DISABLED, State.OPERATION_ENABLED) is Command.SHUTDOWN
    assert next_command(State.OPERATION_ENABLED, State.SWITCH_ON_DISABLED) is \
        Command.DISABLE_VOLTAGE
    assert next_command(State.OPERATION_ENABLED, State.OPERATION_ENABLED) is None
    assert next_command(State.FAULT_REACTION_ACTIVE, State.OPERATION_ENABLED) is None
    with pytest.raises(ValueError, match='FAULT'):
        next_command(State.SWITCH_ON_DISABLED, State.FAULT)
    with pytest.raises(ValueError):
        Cia402Stepper('x', timeout_s=0.0)
