"""Cable-tension allocation for a cable-driven arm (paper 002, Secs. III-A and IV-B).

Given the cable Jacobian A = J(q)^T (n, m) of `robot.cable_jacobian(q)` and a demanded joint
torque tau (n,) [N m], find tensions T (m,) [N] with

    A T = tau,   t_min <= T <= t_max                                      # paper 002, Eq. 2

(t_min > 0 keeps every cable taut). Three ways to pick one T of the 2-parameter family
T = T_bar + N(A) m (Eqs. 3-4):

- `min_norm`: min ||T||^2, a QP solved by OSQP. The solver is set up once per allocator (the
  sparsity of [A; I] is fixed) and every call only `update`s A, tau and the bounds, warm-started
  from the previous solution; polishing makes the active set exact.
- `min_sum`: the nullspace LP of Eq. 5, min c^T m over t_min <= T_bar + N m <= t_max, by HiGHS.
  The paper's objective sum(m_i) depends on the arbitrary basis N(A); we use c = N^T 1, so the
  objective is the total tension 1^T T (basis independent; the same LP up to the constant
  1^T T_bar).
- `safety`: Eq. 13, min max(R_fs, R_taus, R_fe, R_taue) with R = |reaction| / critical value
  (shoulder force 100 N, shoulder moment 4 N m, elbow force 20 N, elbow moment 1 N m; paper 002
  Sec. V). The reactions are affine in T (see `reaction.ReactionMap`), so Eq. 13 is the convex
  second-order-cone program min t s.t. ||w_k(T)|| <= c_k t. We solve it exactly up to a
  certified gap by Kelley's cutting planes: each HiGHS LP over (m, t) gives a lower bound, the
  true max index at its solution an upper bound, and supporting planes of the violated cones
  are added until upper - lower <= `safety_gap` (relative); the gap reached is in `status`.

When no admissible T exists (or the torque is outside the range of a singular A), the result is
the nearest admissible T, min ||A T - tau||_2 over the box (bounded-variable least squares), with
`feasible=False` and its residual. Tensions are always finite and inside [t_min, t_max].
"""
from __future__ import annotations

import enum
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.optimize import linprog, lsq_linear

from .errors import ControllerInputError
from .feasibility import check_bounds, nullspace_split

__all__ = ['AllocationMethod', 'AllocationResult', 'TensionSolver', 'TensionAllocator']

_OSQP_SETTINGS = dict(verbose=False, polishing=True, eps_abs=1e-4, eps_rel=1e-4,
                      max_iter=4000, warm_starting=True, polish_refine_iter=5)
_OSQP_TIGHT = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=50000)


class AllocationMethod(str, enum.Enum):
    """How the allocator picks one tension vector among the admissible ones."""

    MIN_NORM = 'min_norm'
    MIN_SUM = 'min_sum'
    SAFETY = 'safety'


@dataclass(frozen=True)
class AllocationResult:
    """One allocation.

    tensions_n (m,) [N], always finite and within [t_min, t_max]; feasible: A T = tau holds to
    `residual_tol_nm`; residual_nm = max |A T - tau| [N m]; margin_n = min distance of T to its
    bounds [N]; method; solve_time_s (wall time of the call); status (solver detail, e.g.
    'osqp solved', 'infeasible: bvls', 'safety gap=3e-07').
    """

    tensions_n: np.ndarray
    feasible: bool
    residual_nm: float
    margin_n: float
    method: str
    solve_time_s: float
    status: str


class TensionSolver:
    """Robot-independent allocator for a fixed number of joints n and cables m.

    `solve(jacobian (n, m), tau (n,), reaction=None) -> AllocationResult`. The `safety` method
    needs `reaction`, an object with `offset` (k, 3), `gain` (k, 3, m) and `critical` (k,)
    describing the reaction vectors w_k(T) = offset_k + gain_k T (`reaction.ReactionMap`).
    """

    def __init__(self, n_joints: int, n_cables: int, t_min, t_max,
                 method: str | AllocationMethod = AllocationMethod.MIN_NORM, *,
                 residual_tol_nm: float = 1e-7, safety_gap: float = 1e-6,
                 safety_max_iter: int = 200) -> None:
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
        self.t_min, self.t_max = check_bounds(t_min, t_max, n_cables)
        self.residual_tol_nm = float(residual_tol_nm)
        self.safety_gap = float(safety_gap)
        self.safety_max_iter = int(safety_max_iter)
        self._setup_osqp()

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
    def solve(self, jacobian, tau, reaction=None) -> AllocationResult:
        """Tensions for `tau` [N m] through `jacobian` (n, m); see the module docstring."""
        start = time.perf_counter()
        jac, tau = self._check(jacobian, tau)
        if self.method is AllocationMethod.MIN_NORM:
            tensions, feasible, status = self._min_norm(jac, tau)
        elif self.method is AllocationMethod.MIN_SUM:
            tensions, feasible, status = self._min_sum(jac, tau)
        else:
            if reaction is None:
                raise ControllerInputError('method safety needs the reaction map of the state')
            tensions, feasible, status = self._safety(jac, tau, reaction)
        return self._result(jac, tau, tensions, feasible, status, start)

    def nearest(self, jacobian, tau) -> AllocationResult:
        """The admissible T closest to producing `tau` (bounded least squares), any method."""
        start = time.perf_counter()
        jac, tau = self._check(jacobian, tau)
        tensions, feasible, status = self._nearest(jac, tau)
        return self._result(jac, tau, tensions, feasible, status, start)

    # -- methods ---------------------------------------------------------------------------
    def _min_norm(self, jac, tau):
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
        # paper 002, Eq. 5 with objective weights N^T 1 (total tension)
        res = linprog(null_basis.sum(axis=0),
                      A_ub=np.vstack([null_basis, -null_basis]),
                      b_ub=np.concatenate([self.t_max - t_bar, t_bar - self.t_min]),
                      bounds=[(None, None)] * null_basis.shape[1], method='highs')
        if res.status != 0:
            return self._nearest(jac, tau)
        return t_bar + null_basis @ res.x, True, 'highs optimal'

    def _safety(self, jac, tau, reaction):
        offset = np.asarray(reaction.offset, dtype=float)
        gain = np.asarray(reaction.gain, dtype=float)
        critical = np.asarray(reaction.critical, dtype=float)
        k = offset.shape[0]
        if gain.shape != (k, offset.shape[1], self.n_cables) or critical.shape != (k,):
            raise ControllerInputError(f'reaction map {offset.shape=} {gain.shape=} '
                                       f'{critical.shape=} does not fit {self.n_cables} cables')
        t_bar, null_basis, residual = nullspace_split(jac, tau)
        if residual > self.residual_tol_nm:
            return self._nearest(jac, tau)
        start_t, feasible, _ = self._min_norm(jac, tau)
        if not feasible:
            return start_t, False, 'infeasible: bvls'
        d = null_basis.shape[1]
        if d == 0:
            return start_t, True, 'unique solution'
        # w_k(m) = (offset_k + gain_k T_bar) + (gain_k N) m, scaled by 1 / c_k
        base = (offset + gain @ t_bar) / critical[:, None]                 # (k, 3)
        slope = np.einsum('kij,jd->kid', gain, null_basis) / critical[:, None, None]   # (k,3,d)

        def indices(mv):
            return np.linalg.norm(base + slope @ mv, axis=1)

        cuts_a: list = []
        cuts_b: list = []

        def add_cuts(mv):
            w = base + slope @ mv
            for j in range(k):
                nrm = np.linalg.norm(w[j])
                if nrm > 1e-12:
                    g = w[j] / nrm                  # supporting plane: g . w_j(m) <= t
                    cuts_a.append(np.concatenate([g @ slope[j], [-1.0]]))
                    cuts_b.append(-(g @ base[j]))

        best_m = null_basis.T @ (start_t - t_bar)
        best_u = float(np.max(indices(best_m)))
        add_cuts(best_m)
        box_a = np.hstack([np.vstack([null_basis, -null_basis]), np.zeros((2 * self.n_cables, 1))])
        box_b = np.concatenate([self.t_max - t_bar, t_bar - self.t_min])
        c = np.zeros(d + 1)
        c[-1] = 1.0
        lower = 0.0
        for it in range(self.safety_max_iter):
            if best_u - lower <= self.safety_gap * max(best_u, 1e-9):
                break
            res = linprog(c, A_ub=np.vstack([box_a, np.array(cuts_a)]),
                          b_ub=np.concatenate([box_b, cuts_b]),
                          bounds=[(None, None)] * d + [(0.0, None)], method='highs')
            if res.status != 0:
                break
            lower = max(lower, float(res.fun))
            mv = res.x[:d]
            u_val = float(np.max(indices(mv)))
            if u_val < best_u:
                best_u, best_m = u_val, mv
            add_cuts(mv)
        gap = (best_u - lower) / max(best_u, 1e-9)
        return t_bar + null_basis @ best_m, True, f'safety max index={best_u:.6g} gap={gap:.1e}'

    def _nearest(self, jac, tau):
        res = lsq_linear(jac, tau, bounds=(self.t_min, self.t_max), method='bvls')
        x = np.clip(res.x, self.t_min, self.t_max)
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
        if not np.all(np.isfinite(jac)):
            raise ControllerInputError('jacobian is not finite')
        if not np.all(np.isfinite(tau_arr)):
            raise ControllerInputError(f'tau={tau_arr} is not finite')
        return jac, tau_arr

    def _result(self, jac, tau, tensions, feasible, status, start) -> AllocationResult:
        t = np.clip(np.asarray(tensions, dtype=float), self.t_min, self.t_max)
        if not np.all(np.isfinite(t)):      # defensive: never hand out NaN
            t, feasible, status = self.t_min.copy(), False, f'{status}; non-finite -> t_min'
        residual = float(np.max(np.abs(jac @ t - tau)))
        feasible = bool(feasible and residual <= self.residual_tol_nm)
        margin = float(np.min(np.minimum(t - self.t_min, self.t_max - t)))
        t.setflags(write=False)
        return AllocationResult(tensions_n=t, feasible=feasible, residual_nm=residual,
                                margin_n=margin, method=self.method.value,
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
        """Tensions [N] that make the joint torque `tau` [N m] at configuration q [rad]."""
        q = self._vector(q, 'q')
        tau = self._vector(tau, 'tau')
        jac = self.robot.cable_jacobian(q)
        reaction = None
        if self._reaction is not None:
            qd = np.zeros(self.robot.nq) if qd is None else self._vector(qd, 'qd')
            qdd = (self.robot.forward_dynamics(q, qd, tau) if qdd is None
                   else self._vector(qdd, 'qdd'))
            reaction = self._reaction.reaction_map(q, qd, qdd)
        return self.solver.solve(jac, tau, reaction)

    def hold(self, q) -> AllocationResult:
        """Tensions that hold the arm still at q against gravity (qd = qdd = 0)."""
        q = self._vector(q, 'q')
        zero = np.zeros(self.robot.nq)
        return self.allocate(q, self.robot.gravity_torque(q), zero, zero)

    def _vector(self, value, name: str) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (self.robot.nq,):
            raise ControllerInputError(f'{name}.shape={arr.shape} but robot.nq={self.robot.nq}')
        if not np.all(np.isfinite(arr)):
            raise ControllerInputError(f'{name}={arr} is not finite')
        return arr
