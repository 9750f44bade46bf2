"""Command watchdog: no valid command for `timeout_s` -> the bridge holds the actuators.

Armed by the first valid command after enable, fed by every valid command, checked once per
bridge cycle with a monotonic time; trips once per silence (re-armed by the next command).
The hold depends on the interface of the last command: position -> hold the last position
target (feed-forward dropped), velocity -> zero velocity, effort (torque, tension) -> quick stop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

__all__ = ['CommandWatchdog', 'WatchdogTrip', 'HOLD_ACTIONS']

HOLD_ACTIONS = {'position': 'hold last position', 'velocity': 'zero velocity',
                'effort': 'quick stop'}


@dataclass(frozen=True)
class WatchdogTrip:
    """A trip: how long it was silent [s], the interface of the last command, the hold chosen."""

    silence_s: float
    timeout_s: float
    interface: str
    action: str


class CommandWatchdog:
    """Deadline on valid commands; `timeout_s` > 0 [s]."""

    def __init__(self, timeout_s: float) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f'{timeout_s=} must be finite and > 0')
        self.timeout_s = float(timeout_s)
        self._last_s: Optional[float] = None
        self._interface = 'position'
        self.trips = 0

    @property
    def armed(self) -> bool:
        return self._last_s is not None

    def disarm(self) -> None:
        """Forget the last command (on enable, disable, quick stop, fault)."""
        self._last_s = None

    def feed(self, now_s: float, interface: str) -> None:
        """A valid command of `interface` ('position', 'velocity', 'effort') arrived at `now_s`."""
        if interface not in HOLD_ACTIONS:
            raise ValueError(f'{interface=} is not one of {tuple(HOLD_ACTIONS)}')
        self._last_s = now_s
        self._interface = interface

    def check(self, now_s: float) -> Optional[WatchdogTrip]:
        """A trip if armed and silent for more than `timeout_s`; disarms itself when it trips."""
        if self._last_s is None:
            return None
        silence = now_s - self._last_s
        if silence <= self.timeout_s:
            return None
        self._last_s = None
        self.trips += 1
        return WatchdogTrip(silence_s=silence, timeout_s=self.timeout_s,
                            interface=self._interface, action=HOLD_ACTIONS[self._interface])
