"""Exact tension allocation when the cable Jacobian has a 2-D nullspace (paper 002, Eqs. 3-5).

With T = T_p + N a (N (m, 2) orthonormal, a in R^2), the bounds t_min <= T <= t_max cut a
bounded convex polygon out of the a-plane (2m half-planes). Then

- min ||T||^2 = ||T_p + N a||^2 is a 2-D QP: its optimum is the unconstrained minimiser
  a_u = -N^T T_p when that is inside, else the projection of a_u onto one edge's line, or a
  vertex; the nearest admissible candidate among those is the optimum;
- min 1^T T is a 2-D LP: its optimum is at a vertex (the polygon is bounded).

The LP is solved by enumerating every vertex candidate at once with numpy (the 4 C(m, 2)
pairwise line intersections, each checked against all bounds). The QP, when a_u is outside,
walks only the lines of the bounds a_u violates (one of them is active at the optimum) and
clamps a_u's projection to each line's admissible segment, in plain floats: a few microseconds
for m = 6; `min_norm_2d_enumerated` (all edge projections and vertices, numpy) is its
cross-check. A general QP/LP solver (OSQP, HiGHS) spends more time in its set-up and
iterations than either, which is why they are written here; it stays the cross-check in the
tests.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Optional

import numpy as np

__all__ = ['feasible_tol', 'min_norm_2d', 'min_norm_2d_enumerated', 'min_sum_2d',
           'vertices_2d']

_PARALLEL = 1e-12      # |det| of two line normals (unit-bounded rows of N) below this: parallel
_REL_TOL = 1e-10       # bound tolerance relative to max(1 N, |t_max|)


def feasible_tol(t_max: np.ndarray) -> float:
    """Bound tolerance [N] used to accept a candidate (relative to the largest bound)."""
    return _REL_TOL * max(1.0, float(np.max(np.abs(t_max))))


@lru_cache(maxsize=8)
def _pairs(m: int):
    """Index arrays over the 4 C(m, 2) intersections of bound lines of two different cables:
    cable rows (ri, rj) and, into concatenate([lo, hi]), the bound of each line (li, lj)."""
    i, j = np.triu_indices(m, 1)
    ri, rj = np.repeat(i, 4), np.repeat(j, 4)
    li = ri + m * np.tile([0, 0, 1, 1], i.size)
    lj = rj + m * np.tile([0, 1, 0, 1], i.size)
    return ri, rj, li, lj


def vertices_2d(t_p: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray,
                t_max: np.ndarray, tol: float) -> np.ndarray:
    """Tensions (K, m) [N] at the admissible vertices of the polygon; K = 0 when it is empty."""
    tensions, ok = _vertex_candidates(t_p, null_basis, t_min, t_max, tol)
    return tensions[:, ok].T


def _vertex_params(t_p, null_basis, t_min, t_max):
    """Parameters a (2, 4P) of all pairwise intersections of bound lines of two cables
    (Cramer's rule) and which are regular (the two lines are not parallel)."""
    ri, rj, li, lj = _pairs(t_p.shape[0])
    ni, nj = null_basis[ri], null_basis[rj]                            # (4P, 2)
    det = ni[:, 0] * nj[:, 1] - ni[:, 1] * nj[:, 0]
    regular = np.abs(det) > _PARALLEL
    bounds = np.concatenate([t_min - t_p, t_max - t_p])
    bi, bj = bounds[li], bounds[lj]
    inv_det = 1.0 / np.where(regular, det, 1.0)
    a = np.empty((2, ri.size))
    a[0] = (bi * nj[:, 1] - bj * ni[:, 1]) * inv_det
    a[1] = (bj * ni[:, 0] - bi * nj[:, 0]) * inv_det
    return a, regular


def _vertex_candidates(t_p, null_basis, t_min, t_max, tol):
    """All pairwise intersections of the 2m bound lines: tensions (m, 4P) and admissibility."""
    a, regular = _vertex_params(t_p, null_basis, t_min, t_max)
    tensions = t_p[:, None] + null_basis @ a
    return tensions, regular & _inside(tensions, t_min, t_max, tol)


def _inside(tensions: np.ndarray, t_min: np.ndarray, t_max: np.ndarray, tol: float) -> np.ndarray:
    """Columns of tensions (m, K) within the bounds up to tol."""
    return ((tensions >= t_min[:, None] - tol) & (tensions <= t_max[:, None] + tol)).all(axis=0)


def min_norm_2d(t_p: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray, t_max: np.ndarray,
                tol: float) -> Optional[np.ndarray]:
    """argmin ||T||^2 over T = t_p + N a within the bounds, N (m, 2) orthonormal; None if empty."""
    a_u = -(null_basis.T @ t_p)
    t_u = t_p + null_basis @ a_u
    if (t_u >= t_min - tol).all() and (t_u <= t_max + tol).all():
        return t_u
    return _nearest_on_violated_lines(t_u, null_basis, t_min, t_max, tol)


def min_norm_2d_enumerated(t_p: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray,
                           t_max: np.ndarray, tol: float) -> Optional[np.ndarray]:
    """`min_norm_2d` by enumerating every edge projection and vertex at once (numpy); the
    cross-check of the violated-lines walk."""
    a_u = -(null_basis.T @ t_p)
    t_u = t_p + null_basis @ a_u
    if (t_u >= t_min - tol).all() and (t_u <= t_max + tol).all():
        return t_u
    m = t_p.shape[0]
    # ||T||^2 = ||t_u||^2 + ||a - a_u||^2. Edge candidates: a_u projected onto the 2m lines
    # N_i a = bound_i - t_p,i; vertex candidates: the pairwise intersections
    norm2 = np.einsum('ij,ij->i', null_basis, null_basis)
    inv_norm2 = 1.0 / np.where(norm2 > _PARALLEL, norm2, np.inf)
    cand = np.empty((2, 2 * m + 4 * (m * (m - 1) // 2)))
    step = np.concatenate([(t_min - t_u) * inv_norm2, (t_max - t_u) * inv_norm2])
    cand[:, :2 * m] = a_u[:, None] + np.tile(null_basis.T, 2) * step
    cand[:, 2 * m:], regular = _vertex_params(t_p, null_basis, t_min, t_max)
    tensions = t_p[:, None] + null_basis @ cand
    ok = _inside(tensions, t_min, t_max, tol)
    ok[2 * m:] &= regular
    if not ok.any():
        return None
    d = cand - a_u[:, None]
    cost = np.where(ok, d[0] * d[0] + d[1] * d[1], np.inf)
    return tensions[:, int(np.argmin(cost))]


def _nearest_on_violated_lines(t_u: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray,
                               t_max: np.ndarray, tol: float) -> Optional[np.ndarray]:
    """The min-norm optimum when t_u is outside: the nearest point to a_u on the admissible
    segment of the line of each bound t_u violates; None when no such segment exists (empty).

    Exact: at the optimum some active bound is violated by t_u (a_u - a* is a non-negative
    combination of the active bounds' outward normals and has positive length), and the nearest
    point of that bound's admissible segment is then the optimum. Plain floats: for 6 cables a
    few microseconds, against the full enumeration's few dozen numpy calls.
    """
    n0, n1 = null_basis[:, 0].tolist(), null_basis[:, 1].tolist()
    tu, lo, hi = t_u.tolist(), t_min.tolist(), t_max.tolist()
    m = len(tu)
    best, best_cost = None, float('inf')
    for i in range(m):
        if tu[i] < lo[i] - tol:
            bound = lo[i]
        elif tu[i] > hi[i] + tol:
            bound = hi[i]
        else:
            continue
        a0, a1 = n0[i], n1[i]
        norm2 = a0 * a0 + a1 * a1
        if norm2 <= _PARALLEL:
            continue
        step = (bound - tu[i]) / norm2
        d0, d1 = a0 * step, a1 * step        # a_u to its projection on line i, in a
        # along line i: T(s) = T_p + s D, D = N (-a1, a0); admissible s in [s_lo, s_hi],
        # exact (the vertices) and widened by tol (whether the segment exists)
        s_lo = w_lo = -float('inf')
        s_hi = w_hi = float('inf')
        t_p, slope = [], []
        for j in range(m):
            tj = tu[j] + n0[j] * d0 + n1[j] * d1
            dj = a0 * n1[j] - a1 * n0[j]
            t_p.append(tj)
            slope.append(dj)
            if j == i:
                continue
            if abs(dj) <= _PARALLEL:
                if not lo[j] - tol <= tj <= hi[j] + tol:
                    w_lo, w_hi = 1.0, 0.0
                    break
                continue
            inv = 1.0 / dj
            first, second = (lo[j] - tj) * inv, (hi[j] - tj) * inv
            widen = abs(tol * inv)
            if dj < 0.0:
                first, second = second, first
            s_lo, s_hi = max(s_lo, first), min(s_hi, second)
            w_lo, w_hi = max(w_lo, first - widen), min(w_hi, second + widen)
        if w_lo > w_hi:
            continue
        if s_lo > s_hi:
            s_lo, s_hi = w_lo, w_hi
        s_opt = min(max(0.0, s_lo), s_hi)
        cost = d0 * d0 + d1 * d1 + s_opt * s_opt * norm2
        if cost < best_cost:
            best_cost = cost
            best = [tj + s_opt * dj for tj, dj in zip(t_p, slope)]
    return None if best is None else np.array(best)


def min_sum_2d(t_p: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray, t_max: np.ndarray,
               tol: float) -> Optional[np.ndarray]:
    """argmin 1^T T over T = t_p + N a within the bounds (an optimal vertex); None if empty."""
    vert, ok = _vertex_candidates(t_p, null_basis, t_min, t_max, tol)
    cand = vert[:, ok]
    if cand.shape[1] == 0:
        return None
    return cand[:, np.argmin(cand.sum(axis=0))]
