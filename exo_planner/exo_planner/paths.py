"""Desired end-point paths r_d(t) [m] and their derivatives rdot_d(t) [m/s], base frame.

Every path is a small immutable object with `position(t)`, `velocity(t)` (t in seconds, scalar
or array; an array gives shape (len(t), 3)), `duration_s` and `start_point`. After
`duration_s` a line or a waypoint path holds its last point; a circle keeps going round.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np
from scipy.interpolate import CubicSpline

from .errors import PlannerInputError
from .sndf import sndf_profile

__all__ = ['DesiredPath', 'CirclePath', 'LinePath', 'WaypointPath', 'PLANES', 'plane_axes',
           'quintic_profile']

PLANES = ('xy', 'xz', 'yz')
_AXIS = {'x': 0, 'y': 1, 'z': 2}


class DesiredPath(Protocol):
    """What the ZD tracker needs from a path."""

    duration_s: float

    def position(self, t) -> np.ndarray: ...

    def velocity(self, t) -> np.ndarray: ...

    @property
    def start_point(self) -> np.ndarray: ...


def _vec3(value, name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise PlannerInputError(f'{name} must be 3 finite values [m], got {value!r}')
    return arr


def _positive(value: float, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0.0):
        raise PlannerInputError(f'{name}={value} must be finite and > 0')
    return value


def plane_axes(plane: str) -> tuple:
    """Unit vectors (e1, e2) spanning `plane` ('xy', 'xz' or 'yz'), in that order."""
    if plane not in PLANES:
        raise PlannerInputError(f'plane {plane!r} is not one of {PLANES}')
    e1, e2 = np.zeros(3), np.zeros(3)
    e1[_AXIS[plane[0]]] = 1.0
    e2[_AXIS[plane[1]]] = 1.0
    return e1, e2


@dataclass(frozen=True)
class CirclePath:
    """r_d(t) = c + R (cos(phase + w t) e1 + sin(phase + w t) e2), w = 2 pi / period_s.

    The paper 000 test path (radius 0.10 m, X-Y or X-Z plane). `through` builds one whose
    start point is a given point (e.g. the current end point), so tracking starts with zero error.
    """

    centre: np.ndarray
    radius_m: float
    plane: str = 'xy'
    period_s: float = 10.0
    phase_rad: float = 0.0
    duration_s: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'centre', _vec3(self.centre, 'centre'))
        _positive(self.radius_m, 'radius_m')
        _positive(self.period_s, 'period_s')
        _positive(self.duration_s, 'duration_s')
        if not np.isfinite(self.phase_rad):
            raise PlannerInputError(f'phase_rad={self.phase_rad} must be finite')
        plane_axes(self.plane)

    @classmethod
    def through(cls, point, radius_m: float, plane: str = 'xy', period_s: float = 10.0,
                phase_rad: float = 0.0, duration_s: float = 10.0) -> 'CirclePath':
        """The circle that passes through `point` at t = 0 with phase `phase_rad`."""
        e1, e2 = plane_axes(plane)
        centre = _vec3(point, 'point') - radius_m * (np.cos(phase_rad) * e1
                                                     + np.sin(phase_rad) * e2)
        return cls(centre, radius_m, plane, period_s, phase_rad, duration_s)

    @property
    def omega_rad_s(self) -> float:
        return 2.0 * np.pi / self.period_s

    def position(self, t) -> np.ndarray:
        e1, e2 = plane_axes(self.plane)
        a = self.phase_rad + self.omega_rad_s * np.asarray(t, dtype=float)[..., None]
        return self.centre + self.radius_m * (np.cos(a) * e1 + np.sin(a) * e2)

    def velocity(self, t) -> np.ndarray:
        e1, e2 = plane_axes(self.plane)
        a = self.phase_rad + self.omega_rad_s * np.asarray(t, dtype=float)[..., None]
        return self.radius_m * self.omega_rad_s * (-np.sin(a) * e1 + np.cos(a) * e2)

    @property
    def start_point(self) -> np.ndarray:
        return self.position(0.0)


def quintic_profile(t, duration_s: float) -> tuple:
    """Minimum-jerk time law s(t) in [0, 1] with zero speed and acceleration at both ends.

    Returns (s, ds/dt, d2s/dt2); clamps t to [0, duration_s].
    """
    T = duration_s
    tau = np.clip(np.asarray(t, dtype=float) / T, 0.0, 1.0)
    s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
    ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / T
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T ** 2
    return s, ds, dds


@dataclass(frozen=True)
class LinePath:
    """Straight line r_d(t) = p0 + (p1 - p0) s(t) with a smooth time law.

    law 'quintic' (minimum jerk) or 'sndf' (the bell-shaped speed of paper 001, Eq. 47).
    """

    p0: np.ndarray
    p1: np.ndarray
    duration_s: float
    law: str = 'quintic'

    def __post_init__(self) -> None:
        object.__setattr__(self, 'p0', _vec3(self.p0, 'p0'))
        object.__setattr__(self, 'p1', _vec3(self.p1, 'p1'))
        _positive(self.duration_s, 'duration_s')
        if self.law not in ('quintic', 'sndf'):
            raise PlannerInputError(f"law {self.law!r} is not one of ('quintic', 'sndf')")

    def _profile(self, t) -> tuple:
        if self.law == 'quintic':
            return quintic_profile(t, self.duration_s)
        return sndf_profile(t, self.duration_s)

    def position(self, t) -> np.ndarray:
        s = np.asarray(self._profile(t)[0])[..., None]
        return self.p0 + (self.p1 - self.p0) * s

    def velocity(self, t) -> np.ndarray:
        ds = np.asarray(self._profile(t)[1])[..., None]
        return (self.p1 - self.p0) * ds

    @property
    def start_point(self) -> np.ndarray:
        return self.p0.copy()


@dataclass(frozen=True)
class WaypointPath:
    """A path through stamped waypoints (e.g. a nav_msgs/Path; stamps are the times).

    Clamped cubic spline (zero velocity at the first and last waypoint), C2 in between; holds the
    last waypoint after the last time. `times_s` must start at 0 and increase strictly.
    """

    times_s: np.ndarray
    positions: np.ndarray
    _spline: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        times = np.asarray(self.times_s, dtype=float)
        pos = np.asarray(self.positions, dtype=float)
        if times.ndim != 1 or times.size == 0:
            raise PlannerInputError(f'times_s must be a non-empty 1-D array, got {times.shape=}')
        if pos.shape != (times.size, 3):
            raise PlannerInputError(f'{pos.shape=} but ({times.size}, 3) is required')
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(pos))):
            raise PlannerInputError('waypoints contain non-finite times or positions')
        if abs(times[0]) > 1e-12:
            raise PlannerInputError(f'times_s[0]={times[0]} must be 0')
        if times.size > 1 and np.any(np.diff(times) <= 0.0):
            raise PlannerInputError('times_s must increase strictly')
        object.__setattr__(self, 'times_s', times)
        object.__setattr__(self, 'positions', pos)
        if times.size > 1:
            object.__setattr__(self, '_spline', CubicSpline(times, pos, bc_type='clamped'))

    @classmethod
    def from_path_arrays(cls, arrays) -> 'WaypointPath':
        """From `exo_msgs_py.conversions.PathArrays` (or anything with times_s and positions):
        the pose stamps, taken relative to the first, are the times."""
        times = np.asarray(arrays.times_s, dtype=float)
        return cls(times - times[0], arrays.positions)

    @classmethod
    def from_points(cls, points: Sequence, duration_s: float) -> 'WaypointPath':
        """Waypoints spread evenly over `duration_s`."""
        pts = np.asarray(points, dtype=float)
        return cls(np.linspace(0.0, _positive(duration_s, 'duration_s'), len(pts)), pts)

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1])

    def position(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self._spline is None:
            return np.broadcast_to(self.positions[0], t.shape + (3,)).copy()
        return self._spline(np.clip(t, 0.0, self.duration_s))

    def velocity(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self._spline is None:
            return np.zeros(t.shape + (3,))
        inside = ((t >= 0.0) & (t <= self.duration_s))[..., None]
        return np.where(inside, self._spline(np.clip(t, 0.0, self.duration_s), 1), 0.0)

    @property
    def start_point(self) -> np.ndarray:
        return self.positions[0].copy()
