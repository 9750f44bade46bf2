"""The joint controller's view of its loop delay: state age and command delay over a window.

State age is the time from a joint state's measurement (its stamp) to the control cycle that
uses it; the command delay is what the bridge measures from a command's stamp to its
application. Their sum is the loop delay the law sees; its spread (p99 - median) is the part
that delay compensation cannot predict, to be compared with the gains' delay budget.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

__all__ = ['LoopTiming', 'TimingStats']


@dataclass(frozen=True)
class TimingStats:
    """Median and p99 [s] over the window; `unpredicted_s` = p99 - median of the loop delay."""

    state_age_median_s: float
    state_age_p99_s: float
    command_delay_s: float
    loop_delay_median_s: float
    loop_delay_p99_s: float
    samples: int

    @property
    def unpredicted_s(self) -> float:
        return self.loop_delay_p99_s - self.loop_delay_median_s


class LoopTiming:
    """A window of the last `window` cycles' state ages and command delays."""

    def __init__(self, window: int = 400) -> None:
        self._age = collections.deque(maxlen=window)
        self._cmd = collections.deque(maxlen=window)

    def add(self, state_age_s: float, command_delay_s: float) -> None:
        self._age.append(state_age_s)
        self._cmd.append(command_delay_s)

    def stats(self) -> TimingStats:
        """Figures over the window (NaN before the first cycle)."""
        if not self._age:
            nan = float('nan')
            return TimingStats(nan, nan, nan, nan, nan, 0)
        age = np.fromiter(self._age, float)
        total = age + np.fromiter(self._cmd, float)
        (a50, t50), (a99, t99) = np.percentile(np.stack([age, total]), (50, 99), axis=1)
        return TimingStats(float(a50), float(a99), float(self._cmd[-1]), float(t50), float(t99),
                           len(age))
