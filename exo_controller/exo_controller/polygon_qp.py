"""Exact tension allocation when the cable Jacobian has a 2-D nullspace (paper 002, Eqs. 3-5).

With T = T_p + N a (N (m, 2) orthonormal, a in R^2), the bounds t_min <= T <= t_max cut a
bounded convex polygon out of the a-plane (2m half-planes). Then

- min ||T||^2 = ||T_p + N a||^2 is a 2-D QP: its optimum is the unconstrained minimiser
  a_u = -N^T T_p when that is inside, else the projection of a_u onto one edge's line, or a
  vertex; the nearest admissible candidate among those is the optimum;
- min 1^T T is a 2-D LP: its optimum is at a vertex (the polygon is bounded).

The allocator's path is in plain floats on lists (`min_norm_2d_lists`, `min_sum_2d_lists`):
numpy costs about 1 us per call on these 6-vectors, more than the arithmetic. The QP, when a_u
is outside, walks only the lines of the bounds a_u violates (one of them is active at the
optimum) and clamps a_u's projection to each line's admissible segment; the LP walks the m
bound lines facing the objective (one of them is active at the optimum) and takes each
segment's downhill end; the allocator runs the LP as a dual simplex over cable pairs instead
(`min_sum_2d_simplex`, warm-started from the last optimal pair, the walk its fall-back for near
ties and degenerate vertices). A tie between distinct vertices hands the LP to `min_sum_2d`, the
numpy enumeration of every vertex candidate (the 4 C(m, 2) pairwise line intersections), whose
order then picks the vertex; `min_norm_2d_enumerated` (all edge projections and vertices) is
the QP's cross-check. A general QP/LP solver (OSQP, HiGHS) spends more time in its set-up and
iterations than either, which is why they are written here; it stays the cross-check in the
tests.

The dual QP's steps and the dual simplex's pivots run compiled (numba: `_dual_steps`,
`_simplex_steps`), for the allocator's p99 on random states (issue 15: < 100 us over 2000
random cable4 states; they took 7-13 us per state in plain floats, now 4-5 us with the list
conversions): one explicit signature each, cache=True, so built or loaded from numba's cache
at import and never inside a control cycle; nogil, no fastmath, the operations and order of
the plain-float versions before them, so the same bits (a square root's exponent is passed in
at run time, so it stays libm's pow as in CPython's float **, which LLVM would fold into sqrt
when constant). Their Python sources are their references in the tests (py_func). The walks
they hand over to stay in plain floats.
"""
from __future__ import annotations

from functools import lru_cache
from operator import mul
from typing import Optional, Sequence, Union

import numba
import numpy as np

from .compiled import f8_array, njit

__all__ = ['feasible_tol', 'min_norm_2d', 'min_norm_2d_enumerated', 'min_norm_2d_lists',
           'min_norm_2d_dual', 'min_sum_2d', 'min_sum_2d_lists', 'min_sum_2d_simplex',
           'vertices_2d']

_PARALLEL = 1e-12      # |det| of two line normals (unit-bounded rows of N) below this: parallel
_REL_TOL = 1e-10       # bound tolerance relative to max(1 N, |t_max|)
_TIE_REL = 1e-9        # min_sum: a vertex within this (relative) of the best total ties with it
_TIE_N = 1e-9          # [N] min_sum: candidates closer than this are the same vertex
_INF = float('inf')


_IN_MATRIX = numba.types.Array(numba.float64, 2, 'C', readonly=True)   # takes writable ones too
_IN_VECTOR = numba.types.Array(numba.float64, 1, 'C', readonly=True)
_JIT = dict(error_model='numpy')
_ROOT = 0.5            # a square root's exponent, a kernel argument: libm's pow, as CPython's **
# (cable, at its upper bound?) of the kernels' bound codes 2 cable + upper
_BOUNDS = tuple((code >> 1, bool(code & 1)) for code in range(256))


def _bounds(codes: np.ndarray, count: int) -> list:
    """The (cable, upper?) pairs of codes[:count]."""
    return [_BOUNDS[c] if c < 256 else (c >> 1, bool(c & 1)) for c in codes[:count].tolist()]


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
    t = min_norm_2d_lists(t_p.tolist(), null_basis[:, 0].tolist(), null_basis[:, 1].tolist(),
                          t_min.tolist(), t_max.tolist(), tol)
    return None if t is None else np.array(t)


def min_norm_2d_lists(t_p: list, n0: list, n1: list, t_min: list, t_max: list,
                      tol: float) -> Optional[list]:
    """`min_norm_2d` on plain-float lists (N = [n0 n1]), the allocator's form: no numpy call."""
    a0 = -sum(map(mul, n0, t_p))
    a1 = -sum(map(mul, n1, t_p))
    t_u = [t + x * a0 + y * a1 for t, x, y in zip(t_p, n0, n1)]
    for t, lo, hi in zip(t_u, t_min, t_max):
        if not lo - tol <= t <= hi + tol:
            return _nearest_on_violated_lines(t_u, n0, n1, t_min, t_max, tol)
    return t_u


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


def _nearest_on_violated_lines(tu: list, n0: list, n1: list, lo: list, hi: list,
                               tol: float) -> Optional[list]:
    """The min-norm optimum when t_u is outside: the nearest point to a_u on the admissible
    segment of the line of each bound t_u violates; None when no such segment exists (empty).

    Exact: at the optimum some active bound is violated by t_u (a_u - a* is a non-negative
    combination of the active bounds' outward normals and has positive length), and the nearest
    point of that bound's admissible segment is then the optimum. Plain floats: for 6 cables a
    few microseconds, against the full enumeration's few dozen numpy calls.
    """
    m = len(tu)
    best, best_cost = None, _INF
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
        seg = _segment(i, tu, d0, d1, n0, n1, lo, hi, tol)
        if seg is None:
            continue
        s_opt = min(max(0.0, seg[0]), seg[1])
        cost = d0 * d0 + d1 * d1 + s_opt * s_opt * norm2
        if cost < best_cost:
            best_cost, best = cost, (i, d0, d1, s_opt)
    return None if best is None else _on_line(best[0], tu, best[1], best[2], best[3], n0, n1)


def _segment(i: int, origin: list, d0: float, d1: float, n0: list, n1: list, lo: list,
             hi: list, tol: float) -> Optional[tuple]:
    """The admissible part of bound line i through a = (d0, d1): along it T(s) = T(a) + s N
    (-n1_i, n0_i), s in (s_lo, s_hi) (exact: the vertices; when that is empty but the bounds
    widened by tol are not, the widened interval); None when even that is empty."""
    a0, a1 = n0[i], n1[i]
    s_lo = w_lo = -_INF
    s_hi = w_hi = _INF
    for j in range(len(origin)):
        if j == i:
            continue
        tj = origin[j] + n0[j] * d0 + n1[j] * d1
        dj = a0 * n1[j] - a1 * n0[j]
        if -_PARALLEL <= dj <= _PARALLEL:
            if not lo[j] - tol <= tj <= hi[j] + tol:
                return None
            continue
        inv = 1.0 / dj
        if dj > 0.0:
            first, second, widen = (lo[j] - tj) * inv, (hi[j] - tj) * inv, tol * inv
        else:
            first, second, widen = (hi[j] - tj) * inv, (lo[j] - tj) * inv, -tol * inv
        if first > s_lo:
            s_lo = first
        if second < s_hi:
            s_hi = second
        if first - widen > w_lo:
            w_lo = first - widen
        if second + widen < w_hi:
            w_hi = second + widen
        if w_lo > w_hi:
            return None
    if s_lo > s_hi:
        return w_lo, w_hi
    return s_lo, s_hi


def _on_line(i: int, origin: list, d0: float, d1: float, s: float, n0: list, n1: list) -> list:
    """T at parameter s along bound line i through a = (d0, d1) (see `_segment`)."""
    a0, a1 = n0[i], n1[i]
    return [(t + x * d0 + y * d1) + s * (a0 * y - a1 * x) for t, x, y in zip(origin, n0, n1)]


def min_sum_2d(t_p: np.ndarray, null_basis: np.ndarray, t_min: np.ndarray, t_max: np.ndarray,
               tol: float) -> Optional[np.ndarray]:
    """argmin 1^T T over T = t_p + N a within the bounds (an optimal vertex); None if empty."""
    vert, ok = _vertex_candidates(t_p, null_basis, t_min, t_max, tol)
    cand = vert[:, ok]
    if cand.shape[1] == 0:
        return None
    return cand[:, np.argmin(cand.sum(axis=0))]


def min_sum_2d_lists(t_p: list, n0: list, n1: list, t_min: list, t_max: list,
                     tol: float) -> Union[list, str, None]:
    """`min_sum_2d` on plain-float lists (N = [n0 n1]): an optimal vertex, None if the polygon
    is empty, or 'tie' when two distinct vertices are optimal (the caller then runs
    `min_sum_2d`, whose enumeration order decides, so the same vertex is sent).

    Exact: with c = N^T 1, at an optimum c + sum lambda_k g_k = 0 over active bounds with
    outward normals g_k and lambda >= 0, so some active bound has g_k . c < 0. On each of those
    m lines (one bound per cable) the admissible segment's endpoint downhill in c is a
    candidate; the best candidate is the optimum. Plain floats, as `_nearest_on_violated_lines`.
    """
    m = len(t_p)
    c0, c1 = sum(n0), sum(n1)
    total = sum(t_p)
    flat = _PARALLEL * (abs(c0) + abs(c1))
    cands = []                                 # (1^T T, line, foot d0, d1, s)
    for i in range(m):
        a0, a1 = n0[i], n1[i]
        norm2 = a0 * a0 + a1 * a1
        if norm2 <= _PARALLEL:
            continue
        along = a0 * c1 - a1 * c0            # c . (-a1, a0): the objective's slope along line i
        toward = a0 * c0 + a1 * c1           # n_i . c: the upper bound faces c when negative
        bound = t_max[i] if toward < 0.0 else t_min[i]
        step = (bound - t_p[i]) / norm2
        p0, p1 = a0 * step, a1 * step        # the foot of the origin on line i, in a
        seg = _segment(i, t_p, p0, p1, n0, n1, t_min, t_max, tol)
        if seg is None:
            continue
        s_lo, s_hi = seg
        if s_lo == -_INF or s_hi == _INF:
            return 'tie'
        at_foot = total + c0 * p0 + c1 * p1
        if -flat <= along <= flat:                   # an edge level in c: both ends tie
            cands.append((at_foot + s_lo * along, i, p0, p1, s_lo))
            cands.append((at_foot + s_hi * along, i, p0, p1, s_hi))
        else:
            s = s_lo if along > 0.0 else s_hi
            cands.append((at_foot + s * along, i, p0, p1, s))
    if not cands:
        return None
    best = min(cands, key=lambda c: c[0])
    t_best = _on_line(best[1], t_p, best[2], best[3], best[4], n0, n1)
    gap = _TIE_REL * max(1.0, abs(best[0]))
    for cand in cands:
        if cand is not best and cand[0] - best[0] <= gap:
            t = _on_line(cand[1], t_p, cand[2], cand[3], cand[4], n0, n1)
            if max([abs(x - y) for x, y in zip(t, t_best)]) > _TIE_N:
                return 'tie'
    return t_best



_SIMPLEX_STEPS = 24    # dual simplex pivots before min_sum_2d_simplex hands over to the walk
_NO_TIE = 10.0         # the optimum's objective rise margin over the tie gap (rounding room)


def min_sum_2d_simplex(t_p: list, n0: list, n1: list, t_min: Sequence[float],
                       t_max: Sequence[float], tol: float, start: tuple = (0, 1),
                       certificate: Optional[list] = None, as_array: bool = False) -> tuple:
    """`min_sum_2d_lists` by a dual simplex over cable pairs, warm-started from the pair
    `start` (the last optimum's): (result as `min_sum_2d_lists`'s, the optimal pair or None);
    with `as_array`, a vertex found by the pivots comes as a float64 array, not a list.

    Every non-parallel pair (i, j) with c = N^T 1 = mu_i n_i + mu_j n_j is dual feasible once
    each cable sits on the bound its multiplier's sign picks (lower for mu > 0); a pivot brings
    in the most violated bound and drops the basis cable the dual ratio test names, so the
    total tension of the vertex rises to the optimum in a few pivots (none along a motion,
    where the optimal pair rarely changes), against `min_sum_2d_lists`' m segment walks.
    Empty polygon: no dropping candidate (dual unbounded). The vertex is accepted only when
    its multipliers rule out a tie of the walk's rule (every other vertex at least _TIE_N
    away costs more than its tie gap, by a margin: along the polygon the total rises
    monotonically away from the optimum, so the two edges at it decide); near ties, vertices
    with a third bound close by (short edges), parallel pairs and the
    step limit run `min_sum_2d_lists` itself, so its answer, tie reports included, stands.
    On an empty polygon a list `certificate` receives the proving bounds as
    `min_norm_2d_dual`'s. t_min and t_max: lists or float64 arrays. The pivots run compiled
    (`_simplex_steps`).
    """
    out = np.empty(len(t_p))
    codes = np.empty(3, dtype=np.int64)
    lo, hi = f8_array(t_min), f8_array(t_max)
    found = _simplex_steps(np.array((t_p, n0, n1)), lo, hi, float(tol), start[0], start[1],
                           _ROOT, out, codes)
    if found == 0:
        i, j = codes[:2].tolist()
        return (out if as_array else out.tolist()), (i, j)
    if found > 0:
        if certificate is not None:
            certificate[:] = _bounds(codes, found)
        return None, None
    return min_sum_2d_lists(t_p, n0, n1, lo.tolist(), hi.tolist(), tol), None


@njit(numba.int64(_IN_MATRIX, _IN_VECTOR, _IN_VECTOR, numba.float64, numba.int64,
                        numba.int64, numba.float64, numba.float64[::1], numba.int64[::1]),
            **_JIT)
def _simplex_steps(split, t_min, t_max, tol, i, j, root, out, codes):
    """`min_sum_2d_simplex`'s pivots on split = (t_p, n0, n1) (3, m) from the pair (i, j), in
    the operations and order of its plain-float version before (the same bits; root: _ROOT):
    0 with the vertex in out (m,) and its pair in codes[:2]; 3 for an empty polygon, the
    proving bounds in codes as 2 cable + (1 for the upper bound); -1 for the walk."""
    m = split.shape[1]
    t_p, n0, n1 = split[0], split[1], split[2]
    c0 = 0.0
    for k in range(m):
        c0 += n0[k]
    c1 = 0.0
    for k in range(m):
        c1 += n1[k]
    for _ in range(_SIMPLEX_STEPS):
        ai0, ai1, aj0, aj1 = n0[i], n1[i], n0[j], n1[j]
        det = ai0 * aj1 - ai1 * aj0
        if -_PARALLEL <= det <= _PARALLEL:
            break
        inv = 1.0 / det
        mu_i = (c0 * aj1 - c1 * aj0) * inv
        mu_j = (ai0 * c1 - ai1 * c0) * inv
        if mu_i == 0.0 or mu_j == 0.0:
            break
        h_i = (t_min[i] if mu_i > 0.0 else t_max[i]) - t_p[i]
        h_j = (t_min[j] if mu_j > 0.0 else t_max[j]) - t_p[j]
        a0 = (h_i * aj1 - h_j * ai1) * inv
        a1 = (ai0 * h_j - aj0 * h_i) * inv
        # the bound T violates most by more than tol, on T as it is computed
        worst, r, r_sign = tol, -1, 0.0
        for k in range(m):
            tk = t_p[k] + n0[k] * a0 + n1[k] * a1
            if tk < t_min[k] - worst:
                worst, r, r_sign = t_min[k] - tk, k, -1.0
            elif tk > t_max[k] + worst:
                worst, r, r_sign = tk - t_max[k], k, 1.0
        if r < 0:
            for k in range(m):
                out[k] = t_p[k] + n0[k] * a0 + n1[k] * a1
            # rise of the total along line i (away from j) per metre of T, times a lower
            # bound on the length of the edge (no other bound within its slack: |n_k| <= 1)
            slack = _INF
            first = True
            for k in range(m):
                if k != i and k != j:
                    below, above = out[k] - t_min[k], t_max[k] - out[k]
                    near = above if above < below else below
                    if first or near < slack:
                        slack = near
                    first = False
            total = 0.0
            for k in range(m):
                total += out[k]
            size = abs(total)
            gap = _NO_TIE * _TIE_REL * (size if size > 1.0 else 1.0)
            width_j, width_i = t_max[j] - t_min[j], t_max[i] - t_min[i]
            rise_i = abs(mu_j * det) * (width_j if width_j < slack else slack)
            rise_j = abs(mu_i * det) * (width_i if width_i < slack else slack)
            if not (rise_i > gap * (ai0 * ai0 + ai1 * ai1) ** root
                    and rise_j > gap * (aj0 * aj0 + aj1 * aj1) ** root):
                break
            out[i] = t_min[i] if mu_i > 0.0 else t_max[i]
            out[j] = t_min[j] if mu_j > 0.0 else t_max[j]
            codes[0], codes[1] = i, j
            return 0
        # the entering bound's outward normal g_r = r_sign n_r = alpha_i g_i + alpha_j g_j with
        # g_i = -sign(mu_i) n_i; multipliers lambda = |mu| fall as t alpha, the first to 0 leaves
        # g_r parallel to one basis normal (|cross| <= _PARALLEL, as the det test): the other's
        # coefficient is 0, not rounding of either sign (on cable4 the two elbow cables' rows
        # of N are parallel, and a polygon emptied by their bounds alone must show as such)
        g0, g1 = r_sign * n0[r], r_sign * n1[r]
        cross_j, cross_i = g0 * aj1 - g1 * aj0, ai0 * g1 - ai1 * g0
        alpha_i = (0.0 if -_PARALLEL <= cross_j <= _PARALLEL
                   else -cross_j * inv * (1.0 if mu_i > 0.0 else -1.0))
        alpha_j = (0.0 if -_PARALLEL <= cross_i <= _PARALLEL
                   else -cross_i * inv * (1.0 if mu_j > 0.0 else -1.0))
        ratio_i = abs(mu_i) / alpha_i if alpha_i > 0.0 else _INF
        ratio_j = abs(mu_j) / alpha_j if alpha_j > 0.0 else _INF
        if ratio_i == _INF and ratio_j == _INF:
            codes[0] = 2 * i + (1 if mu_i < 0.0 else 0)
            codes[1] = 2 * j + (1 if mu_j < 0.0 else 0)
            codes[2] = 2 * r + (1 if r_sign > 0.0 else 0)
            return 3
        if ratio_i <= ratio_j:
            i = r
        else:
            j = r
    return -1


_DUAL_STEPS = 24       # Goldfarb-Idnani steps before min_norm_2d_dual hands over to the walk


def min_norm_2d_dual(t_p: list, n0: list, n1: list, t_min: Sequence[float],
                     t_max: Sequence[float], tol: float, certificate: Optional[list] = None,
                     last: Optional[list] = None) -> Optional[list]:
    """`min_norm_2d_lists` by the dual active-set method of Goldfarb and Idnani (Math. Prog.
    27, 1983) in the plane: from the unconstrained minimum t_u, add the most violated bound,
    step in the primal and the multipliers, drop a bound whose multiplier reaches 0; at most two
    bounds are active. An empty polygon shows as a violated bound no step can reach (the
    multipliers unbounded), usually after two or three steps, where the walk of
    `_nearest_on_violated_lines` tries every violated line first. Degenerate steps past
    _DUAL_STEPS run the walk itself. On an empty polygon a list `certificate` receives the
    bounds that prove it, (cable, upper bound?) pairs: the active ones and the unreachable one.
    t_min and t_max: lists or float64 arrays. The steps run compiled (`_dual_steps`).

    `last`: a one-element list the caller keeps, True when its previous answer was t_u (no
    bound active): then t_u is tested first in plain floats (the first step's operations),
    which costs less than the compiled call where it holds, as along a motion; set to
    whether this answer is t_u. The answer is the same either way."""
    if last is not None and last[0]:
        a0 = -sum(map(mul, n0, t_p))
        a1 = -sum(map(mul, n1, t_p))
        t_u = [t + x * a0 + y * a1 for t, x, y in zip(t_p, n0, n1)]
        lo = t_min.tolist() if type(t_min) is np.ndarray else t_min
        hi = t_max.tolist() if type(t_max) is np.ndarray else t_max
        for tk, low, high in zip(t_u, lo, hi):
            if tk < low - tol or tk > high + tol:
                break
        else:
            return t_u
    out = np.empty(len(t_p))
    codes = np.empty(3, dtype=np.int64)
    lo, hi = f8_array(t_min), f8_array(t_max)
    found = _dual_steps(np.array((t_p, n0, n1)), lo, hi, float(tol), out, codes)
    if last is not None:
        last[0] = found == 0
    if found == 0 or found == -2:
        return out.tolist()
    if found > 0:
        if certificate is not None:
            certificate[:] = _bounds(codes, found)
        return None
    return _nearest_on_violated_lines(out.tolist(), n0, n1, lo.tolist(), hi.tolist(), tol)


@njit(numba.int64(_IN_MATRIX, _IN_VECTOR, _IN_VECTOR, numba.float64, numba.float64[::1],
                        numba.int64[::1]), **_JIT)
def _dual_steps(split, t_min, t_max, tol, out, codes):
    """`min_norm_2d_dual`'s steps on split = (t_p, n0, n1) (3, m), in the operations and order
    of its plain-float version before (the same bits): the optimum in out (m,) with 0 when it
    is t_u, -2 when bounds are active; k > 0 for an empty polygon, the proving bounds in
    codes[:k] as 2 cable + (1 for the upper bound); -1 after _DUAL_STEPS, t_u in out (the
    walk's start)."""
    m = split.shape[1]
    t_p, n0, n1 = split[0], split[1], split[2]
    a0 = 0.0
    for k in range(m):
        a0 += n0[k] * t_p[k]
    a0 = -a0
    a1 = 0.0
    for k in range(m):
        a1 += n1[k] * t_p[k]
    a1 = -a1
    for k in range(m):
        out[k] = t_p[k] + n0[k] * a0 + n1[k] * a1
    d0 = d1 = 0.0                        # a - a_u
    # the active bounds, at most two: cable, outward normal (g0, g1), multiplier, upper?
    count = 0
    cable = np.empty(2, dtype=np.int64)
    normal0 = np.empty(2)
    normal1 = np.empty(2)
    multiplier = np.empty(2)
    upper = np.empty(2, dtype=np.int64)
    for iteration in range(_DUAL_STEPS):
        # the bound T = t_u + N (a - a_u) violates most by more than tol, on T as it is
        # computed (the list only when it is the answer)
        worst, r, sign = tol, -1, 0.0
        for k in range(m):
            tk = out[k] + n0[k] * d0 + n1[k] * d1 if iteration else out[k]
            if tk < t_min[k] - worst:
                worst, r, sign = t_min[k] - tk, k, -1.0
            elif tk > t_max[k] + worst:
                worst, r, sign = tk - t_max[k], k, 1.0
        if r < 0:
            if not iteration:
                return 0
            for k in range(m):
                out[k] = out[k] + n0[k] * d0 + n1[k] * d1
            return -2
        g0, g1 = sign * n0[r], sign * n1[r]
        violation, added = worst, 0.0
        while True:
            # the step direction z in a and the active multipliers' rates rho, by the number
            # of active bounds; the first multiplier to reach 0 blocks a partial step
            partial, block = _INF, -1
            rho0 = rho1 = 0.0
            if count == 0:
                z0, z1 = g0, g1
                zz = z0 * z0 + z1 * z1
            elif count == 1:
                p0, p1 = normal0[0], normal1[0]
                rho0 = (g0 * p0 + g1 * p1) / (p0 * p0 + p1 * p1)
                z0, z1 = g0 - rho0 * p0, g1 - rho0 * p1
                zz = z0 * z0 + z1 * z1
                if rho0 > 0.0 and multiplier[0] / rho0 < partial:
                    partial, block = multiplier[0] / rho0, 0
            else:
                p0, p1, q0, q1 = normal0[0], normal1[0], normal0[1], normal1[1]
                det = p0 * q1 - p1 * q0
                rho0, rho1 = (g0 * q1 - g1 * q0) / det, (p0 * g1 - p1 * g0) / det
                z0 = z1 = zz = 0.0
                if rho0 > 0.0 and multiplier[0] / rho0 < partial:
                    partial, block = multiplier[0] / rho0, 0
                if rho1 > 0.0 and multiplier[1] / rho1 < partial:
                    partial, block = multiplier[1] / rho1, 1
            full = violation / zz if zz > _PARALLEL else _INF
            if full == _INF and partial == _INF:
                for e in range(count):
                    codes[e] = 2 * cable[e] + upper[e]
                codes[count] = 2 * r + (1 if sign > 0.0 else 0)
                return count + 1
            step = full if full <= partial else partial
            d0 -= step * z0
            d1 -= step * z1
            violation -= step * zz
            added += step
            if count:
                multiplier[0] -= step * rho0
                if count == 2:
                    multiplier[1] -= step * rho1
            if full <= partial:
                cable[count], normal0[count], normal1[count] = r, g0, g1
                multiplier[count], upper[count] = added, 1 if sign > 0.0 else 0
                count += 1
                break
            if block == 0 and count == 2:
                cable[0], normal0[0], normal1[0] = cable[1], normal0[1], normal1[1]
                multiplier[0], upper[0] = multiplier[1], upper[1]
            count -= 1
    return -1
