"""The result every planner returns: a sampled joint trajectory with its status and metrics."""
from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

__all__ = ['PlanStatus', 'Plan']


class PlanStatus(enum.Enum):
    """How well a plan meets its goal."""

    OK = 'ok'                  # every sample meets the task (and the potential-energy row if asked)
    PE_RELAXED = 'pe_relaxed'  # the path is followed, but the PE row was dropped at some samples
    LIMITED = 'limited'        # joint (position/velocity) limits kept the path from being followed
    INFEASIBLE = 'infeasible'  # a feasibility test (e.g. cable tensions) fails at some samples

    @property
    def usable(self) -> bool:
        """True when the trajectory may be sent to a controller."""
        return self in (PlanStatus.OK, PlanStatus.PE_RELAXED)


@dataclass(frozen=True)
class Plan:
    """Joint trajectory sampled at `times_s` (N,) [s] from the start.

    positions/velocities/accelerations (N, n) [rad, rad/s, rad/s^2] in `joint_names` order;
    end_points (N, 3) [m] is the end point of each sample in the base frame.
    """

    method: str
    joint_names: tuple
    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    end_points: np.ndarray
    status: PlanStatus = PlanStatus.OK
    message: str = ''
    metrics: Mapping[str, float] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def ok(self) -> bool:
        return self.status.usable
