"""Cable geometry of a cable-driven arm (paper 002, Sec. II-A), kept as data (YAML).

Frames: every point is fixed in a named pinocchio frame of the robot (a URDF link), given in that
frame's coordinates [m]. The shoulder cuff is a circle arc fixed in `cuff.frame` (the torso,
`base_link` for cable4); motor i sits on it at angle `motor_angles_rad[i]`:

    p_motor_i = center_m + radius_m (cos(angle_i) axis_a + sin(angle_i) axis_b)

so the motors can be moved along the circumference, as paper 002 Sec. III-B optimises. Each
cable leaves its motor and passes through the points of `route` in order (eyelets), ending at its
anchor; its length is the sum of the straight segments (frictionless eyelets). `tension_min_n`
keeps a cable taut, `tension_max_n` is what its motor and spool can pull (T_max of Eq. 5).

`CableKinematics` evaluates the lengths and the cable Jacobian of a geometry on a pinocchio
model together, for loops that need both at every cycle (the sim, the allocator).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pinocchio as pin
import yaml

from .errors import GeometryError

__all__ = ['CablePoint', 'Cable', 'ShoulderCuff', 'CableGeometry', 'CableKinematics',
           'load_cable_geometry', 'parse_cable_geometry']


@dataclass(frozen=True)
class CablePoint:
    """A point fixed in frame `frame`, at `position_m` (3,) in that frame."""

    frame: str
    position_m: tuple[float, float, float]


@dataclass(frozen=True)
class Cable:
    """One cable: from motor `motor` through `route` (eyelets..., anchor)."""

    name: str
    motor: int
    route: tuple[CablePoint, ...]
    tension_min_n: float
    tension_max_n: float


@dataclass(frozen=True)
class ShoulderCuff:
    """The circle arc of the shoulder cuff carrying the motors, fixed in `frame`."""

    frame: str
    center_m: tuple[float, float, float]
    radius_m: float
    axis_a: tuple[float, float, float]
    axis_b: tuple[float, float, float]


@dataclass(frozen=True)
class CableGeometry:
    """Shoulder cuff, motor angles and cables of a cable-driven arm."""

    cuff: ShoulderCuff
    motor_angles_rad: tuple[float, ...]
    cables: tuple[Cable, ...]
    source: str = '<dict>'

    @property
    def cable_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cables)

    @property
    def tension_min_n(self) -> np.ndarray:
        return np.array([c.tension_min_n for c in self.cables])

    @property
    def tension_max_n(self) -> np.ndarray:
        return np.array([c.tension_max_n for c in self.cables])

    def motor_position(self, i: int) -> np.ndarray:
        """Position (3,) [m] of motor i's cable exit in the cuff frame."""
        angle = self.motor_angles_rad[i]
        return (np.asarray(self.cuff.center_m) + self.cuff.radius_m
                * (math.cos(angle) * np.asarray(self.cuff.axis_a)
                   + math.sin(angle) * np.asarray(self.cuff.axis_b)))

    def with_motor_angles(self, angles_rad: Sequence[float]) -> 'CableGeometry':
        """The same geometry with the motors at new angular positions on the cuff [rad]."""
        angles = np.asarray(angles_rad, dtype=float)
        if angles.shape != (len(self.motor_angles_rad),):
            raise GeometryError(f'motor_angles_rad: {angles.shape=} but the cuff has '
                                f'{len(self.motor_angles_rad)} motors')
        if not np.all(np.isfinite(angles)):
            raise GeometryError(f'motor_angles_rad: not finite: {angles.tolist()}')
        return dataclasses.replace(self, motor_angles_rad=tuple(float(a) for a in angles))


def _vector3(value: Any, field: str) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise GeometryError(f'{field}: expected 3 numbers, got {value!r}') from err
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise GeometryError(f'{field}: expected 3 finite numbers, got {value!r}')
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _number(value: Any, field: str, low: float = -math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GeometryError(f'{field}: expected a number, got {value!r}')
    if not math.isfinite(value) or value < low:
        raise GeometryError(f'{field}: {value!r} must be finite and >= {low}')
    return float(value)


def _mapping(value: Any, field: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise GeometryError(f'{field}: expected a mapping, got {type(value).__name__}')
    return value


def _unit(v: tuple[float, float, float], field: str) -> tuple[float, float, float]:
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        raise GeometryError(f'{field}: zero vector')
    return (v[0] / n, v[1] / n, v[2] / n)


def parse_cable_geometry(data: Any, source: str = '<dict>') -> CableGeometry:
    """Validate a geometry mapping (the YAML document) into a `CableGeometry`."""
    root = _mapping(data, source)
    for key in ('shoulder_cuff', 'motor_angles_rad', 'cables'):
        if key not in root:
            raise GeometryError(f'{source}: missing key {key!r}')
    cuff_d = _mapping(root['shoulder_cuff'], 'shoulder_cuff')
    for key in ('frame', 'center_m', 'radius_m', 'axis_a', 'axis_b'):
        if key not in cuff_d:
            raise GeometryError(f'shoulder_cuff: missing key {key!r}')
    axis_a = _unit(_vector3(cuff_d['axis_a'], 'shoulder_cuff.axis_a'), 'shoulder_cuff.axis_a')
    axis_b = _vector3(cuff_d['axis_b'], 'shoulder_cuff.axis_b')
    axis_b = np.asarray(axis_b) - np.dot(axis_b, axis_a) * np.asarray(axis_a)
    axis_b = _unit(tuple(axis_b), 'shoulder_cuff.axis_b (orthogonal to axis_a)')
    cuff = ShoulderCuff(frame=str(cuff_d['frame']),
                        center_m=_vector3(cuff_d['center_m'], 'shoulder_cuff.center_m'),
                        radius_m=_number(cuff_d['radius_m'], 'shoulder_cuff.radius_m', 0.0),
                        axis_a=axis_a, axis_b=axis_b)
    angles_raw = root['motor_angles_rad']
    if not isinstance(angles_raw, list) or not angles_raw:
        raise GeometryError(f'motor_angles_rad: expected a non-empty list, got {angles_raw!r}')
    angles = tuple(_number(a, f'motor_angles_rad[{i}]') for i, a in enumerate(angles_raw))
    cables_raw = root['cables']
    if not isinstance(cables_raw, list) or not cables_raw:
        raise GeometryError(f'cables: expected a non-empty list, got {cables_raw!r}')
    cables = []
    for i, c_raw in enumerate(cables_raw):
        field = f'cables[{i}]'
        c = _mapping(c_raw, field)
        for key in ('name', 'motor', 'route', 'tension_min_n', 'tension_max_n'):
            if key not in c:
                raise GeometryError(f'{field}: missing key {key!r}')
        motor = c['motor']
        if isinstance(motor, bool) or not isinstance(motor, int) or not 0 <= motor < len(angles):
            raise GeometryError(f'{field}.motor: {motor!r} is not a motor index in '
                                f'[0, {len(angles) - 1}]')
        route_raw = c['route']
        if not isinstance(route_raw, list) or not route_raw:
            raise GeometryError(f'{field}.route: expected a non-empty list of points')
        route = []
        for k, p_raw in enumerate(route_raw):
            p = _mapping(p_raw, f'{field}.route[{k}]')
            if 'frame' not in p or 'position_m' not in p:
                raise GeometryError(f'{field}.route[{k}]: needs frame and position_m')
            route.append(CablePoint(frame=str(p['frame']),
                                    position_m=_vector3(p['position_m'],
                                                        f'{field}.route[{k}].position_m')))
        t_min = _number(c['tension_min_n'], f'{field}.tension_min_n', 0.0)
        t_max = _number(c['tension_max_n'], f'{field}.tension_max_n', 0.0)
        if t_max <= t_min:
            raise GeometryError(f'{field}: tension_max_n={t_max} must exceed '
                                f'tension_min_n={t_min}')
        cables.append(Cable(name=str(c['name']), motor=motor, route=tuple(route),
                            tension_min_n=t_min, tension_max_n=t_max))
    names = [c.name for c in cables]
    if len(set(names)) != len(names):
        raise GeometryError(f'cables: duplicate names in {names}')
    return CableGeometry(cuff=cuff, motor_angles_rad=angles, cables=tuple(cables), source=source)


def load_cable_geometry(path: str | Path) -> CableGeometry:
    """Read and validate a cable geometry YAML file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as err:
        raise GeometryError(f'cable geometry {str(path)!r}: cannot read ({err})') from err
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise GeometryError(f'cable geometry {str(path)!r}: invalid YAML ({err})') from err
    return parse_cable_geometry(data, source=str(path))


class CableKinematics:
    """Cable lengths and cable Jacobian of `geometry` on a pinocchio `model`, in one pass.

    A segment from p_a to p_b (world frame) with unit vector u pulls along the line whose Pluecker
    wrench is w = [u, p_a x u] = [p_b - p_a, p_a x p_b] / L, the same at both of its ends, so
    d L / dq_k = +-w^T J_k for each joint k that moves p_b but not p_a (+) or the converse (-),
    J the spatial Jacobian in the world frame (pinocchio `data.J`). Every point is a fixed offset
    in its joint's frame, moved by one pinocchio `computeJointJacobians` placement. The few
    segments and joints make this plain float arithmetic: a numpy call costs more than the
    three-element vector work it would do (no library computes cable Jacobians;
    `Robot.frame_jacobian` gives the frame-Jacobian form). Holds its own pinocchio Data: one
    instance per thread.
    """

    def __init__(self, model: pin.Model, geometry: CableGeometry) -> None:
        self.model = model
        self._data = model.createData()
        self._n_cables = len(geometry.cables)
        points, segments = [], []          # (joint id, position in the joint frame), (a, b, cable)
        for j, cable in enumerate(geometry.cables):
            points.append(self._in_joint_frame(geometry.cuff.frame,
                                               geometry.motor_position(cable.motor)))
            for point in cable.route:
                points.append(self._in_joint_frame(point.frame, point.position_m))
                segments.append((len(points) - 2, len(points) - 1, j))
        # points of the universe never move; the others are placed per call, grouped by joint
        self._fixed_points = [tuple(float(x) for x in position) if joint == 0 else None
                              for joint, position in points]
        joints = sorted({joint for joint, _ in points if joint != 0})
        self._blocks = [(joint, [(k, *(float(x) for x in position))
                                 for k, (jk, position) in enumerate(points) if jk == joint])
                        for joint in joints]

        def moved_by(k: int) -> np.ndarray:
            mask = np.zeros(model.nv, dtype=int)
            for joint in model.supports[points[k][0]]:
                if joint > 0:
                    mask[model.idx_vs[joint]] = 1
            return mask

        # (a, b, cable, joints that move b but not a, the converse): a joint is
        # (velocity index, flat index of jacobian[velocity index, cable])
        m = self._n_cables
        self._segments = []
        for a, b, j in segments:
            sign = moved_by(b) - moved_by(a)
            pulls, pushes = ([(int(k), int(k) * m + j) for k in np.flatnonzero(side)]
                             for side in (sign > 0, sign < 0))
            self._segments.append((a, b, j, tuple(pulls), tuple(pushes)))
        self._jacobian_shape = (int(model.nv), m)
        self._zeros = [0.0] * (int(model.nv) * m)
        self._world = list(self._fixed_points)   # per call: every point in the world frame

    def _in_joint_frame(self, frame: str, position_m) -> tuple:
        if not self.model.existFrame(frame):
            raise GeometryError(f'frame {frame!r} is not in the model {self.model.name!r}')
        placement = self.model.frames[self.model.getFrameId(frame)]
        return (int(placement.parentJoint),
                placement.placement.act(np.asarray(position_m, dtype=float)))

    def _evaluate(self, q: np.ndarray, with_lengths: bool):
        data = self._data
        pin.computeJointJacobians(self.model, data, q)
        world = self._world                     # the fixed points stay, the others are rewritten
        placements = data.oMi.tolist()          # one list beats indexing pinocchio's vector
        for joint, block in self._blocks:
            (r00, r01, r02, tx), (r10, r11, r12, ty), (r20, r21, r22, tz), _ = \
                placements[joint].homogeneous.tolist()
            for k, x, y, z in block:
                world[k] = (r00 * x + r01 * y + r02 * z + tx, r10 * x + r11 * y + r12 * z + ty,
                            r20 * x + r21 * y + r22 * z + tz)
        columns = data.J.T.tolist()
        jacobian = self._zeros[:]
        lengths = [0.0] * self._n_cables
        sqrt = math.sqrt
        for a, b, j, pulls, pushes in self._segments:
            ax, ay, az = world[a]
            bx, by, bz = world[b]
            dx, dy, dz = bx - ax, by - ay, bz - az
            length = sqrt(dx * dx + dy * dy + dz * dz)
            if with_lengths:
                lengths[j] += length
            if length > 1e-12:
                inverse = 1.0 / length
                cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
                for k, flat in pulls:
                    vx, vy, vz, wx, wy, wz = columns[k]
                    jacobian[flat] -= inverse * (dx * vx + dy * vy + dz * vz
                                                 + cx * wx + cy * wy + cz * wz)
                for k, flat in pushes:
                    vx, vy, vz, wx, wy, wz = columns[k]
                    jacobian[flat] += inverse * (dx * vx + dy * vy + dz * vz
                                                 + cx * wx + cy * wy + cz * wz)
        jacobian = np.array(jacobian)
        jacobian.shape = self._jacobian_shape
        if with_lengths:
            return np.array(lengths), jacobian
        return jacobian

    def lengths_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lengths (m,) [m], jacobian (n, m)) at joint positions q (n,) [rad], not validated.

        joint torque = jacobian @ tensions; jacobian = -(d lengths / dq)^T.
        """
        return self._evaluate(q, True)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The jacobian (n, m) of `lengths_and_jacobian` alone, not validated."""
        return self._evaluate(q, False)
