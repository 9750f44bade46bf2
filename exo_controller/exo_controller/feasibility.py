"""Cable-tension feasibility of a motion state and its margin (paper 002, Sec. III-A).

A state (q, qdot, qddot) of a cable-driven arm is feasible when the joint torque of the inverse
dynamics, B = D(q) qddot + C(q, qdot) qdot + g(q) (paper 002, Eq. 1), can be produced by cable
tensions within their bounds:

    A T = B,   A = J(q)^T = robot.cable_jacobian(q)  (n, m),   t_min <= T <= t_max    # Eq. 2

The margin is how far inside the bounds the best tensions can stay, the value of the LP

    s* = max_{T, s} s   s.t.  A T = B,  T - t_min >= s,  t_max - T >= s                 [N]

so s* >= 0 exactly when the state is feasible, and s* < 0 says by how much the bounds would
have to widen. The LP is written in the nullspace form of Eqs. 3-4, T = T_bar + N(A) m with
T_bar = A^+ B, which leaves d + 1 = m - rank(A) + 1 unknowns (3 for cable4); it is solved
exactly by enumerating the vertices of that small polyhedron (the optimum of an LP over a
pointed polyhedron is at a vertex), batched over many states with numpy. Larger nullspaces
fall back to scipy's HiGHS.
"""
from __future__ import annotations

import itertools
from functools import lru_cache
from typing import Optional, Tuple

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import linprog

from .errors import ControllerInputError
from .safety import check_vector

__all__ = ['TensionFeasibility', 'MarginSolution', 'max_margin', 'max_margin_batch',
           'nullspace_split', 'nullspace_split_2d', 'svd_2d', 'Svd2D', 'check_bounds']

_RANK_RTOL = 1e-9        # singular values below this times the largest count as zero
_CONSISTENT_TOL = 1e-9   # [N m] largest residual of A T_bar = B that still counts as consistent
_VERTEX_LIMIT = 3        # nullspace dimensions up to this use vertex enumeration
_CHUNK = 256             # states per batch in vertex enumeration (memory bound)


def check_bounds(t_min, t_max, n_cables: int) -> Tuple[np.ndarray, np.ndarray]:
    """Per-cable tension bounds [N] as two (m,) arrays; scalars are broadcast.

    Raises ControllerInputError unless 0 <= t_min < t_max and both are finite.
    """
    lo = np.broadcast_to(np.asarray(t_min, dtype=float), (n_cables,)).copy()
    hi = np.broadcast_to(np.asarray(t_max, dtype=float), (n_cables,)).copy()
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ControllerInputError(f't_min={lo} and t_max={hi} must be finite')
    if np.any(lo < 0.0):
        raise ControllerInputError(f't_min={lo} must be >= 0 N (cables only pull)')
    if np.any(hi <= lo):
        raise ControllerInputError(f't_max={hi} must exceed t_min={lo} for every cable')
    return lo, hi


def nullspace_split(jacobian: np.ndarray, tau: np.ndarray):
    """Minimum-norm tensions and nullspace basis of A T = tau (paper 002, Eqs. 3-4).

    Returns (t_bar (m,), null_basis (m, d), residual_nm) with `null_basis` orthonormal and
    residual_nm = max |A t_bar - tau| (> 0 only when A is rank deficient and tau is outside its
    range).
    """
    u, sv, vt, info = lapack.dgesdd(jacobian, full_matrices=1)   # LAPACK directly: half the
    if info != 0:                                                 # time of np.linalg.svd
        u, sv, vt = np.linalg.svd(jacobian)
    rank = int(np.count_nonzero(sv > _RANK_RTOL * max(sv[0], 1e-300))) if sv.size else 0
    t_bar = vt[:rank].T @ ((u[:, :rank].T @ tau) / sv[:rank])
    residual = float(abs(jacobian @ t_bar - tau).max()) if tau.size else 0.0
    return t_bar, vt[rank:].T, residual


class Svd2D:
    """One LAPACK SVD A = U diag(S) V^T of a full-rank (n, n + 2) cable Jacobian, for the
    callers that need T_bar = A^+ tau of several torques on one A (`nullspace_split_2d`,
    `scale_lp.ScaleLP2D.solve`, the allocator's solves of one tick): `jacobian` the array it
    factorises (checked by identity), u, sv, vt as dgesdd returns them, norm = ||A||_2 (the
    largest singular value), head = vt[:n] in vt's Fortran layout (so that `ndarray.dot` makes
    the BLAS call that @ makes on the view), null_rows = vt[n:] (the nullspace basis) as
    lists."""

    __slots__ = ('jacobian', 'u', 'sv', 'vt', 'norm', 'head', 'null_rows')

    def __init__(self, jacobian: np.ndarray, u: np.ndarray, sv: np.ndarray, vt: np.ndarray,
                 norm: float) -> None:
        self.jacobian, self.u, self.sv, self.vt, self.norm = jacobian, u, sv, vt, norm
        n = sv.shape[0]
        self.head = np.asfortranarray(vt[:n])
        self.null_rows = vt[n:].tolist()


def svd_2d(jacobian: np.ndarray) -> Optional[Svd2D]:
    """The SVD of `nullspace_split_2d` alone (the same call and rank rule): None unless A is
    (n, n + 2), n >= 1, of full rank."""
    n, m = jacobian.shape
    if m != n + 2 or n == 0:
        return None
    u, sv, vt, info = lapack.dgesdd(jacobian, full_matrices=1)
    if info != 0:
        return None
    s = sv.tolist()
    if not s[-1] > _RANK_RTOL * max(s[0], 1e-300):
        return None
    return Svd2D(jacobian, u, sv, vt, s[0])


def nullspace_split_2d(jacobian: np.ndarray, tau: np.ndarray,
                       svd: Optional[Svd2D] = None) -> Optional[tuple]:
    """`nullspace_split` for a full-rank (n, n + 2) A as plain-float lists (t_bar, n0, n1), n0
    and n1 the two basis vectors, without the residual; None unless A has that shape and rank.

    One LAPACK SVD and the same rank rule; lists because the 2-D allocators use these few
    dozen numbers one by one, where every numpy call on them costs about 1 us. `svd`: that
    SVD of this `jacobian` from `svd_2d` (the same bits), reused instead of a new one.
    """
    if svd is None or svd.jacobian is not jacobian:
        svd = svd_2d(jacobian)
        if svd is None:
            return None
    n0, n1 = svd.null_rows
    return (tau.dot(svd.u) / svd.sv).dot(svd.head).tolist(), n0, n1


class MarginSolution:
    """Result of the margin LP for one state: margin s* [N] and the tensions achieving it."""

    __slots__ = ('margin_n', 'tensions_n', 'consistent')

    def __init__(self, margin_n: float, tensions_n: np.ndarray, consistent: bool) -> None:
        self.margin_n = margin_n
        self.tensions_n = tensions_n
        self.consistent = consistent

    @property
    def feasible(self) -> bool:
        return self.consistent and self.margin_n >= 0.0


@lru_cache(maxsize=8)
def _combos(n_rows: int, k: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(n_rows), k)), dtype=np.intp)


def _margin_lp_highs(t_bar, null_basis, lo, hi):
    m, d = null_basis.shape
    c = np.zeros(d + 1)
    c[-1] = -1.0
    a_ub = np.block([[-null_basis, np.ones((m, 1))], [null_basis, np.ones((m, 1))]])
    b_ub = np.concatenate([t_bar - lo, hi - t_bar])
    bounds = [(None, None)] * d + [(None, 0.5 * np.max(hi - lo))]
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method='highs')
    if res.status != 0:
        raise RuntimeError(f'HiGHS margin LP failed: {res.message}')
    y = res.x
    return float(y[-1]), t_bar + null_basis @ y[:-1]


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u x v over the last axis (np.cross is slow for many tiny vectors)."""
    out = np.empty(np.broadcast_shapes(u.shape, v.shape))
    out[..., 0] = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    out[..., 1] = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    out[..., 2] = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    return out


def _solve_3x3(g_sub: np.ndarray, h_sub: np.ndarray):
    """Cramer's rule for stacked 3x3 systems rows . y = h: (..., 3, 3), (..., 3) -> y, regular."""
    a, b, c = g_sub[..., 0, :], g_sub[..., 1, :], g_sub[..., 2, :]
    bc, ca, ab = _cross(b, c), _cross(c, a), _cross(a, b)
    det = np.sum(a * bc, axis=-1)
    num = h_sub[..., 0, None] * bc + h_sub[..., 1, None] * ca + h_sub[..., 2, None] * ab
    regular = np.abs(det) > 1e-12
    y = num / np.where(regular, det, 1.0)[..., None]
    return y, regular


def _vertex_margins(t_bar: np.ndarray, null_basis: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray):
    """Exact margin LP for K states sharing the nullspace dimension d: (K,) s*, (K, m) T.

    t_bar (K, m), null_basis (K, m, d). Vertices of {G y <= h}, y = (m, s), G = [[-N, 1], [N, 1]].
    """
    k_states, m, d = null_basis.shape
    ones = np.ones((k_states, m, 1))
    g = np.concatenate([np.concatenate([-null_basis, ones], axis=2),
                        np.concatenate([null_basis, ones], axis=2)], axis=1)   # (K, 2m, d+1)
    h = np.concatenate([t_bar - lo, hi - t_bar], axis=1)                      # (K, 2m)
    combos = _combos(2 * m, d + 1)                                            # (C, d+1)
    g_sub = g[:, combos]                                                      # (K, C, d+1, d+1)
    h_sub = h[:, combos]                                                      # (K, C, d+1)
    if d == 2:
        y, regular = _solve_3x3(g_sub, h_sub)
    else:
        regular = np.abs(np.linalg.det(g_sub)) > 1e-12
        safe = np.where(regular[..., None, None], g_sub, np.eye(d + 1))
        y = np.linalg.solve(safe, h_sub[..., None])[..., 0]                   # (K, C, d+1)
    slack = h[:, None, :] - np.einsum('krj,kcj->kcr', g, y)                   # (K, C, 2m)
    tol = 1e-9 * np.maximum(1.0, np.max(np.abs(h), axis=1))
    ok = regular & np.all(slack >= -tol[:, None, None], axis=2)
    s = np.where(ok, y[..., -1], -np.inf)
    best = np.argmax(s, axis=1)
    idx = np.arange(k_states)
    margin = s[idx, best]
    y_best = y[idx, best]
    tensions = t_bar + np.einsum('kmd,kd->km', null_basis, y_best[:, :-1])
    return margin, tensions


def max_margin_batch(jacobians, taus, t_min, t_max) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Margin LP for K states at once.

    jacobians (K, n, m), taus (K, n) [N m], bounds scalars or (m,) [N]. Returns
    (margins_n (K,), tensions_n (K, m), consistent (K,) bool); a state whose torque is outside
    the range of a rank-deficient A gets margin -inf and its minimum-norm tensions clipped to
    the bounds.
    """
    jac = np.asarray(jacobians, dtype=float)
    tau = np.asarray(taus, dtype=float)
    if jac.ndim != 3 or tau.shape != jac.shape[:2]:
        raise ControllerInputError(f'{jac.shape=} must be (K, n, m) and {tau.shape=} (K, n)')
    if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(tau))):
        raise ControllerInputError('jacobians and taus must be finite')
    lo, hi = check_bounds(t_min, t_max, jac.shape[2])
    return _margins(jac, tau, lo, hi)


def _margins(jac: np.ndarray, tau: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """max_margin_batch on validated input."""
    k_states, n, m = jac.shape
    margins = np.full(k_states, -np.inf)
    tensions = np.empty((k_states, m))
    consistent = np.zeros(k_states, dtype=bool)
    u, sv, vt = np.linalg.svd(jac)                          # (K, n, n), (K, r), (K, m, m)
    r = min(n, m)
    full = sv[:, -1] > _RANK_RTOL * np.maximum(sv[:, 0], 1e-300) if r else np.ones(k_states, bool)
    full &= (n <= m)
    regular = np.flatnonzero(full)
    if regular.size:
        coef = np.einsum('kji,kj->ki', u[regular], tau[regular]) / sv[regular]
        t_bar = np.einsum('kij,ki->kj', vt[regular, :n], coef)
        null_basis = np.transpose(vt[regular, n:], (0, 2, 1))          # (K', m, m-n)
        consistent[regular] = True
        d = m - n
        if d == 0:
            tensions[regular] = t_bar
            margins[regular] = np.min(np.minimum(t_bar - lo, hi - t_bar), axis=1)
        elif d <= _VERTEX_LIMIT:
            for start in range(0, regular.size, _CHUNK):
                sl = slice(start, start + _CHUNK)
                ks = regular[sl]
                margins[ks], tensions[ks] = _vertex_margins(t_bar[sl], null_basis[sl], lo, hi)
        else:
            for j, k in enumerate(regular):
                margins[k], tensions[k] = _margin_lp_highs(t_bar[j], null_basis[j], lo, hi)
    for k in np.flatnonzero(~full):      # singular configurations: the general path
        t_bar, null_basis, residual = nullspace_split(jac[k], tau[k])
        if residual > _CONSISTENT_TOL * max(1.0, float(np.max(np.abs(tau[k]), initial=0.0))):
            tensions[k] = np.clip(t_bar, lo, hi)
            continue
        consistent[k] = True
        if null_basis.shape[1] <= _VERTEX_LIMIT and null_basis.shape[1] > 0:
            mg, tn = _vertex_margins(t_bar[None], null_basis[None], lo, hi)
            margins[k], tensions[k] = mg[0], tn[0]
        elif null_basis.shape[1] == 0:
            tensions[k] = t_bar
            margins[k] = float(np.min(np.minimum(t_bar - lo, hi - t_bar)))
        else:
            margins[k], tensions[k] = _margin_lp_highs(t_bar, null_basis, lo, hi)
    lost = consistent & ~np.isfinite(margins)
    for k in np.flatnonzero(lost):       # no vertex passed the tolerance check: ask HiGHS
        t_bar, null_basis, _ = nullspace_split(jac[k], tau[k])
        margins[k], tensions[k] = _margin_lp_highs(t_bar, null_basis, lo, hi)
    return margins, tensions, consistent


def max_margin(jacobian, tau, t_min, t_max) -> MarginSolution:
    """Margin LP for one state: A = jacobian (n, m), tau (n,) [N m] -> MarginSolution."""
    jac = np.asarray(jacobian, dtype=float)
    tau_arr = np.asarray(tau, dtype=float)
    if jac.ndim != 2 or tau_arr.shape != (jac.shape[0],):
        raise ControllerInputError(f'{jac.shape=} must be (n, m) and {tau_arr.shape=} (n,)')
    if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(tau_arr))):
        raise ControllerInputError('jacobian and tau must be finite')
    lo, hi = check_bounds(t_min, t_max, jac.shape[1])
    margins, tensions, consistent = _margins(jac[None], tau_arr[None], lo, hi)
    return MarginSolution(float(margins[0]), tensions[0], bool(consistent[0]))


class TensionFeasibility:
    """Callable feasibility test of a motion state for a cable-driven robot.

    `TensionFeasibility(robot)(q, qd, qdd) -> (feasible, margin_n)`: the inverse-dynamics torque
    of the state can be made by tensions in [t_min, t_max] (defaults: the robot's bounds), and
    the margin s* [N] of the LP above (negative when infeasible, -inf when the torque is outside
    the range of a singular cable Jacobian). This is the check of paper 002, Sec. III-C, used at
    every sample of the polynomial planner.
    """

    def __init__(self, robot, t_min=None, t_max=None) -> None:
        if not getattr(robot, 'is_cable_driven', False):
            name = getattr(robot, 'name', robot)
            raise ControllerInputError(f'robot {name!r} is not cable driven')
        self.robot = robot
        m = len(robot.cable_names)
        self.t_min, self.t_max = check_bounds(
            robot.tension_min if t_min is None else t_min,
            robot.tension_max if t_max is None else t_max, m)

    def solve(self, q, qd, qdd) -> MarginSolution:
        """The margin LP's solution for the state (q [rad], qd [rad/s], qdd [rad/s^2])."""
        q = check_vector(q, self.robot.nq, 'q')
        qd = check_vector(qd, self.robot.nq, 'qd')
        qdd = check_vector(qdd, self.robot.nq, 'qdd')
        tau = self.robot.inverse_dynamics(q, qd, qdd)
        return max_margin(self.robot.cable_jacobian(q), tau, self.t_min, self.t_max)

    def __call__(self, q, qd, qdd) -> Tuple[bool, float]:
        sol = self.solve(q, qd, qdd)
        return sol.feasible, sol.margin_n

    def batch(self, qs, qds, qdds) -> Tuple[np.ndarray, np.ndarray]:
        """Many states at once, (K, n) each -> (feasible (K,) bool, margins_n (K,)).

        Same verdicts and margins as K calls, about 5x faster per state (one vectorised LP
        solve), e.g. for the 200 samples of a planned trajectory.
        """
        arrays = []
        for name, value in (('qs', qs), ('qds', qds), ('qdds', qdds)):
            arr = np.asarray(value, dtype=float)
            if arr.ndim != 2 or arr.shape[1] != self.robot.nq:
                raise ControllerInputError(f'{name}.shape={arr.shape} but (K, {self.robot.nq}) '
                                           'is required')
            if not np.all(np.isfinite(arr)):
                raise ControllerInputError(f'{name} is not finite')
            arrays.append(arr)
        q, qd, qdd = arrays
        if not (q.shape == qd.shape == qdd.shape):
            raise ControllerInputError(f'{q.shape=}, {qd.shape=} and {qdd.shape=} must match')
        jac = np.array([self.robot.cable_jacobian(x) for x in q]).reshape(
            len(q), self.robot.nq, self.t_min.size)
        tau = np.array([self.robot.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd)])
        margins, _, consistent = _margins(jac, tau.reshape(len(q), self.robot.nq),
                                          self.t_min, self.t_max)
        return consistent & (margins >= 0.0), margins
