"""Validated numpy <-> message converters for the suite's standard interfaces.

Every converter that reads a message checks it against the topic contract (docs/contract.md) and
raises `MessageError` naming the field and the bound on the first problem: missing, unknown
or duplicate joint names, wrong array lengths, non-finite values, non-increasing times, empty
trajectories or paths. Joints are reordered by name only when the names are a permutation of the
expected set; anything else is rejected, never guessed.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .errors import MessageError

__all__ = [
    'JointStateArrays', 'TrajectoryArrays', 'PathArrays', 'Level', 'Status',
    'time_to_ns', 'ns_to_time', 'duration_to_s', 's_to_duration',
    'check_names', 'check_vector',
    'joint_state_to_arrays', 'arrays_to_joint_state',
    'trajectory_to_arrays', 'arrays_to_trajectory',
    'path_to_arrays', 'arrays_to_path', 'restamp_path',
    'point_stamped_to_array', 'array_to_point_stamped',
    'statuses_to_diagnostic_array', 'diagnostic_array_to_statuses',
]

_JOINT_FIELDS = ('position', 'velocity', 'effort')


# --- time -----------------------------------------------------------------------------------

def time_to_ns(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_time(stamp_ns: int) -> Time:
    """Integer nanoseconds (>= 0) -> builtin_interfaces/Time."""
    if stamp_ns < 0:
        raise MessageError('stamp', f'{stamp_ns} ns is negative')
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def duration_to_s(duration: Duration) -> float:
    """builtin_interfaces/Duration -> seconds."""
    return float(duration.sec) + float(duration.nanosec) * 1e-9


def s_to_duration(seconds: float) -> Duration:
    """Seconds (finite, >= 0) -> builtin_interfaces/Duration, rounded to the nanosecond."""
    if not math.isfinite(seconds) or seconds < 0.0:
        raise MessageError('time_from_start', f'{seconds} s must be finite and >= 0')
    sec, nanosec = divmod(int(round(seconds * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


# --- generic checks -------------------------------------------------------------------------

def check_names(names: Sequence[str], expected: Optional[Sequence[str]],
                field_name: str = 'name') -> np.ndarray:
    """Index array that maps `names` onto the order of `expected` (identity if None).

    Raises MessageError on empty, duplicate, unknown or missing names.
    """
    names = list(names)
    if not names:
        raise MessageError(field_name, 'is empty; joint names are required')
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise MessageError(f'{field_name}[{i}]', f'duplicate joint name {n!r}')
        seen.add(n)
    if expected is None:
        return np.arange(len(names))
    expected = list(expected)
    unknown = [n for n in names if n not in expected]
    if unknown:
        raise MessageError(field_name, f'unknown joint names {unknown}; expected {expected}')
    missing = [n for n in expected if n not in seen]
    if missing:
        raise MessageError(field_name, f'missing joint names {missing}; expected {expected}')
    return np.array([names.index(n) for n in expected], dtype=int)


def check_vector(values, length: int, field_name: str) -> np.ndarray:
    """A finite float vector of exactly `length` entries, or MessageError."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.shape[0] != length:
        raise MessageError(field_name, f'has {arr.size} values but {length} are required')
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise MessageError(f'{field_name}[{bad[0]}]', f'{arr[bad[0]]} is not finite')
    return arr


# --- sensor_msgs/JointState ------------------------------------------------------------------

@dataclass(frozen=True)
class JointStateArrays:
    """A JointState in the expected joint order; a field is None when the message left it empty."""

    names: tuple
    position: Optional[np.ndarray]
    velocity: Optional[np.ndarray]
    effort: Optional[np.ndarray]
    stamp_ns: int


def joint_state_to_arrays(msg: JointState, expected_names: Optional[Sequence[str]] = None,
                          required: Sequence[str] = ('position',)) -> JointStateArrays:
    """Validate a JointState and return its fields reordered to `expected_names`.

    Each of position/velocity/effort must be empty or have one finite value per name; the
    fields in `required` must be present.
    """
    for r in required:
        if r not in _JOINT_FIELDS:
            raise ValueError(f'required field {r!r} is not one of {_JOINT_FIELDS}')
    order = check_names(msg.name, expected_names)
    n = len(msg.name)
    out = {}
    for f in _JOINT_FIELDS:
        raw = getattr(msg, f)
        if len(raw) == 0:
            if f in required:
                raise MessageError(f, f'is empty but required ({n} values)')
            out[f] = None
            continue
        out[f] = check_vector(raw, n, f)[order]
    names = tuple(expected_names) if expected_names is not None else tuple(msg.name)
    return JointStateArrays(names=names, stamp_ns=time_to_ns(msg.header.stamp), **out)


def arrays_to_joint_state(names: Sequence[str], position=None, velocity=None, effort=None,
                          stamp_ns: int = 0, frame_id: str = '') -> JointState:
    """Build a JointState; every given array must be finite with one value per name."""
    check_names(names, None)
    msg = JointState()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    for f, v in zip(_JOINT_FIELDS, (position, velocity, effort)):
        if v is not None:
            setattr(msg, f, check_vector(v, len(names), f).tolist())
    return msg


# --- trajectory_msgs/JointTrajectory ---------------------------------------------------------

@dataclass(frozen=True)
class TrajectoryArrays:
    """A joint trajectory as arrays: times (N,) [s] from the header stamp, values (N, n)."""

    joint_names: tuple
    times_s: np.ndarray
    positions: np.ndarray
    velocities: Optional[np.ndarray] = None
    accelerations: Optional[np.ndarray] = None
    stamp_ns: int = 0


def trajectory_to_arrays(msg: JointTrajectory,
                         expected_names: Optional[Sequence[str]] = None) -> TrajectoryArrays:
    """Validate a JointTrajectory and return it as arrays in the expected joint order.

    Requires at least one point, positions at every point, strictly increasing
    `time_from_start` starting at >= 0, and velocities/accelerations either at every point or at
    none.
    """
    order = check_names(msg.joint_names, expected_names, 'joint_names')
    n = len(msg.joint_names)
    if len(msg.points) == 0:
        raise MessageError('points', 'is empty; a trajectory needs at least one point')
    times = np.empty(len(msg.points))
    pos = np.empty((len(msg.points), n))
    optional = {'velocities': [], 'accelerations': []}
    for k, pt in enumerate(msg.points):
        times[k] = duration_to_s(pt.time_from_start)
        if pt.time_from_start.nanosec >= 1_000_000_000:
            raise MessageError(f'points[{k}].time_from_start.nanosec',
                               f'{pt.time_from_start.nanosec} must be < 1e9')
        if k == 0 and times[0] < 0.0:
            raise MessageError('points[0].time_from_start', f'{times[0]} s must be >= 0')
        if k > 0 and times[k] <= times[k - 1]:
            raise MessageError(f'points[{k}].time_from_start',
                               f'{times[k]} s is not after the previous point ({times[k - 1]} s)')
        pos[k] = check_vector(pt.positions, n, f'points[{k}].positions')[order]
        for f, rows in optional.items():
            raw = getattr(pt, f)
            if len(raw):
                rows.append(check_vector(raw, n, f'points[{k}].{f}')[order])
    arrays = {}
    for f, rows in optional.items():
        if rows and len(rows) != len(msg.points):
            raise MessageError(f, f'given at {len(rows)} of {len(msg.points)} points; '
                                  'give them at every point or at none')
        arrays[f] = np.array(rows) if rows else None
    names = tuple(expected_names) if expected_names is not None else tuple(msg.joint_names)
    return TrajectoryArrays(joint_names=names, times_s=times, positions=pos,
                            stamp_ns=time_to_ns(msg.header.stamp), **arrays)


def arrays_to_trajectory(joint_names: Sequence[str], times_s, positions, velocities=None,
                         accelerations=None, stamp_ns: int = 0,
                         frame_id: str = '') -> JointTrajectory:
    """Build a JointTrajectory from arrays; validates the result as `trajectory_to_arrays` does."""
    check_names(joint_names, None, 'joint_names')
    times = np.asarray(times_s, dtype=float)
    pos = np.atleast_2d(np.asarray(positions, dtype=float))
    n = len(joint_names)
    if times.ndim != 1 or times.size == 0:
        raise MessageError('points', 'is empty; a trajectory needs at least one point')
    if pos.shape != (times.size, n):
        raise MessageError('positions', f'shape {pos.shape} but ({times.size}, {n}) is required')
    extra = {}
    for f, v in (('velocities', velocities), ('accelerations', accelerations)):
        if v is not None:
            v = np.atleast_2d(np.asarray(v, dtype=float))
            if v.shape != pos.shape:
                raise MessageError(f, f'shape {v.shape} but {pos.shape} is required')
            extra[f] = v
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = list(joint_names)
    for k in range(times.size):
        pt = JointTrajectoryPoint()
        pt.time_from_start = s_to_duration(float(times[k]))
        pt.positions = pos[k].tolist()
        for f, v in extra.items():
            setattr(pt, f, v[k].tolist())
        msg.points.append(pt)
    trajectory_to_arrays(msg)
    return msg


# --- nav_msgs/Path ---------------------------------------------------------------------------

@dataclass(frozen=True)
class PathArrays:
    """A Cartesian path: times (N,) [s] after the first pose's stamp, positions (N, 3) [m]."""

    times_s: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    frame_id: str
    stamp_ns: int


def path_to_arrays(msg: Path) -> PathArrays:
    """Validate a Path (non-empty, finite, strictly increasing pose stamps) and return arrays."""
    if len(msg.poses) == 0:
        raise MessageError('poses', 'is empty; a path needs at least one pose')
    stamps = np.array([time_to_ns(p.header.stamp) for p in msg.poses], dtype=np.int64)
    steps = np.diff(stamps)
    if steps.size and np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise MessageError(f'poses[{k}].header.stamp',
                           f'{stamps[k]} ns is not after the previous pose ({stamps[k - 1]} ns); '
                           'stamps must increase strictly')
    pos = np.empty((len(msg.poses), 3))
    quat = np.empty((len(msg.poses), 4))
    for k, p in enumerate(msg.poses):
        pp, o = p.pose.position, p.pose.orientation
        pos[k] = check_vector([pp.x, pp.y, pp.z], 3, f'poses[{k}].pose.position')
        quat[k] = check_vector([o.x, o.y, o.z, o.w], 4, f'poses[{k}].pose.orientation')
    return PathArrays(times_s=(stamps - stamps[0]) * 1e-9, positions=pos, orientations=quat,
                      frame_id=msg.header.frame_id, stamp_ns=int(stamps[0]))


def arrays_to_path(times_s, positions, frame_id: str = 'base_link', stamp_ns: int = 0) -> Path:
    """Build a Path whose pose k is stamped `stamp_ns + times_s[k]` (identity orientation)."""
    times = np.asarray(times_s, dtype=float)
    pos = np.atleast_2d(np.asarray(positions, dtype=float))
    if times.ndim != 1 or times.size == 0:
        raise MessageError('poses', 'is empty; a path needs at least one pose')
    if pos.shape != (times.size, 3):
        raise MessageError('positions', f'shape {pos.shape} but ({times.size}, 3) is required')
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    for k in range(times.size):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = ns_to_time(stamp_ns + int(round(times[k] * 1e9)))
        x, y, z = check_vector(pos[k], 3, f'positions[{k}]')
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = float(x), float(y), float(z)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    path_to_arrays(msg)
    return msg


def restamp_path(msg: Path, stamp_ns: int) -> Path:
    """Move a Path's header stamp to `stamp_ns`, each pose keeping its offset from it."""
    shift_ns = stamp_ns - time_to_ns(msg.header.stamp)
    msg.header.stamp = ns_to_time(stamp_ns)
    for ps in msg.poses:
        ps.header.stamp = ns_to_time(time_to_ns(ps.header.stamp) + shift_ns)
    return msg


# --- geometry_msgs/PointStamped --------------------------------------------------------------

def point_stamped_to_array(msg: PointStamped) -> np.ndarray:
    """A PointStamped's point as a finite (3,) array [m]."""
    return check_vector([msg.point.x, msg.point.y, msg.point.z], 3, 'point')


def array_to_point_stamped(point, frame_id: str = 'base_link', stamp_ns: int = 0) -> PointStamped:
    """A finite (3,) array [m] as a PointStamped."""
    x, y, z = check_vector(point, 3, 'point')
    msg = PointStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
    return msg


# --- diagnostic_msgs/DiagnosticArray ---------------------------------------------------------

class Level(enum.IntEnum):
    """DiagnosticStatus levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Status:
    """One diagnostics entry: which part, how bad, what happened, and key figures."""

    name: str
    level: Level
    message: str
    hardware_id: str = ''
    values: Mapping[str, str] = field(default_factory=dict)


def statuses_to_diagnostic_array(statuses: Sequence[Status], stamp_ns: int = 0) -> DiagnosticArray:
    """Build a DiagnosticArray; values are turned into strings."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    for s in statuses:
        if not s.name:
            raise MessageError('status.name', 'is empty')
        st = DiagnosticStatus()
        st.level = bytes([int(Level(s.level))])
        st.name = s.name
        st.message = s.message
        st.hardware_id = s.hardware_id
        st.values = [KeyValue(key=str(k), value=str(v)) for k, v in s.values.items()]
        msg.status.append(st)
    return msg


def diagnostic_array_to_statuses(msg: DiagnosticArray) -> list:
    """A DiagnosticArray as a list of `Status`; unknown levels raise MessageError."""
    out = []
    for k, st in enumerate(msg.status):
        raw = st.level
        lvl = raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw)
        try:
            level = Level(lvl)
        except ValueError:
            raise MessageError(f'status[{k}].level', f'{lvl} is not one of 0..3') from None
        out.append(Status(name=st.name, level=level, message=st.message,
                          hardware_id=st.hardware_id,
                          values={kv.key: kv.value for kv in st.values}))
    return out
