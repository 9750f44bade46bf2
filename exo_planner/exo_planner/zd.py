"""Zeroing-dynamics (ZD) path tracking with the potential-energy row (paper 000, Eqs. 5-8).

Error (Eq. 5): e = [f(theta) - r_d(t); U(theta) - U(theta_0)] in R^4. ZD design (Eq. 6):
de/dt = -gamma Phi(e). With J = df/dtheta and dU/dtheta = g(theta)^T (generalised gravity),
this is the linear system (Eq. 7)

    A zdot = b,   A = [J; g^T] (4 x n),   b = [-gamma Phi1(r - r_d) + rdot_d; -gamma Phi2(U - U0)]

`pe_constraint=False` keeps only the three position rows (the paper's baseline). Eq. 8 squares
the system into W zdot = A^T b with W = A^T A, which is n x n of rank 4, hence singular: we never
form W and take the minimum-norm solution of A zdot = b instead (`min_norm`).

Joint limits (beyond the paper): each joint rate is bounded by
    lo_i = max(-v_i, k_lim (l_i + m - q_i)),  hi_i = min(v_i, k_lim (u_i - m - q_i))
(v = velocity_scale * URDF velocity limit, m = limit_margin_rad, k_lim = limit_gain), which keeps
q inside [l + m, u - m] in continuous time. The bounded minimum-norm solve fixes the most
violating joint at its bound and re-solves for the others (saturation in the null space) until
no bound is violated; it is exact when no bound is active. If the rows cannot be met within
the bounds, the PE row (lower priority) is dropped (status PE_RELAXED); if even the position
rows cannot be met, the plan stops there with status LIMITED.

Integration: classical RK4 on dtheta/dt = zdot(t, theta) with `substeps` steps per output
sample at `rate_hz`. The ZD drives e to zero exponentially, so the end-point error settles at the
integration error level (about 1e-12 m at 1 kHz for the paper's circles).
Output velocities are zdot at the samples; accelerations are its second-order finite difference.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dposv

from .activations import ACTIVATIONS, make_activation
from .errors import PlannerInputError
from .metrics import joint_limit_margin, max_tracking_error, pe_range, pevi
from .paths import DesiredPath
from .plan import Plan, PlanStatus

__all__ = ['ZDOptions', 'ZeroingDynamics', 'bounded_min_norm', 'min_norm', 'plan_zd',
           'sndf_cartesian']


@dataclass(frozen=True)
class ZDOptions:
    """Options of the ZD tracker; units SI (gamma in 1/s, rates in Hz, margins in rad)."""

    gamma: float = 100.0
    activation: str = 'linear'
    activation_p: float = 3.0
    activation_xi: float = 4.0
    pe_constraint: bool = True
    rate_hz: float = 1000.0
    substeps: int = 1
    limit_gain: float = 20.0
    limit_margin_rad: float = 0.0
    velocity_scale: float = 1.0
    residual_tol: float = 1e-9
    stop_on_limit: bool = True

    def __post_init__(self) -> None:
        for name in ('gamma', 'rate_hz', 'limit_gain', 'velocity_scale', 'activation_xi',
                     'activation_p', 'residual_tol'):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise PlannerInputError(f'{name}={v} must be finite and > 0')
        if not (np.isfinite(self.limit_margin_rad) and self.limit_margin_rad >= 0):
            raise PlannerInputError(f'limit_margin_rad={self.limit_margin_rad} must be >= 0')
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise PlannerInputError(f'substeps={self.substeps} must be an integer >= 1')
        if self.activation not in ACTIVATIONS:
            raise PlannerInputError(f'activation {self.activation!r} is not one of {ACTIVATIONS}')


def min_norm(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimum-norm solution of the wide system A x = b (rows <= columns).

    Fast path x = A^T (A A^T)^{-1} b (a rows x rows Cholesky solve, LAPACK dposv; W = A^T A is
    never formed), accepted only when it meets A x = b to 1e-12 relative; otherwise (rank
    deficient, ill conditioned) SVD least squares, the minimum-norm least-squares solution.
    """
    _, y, info = dposv(A @ A.T, b)   # Cholesky of the rows x rows Gram matrix
    if info == 0:
        x = A.T @ y
        res = A @ x - b
        if math.sqrt(res @ res) <= 1e-12 * (1.0 + math.sqrt(b @ b)):
            return x
    return np.linalg.lstsq(A, b, rcond=None)[0]


def bounded_min_norm(A: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                     residual_tol: float = 1e-9) -> tuple:
    """Minimum-norm x of A x = b with lo <= x <= hi, by fixing saturated entries one at a time.

    Returns (x, met): x always within [lo, hi]; met is False when A x = b cannot be met that
    way (then x is the least-squares best effort with the saturated entries fixed).
    """
    x = min_norm(A, b)
    over = np.maximum(x - hi, lo - x)
    if over.max() <= 0.0:
        return x, True
    n = A.shape[1]
    free = np.ones(n, dtype=bool)
    fixed = np.zeros(n)
    for _ in range(n):
        j = int(np.argmax(np.where(free, over, -np.inf)))
        if over[j] <= 0.0:
            break
        fixed[j] = min(max(x[j], lo[j]), hi[j])
        free[j] = False
        if not free.any():
            x = fixed.copy()
            break
        rhs = b - A[:, ~free] @ fixed[~free]
        xf = min_norm(A[:, free], rhs)
        x = fixed.copy()
        x[free] = xf
        over = np.maximum(x - hi, lo - x)
    x = np.minimum(np.maximum(x, lo), hi)
    met = bool(np.linalg.norm(A @ x - b) <= residual_tol * (1.0 + np.linalg.norm(b)))
    return x, met


class ZeroingDynamics:
    """ZD tracker for one robot; build once, call `plan` for each path.

    Uses the robot's pinocchio model (its own Data) for f(theta), J, U and g in one pass each.
    """

    def __init__(self, robot, options: Optional[ZDOptions] = None) -> None:
        self.robot = robot
        self.options = options or ZDOptions()
        self.model = robot.model
        if self.model.nq != self.model.nv:
            raise PlannerInputError(f'{self.model.nq=} != {self.model.nv=}: ZD needs revolute '
                                    'or prismatic joints only')
        self.data = self.model.createData()
        self.frame_id = int(robot.end_frame_id)
        self.n = int(robot.nq)
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)
        vlim = np.asarray(robot.velocity_limit, dtype=float)
        self._vlim_raw = np.where((vlim > 0) & np.isfinite(vlim), vlim, np.inf)
        self._A = np.empty((4, self.n))
        self._b = np.empty(4)
        self._configure()

    def _configure(self) -> None:
        o = self.options
        self._phi = make_activation(o.activation, o.activation_p, o.activation_xi)
        self.vmax = self._vlim_raw * o.velocity_scale
        self._neg_vmax = -self.vmax
        self._k_lo = o.limit_gain * (self.lower + o.limit_margin_rad)
        self._k_hi = o.limit_gain * (self.upper - o.limit_margin_rad)

    def with_options(self, **changes) -> 'ZeroingDynamics':
        """This tracker with some options changed (model and data are shared)."""
        other = object.__new__(ZeroingDynamics)
        other.__dict__.update(self.__dict__)
        other.options = replace(self.options, **changes)
        other._configure()
        return other

    def with_limits(self, lower=None, upper=None) -> 'ZeroingDynamics':
        """This tracker with other joint position limits (n,) [rad], e.g. tighter than the URDF's
        for a task that must stay in a smaller range."""
        other = self.with_options()
        for name, value in (('lower', lower), ('upper', upper)):
            if value is not None:
                arr = np.asarray(value, dtype=float)
                if arr.shape != (self.n,) or not np.all(np.isfinite(arr)):
                    raise PlannerInputError(f'{name} must be {self.n} finite values, got {value}')
                setattr(other, name, arr.copy())
        if np.any(other.lower > other.upper):
            raise PlannerInputError(f'lower {other.lower} exceeds upper {other.upper}')
        other._configure()
        return other

    # -- kinematic quantities ------------------------------------------------------------------
    def task(self, q: np.ndarray) -> tuple:
        """(r (3,) [m], J (3, n), U [J], g = dU/dq (n,) [N m]) at q."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        r = pin.updateFramePlacement(m, d, self.frame_id).translation.copy()
        J = pin.getFrameJacobian(m, d, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        U = float(pin.computePotentialEnergy(m, d))  # uses the placements computed above
        g = pin.computeGeneralizedGravity(m, d, q).copy()
        return r, J, U, g

    def end_point(self, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).translation.copy()

    def potential_energy(self, q: np.ndarray) -> float:
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def rate_bounds(self, q: np.ndarray) -> tuple:
        """Joint-rate bounds (lo, hi) [rad/s] at q (see the module docstring)."""
        kq = self.options.limit_gain * q
        return (np.maximum(self._neg_vmax, self._k_lo - kq),
                np.minimum(self.vmax, self._k_hi - kq))

    def rate(self, q: np.ndarray, r_d: np.ndarray, rdot_d: np.ndarray, u0: float) -> tuple:
        """zdot at q for the desired point r_d and velocity rdot_d (paper 000, Eq. 7).

        Returns (zdot (n,), r (3,), U, flag) with flag 0 = all rows met, 1 = PE row dropped,
        2 = position rows not met within the bounds.
        """
        o = self.options
        r, J, U, g = self.task(q)
        b_pos = rdot_d - o.gamma * self._phi(r - r_d)
        lo, hi = self.rate_bounds(q)
        if o.pe_constraint:
            A, b = self._A, self._b
            A[:3] = J
            A[3] = g
            b[:3] = b_pos
            b[3] = -o.gamma * self._phi(U - u0)
            zdot, met = bounded_min_norm(A, b, lo, hi, o.residual_tol)
            if met:
                return zdot, r, U, 0
        zdot, met = bounded_min_norm(J, b_pos, lo, hi, o.residual_tol)
        if met:
            return zdot, r, U, 1 if o.pe_constraint else 0
        return zdot, r, U, 2

    # -- planning ------------------------------------------------------------------------------
    def check_start(self, q0) -> np.ndarray:
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (self.n,):
            raise PlannerInputError(f'{q0.shape=} but robot.nq={self.n}')
        if not np.all(np.isfinite(q0)):
            raise PlannerInputError(f'start q0 has non-finite values: {q0}')
        bad = np.flatnonzero((q0 < self.lower - 1e-9) | (q0 > self.upper + 1e-9))
        if bad.size:
            j = int(bad[0])
            raise PlannerInputError(f'start q0[{j}]={q0[j]:.6g} rad is outside the joint limits '
                                    f'[{self.lower[j]:.6g}, {self.upper[j]:.6g}]')
        return q0

    def plan(self, q0, path: DesiredPath, duration_s: Optional[float] = None) -> Plan:
        """Track `path` from joint configuration q0 (n,) [rad] for duration_s (default path's)."""
        o = self.options
        q = self.check_start(q0).copy()
        T = float(path.duration_s if duration_s is None else duration_s)
        if not (np.isfinite(T) and T > 0):
            raise PlannerInputError(f'duration_s={T} must be finite and > 0')
        n_out = int(round(T * o.rate_hz)) + 1
        sub = int(o.substeps)
        h = 1.0 / (o.rate_hz * sub)
        n_fine = (n_out - 1) * sub
        t_half = np.arange(2 * n_fine + 1) * (0.5 * h)
        rd_all = np.asarray(path.position(t_half), dtype=float).reshape(-1, 3)
        vd_all = np.asarray(path.velocity(t_half), dtype=float).reshape(-1, 3)
        if not (np.all(np.isfinite(rd_all)) and np.all(np.isfinite(vd_all))):
            raise PlannerInputError('path gives non-finite points or velocities')
        u0 = self.potential_energy(q)
        times = np.arange(n_out) / o.rate_hz
        pos = np.empty((n_out, self.n))
        vel = np.empty((n_out, self.n))
        ends = np.empty((n_out, 3))
        energy = np.empty(n_out)
        flag_out = np.zeros(n_out, dtype=int)
        rate = self.rate
        status, message = PlanStatus.OK, 'path followed'
        last = n_out - 1
        for m in range(n_fine + 1):
            k1, r, U, f1 = rate(q, rd_all[2 * m], vd_all[2 * m], u0)
            if m % sub == 0:
                i = m // sub
                pos[i], vel[i], ends[i], energy[i] = q, k1, r, U
                flag_out[i] = max(flag_out[i], f1)
            if f1 == 2 and o.stop_on_limit:
                last = m // sub
                flag_out[last] = 2
                break
            if m == n_fine:
                break
            k2, _, _, f2 = rate(q + 0.5 * h * k1, rd_all[2 * m + 1], vd_all[2 * m + 1], u0)
            k3, _, _, f3 = rate(q + 0.5 * h * k2, rd_all[2 * m + 1], vd_all[2 * m + 1], u0)
            k4, _, _, f4 = rate(q + h * k3, rd_all[2 * m + 2], vd_all[2 * m + 2], u0)
            q = q + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            i_next = min(m // sub + 1, n_out - 1)
            flag_out[i_next] = max(flag_out[i_next], f2, f3, f4)
            if not np.all(np.isfinite(q)):
                last = m // sub
                flag_out[last] = 2
                break
        keep = slice(0, last + 1)
        times, pos, vel, ends, energy = (times[keep], pos[keep], vel[keep], ends[keep],
                                         energy[keep])
        flags = flag_out[keep]
        if np.any(flags == 2):
            k = int(np.argmax(flags == 2))
            status = PlanStatus.LIMITED
            message = (f'path cannot be followed within the joint limits from t={times[k]:.3f} s '
                       f'(q={np.array2string(pos[k], precision=4)})')
        elif np.any(flags == 1):
            k = int(np.argmax(flags == 1))
            status = PlanStatus.PE_RELAXED
            message = (f'path followed; potential-energy row dropped at {int(np.sum(flags == 1))} '
                       f'samples from t={times[k]:.3f} s to stay within the limits')
        acc = (np.gradient(vel, times, axis=0, edge_order=2) if times.size >= 3
               else np.zeros_like(vel))
        desired = rd_all[2 * sub * np.arange(times.size)]
        metrics = {
            'max_tracking_error_m': max_tracking_error(times, ends, desired),
            'max_tracking_error_after_1s_m': max_tracking_error(times, ends, desired, 1.0),
            'final_tracking_error_m': float(np.linalg.norm(ends[-1] - desired[-1])),
            'pevi_js': pevi(times, energy) if times.size >= 2 else 0.0,
            'pe_range_j': pe_range(energy),
            'joint_limit_margin_rad': joint_limit_margin(pos, self.lower, self.upper),
            'max_joint_speed_rad_s': float(np.max(np.abs(vel))),
        }
        return Plan(method='zd', joint_names=tuple(self.robot.joint_names), times_s=times,
                    positions=pos, velocities=vel, accelerations=acc, end_points=ends,
                    status=status, message=message, metrics=metrics)


def plan_zd(robot, q0, path: DesiredPath, options: Optional[ZDOptions] = None,
            duration_s: Optional[float] = None) -> Plan:
    """One-shot convenience: build a `ZeroingDynamics` for robot and plan `path` from q0."""
    return ZeroingDynamics(robot, options).plan(q0, path, duration_s)


def sndf_cartesian(robot, q0, p_goal, duration_s: float,
                   options: Optional[ZDOptions] = None) -> Plan:
    """Cartesian SNDF (paper 001, Sec. 4.2 in task space): the straight line from the current
    end point to p_goal (3,) [m] with the bell-shaped speed of Eq. 47, turned into joint motion
    by ZD tracking (position rows only unless options say otherwise)."""
    from .paths import LinePath
    zd = ZeroingDynamics(robot, options or ZDOptions(pe_constraint=False))
    line = LinePath(zd.end_point(zd.check_start(q0)), p_goal, duration_s, law='sndf')
    plan = zd.plan(q0, line)
    return replace(plan, method='sndf_cartesian')
