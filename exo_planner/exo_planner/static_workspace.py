"""Static workspace of a cable-driven arm, and a motor placement enlarging it (paper 002 III-B).

Frames: W = the robot base frame at the shoulder centre; F = `robot.anterior` (forward),
U = -gravity / |gravity| (up), L = U x F (lateral; outward for cable4's left arm).

Test points: evenly spaced in polar coordinates over the most frequently used volume (MFUV,
paper 002 Fig. 3): wrist distance r from the shoulder, azimuth phi from F toward L (overhead
view) and elevation theta above the horizontal (side view),

    p = r (cos theta cos phi F + cos theta sin phi L + sin theta U).

The paper's MFUV is only drawn, not dimensioned, and its grid of 4292 points is not given; our
default `MfuvGrid` is 4 x 29 x 37 = 4292 points over r in [0.40, 0.56] m, phi in [0, 60] deg,
theta in [-45, 0] deg: the volume in front of and beside the shoulder, below shoulder height,
that contains the paper's start and goal wrist points x_i, x_f of Sec. V (phi = 28 deg and 36
deg, theta = -17 deg and -21 deg on cable4). Each point is mapped to joint angles by
`robot.inverse_kinematics` (the Fig. 4 configuration), once, since the arm's kinematics do not
depend on the motors.

A point is statically feasible when tensions within the bounds hold the arm still there:
A(q) T = g(q) (paper 002 Eq. 1 with qdot = qddot = 0), decided by the exact margin LP of
`exo_controller.feasibility`. The static workspace is the count of feasible points.

Motor placement: only the motors' angular positions on the shoulder cuff change (the paper fixes
the radial positions and the elbow attachments). The cable Jacobian depends on them only through
the first segment of each cable, motor -> first route point P1, so for any angles

    A_i(q) = A_i,0(q) + (u_0(q) - u(q))^T J_P1(q),   u = (P1 - M_i) / |P1 - M_i|

with A_0, u_0 of the robot's own placement and J_P1 the Jacobian of P1: every candidate
placement is evaluated without rebuilding the model. The optimiser maximises the count
(ties broken by a smooth margin term, `score`), keeping the motors on the cuff's arc and at
least `min_separation_rad` apart: random restarts, then a compass search with halving steps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from .errors import PlannerInputError

__all__ = ['MfuvGrid', 'WorkspacePoints', 'PlacementResult', 'StaticWorkspace',
           'mfuv_points', 'optimize_motor_angles']


@dataclass(frozen=True)
class MfuvGrid:
    """Polar grid of the MFUV: ranges [m] / [deg] and point counts per axis."""

    radius_m: tuple = (0.40, 0.56)
    azimuth_deg: tuple = (0.0, 60.0)
    elevation_deg: tuple = (-45.0, 0.0)
    n_radius: int = 4
    n_azimuth: int = 29
    n_elevation: int = 37

    @property
    def size(self) -> int:
        return self.n_radius * self.n_azimuth * self.n_elevation


def _frame_vectors(robot):
    up = -np.asarray(robot.gravity, dtype=float)
    up = up / np.linalg.norm(up)
    fwd = np.asarray(getattr(robot, 'anterior', (1.0, 0.0, 0.0)), dtype=float)
    fwd = fwd - (fwd @ up) * up
    fwd = fwd / np.linalg.norm(fwd)
    return fwd, np.cross(up, fwd), up


def mfuv_points(robot, grid: MfuvGrid = MfuvGrid()) -> np.ndarray:
    """Test points (K, 3) [m] in W, ordered radius-major, then azimuth, then elevation."""
    for name in ('n_radius', 'n_azimuth', 'n_elevation'):
        if int(getattr(grid, name)) < 1:
            raise PlannerInputError(f'grid.{name}={getattr(grid, name)} must be >= 1')
    fwd, lat, up = _frame_vectors(robot)
    r = np.linspace(*grid.radius_m, grid.n_radius)
    phi = np.radians(np.linspace(*grid.azimuth_deg, grid.n_azimuth))
    theta = np.radians(np.linspace(*grid.elevation_deg, grid.n_elevation))
    rr, pp, tt = np.meshgrid(r, phi, theta, indexing='ij')
    d = (np.cos(tt) * np.cos(pp))[..., None] * fwd + (np.cos(tt) * np.sin(pp))[..., None] * lat \
        + np.sin(tt)[..., None] * up
    origin = np.array(robot.model.jointPlacements[1].translation)   # the shoulder centre
    return (origin + rr[..., None] * d).reshape(-1, 3)


@dataclass(frozen=True)
class WorkspacePoints:
    """Test points and their IK: points_m (K, 3), q (K', n) of the reachable ones, reachable (K,).
    """

    points_m: np.ndarray
    q: np.ndarray
    reachable: np.ndarray


@dataclass(frozen=True)
class PlacementResult:
    """Outcome of the placement optimisation: counts of feasible points before and after."""

    angles_before_rad: np.ndarray
    angles_after_rad: np.ndarray
    count_before: int
    count_after: int
    total: int
    unreachable: int
    evaluations: int
    feasible_before: np.ndarray = field(repr=False)
    feasible_after: np.ndarray = field(repr=False)


class StaticWorkspace:
    """Static-workspace counter for one robot and set of test points (built once, reused)."""

    def __init__(self, robot, points_m: Optional[np.ndarray] = None,
                 grid: MfuvGrid = MfuvGrid(), t_min=None, t_max=None,
                 progress: Optional[Callable] = None) -> None:
        if not getattr(robot, 'is_cable_driven', False):
            raise PlannerInputError(f'robot {getattr(robot, "name", robot)!r} is not cable driven')
        from exo_controller.feasibility import check_bounds
        self.robot = robot
        m = len(robot.cable_names)
        self.t_min, self.t_max = check_bounds(robot.tension_min if t_min is None else t_min,
                                              robot.tension_max if t_max is None else t_max, m)
        pts = mfuv_points(robot, grid) if points_m is None else np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
            raise PlannerInputError(f'points_m.shape={pts.shape} must be (K, 3) and finite')
        self.points = self._solve_ik(pts, progress)
        self._precompute()

    def _solve_ik(self, pts: np.ndarray, progress) -> WorkspacePoints:
        from exo_description import errors as desc_errors
        qs, ok = [], np.zeros(len(pts), dtype=bool)
        seed = None
        iterator = range(len(pts))
        if progress:
            iterator = progress(iterator, desc='inverse kinematics')
        for k in iterator:
            try:
                q = self.robot.inverse_kinematics(pts[k], seed)
            except desc_errors.ModelError:
                continue
            qs.append(q)
            ok[k] = True
            seed = q
        q_arr = np.array(qs).reshape(-1, self.robot.nq)
        return WorkspacePoints(points_m=pts, q=q_arr, reachable=ok)

    def _precompute(self) -> None:
        """Gravity torques and the motor-independent parts of the cable Jacobians."""
        robot, geom = self.robot, self.robot.cable_geometry
        qs = self.points.q
        self.gravity = np.array([robot.gravity_torque(q) for q in qs]).reshape(-1, robot.nq)
        self.jac0 = np.array([robot.cable_jacobian(q) for q in qs]).reshape(-1, robot.nq,
                                                                             len(geom.cables))
        self.angles0 = np.array(geom.motor_angles_rad, dtype=float)
        self._motor_of = np.array([c.motor for c in geom.cables])
        k, m = len(qs), len(geom.cables)
        self.p1 = np.empty((k, m, 3))          # first route point of each cable, in W
        self.jp1 = np.empty((k, m, 3, robot.nq))
        frames = [c.route[0].frame for c in geom.cables]
        for i, q in enumerate(qs):
            points = robot.cable_points(q)
            for j in range(m):
                jac = robot.frame_jacobian(q, frames[j])
                p = points[j][1]
                self.p1[i, j] = p
                self.jp1[i, j] = jac[:3] - _skew(p - robot.frame_position(q, frames[j])) @ jac[3:]
        self._cuff_rot, self._cuff_origin = self._cuff_pose()
        self.u0 = _unit(self.p1 - self._motors(self.angles0)[None])

    def _cuff_pose(self):
        """Rotation and origin of the shoulder-cuff frame in W (it must be fixed to the base)."""
        model = self.robot.model
        frame = self.robot.cable_geometry.cuff.frame
        f = model.frames[self.robot.frame_id(frame)]
        if int(f.parentJoint) != 0:
            raise PlannerInputError(f'shoulder cuff frame {frame!r} moves with the joints')
        return np.array(f.placement.rotation), np.array(f.placement.translation)

    def _motors(self, angles: np.ndarray) -> np.ndarray:
        """(m, 3) motor exit of each cable in W for the motor angles."""
        geom = self.robot.cable_geometry
        cuff = geom.cuff
        a = np.asarray(angles, dtype=float)[self._motor_of]
        local = (np.asarray(cuff.center_m) + cuff.radius_m
                 * (np.cos(a)[:, None] * np.asarray(cuff.axis_a)
                    + np.sin(a)[:, None] * np.asarray(cuff.axis_b)))
        return local @ self._cuff_rot.T + self._cuff_origin

    # -- evaluation ------------------------------------------------------------------------
    def jacobians(self, angles) -> np.ndarray:
        """(K', n, m) cable Jacobians at the reachable points for the motor angles [rad]."""
        u = _unit(self.p1 - self._motors(angles)[None])
        return self.jac0 + np.einsum('kmi,kmin->knm', self.u0 - u, self.jp1)

    def margins(self, angles) -> np.ndarray:
        """(K',) static margin [N] of every reachable point (>= 0: feasible)."""
        from exo_controller.feasibility import max_margin_batch
        margins, _, _ = max_margin_batch(self.jacobians(angles), self.gravity, self.t_min,
                                         self.t_max)
        return margins

    def feasible(self, angles) -> np.ndarray:
        """(K,) bool over all test points: reachable and statically feasible."""
        out = np.zeros(len(self.points.points_m), dtype=bool)
        out[self.points.reachable] = self.margins(angles) >= 0.0
        return out

    def count(self, angles=None) -> int:
        """Number of statically feasible test points for the motor angles (default: the robot's)."""
        return int(np.count_nonzero(self.margins(self.angles0 if angles is None else angles) >= 0))

    def score(self, angles, margin_scale_n: float = 20.0) -> float:
        """count + a tie-break in [0, 1): the mean of 0.5 (1 + tanh(margin / scale))."""
        m = self.margins(angles)
        tie_break = 0.5 * (1.0 + np.mean(np.tanh(m / margin_scale_n)))
        return float(np.count_nonzero(m >= 0.0) + tie_break)


def optimize_motor_angles(workspace: StaticWorkspace,
                          bounds_rad: Sequence[float] = (-math.pi / 4, 5 * math.pi / 4),
                          min_separation_rad: float = 0.3, restarts: int = 40,
                          initial_step_rad: float = 0.4, final_step_rad: float = 0.01,
                          max_evaluations: int = 600, seed: int = 0,
                          progress: Optional[Callable] = None) -> PlacementResult:
    """Motor angles on the cuff arc [bounds] that maximise the static workspace count.

    Random feasible placements (`restarts`) and the robot's own, then a compass search from the
    best: each motor angle is moved by +-step; a better score is kept, otherwise the step halves
    down to `final_step_rad`. Placements with two motors closer than `min_separation_rad` or
    outside the arc are rejected. `progress(total=...)` (e.g. tqdm) gets one update per
    evaluation.
    """
    lo, hi = float(bounds_rad[0]), float(bounds_rad[1])
    if not hi > lo:
        raise PlannerInputError(f'bounds_rad={bounds_rad} must be increasing')
    n_motors = workspace.angles0.size
    if min_separation_rad * (n_motors - 1) > hi - lo:
        raise PlannerInputError(f'{n_motors} motors {min_separation_rad} rad apart do not fit '
                                f'in [{lo}, {hi}] rad')
    rng = np.random.default_rng(seed)
    bar = progress(total=max_evaluations, desc='motor placement') if progress else None
    evaluations = 0

    def valid(a: np.ndarray) -> bool:
        if np.any(a < lo - 1e-12) or np.any(a > hi + 1e-12):
            return False
        s = np.sort(a)
        return bool(np.all(np.diff(s) >= min_separation_rad - 1e-12))

    def evaluate(a: np.ndarray) -> float:
        nonlocal evaluations
        evaluations += 1
        if bar is not None:
            bar.update(1)
        return workspace.score(a)

    def random_valid() -> np.ndarray:
        span = hi - lo - min_separation_rad * (n_motors - 1)
        gaps = np.sort(rng.uniform(0.0, span, n_motors))
        ordered = lo + gaps + min_separation_rad * np.arange(n_motors)
        return rng.permutation(ordered)

    before = workspace.angles0.copy()
    best, best_score = before.copy(), evaluate(before) if valid(before) else -np.inf
    count_before = workspace.count(before)
    for _ in range(restarts):
        if evaluations >= max_evaluations:
            break
        cand = random_valid()
        s = evaluate(cand)
        if s > best_score:
            best, best_score = cand, s
    step = initial_step_rad
    while step >= final_step_rad and evaluations < max_evaluations:
        improved = False
        for j in range(n_motors):
            for sign in (1.0, -1.0):
                if evaluations >= max_evaluations:
                    break
                cand = best.copy()
                cand[j] = min(max(cand[j] + sign * step, lo), hi)
                if not valid(cand):
                    continue
                s = evaluate(cand)
                if s > best_score:
                    best, best_score, improved = cand, s, True
        if not improved:
            step *= 0.5
    if bar is not None:
        bar.close()
    feasible_before = workspace.feasible(before)
    feasible_after = workspace.feasible(best)
    return PlacementResult(angles_before_rad=before, angles_after_rad=best,
                           count_before=count_before,
                           count_after=int(np.count_nonzero(feasible_after)),
                           total=len(workspace.points.points_m),
                           unreachable=int(np.count_nonzero(~workspace.points.reachable)),
                           evaluations=evaluations, feasible_before=feasible_before,
                           feasible_after=feasible_after)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)
