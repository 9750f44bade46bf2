"""A joint trajectory (the arrays of a trajectory_msgs/JointTrajectory) interpolated in time.

Per segment between knots k and k+1 the interpolant is a Hermite polynomial that meets the
knots' given derivatives:

- positions, velocities and accelerations given: quintic Hermite (C2, exact q, v, a at knots);
- positions and velocities: cubic Hermite (C1, exact q, v at knots);
- positions only: cubic Hermite with velocities estimated by finite differences of the knots
  (second-order accurate inside, zero at both ends, as a planner's rest-to-rest plan has).

Before the first knot the first point is held, after the last knot the last point is held
(velocity and acceleration zero): the end of a trajectory holds its last point. A single-point
trajectory is a set point. Sampling is O(log N) (binary search) with coefficients built once.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .errors import ControllerInputError

__all__ = ['ReferenceSample', 'JointTrajectoryReference']

_POWERS = np.arange(6)                        # u^0 .. u^5
_DQ_FACTORS = np.arange(1, 6)                 # d/du of u^1 .. u^5
_DDQ_FACTORS = np.array([2.0, 6.0, 12.0, 20.0])   # d2/du2 of u^2 .. u^5


@dataclass(frozen=True)
class ReferenceSample:
    """Reference at one time: q [rad], v [rad/s], a [rad/s^2], each (n,); `done` past the end."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    done: bool


def _check(name: str, arr, shape) -> np.ndarray:
    arr = np.asarray(arr, dtype=float)
    if arr.shape != shape:
        raise ControllerInputError(f'{name}.shape={arr.shape} but {shape} is required')
    if not np.all(np.isfinite(arr)):
        raise ControllerInputError(f'{name} has non-finite values')
    return arr


class JointTrajectoryReference:
    """Time-interpolated joint trajectory; times (N,) [s] strictly increasing, values (N, n)."""

    def __init__(self, times_s, positions, velocities=None, accelerations=None,
                 joint_names: Optional[Sequence[str]] = None) -> None:
        times = np.asarray(times_s, dtype=float).reshape(-1)
        pos = np.atleast_2d(np.asarray(positions, dtype=float))
        n_pts, n = pos.shape
        times = _check('times_s', times, (n_pts,))
        pos = _check('positions', pos, (n_pts, n))
        if n_pts > 1 and np.any(np.diff(times) <= 0.0):
            raise ControllerInputError('times_s must increase strictly')
        self.joint_names = tuple(joint_names) if joint_names is not None else None
        if self.joint_names is not None and len(self.joint_names) != n:
            raise ControllerInputError(f'{len(self.joint_names)=} but positions have {n} columns')
        self.times_s = times
        self.positions = pos
        self.n = n
        if velocities is None:
            self.order = 'estimated'
            vel = np.zeros_like(pos)
            if n_pts > 2:
                vel[1:-1] = np.gradient(pos, times, axis=0, edge_order=2)[1:-1]
        else:
            vel = _check('velocities', velocities, (n_pts, n))
            self.order = 'cubic'
        acc = None
        if accelerations is not None:
            acc = _check('accelerations', accelerations, (n_pts, n))
            if velocities is not None:
                self.order = 'quintic'
        self.velocities = vel
        self.accelerations = acc if self.order == 'quintic' else None
        self._coef = self._build()
        self._times = times.tolist()

    @classmethod
    def from_arrays(cls, arrays) -> 'JointTrajectoryReference':
        """From an `exo_msgs_py.conversions.TrajectoryArrays` (already validated, robot order)."""
        return cls(arrays.times_s, arrays.positions, arrays.velocities, arrays.accelerations,
                   arrays.joint_names)

    @property
    def start_s(self) -> float:
        return float(self.times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def _build(self) -> np.ndarray:
        """Coefficients c[seg, power, joint] in the local variable u = t - t_k (power 0..5)."""
        t, p, v = self.times_s, self.positions, self.velocities
        n_seg = max(len(t) - 1, 0)
        coef = np.zeros((n_seg, 6, self.n))
        if n_seg == 0:
            return coef
        h = np.diff(t)[:, None]
        p0, p1, v0, v1 = p[:-1], p[1:], v[:-1], v[1:]
        if self.order == 'quintic':
            a0, a1 = self.accelerations[:-1], self.accelerations[1:]
            d = p1 - p0 - v0 * h - 0.5 * a0 * h ** 2
            e = v1 - v0 - a0 * h
            f = a1 - a0
            coef[:, 0], coef[:, 1], coef[:, 2] = p0, v0, 0.5 * a0
            coef[:, 3] = (10 * d - 4 * e * h + 0.5 * f * h ** 2) / h ** 3
            coef[:, 4] = (-15 * d + 7 * e * h - f * h ** 2) / h ** 4
            coef[:, 5] = (6 * d - 3 * e * h + 0.5 * f * h ** 2) / h ** 5
        else:
            coef[:, 0], coef[:, 1] = p0, v0
            coef[:, 2] = (3 * (p1 - p0) / h - 2 * v0 - v1) / h
            coef[:, 3] = (2 * (p0 - p1) / h + v0 + v1) / h ** 2
        return coef

    def sample(self, t_s: float) -> ReferenceSample:
        """q, v, a at time `t_s` (same time base as `times_s`)."""
        if not math.isfinite(t_s):
            raise ControllerInputError(f't_s={t_s} is not finite')
        t = self._times
        if t_s < t[0]:
            return ReferenceSample(self.positions[0].copy(), np.zeros(self.n), np.zeros(self.n),
                                   False)
        if t_s >= t[-1]:
            return ReferenceSample(self.positions[-1].copy(), np.zeros(self.n), np.zeros(self.n),
                                   True)
        k = bisect.bisect_right(t, t_s) - 1
        u = t_s - t[k]
        c = self._coef[k]
        powers = u ** _POWERS
        q = powers @ c
        v = (_DQ_FACTORS * powers[:5]) @ c[1:]
        a = (_DDQ_FACTORS * powers[:4]) @ c[2:]
        return ReferenceSample(q, v, a, False)

    def sample_many(self, times_s) -> tuple:
        """`sample` at each of `times_s` (K,): arrays (K, n) of q, v, a."""
        out = [self.sample(float(t)) for t in np.asarray(times_s, dtype=float).reshape(-1)]
        return (np.array([s.q for s in out]), np.array([s.v for s in out]),
                np.array([s.a for s in out]))
