"""Position streaming: the interpolated reference forwarded to position-mode drives.

Paper 000 streamed joint angles to EPOS4 drives in profile-position mode at 20 Hz. The drive's
own profile generator moves between set points, so the stream sends the reference position
and velocity (the velocity is the profile velocity a PPM drive needs) at `stream_rate_hz`,
decimating the controller's faster loop. Positions are kept inside the joint limits and
velocities inside the velocity limits (clamped joints are reported).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import ControllerInputError
from .safety import clamp_position, clamp_velocity

__all__ = ['PositionCommand', 'PositionStream']


@dataclass(frozen=True)
class PositionCommand:
    """A position-interface command: position [rad], velocity [rad/s] (n,), clamped mask."""

    position: np.ndarray
    velocity: np.ndarray
    clamped: np.ndarray


class PositionStream:
    """Emit the reference at most every 1/`stream_rate_hz` seconds (0: every call)."""

    def __init__(self, robot, stream_rate_hz: float = 20.0) -> None:
        if not np.isfinite(stream_rate_hz) or stream_rate_hz < 0.0:
            raise ControllerInputError(f'stream_rate_hz={stream_rate_hz} must be finite and >= 0')
        self.robot = robot
        self.period_s = 0.0 if stream_rate_hz == 0.0 else 1.0 / float(stream_rate_hz)
        self._next_s: Optional[float] = None

    def reset(self) -> None:
        self._next_s = None

    def due(self, t: float) -> bool:
        """True when a set point is due at time `t` [s] (monotonic time base)."""
        return self._next_s is None or t >= self._next_s - 1e-9

    def command(self, q_d, v_d=None) -> PositionCommand:
        """The clamped command for reference (q_d, v_d), without rate limiting."""
        q, q_clamped = clamp_position(q_d, self.robot.lower, self.robot.upper)
        v = np.zeros(self.robot.nq) if v_d is None else np.asarray(v_d, dtype=float)
        v, v_clamped = clamp_velocity(v, self.robot.velocity_limit)
        return PositionCommand(q, v, q_clamped | v_clamped)

    def step(self, t: float, q_d, v_d=None) -> Optional[PositionCommand]:
        """The command if one is due at `t`, else None; keeps a fixed cadence without drift."""
        if not self.due(t):
            return None
        if self._next_s is None or t - self._next_s > self.period_s:
            self._next_s = t + self.period_s
        else:
            self._next_s += self.period_s
        return self.command(q_d, v_d)
