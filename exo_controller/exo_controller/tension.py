"""Cable-tension allocation for a cable-driven arm (paper 002, Secs. III-A and IV-B).

Given the cable Jacobian A = J(q)^T (n, m) of `robot.cable_jacobian(q)` and a demanded joint
torque tau (n,) [N m], find tensions T (m,) [N] with

    A T = tau,   t_min <= T <= t_max                                      # paper 002, Eq. 2

(t_min > 0 keeps every cable taut). Three ways to pick one T of the 2-parameter family
T = T_bar + N(A) m (Eqs. 3-4):

- `min_norm`: min ||T||^2. When the nullspace is 2-D (m = n + 2 cables and A of full rank, as
  on cable4) the admissible m form a convex polygon and the QP is solved exactly in plain floats
  after one LAPACK SVD (`feasibility.nullspace_split_2d`, `polygon_qp.min_norm_2d_dual`, a
  dual active-set method in the plane, about 30 us with the checks on this VM). Otherwise a QP
  solved by OSQP, set up once per allocator (the sparsity of [A; I] is fixed); every call only
  `update`s A, tau and the bounds, warm-started from the previous solution; polishing makes the
  active set exact.
- `min_sum`: the nullspace LP of Eq. 5, min c^T m over t_min <= T_bar + N m <= t_max: an optimal
  vertex of the polygon when the nullspace is 2-D (`polygon_qp.min_sum_2d_simplex`), HiGHS
  otherwise. The paper's objective sum(m_i) depends on the arbitrary basis N(A); we use
  c = N^T 1, so the objective is the total tension 1^T T (basis independent; the same LP up to
  the constant 1^T T_bar).
- `safety`: Eq. 13, min max(R_fs, R_taus, R_fe, R_taue) with R = |reaction| / critical value
  (shoulder force 100 N, shoulder moment 4 N m, elbow force 20 N, elbow moment 1 N m; paper 002
  Sec. V). The reactions are affine in T (see `reaction.ReactionMap`), so Eq. 13 is the convex
  second-order-cone program min t s.t. ||w_k(T)|| <= c_k t over the nullspace parameter m.
  With a 2-D nullspace (cable4) it is solved in plain floats by `minimax_2d.min_max_norm_2d`
  (candidate lines and points, then a first-order optimality certificate); its answer depends
  only on the state. What that does not certify, and every other nullspace dimension, goes to
  Clarabel (an interior-point conic solver), built once per nullspace dimension with a dense
  sparsity pattern; every call only `update`s A and b (written into buffers kept with it).
  Clarabel's `update` keeps the equilibration of the first problem, so its tensions depend
  (within the optimal set, where it is not a point) on the first state the allocator saw; its
  status ends in '(clarabel)'. The index reached is in `status`.

`exact_2d=False` forces the general solvers (OSQP, HiGHS, Clarabel) for every nullspace
dimension, the cross-check of the polygon and min-max solvers.

When no admissible T exists (or the torque is outside the range of a singular A), the result is
the nearest admissible T, min ||A T - tau||_2 over the box (bounded-variable least squares), with
`feasible=False` and its residual. `TensionAllocator` first tries to keep the torque's direction
instead: gravity plus the largest fraction s of the rest that the cables can make (one LP), the
usual saturation of a control allocator; a least-squares residual would land on whichever joint
is cheapest in N m, often the lightest one, and kick it. Tensions are always finite and inside
[t_min, t_max].
"""
from __future__ import annotations

import enum
import time
from math import isfinite
from dataclasses import dataclass
from operator import mul
from typing import Optional

import clarabel
import numba
import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import linprog

from .compiled import njit
from .errors import ControllerInputError
from .feasibility import Svd2D, check_bounds, nullspace_split, nullspace_split_2d, svd_2d
from .minimax_2d import min_max_norm_2d
from .nearest_active_set import (_chol_loops, _chol_solve, _fit, nearest_active_set,
                                 nearest_with_fit)
from .polygon_qp import (feasible_tol, min_norm_2d, min_norm_2d_dual, min_sum_2d,
                         min_sum_2d_simplex)
from .safety import check_vector
from .scale_lp import ScaleLP2D

__all__ = ['AllocationMethod', 'AllocationResult', 'TensionSolver', 'TensionAllocator',
           'bounded_least_squares']

_OSQP_SETTINGS = dict(verbose=False, polishing=True, eps_abs=1e-4, eps_rel=1e-4,
                      max_iter=4000, warm_starting=True, polish_refine_iter=5)
_OSQP_TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=50000)
_INF = float('inf')
_FLOAT64 = np.dtype(np.float64)
_SCALE_MARGIN = 0.999     # a scaled torque just inside the boundary, so the method's solve succeeds


# A and tau as they come from the caller: any layout, read-only or not
_IN_A = numba.types.Array(numba.float64, 2, 'A', readonly=True)
_IN_TAU = numba.types.Array(numba.float64, 1, 'A', readonly=True)


@njit(numba.void(_IN_A, _IN_TAU, numba.float64[::1], numba.float64[::1], numba.float64[::1],
                 numba.float64[::1]))
def _clip_fit(jacobian, tau, lo, hi, t, fit):  # pragma: no cover (compiled)
    """t clipped to [lo, hi] in place, and (max |A t - tau|, the margin) of it into fit, each
    dot product summed in order and the extremes taken first-wins (`nearest_active_set._fit`):
    the bits of the same clip and checks in plain Python floats."""
    for j in range(t.shape[0]):
        x = t[j]
        if x < lo[j]:
            t[j] = lo[j]
        elif x > hi[j]:
            t[j] = hi[j]
    _fit(jacobian, tau, lo, hi, t, fit)


class AllocationMethod(str, enum.Enum):
    """How the allocator picks one tension vector among the admissible ones."""

    MIN_NORM = 'min_norm'
    MIN_SUM = 'min_sum'
    SAFETY = 'safety'


@dataclass(frozen=True, init=False)
class AllocationResult:
    """One allocation.

    tensions_n (m,) [N], always finite and within [t_min, t_max]; feasible: A T = tau holds to
    `residual_tol_nm`; residual_nm = max |A T - tau| [N m]; margin_n = min distance of T to its
    bounds [N]; method; solve_time_s (wall time of the call); status (solver detail, e.g.
    'osqp solved', 'infeasible: bvls', 'safety max index=1.65').
    """

    tensions_n: np.ndarray
    feasible: bool
    residual_nm: float
    margin_n: float
    method: str
    solve_time_s: float
    status: str
    scale: float = 1.0

    def __init__(self, tensions_n: np.ndarray, feasible: bool, residual_nm: float,
                 margin_n: float, method: str, solve_time_s: float, status: str,
                 scale: float = 1.0) -> None:
        # one per solve: a dict update, not the frozen dataclass's setattr per field
        self.__dict__.update(tensions_n=tensions_n, feasible=feasible, residual_nm=residual_nm,
                             margin_n=margin_n, method=method, solve_time_s=solve_time_s,
                             status=status, scale=scale)


class TensionSolver:
    """Robot-independent allocator for a fixed number of joints n and cables m.

    `solve(jacobian (n, m), tau (n,), reaction=None) -> AllocationResult`. The `safety` method
    needs `reaction`, an object with `offset` (k, 3), `gain` (k, 3, m) and `critical` (k,)
    describing the reaction vectors w_k(T) = offset_k + gain_k T (`reaction.ReactionMap`).
    """

    def __init__(self, n_joints: int, n_cables: int, t_min, t_max,
                 method: str | AllocationMethod = AllocationMethod.MIN_NORM, *,
                 residual_tol_nm: float = 1e-7, exact_2d: bool = True) -> None:
        if n_joints < 1 or n_cables < 1:
            raise ControllerInputError(f'{n_joints=} and {n_cables=} must be >= 1')
        try:
            self.method = AllocationMethod(method)
        except ValueError:
            raise ControllerInputError(
                f'method={method!r} is not one of {[m.value for m in AllocationMethod]}') from None
        if not residual_tol_nm > 0.0:
            raise ControllerInputError(f'{residual_tol_nm=} must be > 0')
        self.n_joints, self.n_cables = n_joints, n_cables
        self._method_name = self.method.value
        self._min_norm_method = self.method is AllocationMethod.MIN_NORM
        self._shape = (n_joints, n_cables)
        self.t_min, self.t_max = check_bounds(t_min, t_max, n_cables)
        self.residual_tol_nm = float(residual_tol_nm)
        self.exact_2d = bool(exact_2d)
        self._bound_tol = feasible_tol(self.t_max)
        self._sum_pair = (0, 1)           # min_sum's last optimal cable pair, the next start
        self._certificate = []            # the bounds that proved the last polygon empty
        self._dual_last = [False]         # min_norm's last polygon optimum was T_u (a hint)
        self._lo, self._hi = self.t_min.tolist(), self.t_max.tolist()
        self._fit = np.empty(2)        # `_result_2d`'s residual and margin
        self._polygon = self.exact_2d and n_cables == n_joints + 2 and self.method in (
            AllocationMethod.MIN_NORM, AllocationMethod.MIN_SUM)
        self._setup_osqp()
        self._clarabel_settings = clarabel.DefaultSettings()
        self._clarabel_settings.verbose = False
        self._clarabel_settings.presolve_enable = False   # keeps every row, so `update` applies
        self._socp = {}                                   # nullspace dimension -> workspace
        self._socp_layout = {}                            # the same -> its A and b buffers
        m = n_cables
        eye = np.eye(m + 1)
        self._scale_a = np.vstack([np.zeros((n_joints, m + 1)), eye, -eye])
        self._scale_b = np.concatenate([np.zeros(n_joints), self.t_max, [1.0], -self.t_min, [0.0]])
        self._scale_lp = None                             # max_scale's LP workspace
        self._scale_dual = None                           # its last multipliers of A T - s e = b
        self._dual_lists = None                           # (those, as a list, their norm)
        self._scale_exact = (ScaleLP2D(self.t_min, self.t_max, self._bound_tol)
                             if self.exact_2d and n_cables == n_joints + 2 else False)
        self._box_diameter = float(np.linalg.norm(self.t_max - self.t_min))   # Eq. 13's certificate
        self._deferring = False
        self._svd_kept = None                             # the last SVD a solve computed

    # -- set-up ----------------------------------------------------------------------------
    def _setup_osqp(self) -> None:
        n, m = self.n_joints, self.n_cables
        constraint = sp.csc_matrix(np.vstack([np.ones((n, m)), np.eye(m)]))
        self._qp = osqp.OSQP()
        self._qp.setup(P=sp.csc_matrix(np.eye(m)), q=np.zeros(m), A=constraint,
                       l=np.concatenate([np.zeros(n), self.t_min]),
                       u=np.concatenate([np.zeros(n), self.t_max]), **_OSQP_SETTINGS)
        self._ax = np.empty((m, n + 1))   # CSC data of [A; I], column by column
        self._ax[:, n] = 1.0
        self._lower = np.concatenate([np.zeros(n), self.t_min])
        self._upper = np.concatenate([np.zeros(n), self.t_max])
        # osqp's Python wrapper spends more time per call (an info namespace per solve, limit
        # clamping per update) than the 16-row QP itself; use the solver object it wraps when
        # it has the methods the wrapper calls (osqp 1.x), the public API otherwise.
        raw = getattr(self._qp, '_solver', None)
        needed = ('update_data_vec', 'update_data_mat', 'solve', 'solution', 'info')
        self._raw = raw if all(hasattr(raw, a) for a in needed) else None

    # -- public ----------------------------------------------------------------------------
    def solve(self, jacobian, tau, reaction=None, *, defer_nearest: bool = False,
              svd: Optional[Svd2D] = None) -> Optional[AllocationResult]:
        """Tensions for `tau` [N m] through `jacobian` (n, m); see the module docstring. With
        `defer_nearest`, None where the answer would be `nearest(jacobian, tau)` (not computed).
        `svd`: `feasibility.svd_2d(jacobian)` when the caller has it (the same SVD, so the same
        answer), for several torques on one A."""
        start = time.perf_counter()
        if self._polygon:
            jac, tau = self._check_fast(jacobian, tau)
            split = nullspace_split_2d(jac, tau, self._svd_of(jac, svd))
            if split is not None:
                tensions, status = self._polygon_2d(split)
                if tensions is not None:
                    result = self._result_2d(jac, tau, tensions, status, start)
                    if result is not None:
                        return result
                elif status is None:
                    return self._solve_nearest(jac, tau, start, defer_nearest, split)
        else:
            jac, tau = self._check(jacobian, tau)
        self._deferring = defer_nearest
        try:
            if self.method is AllocationMethod.MIN_NORM:
                tensions, feasible, status = self._min_norm(jac, tau)
            elif self.method is AllocationMethod.MIN_SUM:
                tensions, feasible, status = self._min_sum(jac, tau)
            else:
                if reaction is None:
                    raise ControllerInputError('method safety needs the reaction map of the state')
                tensions, feasible, status = self._safety(jac, tau, reaction, svd)
                if feasible and status.startswith('safety'):
                    result = self._result_2d(jac, tau, tensions, status, start)
                    if result is not None:
                        return result
        finally:
            self._deferring = False
        if tensions is None:
            return None
        return self._result(jac, tau, tensions, feasible, status, start)

    def _svd_of(self, jac: np.ndarray, svd: Optional[Svd2D]) -> Optional[Svd2D]:
        """`svd` when it factorises this (checked) `jac`, else `svd_2d(jac)`, kept in
        `_svd_kept` for the allocator's later solves of the same A."""
        if svd is None or svd.jacobian is not jac:
            svd = self._svd_kept = svd_2d(jac)
        return svd

    def _polygon_2d(self, split):
        """min_norm / min_sum on the plain-float split: (T, status) when solved (a list, or
        an array from min_sum's pivots), (None, None) when the polygon is empty (the nearest
        tensions), (None, 'general') for a min_sum tie (`_min_sum` then decides as before)."""
        t_bar, n0, n1 = split
        certificate = self._certificate
        certificate.clear()
        if self._min_norm_method:
            t = min_norm_2d_dual(t_bar, n0, n1, self.t_min, self.t_max, self._bound_tol,
                                 certificate, self._dual_last)
            return (None, None) if t is None else (t, 'polygon min_norm')
        t, pair = min_sum_2d_simplex(t_bar, n0, n1, self.t_min, self.t_max, self._bound_tol,
                                     self._sum_pair, certificate, as_array=True)
        if pair is not None:
            self._sum_pair = pair
        if t is None:
            return None, None
        return (None, 'general') if isinstance(t, str) else (t, 'polygon min_sum')

    def _solve_nearest(self, jac, tau, start, defer_nearest, split):
        """`_nearest` and `_result` with the compiled checks (None when deferred); BVLS
        starts from the split's T_bar, its own first step, and first from the bounds that
        proved the polygon empty (accepted only at the unique minimiser, scipy's T)."""
        if defer_nearest:
            return None
        lo, hi, certificate = self._lo, self._hi, self._certificate
        if not certificate:            # e.g. min_sum's walk decided: the dual QP proves it too
            min_norm_2d_dual(*split, self.t_min, self.t_max, self._bound_tol, certificate)
        found = (nearest_with_fit(jac, tau, self.t_min, self.t_max, certificate)
                 if certificate else None)
        if found is not None:          # within the bounds already: no clipping
            t, residual, margin = found
        else:
            t_bar = split[0]
            x = None
            if certificate:
                x = _bvls(jac, tau, lo, hi, x0=t_bar, bounded=certificate, active_set=False)
            if x is None:
                x = _bvls(jac, tau, lo, hi, x0=t_bar)
            t, residual, margin = self._clipped_fit(jac, tau, x)
        if not isfinite(residual + margin):
            tensions, feasible, status = self._nearest(jac, tau)
            return self._result(jac, tau, tensions, feasible, status, start)
        feasible = residual <= self.residual_tol_nm
        t.setflags(write=False)
        return AllocationResult(tensions_n=t, feasible=feasible, residual_nm=residual,
                                margin_n=margin, method=self._method_name,
                                solve_time_s=time.perf_counter() - start,
                                status='feasible: bvls' if feasible else 'infeasible: bvls')

    def nearest(self, jacobian, tau) -> AllocationResult:
        """The admissible T closest to producing `tau` (bounded least squares), any method.
        A 2-D nullspace (exact_2d, A of full rank) whose polygon is empty: BVLS started from
        the bounds that prove it, as in `solve` (the SVD of the last solve when it was of
        this A); otherwise BVLS from the clipped minimum-norm solution, scipy's steps."""
        start = time.perf_counter()
        jac, tau = self._check(jacobian, tau)
        if self.exact_2d and self.n_cables == self.n_joints + 2:
            kept = self._svd_kept
            split = nullspace_split_2d(
                jac, tau, kept if kept is not None and kept.jacobian is jac else None)
            certificate = []
            if (split is not None and min_norm_2d_dual(*split, self.t_min, self.t_max,
                                                       self._bound_tol, certificate) is None
                    and certificate):
                x = _bvls(jac, tau, self._lo, self._hi, x0=split[0], bounded=certificate)
                if x is not None:
                    t = np.clip(np.array(x), self.t_min, self.t_max)
                    feasible = float(np.max(np.abs(jac @ t - tau))) <= self.residual_tol_nm
                    return self._result(jac, tau, t, feasible,
                                        'feasible: bvls' if feasible else 'infeasible: bvls',
                                        start)
        tensions, feasible, status = self._nearest(jac, tau)
        return self._result(jac, tau, tensions, feasible, status, start)

    def max_scale(self, jacobian, tau_base, tau_extra, *,
                  svd: Optional[Svd2D] = None) -> Optional[float]:
        """Largest s in [0, 1] with tau_base + s tau_extra admissible (the top of the interval
        of such s, which need not hold 0); None when no s in [0, 1] is. A 2-D nullspace
        (exact_2d and A of full rank): exactly, by `scale_lp.ScaleLP2D` (one SVD and the
        C(m, 3) cable triples; tau_base within the polygon's bound tolerance). Otherwise one
        LP over x = (T, s) by Clarabel: A T - s tau_extra = tau_base, bounds; its workspace is
        built on the first call and only `update`d after. Either keeps its multipliers (the
        separating direction w in torque space) for `surely_infeasible`. `svd`: as in
        `solve`."""
        jac, pair = jacobian, None
        if (type(jac) is np.ndarray and jac.dtype == _FLOAT64 and type(tau_base) is np.ndarray
                and type(tau_extra) is np.ndarray and tau_base.shape == tau_extra.shape):
            pair = np.array((tau_base, tau_extra), dtype=float)
            # `_check_scale`'s test on sums, on lists (numpy's sum costs 1.5 us on this VM)
            if (jac.shape != (self.n_joints, self.n_cables) or pair.shape != (2, self.n_joints)
                    or not isfinite(sum(jac.ravel().tolist()) + sum(pair.ravel().tolist()))):
                pair = None
        if pair is None:                          # anything else: `_check_scale` decides
            jac, pair = self._check_scale(jacobian, tau_base, tau_extra)
        exact = self._scale_exact
        if exact:
            solution = exact.solve(jac, pair, svd)
            if solution is not None:              # else A is rank deficient: the general LP
                self._scale_dual = solution.multipliers_nm
                return solution.scale
        base, extra = pair
        n, m = self.n_joints, self.n_cables
        self._scale_a[:n, :m] = jac
        self._scale_a[:n, m] = -extra
        self._scale_b[:n] = base
        solver = self._scale_lp
        if solver is None:
            # built once with every entry of [A, -tau_extra] structural; later calls `update`
            a_mat = self._scale_a
            rows, cols = a_mat.shape
            head = np.zeros((rows, cols), dtype=bool)
            head[:n] = True
            structural = head | (a_mat != 0.0)
            col_ptr = np.concatenate([[0], np.cumsum(structural.sum(axis=0))])
            row_idx = np.concatenate([np.flatnonzero(structural[:, c]) for c in range(cols)])
            self._scale_nz = (row_idx, np.repeat(np.arange(cols), np.diff(col_ptr)))
            pattern = sp.csc_matrix((a_mat[self._scale_nz], row_idx, col_ptr), shape=(rows, cols))
            cost = np.zeros(cols)
            cost[m] = -1.0
            solver = clarabel.DefaultSolver(
                sp.csc_matrix((cols, cols)), cost, pattern, self._scale_b,
                [clarabel.ZeroConeT(n), clarabel.NonnegativeConeT(2 * (m + 1))],
                self._clarabel_settings)
            self._scale_lp = solver
        else:
            solver.update(A=self._scale_a[self._scale_nz], b=self._scale_b)
        solution = solver.solve()
        if str(solution.status) not in ('Solved', 'AlmostSolved'):
            self._scale_dual = None
            return None
        self._scale_dual = np.array(solution.z[:n])
        return float(np.clip(solution.x[m], 0.0, 1.0))

    def _check_scale(self, jacobian, tau_base, tau_extra):
        """(A, [tau_base, tau_extra] as a (2, n) array) for `max_scale`; the finiteness test on
        their sums (inf or nan anywhere makes them non-finite), `_check`'s when that fails."""
        jac = np.asarray(jacobian, dtype=float)
        try:
            pair = np.array((tau_base, tau_extra), dtype=float)
        except ValueError:                        # ragged: `_check` names the field
            pair = None
        if (pair is None or jac.shape != (self.n_joints, self.n_cables)
                or pair.shape != (2, self.n_joints)
                or not isfinite(float(jac.sum()) + float(pair.sum()))):
            jac, base = self._check(jacobian, tau_base)
            pair = np.array((base, self._check(jac, tau_extra)[1]))
        return jac, pair

    def surely_infeasible(self, jacobian, tau) -> bool:
        """True only when no admissible T has max |A T - tau| <= residual_tol_nm, certified by
        weak duality with the last `max_scale` multipliers w as the separating direction:
        min over the box of ||A T - tau||_2 >= (min_T w.A T - w.tau) / ||w||_2 (valid for any
        w; the LP's w makes it tight along the scaled ray)."""
        jac = np.asarray(jacobian, dtype=float)
        tau_arr = np.asarray(tau, dtype=float)
        if (jac.shape != (self.n_joints, self.n_cables) or tau_arr.shape != (self.n_joints,)
                or not isfinite(float(jac.sum()) + float(tau_arr.sum()))):
            jac, tau_arr = self._check(jac, tau_arr)
        bound = 2.0 * self.n_joints ** 0.5 * self.residual_tol_nm
        return self._dual_distance(jac, tau_arr.tolist()) > bound

    def _dual_distance(self, jac: np.ndarray, tau_list: list) -> float:
        """`surely_infeasible`'s lower bound on min over the box of ||A T - tau||_2 [N m] for
        checked, finite A and tau (-inf without usable multipliers)."""
        dual = self._scale_dual
        if dual is None:
            return -_INF
        kept = self._dual_lists
        if kept is None or kept[0] is not dual:
            w_list = dual.tolist()
            kept = self._dual_lists = (dual, w_list, sum(x * x for x in w_list) ** 0.5)
        _, w_list, norm = kept
        if not (norm > 0.0 and isfinite(norm)):
            return -_INF
        low = high = 0.0                          # min and max over the box of w . A T
        for c, lo, hi in zip((dual @ jac).tolist(), self._lo, self._hi):
            if c >= 0.0:
                low += c * lo
                high += c * hi
            else:
                low += c * hi
                high += c * lo
        w_tau = sum(map(mul, w_list, tau_list))
        return max(low - w_tau, w_tau - high) / norm

    def _polygon_surely_empty(self, svd: Svd2D, tau_arr: np.ndarray) -> bool:
        """True only when `solve(svd.jacobian, tau, defer_nearest=True)` of a min_norm solver
        returns None (the polygon widened by the bound tolerance is empty), by `_dual_distance`
        with the kept multipliers: a point the polygon solvers accept lies within bound_tol of
        the box, so its clipping is a box point with ||A T - tau||_2 <= ||A||_2 sqrt(m)
        bound_tol (+ rounding); a larger distance rules it out, with a factor 2, the residual
        tolerance and a relative 1e-9 of tau to spare."""
        tau_list = tau_arr.tolist()
        tau_norm = sum([x * x for x in tau_list]) ** 0.5
        bound = (2.0 * (svd.norm * self.n_cables ** 0.5 * self._bound_tol
                        + self.n_joints ** 0.5 * self.residual_tol_nm)
                 + 1e-9 * (1.0 + tau_norm))
        return self._dual_distance(svd.jacobian, tau_list) > bound

    # -- methods ---------------------------------------------------------------------------
    def _split_2d(self, jac, tau):
        """(T_bar, N) when the polygon solver applies (exact_2d, A T = tau solvable, 2-D
        nullspace); 'nearest' when tau is outside the range of A; None for the general path."""
        if not self.exact_2d or self.n_cables - self.n_joints != 2:
            return None
        t_bar, null_basis, residual = nullspace_split(jac, tau)
        if residual > self.residual_tol_nm:
            return 'nearest'
        return (t_bar, null_basis) if null_basis.shape[1] == 2 else None

    def _min_norm(self, jac, tau):
        split = self._split_2d(jac, tau)
        if split is not None:
            if isinstance(split, str):
                return self._nearest(jac, tau)
            t = min_norm_2d(split[0], split[1], self.t_min, self.t_max, self._bound_tol)
            if t is None:
                return self._nearest(jac, tau)
            return t, True, 'polygon min_norm'
        n = self.n_joints
        self._ax[:, :n] = jac.T
        self._lower[:n] = tau
        self._upper[:n] = tau
        x, status = self._qp_solve(update=True)
        if self._accept(jac, tau, x, status):
            return x, True, 'osqp solved'
        if status in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                      osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            return self._nearest(jac, tau)
        # inaccurate or unpolished: one tight re-solve from this warm start, then the fallback
        self._qp.update_settings(**_OSQP_TIGHT)
        try:
            x, status = self._qp_solve(update=False)
        finally:
            self._qp.update_settings(**{k: _OSQP_SETTINGS[k] for k in _OSQP_TIGHT})
        if self._accept(jac, tau, x, status):
            return x, True, 'osqp solved (tight re-solve)'
        return self._nearest(jac, tau)

    def _qp_solve(self, update: bool):
        """Update A, l = u = tau and solve (warm-started); returns (x or None, status value)."""
        raw = self._raw
        if raw is not None:
            if update:
                raw.update_data_vec(q=None, l=self._lower, u=self._upper)
                raw.update_data_mat(P_x=None, P_i=None, A_x=self._ax.ravel(), A_i=None)
            raw.solve()
            return np.array(raw.solution.x), int(raw.info.status_val)
        if update:
            self._qp.update(Ax=self._ax.ravel(), l=self._lower, u=self._upper)
        res = self._qp.solve(raise_error=False)
        return (None if res.x is None else np.array(res.x)), int(res.info.status_val)

    def _accept(self, jac, tau, x, status) -> bool:
        if x is None or status != osqp.SolverStatus.OSQP_SOLVED or not np.all(np.isfinite(x)):
            return False
        x = np.clip(x, self.t_min, self.t_max)
        return float(np.max(np.abs(jac @ x - tau))) <= self.residual_tol_nm

    def _min_sum(self, jac, tau):
        t_bar, null_basis, residual = nullspace_split(jac, tau)
        if residual > self.residual_tol_nm:
            return self._nearest(jac, tau)
        if null_basis.shape[1] == 0:
            if np.all(t_bar >= self.t_min) and np.all(t_bar <= self.t_max):
                return t_bar, True, 'unique solution'
            return self._nearest(jac, tau)
        if self.exact_2d and null_basis.shape[1] == 2:
            t = min_sum_2d(t_bar, null_basis, self.t_min, self.t_max, self._bound_tol)
            if t is None:
                return self._nearest(jac, tau)
            return t, True, 'polygon min_sum'
        # paper 002, Eq. 5 with objective weights N^T 1 (total tension)
        res = linprog(null_basis.sum(axis=0),
                      A_ub=np.vstack([null_basis, -null_basis]),
                      b_ub=np.concatenate([self.t_max - t_bar, t_bar - self.t_min]),
                      bounds=[(None, None)] * null_basis.shape[1], method='highs')
        if res.status != 0:
            return self._nearest(jac, tau)
        return t_bar + null_basis @ res.x, True, 'highs optimal'

    def _safety(self, jac, tau, reaction, svd=None):
        offset = np.asarray(reaction.offset, dtype=float)
        gain = np.asarray(reaction.gain, dtype=float)
        critical = np.asarray(reaction.critical, dtype=float)
        k = offset.shape[0]
        if gain.shape != (k, offset.shape[1], self.n_cables) or critical.shape != (k,):
            raise ControllerInputError(f'reaction map {offset.shape=} {gain.shape=} '
                                       f'{critical.shape=} does not fit {self.n_cables} cables')
        if self.exact_2d and self.n_cables == self.n_joints + 2 and offset.shape[1] == 3:
            split = nullspace_split_2d(jac, tau, self._svd_of(jac, svd))
            if split is not None:
                found = self._safety_2d(offset, gain, critical, split)
                if found is not None:
                    return found
        t_bar, null_basis, residual = nullspace_split(jac, tau)
        if residual > self.residual_tol_nm:
            return self._nearest(jac, tau)
        d = null_basis.shape[1]
        if d == 0:
            if np.all(t_bar >= self.t_min) and np.all(t_bar <= self.t_max):
                return t_bar, True, 'unique solution'
            return self._nearest(jac, tau)
        # w_k(m) = (offset_k + gain_k T_bar) + (gain_k N) m, scaled by 1 / c_k
        base = (offset + gain @ t_bar) / critical[:, None]                 # (k, 3)
        slope = np.einsum('kij,jd->kid', gain, null_basis) / critical[:, None, None]   # (k,3,d)
        m_cab, dim = self.n_cables, offset.shape[1]
        # Clarabel's form: min c.x s.t. b - A x in cones, x = (m, t); paper 002, Eq. 13
        a_cols, b_vec, a_body, b_body = self._socp_buffers(d, k, dim)
        a_cols[:d, :m_cab] = null_basis.T
        a_cols[:d, m_cab:2 * m_cab] = -null_basis.T
        a_body[...] = -slope.transpose(2, 0, 1)
        np.subtract(self.t_max, t_bar, out=b_vec[:m_cab])
        np.subtract(t_bar, self.t_min, out=b_vec[m_cab:2 * m_cab])
        b_body[...] = base
        x = self._socp_solve((d, k, dim), a_cols, b_vec)
        if x is None:
            return self._nearest(jac, tau)
        m_opt = x[:d]
        w = base + slope @ m_opt
        index = float(np.sqrt(np.add.reduce(w * w, axis=1)).max())    # np.linalg.norm's sum
        return t_bar + null_basis @ m_opt, True, f'safety max index={index:.6g} (clarabel)'

    def _safety_2d(self, offset, gain, critical, split):
        """Eq. 13 on a 2-D nullspace by `minimax_2d.min_max_norm_2d` (certified, independent
        of earlier calls); None when it does not certify an optimum (then Clarabel)."""
        t_bar, n0, n1 = split
        # per reaction k: b_k, then the columns of S_k, scaled by 1 / c_k
        rows = np.array([t_bar, n0, n1]) @ gain.transpose(0, 2, 1)
        rows[:, 0] += offset
        rows *= (1.0 / critical)[:, None, None]
        vectors = rows.tolist()
        found = min_max_norm_2d(vectors, t_bar, n0, n1, self._lo, self._hi, self._bound_tol,
                                self._box_diameter)
        if found is None:
            return None
        m0, m1 = found
        tensions = [tb + a * m0 + b * m1 for tb, a, b in zip(t_bar, n0, n1)]
        index = max([sum([(x + y * m0 + z * m1) ** 2 for x, y, z in zip(*vec)])
                     for vec in vectors]) ** 0.5
        if not isfinite(index + sum(tensions)):
            return None
        return np.array(tensions), True, f'safety max index={index:.6g}'

    def _socp_buffers(self, d: int, k: int, dim: int):
        """Eq. 13's constraint data for nullspace dimension d and k cones of dimension dim + 1,
        kept per shape: A column by column (d + 1, rows), b (rows,), and views of their cone
        bodies (d, k, dim) and (k, dim); the rows are t_max - T >= 0, T - t_min >= 0, then per
        cone (t, w_k(m)); the head entries (-1 for t, 0 in b) are set once."""
        buffers = self._socp_layout.get((d, k, dim))
        if buffers is None:
            first = 2 * self.n_cables
            rows = first + (dim + 1) * k
            a_cols = np.zeros((d + 1, rows))
            a_cols[d, first::dim + 1] = -1.0
            b_vec = np.zeros(rows)
            a_body = a_cols[:d, first:].reshape(d, k, dim + 1)[:, :, 1:]
            b_body = b_vec[first:].reshape(k, dim + 1)[:, 1:]
            assert np.shares_memory(a_body, a_cols) and np.shares_memory(b_body, b_vec)
            buffers = self._socp_layout[(d, k, dim)] = (a_cols, b_vec, a_body, b_body)
        return buffers

    def _socp_solve(self, shape, a_cols, b_vec) -> Optional[np.ndarray]:
        """Eq. 13's SOCP in a Clarabel workspace kept per shape (d, k, dim): the first call
        builds it with every entry of A structural, later calls `update` A and b only. a_cols
        is A transposed (its CSC data in order)."""
        solver = self._socp.get(shape)
        if solver is None:
            d, k, dim = shape
            cols, rows = a_cols.shape
            pattern = sp.csc_matrix((a_cols.ravel(), np.tile(np.arange(rows), cols),
                                     np.arange(0, rows * cols + 1, rows)), shape=(rows, cols))
            cost = np.zeros(cols)
            cost[d] = 1.0
            cones = ([clarabel.NonnegativeConeT(rows - (dim + 1) * k)]
                     + [clarabel.SecondOrderConeT(dim + 1)] * k)
            solver = clarabel.DefaultSolver(sp.csc_matrix((cols, cols)), cost, pattern, b_vec,
                                            cones, self._clarabel_settings)
            self._socp[shape] = solver
        else:
            solver.update(A=a_cols.ravel(), b=b_vec)
        solution = solver.solve()
        if str(solution.status) not in ('Solved', 'AlmostSolved'):
            return None
        return np.asarray(solution.x, dtype=float)

    def _nearest(self, jac, tau):
        if self._deferring:
            return None, False, 'deferred'
        x = np.clip(bounded_least_squares(jac, tau, self.t_min, self.t_max),
                    self.t_min, self.t_max)
        feasible = float(np.max(np.abs(jac @ x - tau))) <= self.residual_tol_nm
        return x, feasible, 'feasible: bvls' if feasible else 'infeasible: bvls'

    # -- helpers ---------------------------------------------------------------------------
    def _check(self, jacobian, tau):
        jac = np.asarray(jacobian, dtype=float)
        tau_arr = np.asarray(tau, dtype=float)
        if jac.shape != (self.n_joints, self.n_cables):
            raise ControllerInputError(
                f'jacobian.shape={jac.shape} but ({self.n_joints}, {self.n_cables}) is required')
        if tau_arr.shape != (self.n_joints,):
            raise ControllerInputError(
                f'tau.shape={tau_arr.shape} but ({self.n_joints},) is required')
        if not np.isfinite(jac).all():
            raise ControllerInputError('jacobian is not finite')
        if not np.isfinite(tau_arr).all():
            raise ControllerInputError(f'tau={tau_arr} is not finite')
        return jac, tau_arr

    def _check_fast(self, jacobian, tau):
        """`_check` with the finiteness test on the sum of A's and tau's entries as floats (inf
        or nan in any entry makes it non-finite), `_check`'s own when that fails."""
        jac = np.asarray(jacobian, dtype=float)
        tau_arr = np.asarray(tau, dtype=float)
        if jac.shape != self._shape or tau_arr.shape != self._shape[:1]:
            self._check(jac, tau_arr)
        if not isfinite(sum(map(sum, jac.tolist())) + sum(tau_arr.tolist())):
            self._check(jac, tau_arr)
        return jac, tau_arr

    def _clipped_fit(self, jac, tau, tensions):
        """Tensions (a list or an array, not changed) clipped to the bounds as a new array, max
        |A T - tau| [N m] and the margin [N] within the bounds (compiled: `_clip_fit`)."""
        arr = np.array(tensions, dtype=float)
        fit = self._fit
        _clip_fit(jac, tau, self.t_min, self.t_max, arr, fit)
        residual, margin = fit.tolist()
        return arr, residual, margin

    def _result_2d(self, jac, tau, tensions, status, start):
        """`_result` for a polygon solution; None when its residual is above half the
        tolerance (then A T_bar = tau may not hold: the general path decides, as it did before
        the residual of T_bar was left out of the split)."""
        arr, residual, margin = self._clipped_fit(jac, tau, tensions)
        if not (residual <= 0.5 * self.residual_tol_nm and isfinite(margin)):
            return None
        arr.setflags(write=False)
        return AllocationResult(tensions_n=arr, feasible=True, residual_nm=residual,
                                margin_n=margin, method=self._method_name,
                                solve_time_s=time.perf_counter() - start, status=status)

    def _result(self, jac, tau, tensions, feasible, status, start) -> AllocationResult:
        t = np.clip(np.asarray(tensions, dtype=float), self.t_min, self.t_max)
        if not np.isfinite(t).all():        # defensive: never hand out NaN
            t, feasible, status = self.t_min.copy(), False, f'{status}; non-finite -> t_min'
        residual = float(abs(jac @ t - tau).max())
        feasible = bool(feasible and residual <= self.residual_tol_nm)
        margin = float(np.minimum(t - self.t_min, self.t_max - t).min())
        t.setflags(write=False)
        return AllocationResult(tensions_n=t, feasible=feasible, residual_nm=residual,
                                margin_n=margin, method=self._method_name,
                                solve_time_s=time.perf_counter() - start, status=status)


class TensionAllocator:
    """Tension allocation for a cable-driven robot model (exo_description `Robot`).

    `allocate(q, tau, qd=None, qdd=None)`: A = robot.cable_jacobian(q). The `safety` method
    evaluates the reactions of Eq. 12 at the state (q, qd, qdd); when qdd is not given it is
    the acceleration that tau produces, qdd = forward_dynamics(q, qd, tau), and qd defaults to 0.
    """

    def __init__(self, robot, method: str | AllocationMethod = AllocationMethod.MIN_NORM,
                 t_min=None, t_max=None, **solver_options) -> None:
        if not getattr(robot, 'is_cable_driven', False):
            name = getattr(robot, 'name', robot)
            raise ControllerInputError(f'robot {name!r} is not cable driven')
        self.robot = robot
        self.solver = TensionSolver(
            robot.nq, len(robot.cable_names),
            robot.tension_min if t_min is None else t_min,
            robot.tension_max if t_max is None else t_max, method, **solver_options)
        self._reaction = None
        self._saturated = False           # the last allocate reached max_scale
        # the first solve's None may be certified in advance (min_norm: its solve keeps no state
        # on the polygon path, so not running it changes no later answer)
        self._skip_ok = self.solver.method is AllocationMethod.MIN_NORM and self.solver._polygon
        if self.solver.method is AllocationMethod.SAFETY:
            from .reaction import ReactionModel
            self._reaction = ReactionModel(robot)

    @property
    def method(self) -> AllocationMethod:
        return self.solver.method

    @property
    def t_min(self) -> np.ndarray:
        return self.solver.t_min

    @property
    def t_max(self) -> np.ndarray:
        return self.solver.t_max

    def allocate(self, q, tau, qd=None, qdd=None) -> AllocationResult:
        """Tensions [N] that make the joint torque `tau` [N m] at configuration q [rad]; when
        no admissible T makes it, gravity plus the largest feasible fraction of the rest. A
        2-D nullspace: one SVD of A for every solve of the call (`feasibility.svd_2d`)."""
        start = time.perf_counter()
        q = check_vector(q, self.robot.nq, 'q')
        tau = check_vector(tau, self.robot.nq, 'tau')
        jac = self.robot.cable_jacobian(q)
        solver = self.solver
        svd = None
        if (self._saturated and self._skip_ok and type(jac) is np.ndarray
                and jac.dtype == _FLOAT64 and jac.shape == (solver.n_joints, solver.n_cables)
                and isfinite(sum(jac.ravel().tolist()))):
            svd = svd_2d(jac)
        # the nearest tensions (BVLS) only when they are the answer: not when the scaled demand
        # is sent, which the duality bound of `surely_infeasible` tells before BVLS runs. After
        # a saturated call, the same bound with its multipliers may tell that the first solve
        # would find the polygon empty (and return None), so it is not run.
        if svd is not None and solver._polygon_surely_empty(svd, tau):
            result = None
        else:
            result = self._solve(jac, q, tau, qd, qdd, True, svd)
            if result is not None and result.feasible:
                self._saturated = False
                return result
            kept = solver._svd_kept               # the SVD that solve computed, if of this A
            if svd is None and kept is not None and kept.jacobian is jac:
                svd = kept
        self._saturated = True
        gravity = self.robot.gravity_torque(q)
        extra = tau - gravity
        s = solver.max_scale(jac, gravity, extra, svd=svd)
        if result is None and (s is None or not solver.surely_infeasible(jac, tau)):
            result = solver.nearest(jac, tau)
            if result.feasible:
                return result
        if s is None:
            return result
        scale = _SCALE_MARGIN * s
        scaled = self._solve(jac, q, gravity + scale * extra, qd, None, False, svd)
        if not scaled.feasible:
            return result if result is not None else solver.nearest(jac, tau)
        return AllocationResult(
            tensions_n=scaled.tensions_n, feasible=False,
            residual_nm=float(abs(jac @ scaled.tensions_n - tau).max()),
            margin_n=scaled.margin_n, method=scaled.method,
            solve_time_s=time.perf_counter() - start,
            status=f'scaled to {scale:.3f} of the demand above gravity; {scaled.status}',
            scale=scale)

    def _solve(self, jac, q, tau, qd, qdd, defer_nearest: bool = False, svd=None):
        reaction = None
        if self._reaction is not None:
            qd = np.zeros(self.robot.nq) if qd is None else check_vector(qd, self.robot.nq, 'qd')
            qdd = check_vector(self.robot.forward_dynamics(q, qd, tau) if qdd is None else qdd,
                               self.robot.nq, 'qdd')
            reaction = self._reaction.reaction_map_checked(q, qd, qdd)   # q checked in allocate
        return self.solver.solve(jac, tau, reaction, defer_nearest=defer_nearest, svd=svd)

    def hold(self, q) -> AllocationResult:
        """Tensions that hold the arm still at q against gravity (qd = qdd = 0)."""
        q = check_vector(q, self.robot.nq, 'q')
        zero = np.zeros(self.robot.nq)
        return self.allocate(q, self.robot.gravity_torque(q), zero, zero)


def bounded_least_squares(jacobian: np.ndarray, tau: np.ndarray, t_min: np.ndarray,
                          t_max: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """argmin ||A T - tau||_2 over t_min <= T <= t_max: the same steps as scipy's
    `lsq_linear(A, tau, (t_min, t_max), method='bvls')` (see `_bvls`)."""
    return np.array(_bvls(jacobian, tau, t_min.tolist(), t_max.tolist(), tol))


def _bvls(jacobian: np.ndarray, tau: np.ndarray, lo: list, hi: list,
          tol: float = 1e-10, x0: Optional[list] = None,
          bounded: Optional[list] = None, active_set: bool = True) -> Optional[list]:
    """argmin ||A T - tau||_2 over t_min <= T <= t_max: the same steps as scipy's
    `lsq_linear(A, tau, (t_min, t_max), method='bvls')` (Stark-Parker BVLS, its initialisation,
    stopping rules and iteration limit), so the same T, also where the minimiser is not unique.

    Written for the few-cable case: every sub-problem is a k x k Cholesky solve in plain floats
    (the Gram matrix of the free columns, or A_F A_F^T for the minimum-norm solution when more
    columns than rows are free) instead of an SVD per step; an ill-conditioned sub-problem goes
    to numpy's lstsq as in scipy. `x0`: the minimum-norm solution of A T = tau when the caller
    has it (full row rank), BVLS's first step.

    `bounded`, a list of (cable, at its upper bound?): start from that active set instead of
    x0's clipping (a guess, e.g. the bounds that prove the polygon empty), first by the
    primal active-set method `nearest_active_set.nearest_active_set` (KKT-certified,
    compiled; it answers all but about 0.5 % of cable4's certificates), then by these BVLS
    steps.
    Either end point is returned only when it is optimal (the optimality measure below tol,
    where scipy's own loop may also stop on a stalled cost): a minimiser, scipy's T up to
    rounding wherever the minimiser is unique (a strictly convex residual: always
    generically; cable4's structural zeros give segments of minimisers now and then, where
    this end point may be another point of the segment, with the same residual); else None
    (run without the guess). `active_set=False` skips the active-set method (the caller ran
    it and it gave None).
    """
    if bounded is not None and active_set:
        x = nearest_active_set(jacobian, tau, lo, hi, bounded, tol)
        if x is not None:
            return x
    rows, n = jacobian.shape
    a = jacobian.tolist()
    at = jacobian.T.tolist()
    bl = tau.tolist()
    gram = (jacobian.T @ jacobian).tolist()
    atb = (jacobian.T @ tau).tolist()

    def lsq(free, xb, rcond=None):
        """lstsq(A[:, free], tau - A xb), xb zero on the free columns."""
        if len(free) <= rows:
            rhs = [atb[i] - sum(map(mul, gram[i], xb)) for i in free]
            z = _chol_solve([[gram[i][j] for j in free] for i in free], rhs)
            if z is not None:
                return z
        else:
            target = [b - sum(map(mul, row, xb)) for row, b in zip(a, bl)]
            a_free = [[row[j] for j in free] for row in a]
            w = _chol_solve([[sum(map(mul, ar, ac)) for ac in a_free] for ar in a_free], target)
            if w is not None:
                return [sum(map(mul, at[j], w)) for j in free]
        target = tau - jacobian @ np.array(xb)
        return np.linalg.lstsq(jacobian[:, free], target, rcond=rcond)[0].tolist()

    def cost_grad(x):
        r = [sum(map(mul, row, x)) - b for row, b in zip(a, bl)]
        return 0.5 * sum(map(mul, r, r)), [sum(map(mul, col, r)) for col in at]

    x = lsq(list(range(n)), [0.0] * n, rcond=-1) if x0 is None else list(x0)
    on_bound = [0] * n
    if bounded is None:
        if all(lo[j] <= x[j] <= hi[j] for j in range(n)):
            return list(x)
        for j in range(n):
            if x[j] <= lo[j]:
                x[j], on_bound[j] = lo[j], -1
            elif x[j] >= hi[j]:
                x[j], on_bound[j] = hi[j], 1
    else:
        for j, upper in bounded:
            x[j], on_bound[j] = (hi[j], 1) if upper else (lo[j], -1)
    free = [j for j in range(n) if on_bound[j] == 0]
    if not free:
        cost, grad = cost_grad(x)
    iteration = 0
    while free:          # initialisation: the free variables' LS solution made feasible
        iteration += 1
        z = lsq(free, [0.0 if on_bound[j] == 0 else x[j] for j in range(n)])
        keep = []
        for zi, j in zip(z, free):
            if zi < lo[j]:
                x[j], on_bound[j] = lo[j], -1
            elif zi > hi[j]:
                x[j], on_bound[j] = hi[j], 1
            else:
                x[j] = zi
                keep.append(j)
        cost, grad = cost_grad(x)
        if len(keep) == len(free):
            break
        free = keep

    def optimality(g):
        return max(abs(g[j]) if on_bound[j] == 0 else g[j] * on_bound[j] for j in range(n))

    opt = optimality(grad)
    for _ in range(iteration, n + iteration):
        if opt < tol:
            break
        signed = [g * b for g, b in zip(grad, on_bound)]
        on_bound[max(range(n), key=signed.__getitem__)] = 0     # first maximum, as np.argmax
        while True:
            free = [j for j in range(n) if on_bound[j] == 0]
            z = lsq(free, [0.0 if on_bound[j] == 0 else x[j] for j in range(n)])
            low_v = [i for i, j in enumerate(free) if z[i] < lo[j]]
            high_v = [i for i, j in enumerate(free) if z[i] > hi[j]]
            if not low_v and not high_v:
                for zi, j in zip(z, free):
                    x[j] = zi
                break
            x_free = [x[j] for j in free]
            alphas = ([(lo[free[i]] - x_free[i]) / (z[i] - x_free[i]) for i in low_v]
                      + [(hi[free[i]] - x_free[i]) / (z[i] - x_free[i]) for i in high_v])
            best = min(range(len(alphas)), key=alphas.__getitem__)
            alpha = alphas[best]
            for i, j in enumerate(free):
                x[j] = x_free[i] * (1 - alpha) + alpha * z[i]
            on_bound[free[(low_v + high_v)[best]]] = -1 if best < len(low_v) else 1
        cost_new, grad = cost_grad(x)
        stop = cost - cost_new < tol * cost
        cost = cost_new
        opt = optimality(grad)
        if stop:
            break
    if bounded is not None and not opt < tol:
        return None
    return x
