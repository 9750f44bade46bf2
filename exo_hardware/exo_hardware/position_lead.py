"""Position set-points of a late or missing command carried forward to the present.

A CSP drive moves to each set-point at the next SYNC and holds it until the next one. The
controller samples its reference when it computes a command, so when a command waits in DDS
or behind a stalled process longer than usual, the arm falls behind by velocity x the extra
age, and cycles with no new command freeze it while the reference moves on (a 70 ms stall of
the bridge left the ZD circle 6.7 mm behind its plan in CSP). The bridge therefore advances the
last position command along its own velocity by its age beyond the usual one (the median of
the last `window` commands' ages when they were first applied), for at most `max_lead_s`, and
keeps the result inside the position limits: a first-order hold of the stream. A command of the
usual age is applied as it is, so a quiet loop runs exactly as without the lead. Past
`max_lead_s` the set-point stops where it got to, and its velocity offset goes to zero.
"""
from __future__ import annotations

import collections
from typing import Optional

import numpy as np

from .backend import ActuatorCommand

__all__ = ['PositionLead']


class PositionLead:
    """The last position command of a cyclic-position backend, advanced to the present."""

    def __init__(self, position_min: np.ndarray, position_max: np.ndarray,
                 max_lead_s: float, window: int = 50) -> None:
        if not np.isfinite(max_lead_s) or not 0.0 <= max_lead_s <= 1.0:
            raise ValueError(f'max_lead_s={max_lead_s!r} must be in [0, 1] s')
        self.position_min = np.asarray(position_min, dtype=float)
        self.position_max = np.asarray(position_max, dtype=float)
        self.max_lead_s = float(max_lead_s)
        self._cmd: Optional[ActuatorCommand] = None
        self._stamp_ns = 0
        self._ages_s: collections.deque = collections.deque(maxlen=window)
        self.usual_age_s = 0.0
        self.last_lead_s = 0.0

    @property
    def active(self) -> bool:
        """True while a position command with a velocity and a stamp is held."""
        return self._cmd is not None

    def set(self, cmd: ActuatorCommand, stamp_ns: int, now_ns: int) -> None:
        """Hold `cmd` (validated, backend order), first applied at `now_ns`; one without
        velocity or stamp is not led."""
        led = (self.max_lead_s > 0.0 and cmd.interface == 'position'
               and cmd.velocity is not None and stamp_ns > 0)
        repeated = led and int(stamp_ns) == self._stamp_ns     # a copy: no new age sample
        self._cmd, self._stamp_ns = (cmd, int(stamp_ns)) if led else (None, 0)
        if led and not repeated:
            self._ages_s.append((now_ns - stamp_ns) * 1e-9)
            self.usual_age_s = max(float(np.median(self._ages_s)), 0.0)

    def clear(self) -> None:
        self._cmd, self._stamp_ns = None, 0

    def at(self, now_ns: int) -> Optional[ActuatorCommand]:
        """The held command advanced to `now_ns` (ROS time, as its stamp) by its age beyond the
        usual one, or None if none is held."""
        cmd = self._cmd
        if cmd is None:
            return None
        extra_s = (now_ns - self._stamp_ns) * 1e-9 - self.usual_age_s
        if extra_s <= 0.0:
            self.last_lead_s = 0.0
            return cmd
        lead_s = min(extra_s, self.max_lead_s)
        self.last_lead_s = lead_s
        position = np.minimum(np.maximum(cmd.position + cmd.velocity * lead_s,
                                         self.position_min), self.position_max)
        velocity = cmd.velocity if extra_s < self.max_lead_s else np.zeros_like(cmd.velocity)
        return ActuatorCommand(cmd.names, position=position, velocity=velocity,
                               effort=cmd.effort)
