"""CiA 402 drive state machine: statusword decoding, controlword commands, table-driven stepping.

Pure logic, no I/O: a `Cia402Stepper` is fed the latest statusword and the current monotonic
time, and answers the controlword to send next. It never blocks; a walk that does not reach
its target state before its deadline raises `DriveTimeoutError` naming the drive and the state
it is stuck in.

Sources (CiA DS402, the EPOS4 Firmware Specification): statusword bits and masks after CiA DS402
table 27 (mask 0x4F for the four states that ignore bit 5, 0x6F for the rest; the same masks as
canopen's `State402.SW_MASK`), controlword commands and transition numbers after canopen's
`TRANSITIONTABLE` and ros2_canopen `command.cpp`. Fault reset acts on the rising edge of
controlword bit 7, so the stepper sends one word with bit 7 cleared before the word that sets it.
"""
from __future__ import annotations

import enum
from typing import Dict, Optional, Tuple

from .errors import DriveTimeoutError

__all__ = [
    'State', 'Command', 'SW', 'CW', 'decode_state', 'command_word', 'next_command',
    'Cia402Stepper', 'STATE_PATTERNS', 'TARGETS', 'PPM_NEW_SETPOINT', 'PPM_CHANGE_IMMEDIATELY',
    'PPM_RELATIVE', 'HALT',
]


class State(enum.Enum):
    """The eight CiA 402 power states (plus UNKNOWN for a statusword that matches none)."""

    NOT_READY_TO_SWITCH_ON = 'not ready to switch on'
    SWITCH_ON_DISABLED = 'switch on disabled'
    READY_TO_SWITCH_ON = 'ready to switch on'
    SWITCHED_ON = 'switched on'
    OPERATION_ENABLED = 'operation enabled'
    QUICK_STOP_ACTIVE = 'quick stop active'
    FAULT_REACTION_ACTIVE = 'fault reaction active'
    FAULT = 'fault'
    UNKNOWN = 'unknown'


class SW(enum.IntFlag):
    """Statusword 0x6041 bits (EPOS4 firmware specification numbering)."""

    READY_TO_SWITCH_ON = 1 << 0
    SWITCHED_ON = 1 << 1
    OPERATION_ENABLED = 1 << 2
    FAULT = 1 << 3
    VOLTAGE_ENABLED = 1 << 4
    QUICK_STOP = 1 << 5          # 0 = quick stop active
    SWITCH_ON_DISABLED = 1 << 6
    WARNING = 1 << 7
    REMOTE = 1 << 9
    TARGET_REACHED = 1 << 10
    INTERNAL_LIMIT = 1 << 11
    SETPOINT_ACK = 1 << 12       # PPM set-point acknowledge; CSx: drive follows command value
    FOLLOWING_ERROR = 1 << 13


class CW(enum.IntFlag):
    """Controlword 0x6040 bits."""

    SWITCH_ON = 1 << 0
    ENABLE_VOLTAGE = 1 << 1
    QUICK_STOP = 1 << 2          # 0 = quick stop
    ENABLE_OPERATION = 1 << 3
    NEW_SETPOINT = 1 << 4
    CHANGE_IMMEDIATELY = 1 << 5
    RELATIVE = 1 << 6
    FAULT_RESET = 1 << 7
    HALT = 1 << 8


PPM_NEW_SETPOINT = int(CW.NEW_SETPOINT)
PPM_CHANGE_IMMEDIATELY = int(CW.CHANGE_IMMEDIATELY)
PPM_RELATIVE = int(CW.RELATIVE)
HALT = int(CW.HALT)

#: (mask, value) per state, checked in this order [CiA DS402 table 27; canopen SW_MASK].
STATE_PATTERNS: Tuple[Tuple[State, int, int], ...] = (
    (State.NOT_READY_TO_SWITCH_ON, 0x4F, 0x00),
    (State.SWITCH_ON_DISABLED, 0x4F, 0x40),
    (State.READY_TO_SWITCH_ON, 0x6F, 0x21),
    (State.SWITCHED_ON, 0x6F, 0x23),
    (State.OPERATION_ENABLED, 0x6F, 0x27),
    (State.QUICK_STOP_ACTIVE, 0x6F, 0x07),
    (State.FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (State.FAULT, 0x4F, 0x08),
)


def decode_state(statusword: int) -> State:
    """CiA 402 state of a statusword (0..0xFFFF)."""
    for state, mask, value in STATE_PATTERNS:
        if statusword & mask == value:
            return state
    return State.UNKNOWN


class Command(enum.Enum):
    """Device control commands: the controlword value sent (low byte; mode bits are OR-ed in)."""

    SHUTDOWN = 0x0006            # transitions 2, 6, 8
    SWITCH_ON = 0x0007           # 3
    ENABLE_OPERATION = 0x000F    # 4, 16 (EPOS4 also takes 3+4 in one step)
    DISABLE_OPERATION = 0x0007   # 5
    DISABLE_VOLTAGE = 0x0000     # 7, 9, 10, 12
    QUICK_STOP = 0x0002          # 7, 10, 11
    FAULT_RESET = 0x0080         # 15, on the rising edge of bit 7


def command_word(command: Command) -> int:
    """The controlword that issues `command`."""
    return command.value


# Table of the next command on the way from a state to a target state. Targets are the stable
# states a master asks for; FAULT, FAULT_REACTION_ACTIVE and NOT_READY are never targets.
_S = State
_C = Command
_TABLE: Dict[Tuple[State, State], Optional[Command]] = {
    # -> OPERATION_ENABLED
    (_S.SWITCH_ON_DISABLED, _S.OPERATION_ENABLED): _C.SHUTDOWN,
    (_S.READY_TO_SWITCH_ON, _S.OPERATION_ENABLED): _C.SWITCH_ON,
    (_S.SWITCHED_ON, _S.OPERATION_ENABLED): _C.ENABLE_OPERATION,
    (_S.QUICK_STOP_ACTIVE, _S.OPERATION_ENABLED): _C.ENABLE_OPERATION,
    (_S.FAULT, _S.OPERATION_ENABLED): _C.FAULT_RESET,
    # -> SWITCHED_ON
    (_S.SWITCH_ON_DISABLED, _S.SWITCHED_ON): _C.SHUTDOWN,
    (_S.READY_TO_SWITCH_ON, _S.SWITCHED_ON): _C.SWITCH_ON,
    (_S.OPERATION_ENABLED, _S.SWITCHED_ON): _C.DISABLE_OPERATION,
    (_S.QUICK_STOP_ACTIVE, _S.SWITCHED_ON): _C.DISABLE_VOLTAGE,
    (_S.FAULT, _S.SWITCHED_ON): _C.FAULT_RESET,
    # -> READY_TO_SWITCH_ON
    (_S.SWITCH_ON_DISABLED, _S.READY_TO_SWITCH_ON): _C.SHUTDOWN,
    (_S.SWITCHED_ON, _S.READY_TO_SWITCH_ON): _C.SHUTDOWN,
    (_S.OPERATION_ENABLED, _S.READY_TO_SWITCH_ON): _C.SHUTDOWN,
    (_S.QUICK_STOP_ACTIVE, _S.READY_TO_SWITCH_ON): _C.DISABLE_VOLTAGE,
    (_S.FAULT, _S.READY_TO_SWITCH_ON): _C.FAULT_RESET,
    # -> SWITCH_ON_DISABLED
    (_S.READY_TO_SWITCH_ON, _S.SWITCH_ON_DISABLED): _C.DISABLE_VOLTAGE,
    (_S.SWITCHED_ON, _S.SWITCH_ON_DISABLED): _C.DISABLE_VOLTAGE,
    (_S.OPERATION_ENABLED, _S.SWITCH_ON_DISABLED): _C.DISABLE_VOLTAGE,
    (_S.QUICK_STOP_ACTIVE, _S.SWITCH_ON_DISABLED): _C.DISABLE_VOLTAGE,
    (_S.FAULT, _S.SWITCH_ON_DISABLED): _C.FAULT_RESET,
    # -> QUICK_STOP_ACTIVE (from the enabled state only; elsewhere quick stop disables)
    (_S.OPERATION_ENABLED, _S.QUICK_STOP_ACTIVE): _C.QUICK_STOP,
    (_S.READY_TO_SWITCH_ON, _S.QUICK_STOP_ACTIVE): _C.QUICK_STOP,
    (_S.SWITCHED_ON, _S.QUICK_STOP_ACTIVE): _C.QUICK_STOP,
}

#: States a master may ask for.
TARGETS = frozenset({State.OPERATION_ENABLED, State.SWITCHED_ON, State.READY_TO_SWITCH_ON,
                     State.SWITCH_ON_DISABLED, State.QUICK_STOP_ACTIVE})


def next_command(current: State, target: State) -> Optional[Command]:
    """Next command on the way from `current` to `target`; None if there or nothing to send.

    None is also the answer for transient states (NOT_READY, FAULT_REACTION_ACTIVE, UNKNOWN)
    that the drive leaves by itself, and for QUICK_STOP_ACTIVE asked from SWITCH_ON_DISABLED
    (the drive is already without power).
    """
    if target not in TARGETS:
        raise ValueError(f'{target=} is not a state a master can ask for; one of '
                         f'{sorted(t.name for t in TARGETS)}')
    if current == target:
        return None
    return _TABLE.get((current, target))


class Cia402Stepper:
    """Walks one drive to a target state, one controlword per call, with a deadline.

    Call `step(statusword, now_s)` every cycle with the latest statusword (from the TPDO); it
    returns the controlword to send (mode-specific bits such as PPM's new set-point are the
    caller's, OR-ed in with `mode_bits`). `set_target()` starts a walk that must end before
    `now_s + timeout_s`; `step` raises `DriveTimeoutError` once, when that deadline passes
    with the drive elsewhere, and the walk is then abandoned (the drive holds the last word).
    A fault reset goes out as bit 7 cleared then bit 7 set (rising edge).
    """

    def __init__(self, drive: str, timeout_s: float = 2.0) -> None:
        if timeout_s <= 0.0:
            raise ValueError(f'{timeout_s=} must be > 0')
        self.drive = drive
        self.timeout_s = timeout_s
        self.target: State = State.SWITCH_ON_DISABLED
        self.deadline_s: Optional[float] = None
        self.state: State = State.UNKNOWN
        self._last_word = Command.DISABLE_VOLTAGE.value
        self._reset_low_sent = False
        self._reset_allowed = False

    def set_target(self, target: State, now_s: float, timeout_s: Optional[float] = None,
                   reset_fault: bool = False) -> None:
        """Start walking to `target`; the walk must finish before `now_s + timeout_s`.

        A drive in FAULT is reset on the way only with `reset_fault=True` (never implicitly):
        without it the walk sends Disable voltage and times out stuck in FAULT.
        """
        next_command(State.UNKNOWN, target)  # validates target
        self.target = target
        self.deadline_s = now_s + (self.timeout_s if timeout_s is None else timeout_s)
        self._reset_low_sent = False
        self._reset_allowed = reset_fault

    @property
    def reached(self) -> bool:
        """Whether the last statusword showed the target state."""
        return self.state == self.target

    @property
    def busy(self) -> bool:
        """A walk is in progress (target not reached, deadline not yet passed)."""
        return self.deadline_s is not None

    def step(self, statusword: int, now_s: float) -> int:
        """Controlword to send now, given the latest statusword. Raises DriveTimeoutError."""
        self.state = decode_state(statusword)
        if self.state == self.target:
            self.deadline_s = None
            self._reset_allowed = False
            self._last_word = self._hold_word()
            return self._last_word
        if self.deadline_s is not None and now_s > self.deadline_s:
            self.deadline_s = None
            raise DriveTimeoutError(f'did not reach {self.target.name} within {self.timeout_s} s',
                                    drive=self.drive, state=self.state.name)
        command = next_command(self.state, self.target)
        if command is Command.FAULT_RESET and not self._reset_allowed:
            word = Command.DISABLE_VOLTAGE.value
        elif command is Command.FAULT_RESET:
            # bit 7 low first, then high: the drive acts on the rising edge
            if self._last_word & CW.FAULT_RESET or not self._reset_low_sent:
                word = Command.DISABLE_VOLTAGE.value
                self._reset_low_sent = True
            else:
                word = Command.FAULT_RESET.value
        elif command is None:
            word = self._last_word & ~int(CW.FAULT_RESET)
        else:
            word = command.value
        self._last_word = word
        return word

    def _hold_word(self) -> int:
        """Word that keeps the drive in the target state it reached."""
        return {
            State.OPERATION_ENABLED: Command.ENABLE_OPERATION.value,
            State.SWITCHED_ON: Command.SWITCH_ON.value,
            State.READY_TO_SWITCH_ON: Command.SHUTDOWN.value,
            State.SWITCH_ON_DISABLED: Command.DISABLE_VOLTAGE.value,
            State.QUICK_STOP_ACTIVE: Command.QUICK_STOP.value,
        }[self.target]

