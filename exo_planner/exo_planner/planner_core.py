"""What the `planner` node does with each goal, without ROS: pick the method, check, plan.

- path (stamped points) and circle (parameters): ZD tracking, whatever the method (ZD is the
  only path tracker), with the PE row as configured;
- joint target: joint SNDF for `zd` and `sndf`, the polynomial with nullspace k for
  `poly_nullspace`;
- Cartesian point (checked reachable by IK first): for `zd` a straight line with SNDF speed
  tracked by ZD (PE row as configured); for `sndf` the same with position rows only
  (Cartesian SNDF); for `poly_nullspace` the polynomial to the IK solution.

A path whose first point is farther than `max_start_offset_m` from the current end point is
rejected rather than jumped to. A point-to-point duration of 0 means the shortest SNDF duration
whose peak joint speed stays within p2p_velocity_scale * the URDF velocity limits, and at least
min_duration_s.
A plan that is not usable (LIMITED, INFEASIBLE) is returned with its status so the node can
report it; bad input raises PlannerInputError / UnreachableGoalError.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from .errors import PlannerInputError, UnreachableGoalError
from .metrics import joint_limit_margin
from .paths import PLANES, CirclePath, LinePath, WaypointPath
from .plan import Plan, PlanStatus
from .poly_nullspace import plan_poly_nullspace, poly_evaluate
from .sndf import sndf_duration_for_limits, sndf_joint
from .zd import ZDOptions, ZeroingDynamics

__all__ = ['METHODS', 'CircleConfig', 'PlannerConfig', 'PlannerCore']

METHODS = ('zd', 'sndf', 'poly_nullspace')


@dataclass(frozen=True)
class CircleConfig:
    """The circle planned on request; centre None = the circle through the current end point."""

    radius_m: float = 0.10
    plane: str = 'xy'
    period_s: float = 10.0
    duration_s: float = 10.0
    phase_rad: float = 0.0
    centre: Optional[tuple] = None

    def __post_init__(self) -> None:
        if self.plane not in PLANES:
            raise PlannerInputError(f'circle.plane {self.plane!r} is not one of {PLANES}')
        if self.centre is not None and len(self.centre) != 3:
            raise PlannerInputError(f'circle.centre must be empty or 3 values, got {self.centre}')


@dataclass(frozen=True)
class PlannerConfig:
    method: str = 'zd'
    zd: ZDOptions = field(default_factory=ZDOptions)
    duration_s: float = 0.0
    min_duration_s: float = 1.0
    p2p_velocity_scale: float = 0.5
    zero_end_velocity: bool = False
    poly_samples: int = 200
    poly_k_min: float = -400.0
    poly_k_max: float = 400.0
    poly_max_evaluations: int = 300
    poly_margin_target: float = 10.0
    max_start_offset_m: float = 0.01
    circle: CircleConfig = field(default_factory=CircleConfig)

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise PlannerInputError(f'method {self.method!r} is not one of {METHODS}')
        if not (np.isfinite(self.duration_s) and self.duration_s >= 0):
            raise PlannerInputError(f'duration_s={self.duration_s} must be >= 0 (0 = automatic)')
        if not (self.min_duration_s > 0 and 0 < self.p2p_velocity_scale <= 1):
            raise PlannerInputError(f'min_duration_s={self.min_duration_s} must be > 0 and '
                                    f'p2p_velocity_scale={self.p2p_velocity_scale} in (0, 1]')
        if not self.max_start_offset_m >= 0:
            raise PlannerInputError(f'max_start_offset_m={self.max_start_offset_m} must be >= 0')


def _always_feasible(q, qd, qdd):
    return True, float('inf')


class PlannerCore:
    """Plans for one robot with one configuration; trackers are built once and reused."""

    def __init__(self, robot, config: Optional[PlannerConfig] = None,
                 feasibility: Optional[Callable] = None) -> None:
        self.robot = robot
        self.config = config or PlannerConfig()
        self.zd = ZeroingDynamics(robot, self.config.zd)
        self._zd_line = self.zd.with_options(pe_constraint=False)
        self._feasibility = feasibility
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)

    # -- helpers -------------------------------------------------------------------------------
    @property
    def feasibility(self) -> Callable:
        """The poly_nullspace feasibility test; for a cable-driven robot the tension LP
        (imported only when first needed), else only the joint limits count."""
        if self._feasibility is None:
            if getattr(self.robot, 'is_cable_driven', False):
                from exo_controller.feasibility import TensionFeasibility
                self._feasibility = TensionFeasibility(self.robot)
            else:
                self._feasibility = _always_feasible
        return self._feasibility

    def _check_q(self, q, name: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.nq,):
            raise PlannerInputError(f'{name}: {q.shape=} but robot.nq={self.robot.nq}')
        if not np.all(np.isfinite(q)):
            raise PlannerInputError(f'{name} has non-finite values: {q}')
        bad = np.flatnonzero((q < self.lower - 1e-9) | (q > self.upper + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise UnreachableGoalError(
                f'{name}[{j}] ({self.robot.joint_names[j]}) = {q[j]:.6g} rad is outside the '
                f'joint limits [{self.lower[j]:.6g}, {self.upper[j]:.6g}]')
        return q

    def _check_point(self, p, name: str) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise PlannerInputError(f'{name} must be 3 finite values [m], got {p}')
        return p

    def _duration(self, q0, qf) -> float:
        if self.config.duration_s > 0:
            return float(self.config.duration_s)
        return sndf_duration_for_limits(qf - q0, self.robot.velocity_limit,
                                        self.config.p2p_velocity_scale,
                                        self.config.min_duration_s)

    def _ik(self, p, q_seed) -> np.ndarray:
        from exo_description import UnreachableError
        try:
            qf = self.robot.inverse_kinematics(p, q_seed=q_seed)
        except UnreachableError as err:
            raise UnreachableGoalError(f'goal point {np.round(p, 4).tolist()} m is not '
                                       f'reachable within the joint limits: {err}') from err
        return self._check_q(qf, 'IK solution')

    def _end_points(self, positions) -> np.ndarray:
        return np.array([self.zd.end_point(q) for q in positions])

    def _joint_plan(self, method: str, times, q, qd, qdd, status=PlanStatus.OK, message='',
                    metrics=None) -> Plan:
        m = {'joint_limit_margin_rad': joint_limit_margin(q, self.lower, self.upper),
             'max_joint_speed_rad_s': float(np.max(np.abs(qd)))}
        m.update(metrics or {})
        return Plan(method=method, joint_names=tuple(self.robot.joint_names), times_s=times,
                    positions=q, velocities=qd, accelerations=qdd,
                    end_points=self._end_points(q), status=status,
                    message=message or 'joint target reached', metrics=m)

    # -- goals ---------------------------------------------------------------------------------
    def plan_path(self, q0, times_s, positions) -> Plan:
        """ZD tracking of stamped waypoints (times from the first stamp, (N, 3) [m])."""
        q0 = self._check_q(q0, 'start joint state')
        times = np.asarray(times_s, dtype=float)
        if times.ndim != 1 or times.size < 2:
            raise PlannerInputError('goal path needs at least two poses with increasing stamps')
        path = WaypointPath(times - times[0], positions)
        offset = float(np.linalg.norm(path.start_point - self.zd.end_point(q0)))
        if offset > self.config.max_start_offset_m:
            raise PlannerInputError(
                f'goal path starts {offset:.4f} m from the current end point '
                f'(max_start_offset_m={self.config.max_start_offset_m})')
        return self.zd.plan(q0, path)

    def circle_path(self, q0) -> CirclePath:
        c = self.config.circle
        if c.centre is None:
            return CirclePath.through(self.zd.end_point(q0), c.radius_m, c.plane, c.period_s,
                                      c.phase_rad, c.duration_s)
        return CirclePath(np.asarray(c.centre, dtype=float), c.radius_m, c.plane, c.period_s,
                          c.phase_rad, c.duration_s)

    def plan_circle(self, q0) -> Plan:
        """ZD tracking of the configured circle (paper 000's test path) from q0."""
        q0 = self._check_q(q0, 'start joint state')
        path = self.circle_path(q0)
        offset = float(np.linalg.norm(path.start_point - self.zd.end_point(q0)))
        if offset > self.config.max_start_offset_m:
            raise PlannerInputError(f'circle starts {offset:.4f} m from the current end point '
                                    f'(max_start_offset_m={self.config.max_start_offset_m})')
        return self.zd.plan(q0, path)

    def plan_joint(self, q0, qf) -> Plan:
        """Point-to-point in joint space: SNDF, or the polynomial for poly_nullspace."""
        q0 = self._check_q(q0, 'start joint state')
        qf = self._check_q(qf, 'goal joint position')
        T = self._duration(q0, qf)
        if self.config.method == 'poly_nullspace':
            return self._poly(q0, qf, T)
        c = self.config
        times, q, qd, qdd = sndf_joint(q0, qf, T, c.zd.rate_hz, c.zero_end_velocity,
                                       self.lower, self.upper)
        return self._joint_plan('sndf', times, q, qd, qdd)

    def plan_point(self, q0, p) -> Plan:
        """Point-to-point to a Cartesian point (checked reachable by IK first)."""
        q0 = self._check_q(q0, 'start joint state')
        p = self._check_point(p, 'goal point')
        qf = self._ik(p, q0)
        T = self._duration(q0, qf)
        if self.config.method == 'poly_nullspace':
            return self._poly(q0, qf, T)
        zd = self.zd if self.config.method == 'zd' else self._zd_line
        line = LinePath(self.zd.end_point(q0), p, T, law='sndf')
        plan = zd.plan(q0, line)
        return replace(plan, method=f'{self.config.method}_cartesian')

    def _poly(self, q0, qf, T) -> Plan:
        c = self.config
        res = plan_poly_nullspace(q0, qf, T, self.feasibility, samples=c.poly_samples,
                                  k_min=c.poly_k_min, k_max=c.poly_k_max,
                                  lower=self.lower, upper=self.upper,
                                  max_evaluations=c.poly_max_evaluations,
                                  margin_target=c.poly_margin_target)
        n_out = max(2, int(round(T * c.zd.rate_hz)) + 1)
        times = np.linspace(0.0, T, n_out)
        q, qd, qdd = poly_evaluate(res.coefficients, times)
        q[-1] = qf
        metrics = {'infeasible_samples': float(res.infeasible_count),
                   'feasibility_margin': res.margin,
                   'infeasible_samples_k0': float(res.count_at_zero),
                   'search_evaluations': float(res.evaluations)}
        for j, k in enumerate(res.k):
            metrics[f'k_{j}'] = float(k)
        if res.infeasible_count:
            return self._joint_plan('poly_nullspace', times, q, qd, qdd, PlanStatus.INFEASIBLE,
                                    f'{res.infeasible_count} of {c.poly_samples} samples stay '
                                    f'infeasible for the best k found', metrics)
        return self._joint_plan('poly_nullspace', times, q, qd, qdd, metrics=metrics)
