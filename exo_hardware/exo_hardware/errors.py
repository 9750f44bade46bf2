"""Exception tree of exo_hardware: every error names the drive, object, field or bound at fault.

`HardwareError` is the base (an `ExoError`); errors from bad input (`CommandError`) are also
`ValueError`, timeouts are also `TimeoutError`, so standard-library callers still catch them.
"""
from __future__ import annotations

from typing import Optional

from exo_msgs_py.errors import ExoError

__all__ = ['HardwareError', 'DriveTimeoutError', 'SdoAbortError', 'CommandError',
           'BridgeStateError', 'DriveFaultError', 'ConfigError']


class HardwareError(ExoError):
    """A drive, the bus or the sim loopback failed or refused; `drive` names it when known."""

    def __init__(self, message: str, drive: Optional[str] = None) -> None:
        self.drive = drive
        super().__init__(f'{drive}: {message}' if drive else message)


class DriveTimeoutError(HardwareError, TimeoutError):
    """A drive did not answer or reach a state before its deadline.

    `state` names the state the drive is stuck in (e.g. ``'SWITCH_ON_DISABLED'``) when known.
    """

    def __init__(self, message: str, drive: Optional[str] = None,
                 state: Optional[str] = None) -> None:
        self.state = state
        super().__init__(f'{message} (stuck in {state})' if state else message, drive)


class SdoAbortError(HardwareError):
    """A drive refused an SDO access: object `index:subindex` and the CiA 301 abort code."""

    def __init__(self, message: str, drive: Optional[str] = None, index: Optional[int] = None,
                 subindex: Optional[int] = None, abort_code: Optional[int] = None) -> None:
        self.index = index
        self.subindex = subindex
        self.abort_code = abort_code
        parts = [message]
        if index is not None:
            parts.append(f'object 0x{index:04X}:{subindex or 0:02X}')
        if abort_code is not None:
            parts.append(f'abort code 0x{abort_code:08X}')
        super().__init__(', '.join(parts), drive)


class CommandError(HardwareError, ValueError):
    """A joint or cable command was rejected before reaching any backend.

    `field` names the offending field (``'position[2]'``, ``'name'``), `bound` the limit it broke.
    """

    def __init__(self, field: str, problem: str, bound: Optional[str] = None) -> None:
        self.field = field
        self.problem = problem
        self.bound = bound
        text = f'{field}: {problem}' + (f' (bound {bound})' if bound else '')
        super().__init__(text)


class BridgeStateError(HardwareError):
    """A transition the current state does not allow (e.g. enable in FAULT)."""


class DriveFaultError(HardwareError):
    """A drive reported a fault (statusword fault bit, EMCY) or was lost (heartbeat)."""


class ConfigError(HardwareError, ValueError):
    """A parameter or drive table entry is missing or out of range; names the key and bound."""
