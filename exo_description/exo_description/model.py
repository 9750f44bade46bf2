"""Pinocchio-backed model of one exoskeleton: kinematics, dynamics, potential energy, cables.

Frames: W is the base frame of the URDF (`base_link`, the world); E the end point frame
(`end_point`: the tool point of industrial6, the wrist B of the 4-DoF arms); A the elbow
(`elbow`, 4-DoF arms only). All positions [m] are p_W* (expressed in W), all Jacobians map
joint velocities [rad/s] to linear velocities [m/s] in W. Arrays follow `joint_names` (URDF order).

A `Robot` is built once (`load_robot` caches by name or path) and reused. Kinematic results
(joint placements and Jacobians) are cached for the last configuration, keyed on the bytes of q,
so end_point + end_point_jacobian + cable_lengths + cable_jacobian at one q cost one pinocchio
`computeJointJacobians`. Dynamics use their own pinocchio Data, so they never spoil that cache;
`robot.data` is a third Data, free for the caller. Public methods hold a per-robot lock, so one
`Robot` may be shared by the callbacks of a multi-threaded executor.
"""
from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
import pinocchio as pin

from .cable_geometry import CableGeometry, CableKinematics, load_cable_geometry
from .errors import ModelError

__all__ = ['Robot', 'load_robot', 'robot_names', 'package_path']

_PKG = 'exo_description'
STANDARD_GRAVITY = 9.81


def package_path(kind: str, filename: str) -> Path:
    """Path of a data file of this package (`kind` = 'urdf' or 'config').

    Looks next to the source tree first, then in the ament share directory.
    """
    local = Path(__file__).resolve().parent.parent / kind / filename
    if local.is_file():
        return local
    try:
        from ament_index_python.packages import get_package_share_directory
        shared = Path(get_package_share_directory(_PKG)) / kind / filename
    except Exception:  # noqa: BLE001 - no ament index: report the local path
        return local
    return shared if shared.is_file() else local


@dataclass(frozen=True)
class _Spec:
    urdf: str
    gravity: tuple[float, float, float]
    geometry: Optional[str]
    anterior: tuple[float, float, float]
    lateral: Optional[tuple[float, float, float]]


_ROBOTS = {
    'cable4': _Spec('cable4.urdf', (0.0, -STANDARD_GRAVITY, 0.0), 'cable4_geometry.yaml',
                    (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    'industrial6': _Spec('industrial6.urdf', (0.0, 0.0, -STANDARD_GRAVITY), None,
                         (1.0, 0.0, 0.0), None),
    'rehab4': _Spec('rehab4.urdf', (0.0, -STANDARD_GRAVITY, 0.0), None,
                    (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}

_CACHE: dict = {}
_FLOAT = np.dtype(float)


def robot_names() -> tuple[str, ...]:
    """Names of the built-in robots, sorted."""
    return tuple(sorted(_ROBOTS))


def load_robot(name_or_path: str | Path, cable_geometry: str | Path | CableGeometry | None = None,
               gravity: Sequence[float] | None = None,
               anterior: Sequence[float] | None = None) -> 'Robot':
    """The robot named `name_or_path` (see `robot_names()`) or built from a URDF file.

    cable_geometry: a YAML path or a `CableGeometry` (default: the built-in robot's own file;
    none for a URDF path). gravity (3,) [m/s^2] in the base frame (default: the built-in robot's,
    (0, 0, -9.81) for a URDF path). anterior (3,): the forward direction of the wearer in the base
    frame, used by the 4-DoF arm IK (default: the built-in robot's, (1, 0, 0) for a URDF path);
    `robot.lateral` (outward from the body) is the built-in robot's, or up x anterior (the
    wearer's left) for a URDF path.
    Robots are cached, so repeated calls return the same object.
    """
    key_name = str(name_or_path)
    if key_name in _ROBOTS:
        spec = _ROBOTS[key_name]
        urdf_path = package_path('urdf', spec.urdf)
        name = key_name
        if cable_geometry is None and spec.geometry is not None:
            cable_geometry = package_path('config', spec.geometry)
        if gravity is None:
            gravity = spec.gravity
        if anterior is None:
            anterior = spec.anterior
        lateral = spec.lateral
    else:
        urdf_path = Path(name_or_path)
        if urdf_path.suffix.lower() not in ('.urdf', '.xml') or not urdf_path.is_file():
            raise ModelError(f'robot {key_name!r}: neither a known robot {robot_names()} '
                             'nor an existing .urdf file')
        urdf_path = urdf_path.resolve()
        name = None
        if gravity is None:
            gravity = (0.0, 0.0, -STANDARD_GRAVITY)
        if anterior is None:
            anterior = (1.0, 0.0, 0.0)
        lateral = None
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ModelError(f'gravity: expected 3 finite numbers, got {gravity!r}')
    fwd = np.asarray(anterior, dtype=float)
    if fwd.shape != (3,) or not np.all(np.isfinite(fwd)) or np.linalg.norm(fwd) < 1e-9:
        raise ModelError(f'anterior: expected a non-zero 3-vector, got {anterior!r}')
    if isinstance(cable_geometry, CableGeometry):
        geom_key: Any = cable_geometry
    elif cable_geometry is not None:
        geom_key = str(Path(cable_geometry).resolve())
    else:
        geom_key = None
    key = (str(urdf_path), geom_key, tuple(g.tolist()), tuple(fwd.tolist()))
    robot = _CACHE.get(key)
    if robot is None:
        if isinstance(cable_geometry, (str, Path)):
            cable_geometry = load_cable_geometry(cable_geometry)
        robot = Robot(urdf_path, gravity=g, cable_geometry=cable_geometry, name=name,
                      anterior=fwd, lateral=lateral)
        _CACHE[key] = robot
    return robot


def _locked(method):
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)
    return wrapper


class Robot:
    """One exoskeleton. Build with `load_robot`; see the module docstring for frames."""

    def __init__(self, urdf_path: str | Path, gravity: Sequence[float] = (0.0, 0.0, -9.81),
                 cable_geometry: CableGeometry | None = None, name: str | None = None,
                 end_frame: str = 'end_point', elbow_frame: str = 'elbow',
                 anterior: Sequence[float] = (1.0, 0.0, 0.0),
                 lateral: Sequence[float] | None = None,
                 _model: Optional[pin.Model] = None) -> None:
        self.urdf_path = Path(urdf_path)
        try:
            self.urdf_xml = self.urdf_path.read_text()
        except OSError as err:
            raise ModelError(f'urdf {str(self.urdf_path)!r}: cannot read ({err})') from err
        if _model is None:
            try:
                _model = pin.buildModelFromXML(self.urdf_xml)
            except (RuntimeError, ValueError) as err:
                raise ModelError(f'urdf {str(self.urdf_path)!r}: {err}') from err
        self.model = _model
        self.name = name or self.model.name or self.urdf_path.stem
        if self.model.nq != self.model.nv:
            raise ModelError(f'{self.name}: only 1-DoF revolute/prismatic joints are supported '
                             f'({self.model.nq=} != {self.model.nv=})')
        self.nq = int(self.model.nq)
        self.model.gravity.linear = np.asarray(gravity, dtype=float)
        self.gravity = np.array(self.model.gravity.linear)
        fwd = np.asarray(anterior, dtype=float)
        self.anterior = fwd / np.linalg.norm(fwd)
        g_norm = float(np.linalg.norm(self.gravity))
        up = -self.gravity / g_norm if g_norm > 0 else np.array([0.0, 0.0, 1.0])
        side = np.cross(up, self.anterior) if lateral is None else np.asarray(lateral, float)
        self.lateral = side / np.linalg.norm(side)
        self.joint_names = tuple(self.model.names[i] for i in range(1, self.model.njoints))
        self.lower = np.array(self.model.lowerPositionLimit)
        self.upper = np.array(self.model.upperPositionLimit)
        self.velocity_limit = np.array(self.model.velocityLimit)
        self.effort_limit = np.array(self.model.effortLimit)
        for i, jn in enumerate(self.joint_names):
            if not (np.isfinite(self.lower[i]) and np.isfinite(self.upper[i])
                    and self.lower[i] < self.upper[i]):
                raise ModelError(f'{self.name}.{jn}: position limits [{self.lower[i]}, '
                                 f'{self.upper[i]}] are not a finite interval')
            if not (self.velocity_limit[i] > 0 and self.effort_limit[i] > 0):
                raise ModelError(f'{self.name}.{jn}: velocity limit {self.velocity_limit[i]} '
                                 f'and effort limit {self.effort_limit[i]} must be > 0')
        if not self.model.existFrame(end_frame):
            raise ModelError(f'{self.name}: no frame {end_frame!r} for the end point')
        self.end_frame_id = int(self.model.getFrameId(end_frame))
        self.elbow_frame_id: Optional[int] = (int(self.model.getFrameId(elbow_frame))
                                              if self.model.existFrame(elbow_frame) else None)
        for arr in (self.gravity, self.anterior, self.lateral, self.lower, self.upper,
                    self.velocity_limit, self.effort_limit):
            arr.setflags(write=False)
        self._lock = threading.RLock()
        self.data = self.model.createData()
        self._kin = self.model.createData()
        self._dyn = self.model.createData()
        self._kin_key: Optional[bytes] = None
        self._vector_shape = (self.nq,)
        # flat index of M[min(i, j), max(i, j)]: crba fills the upper triangle only
        rows, cols = np.indices((self.nq, self.nq))
        self._upper_index = np.minimum(rows, cols) * self.nq + np.maximum(rows, cols)
        self._frames_done: set = set()
        self.cable_geometry = cable_geometry
        self._setup_cables()

    # ------------------------------------------------------------------ validation
    def check_q(self, q: Any, field: str = 'q') -> np.ndarray:
        """A validated float copy of a joint vector (n,); ModelError naming `field` otherwise."""
        return self._check(q, field, self.nq)

    def _read_q(self, q: Any, field: str = 'q') -> np.ndarray:
        """`check_q` without the copy when q is already a float vector (n,): for callers that
        only read it during the call."""
        if type(q) is np.ndarray and q.dtype == _FLOAT and q.shape == self._vector_shape:
            values = q.tolist()
            if math.isfinite(sum(values)):      # a finite sum has finite terms
                return q
        return self._check(q, field, self.nq)

    def check_point(self, p: Any, field: str = 'p') -> np.ndarray:
        """A validated float copy of a point (3,) [m]."""
        return self._check(p, field, 3)

    def _check(self, x: Any, field: str, size: int) -> np.ndarray:
        try:
            arr = np.array(x, dtype=float)
        except (TypeError, ValueError) as err:
            raise ModelError(f'{field}: not a numeric vector ({err})') from err
        if arr.shape != (size,):
            raise ModelError(f'{field}: {arr.shape=} but {self.name} needs ({size},)')
        values = arr.tolist()
        if not all(map(math.isfinite, values)):      # np.isfinite(arr).all() costs ten times more
            raise ModelError(f'{field}: not finite: {values}')
        return arr

    def within_limits(self, q: Any, tol: float = 0.0) -> bool:
        """True if lower - tol <= q <= upper + tol for every joint."""
        q = self._read_q(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    # ------------------------------------------------------------------ kinematics
    def _kinematics(self, q: np.ndarray) -> pin.Data:
        key = q.tobytes()
        if key != self._kin_key:
            pin.computeJointJacobians(self.model, self._kin, q)
            self._kin_key = key
            self._frames_done = set()
        return self._kin

    def _frame(self, fid: int) -> pin.SE3:
        if fid not in self._frames_done:
            pin.updateFramePlacement(self.model, self._kin, fid)
            self._frames_done.add(fid)
        return self._kin.oMf[fid]

    def frame_id(self, frame: str) -> int:
        """Pinocchio id of a frame (URDF link or joint name); ModelError if unknown."""
        if not self.model.existFrame(frame):
            raise ModelError(f'{self.name}: unknown frame {frame!r}')
        return int(self.model.getFrameId(frame))

    @_locked
    def frame_position(self, q: Any, frame: str | int) -> np.ndarray:
        """Position (3,) [m] in the base frame of the origin of `frame` at q."""
        q = self._read_q(q)
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        self._kinematics(q)
        return np.array(self._frame(fid).translation)

    @_locked
    def frame_jacobian(self, q: Any, frame: str | int) -> np.ndarray:
        """Jacobian (6, n) of `frame`: linear velocity of its origin, then angular, in W."""
        q = self._read_q(q)
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        self._kinematics(q)
        return pin.getFrameJacobian(self.model, self._kin, fid, pin.LOCAL_WORLD_ALIGNED)

    @_locked
    def link_positions(self, q: Any) -> dict[str, np.ndarray]:
        """Origins (3,) [m] of every URDF link frame at q, by link name."""
        q = self._read_q(q)
        self._kinematics(q)
        out = {}
        for fid, frame in enumerate(self.model.frames):
            if frame.type == pin.FrameType.BODY:
                out[frame.name] = np.array(self._frame(fid).translation)
        return out

    @_locked
    def end_point(self, q: Any) -> np.ndarray:
        """p_WE (3,) [m]: the end point (tool point or wrist) in the base frame."""
        q = self._read_q(q)
        self._kinematics(q)
        return np.array(self._frame(self.end_frame_id).translation)

    @_locked
    def end_point_jacobian(self, q: Any) -> np.ndarray:
        """J_WE (3, n): d p_WE / dq."""
        q = self._read_q(q)
        self._kinematics(q)
        return pin.getFrameJacobian(self.model, self._kin, self.end_frame_id,
                                    pin.LOCAL_WORLD_ALIGNED)[:3]

    @_locked
    def elbow_point(self, q: Any) -> np.ndarray:
        """p_WA (3,) [m]: the elbow (paper 001 Eq. 11 for rehab4). 4-DoF arms only."""
        if self.elbow_frame_id is None:
            raise ModelError(f'{self.name} has no elbow frame')
        q = self._read_q(q)
        self._kinematics(q)
        return np.array(self._frame(self.elbow_frame_id).translation)

    def inverse_kinematics(self, p: Any, q_seed: Any = None) -> np.ndarray:
        """Joint angles (n,) within the limits that put the end point at p (3,) [m].

        4-DoF arms: the analytic wrist-point IK of paper 002 Fig. 4 (see `ik.arm_ik`);
        otherwise damped least squares from several seeds (`ik.numerical_ik`).
        Raises UnreachableError if no such configuration is found.
        """
        from .ik import solve_ik
        return solve_ik(self, p, q_seed)

    # ------------------------------------------------------------------ dynamics
    @_locked
    def potential_energy(self, q: Any) -> float:
        """U(q) [J] of gravity, zero at the base origin (paper 000 Sec. 2.1 U for industrial6)."""
        q = self._read_q(q)
        return float(pin.computePotentialEnergy(self.model, self._dyn, q))

    def gravity_torque(self, q: Any) -> np.ndarray:
        """g(q) = dU/dq (n,) [N m]: the joint torque that holds the arm still."""
        q = self._read_q(q)
        with self._lock:
            g = pin.computeGeneralizedGravity(self.model, self._dyn, q)
            return g if g.base is None else g.copy()

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q) (n, n) [kg m^2], symmetric positive definite."""
        q = self._read_q(q)
        with self._lock:
            return pin.crba(self.model, self._dyn, q).take(self._upper_index)

    @_locked
    def nonlinear_effects(self, q: Any, v: Any) -> np.ndarray:
        """C(q, v) v + g(q) (n,) [N m]."""
        q = self._read_q(q)
        v = self._read_q(v, 'v')
        return np.array(pin.nonLinearEffects(self.model, self._dyn, q, v))

    @_locked
    def inverse_dynamics(self, q: Any, v: Any, a: Any) -> np.ndarray:
        """tau = M(q) a + C(q, v) v + g(q) (n,) [N m] (RNEA)."""
        q = self._read_q(q)
        v = self._read_q(v, 'v')
        a = self._read_q(a, 'a')
        return np.array(pin.rnea(self.model, self._dyn, q, v, a))

    @_locked
    def forward_dynamics(self, q: Any, v: Any, tau: Any) -> np.ndarray:
        """Joint accelerations (n,) [rad/s^2] under torque tau (ABA)."""
        q = self._read_q(q)
        v = self._read_q(v, 'v')
        tau = self._read_q(tau, 'tau')
        return np.array(pin.aba(self.model, self._dyn, q, v, tau))

    # ------------------------------------------------------------------ cables
    @property
    def is_cable_driven(self) -> bool:
        return self.cable_geometry is not None

    def _setup_cables(self) -> None:
        """Flatten the geometry into arrays: points (frame slot, local position), segments."""
        geom = self.cable_geometry
        self._cable_key: Optional[bytes] = None
        if geom is None:
            self.cable_names: tuple[str, ...] = ()
            self.tension_min = np.zeros(0)
            self.tension_max = np.zeros(0)
            self.tension_min.setflags(write=False)
            self.tension_max.setflags(write=False)
            self._cable_frames: list = []
            return
        frame_ids: list = []

        def slot(frame: str, where: str) -> int:
            if not self.model.existFrame(frame):
                raise ModelError(f'cable geometry {geom.source}: {where}: {self.name} has no '
                                 f'frame {frame!r}')
            fid = int(self.model.getFrameId(frame))
            if fid not in frame_ids:
                frame_ids.append(fid)
            return frame_ids.index(fid)

        cuff_slot = slot(geom.cuff.frame, 'shoulder_cuff.frame')
        point_slot, point_local, seg_a, seg_b, seg_cable, cable_first = [], [], [], [], [], []
        for j, cable in enumerate(geom.cables):
            cable_first.append(len(point_slot))
            point_slot.append(cuff_slot)
            point_local.append(geom.motor_position(cable.motor))
            for k, point in enumerate(cable.route):
                point_slot.append(slot(point.frame, f'{cable.name}.route[{k}]'))
                point_local.append(np.asarray(point.position_m, dtype=float))
                seg_a.append(len(point_slot) - 2)
                seg_b.append(len(point_slot) - 1)
                seg_cable.append(j)
        cable_first.append(len(point_slot))
        self.cable_names = geom.cable_names
        self.tension_min = geom.tension_min_n
        self.tension_max = geom.tension_max_n
        self.tension_min.setflags(write=False)
        self.tension_max.setflags(write=False)
        self._cable_frames = frame_ids
        self._point_slot = np.array(point_slot)
        self._point_local = np.array(point_local)
        self._cable_first = cable_first
        n_frames = len(frame_ids)
        # points grouped by frame: local positions (k, 3) and where they go in the flat list
        slots = np.array(point_slot)
        self._frame_points = [(np.flatnonzero(slots == i), self._point_local[slots == i])
                              for i in range(n_frames)]
        self._cable_kinematics = CableKinematics(self.model, geom)

    def _require_cables(self) -> None:
        if self.cable_geometry is None:
            raise ModelError(f'{self.name} is not cable-driven (no cable geometry)')

    def _cable_world_points(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All cable points p (P, 3) in W and the origins (F, 3) of the frames they are fixed in."""
        self._kinematics(q)
        points = np.empty((len(self._point_slot), 3))
        origins = np.empty((len(self._cable_frames), 3))
        for i, fid in enumerate(self._cable_frames):
            placement = self._frame(fid)
            index, local = self._frame_points[i]
            origins[i] = placement.translation
            points[index] = local @ placement.rotation.T + origins[i]
        return points, origins

    @_locked
    def cable_points(self, q: Any) -> list[np.ndarray]:
        """Per cable, the points (k, 3) [m] in W: motor exit, eyelets..., anchor."""
        self._require_cables()
        points, _ = self._cable_world_points(self._read_q(q))
        f = self._cable_first
        return [points[f[j]:f[j + 1]].copy() for j in range(len(f) - 1)]

    def cable_lengths_and_jacobian(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(`cable_lengths`, `cable_jacobian`) at q from one pass
        (`cable_geometry.CableKinematics`)."""
        self._require_cables()
        q = self._read_q(q)
        with self._lock:
            return self._cable_kinematics.lengths_and_jacobian(q)

    def cable_lengths(self, q: Any) -> np.ndarray:
        """Cable lengths (m,) [m]: sum of the straight segments motor -> eyelets -> anchor."""
        return self.cable_lengths_and_jacobian(q)[0]

    def cable_jacobian(self, q: Any) -> np.ndarray:
        """(n, m): joint torque = cable_jacobian(q) @ tensions; equals -(d lengths / dq)^T."""
        self._require_cables()
        q = self._read_q(q)
        with self._lock:
            return self._cable_kinematics.jacobian(q)

    def with_motor_angles(self, angles_rad: Sequence[float]) -> 'Robot':
        """The same arm with the shoulder-cuff motors at new angles [rad] (paper 002 Sec. III-B)."""
        self._require_cables()
        geom = self.cable_geometry.with_motor_angles(angles_rad)
        return Robot(self.urdf_path, gravity=self.gravity, cable_geometry=geom, name=self.name,
                     end_frame=self.model.frames[self.end_frame_id].name,
                     anterior=self.anterior, lateral=self.lateral, _model=self.model)

    def __repr__(self) -> str:
        return f'Robot({self.name!r}, nq={self.nq}, joints={self.joint_names})'
