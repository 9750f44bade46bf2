"""Command watchdog: no valid command for `timeout_s` -> the bridge holds the actuators.

Armed by the first valid command after enable, fed by every valid command, checked once per
bridge cycle with a monotonic time; trips once per silence (re-armed by the next command).
The hold depends on the interface of the last command: position -> hold the last position
target (feed-forward dropped), velocity -> zero velocity, effort (torque, tension) -> quick stop.

Command deadline (`CommandDeadline`): an effort or tension command lives `deadline_s` from its
header stamp (ROS time of the same host), or from its arrival when it has no stamp. One that is
already dead when it arrives, or by the cycle that would apply it, is never applied (`stale`);
when the last applied one dies without a fresh one, the bridge holds the arm itself (`missed`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

__all__ = ['CommandWatchdog', 'WatchdogTrip', 'HOLD_ACTIONS', 'CommandDeadline',
           'default_deadline_s']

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


def default_deadline_s(period_s: float) -> float:
    """Default lifetime of an effort command: max(5 bridge periods, 0.05 s)."""
    return max(5.0 * period_s, 0.05)


class CommandDeadline:
    """Lifetime `deadline_s` > 0 [s] of effort/tension commands, on integer ROS-time ns."""

    def __init__(self, deadline_s: float) -> None:
        if not (math.isfinite(deadline_s) and deadline_s > 0):
            raise ValueError(f'{deadline_s=} must be finite and > 0')
        self.deadline_s = float(deadline_s)
        self._deadline_ns = int(round(deadline_s * 1e9))
        self.stale = 0
        self.missed = 0

    @staticmethod
    def born_ns(stamp_ns: int, arrival_ns: int) -> int:
        """Where a command's life starts: its stamp, or its arrival (a stamp from the future
        counts from the arrival, so a skewed clock cannot make a command live longer)."""
        return min(stamp_ns, arrival_ns) if stamp_ns > 0 else arrival_ns

    def expired(self, born_ns: int, now_ns: int) -> bool:
        """True when a command born at `born_ns` is dead at `now_ns`."""
        return now_ns - born_ns > self._deadline_ns
