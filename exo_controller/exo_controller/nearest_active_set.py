"""The nearest admissible tensions by a warm-started primal active-set method, KKT-certified.

min 1/2 ||A T - tau||^2 over t_min <= T <= t_max, for the few-cable allocator (A (n, m) with
m, n <= 6 or so): the convex box-constrained least squares that `tension._bvls` solves the way
scipy's BVLS does. When the polygon of admissible T is empty its solver names the bounds that
prove it (`polygon_qp.min_norm_2d_dual`'s or `min_sum_2d_simplex`'s certificate); on cable4
those are the optimal active set about half the time and one or two swaps away otherwise. From
there a textbook primal active-set method (Nocedal and Wright, Numerical Optimization, 2nd ed.,
Alg. 16.3, with bounds as the constraints) reaches the optimum in a few steps, each a k x k
Cholesky solve (k <= 4 free cables) on the Gram matrix G = A^T A in plain floats.

The end point is returned only when it satisfies the KKT conditions of the convex problem,
which make it a global minimiser: every free cable inside its bounds with |g_j| < tol, every
cable on a bound with its gradient g = A^T (A T - tau) pointing out of the box (g_j >= -tol at
t_min, g_j <= tol at t_max), the test of scipy's BVLS with its tol. Anything else (an
ill-conditioned sub-problem, more than four free cables, cycling, the step limit) returns
None, and the caller runs BVLS itself. Written by hand because no library solves a 6-variable
problem in a few microseconds: scipy's lsq_linear and the QP solvers spend more time in set-up
than this needs in all. The unrolled Cholesky solves (`_chol_solve`) also serve
`tension._bvls`, whose ill-conditioned sub-problems go to numpy's lstsq as in scipy.
"""
from __future__ import annotations

from bisect import insort
from math import isfinite
from operator import itemgetter, mul
from typing import Optional

import numpy as np

__all__ = ['nearest_active_set']

_GRAM_RTOL = 1e-6     # Cholesky pivot / diagonal below this: singular or ill conditioned
_STEPS = 16           # bounds released before giving up


def nearest_active_set(jacobian: np.ndarray, tau: np.ndarray, lo: list, hi: list,
                       bounded: list, tol: float = 1e-10) -> Optional[list]:
    """argmin ||A T - tau||_2 over lo <= T <= hi, started from the active set `bounded`
    ((cable, at its upper bound?) pairs, e.g. the bounds that proved the polygon empty);
    None unless the end point passes the KKT test (see the module docstring). Every entry
    of the end point is a bound or a sub-problem's value within its bounds, so it needs no
    clipping."""
    m = jacobian.shape[1]
    jt = jacobian.T
    # ndarray.dot makes the same BLAS calls as the @ operator, without the ufunc's overhead
    gram = jt.dot(jacobian).tolist()
    atb = jt.dot(tau).tolist()
    rest = atb                         # A^T tau - G x_B: the free cables' right-hand side
    x = [0.0] * m
    side = [0] * m                     # -1 on t_min, +1 on t_max, 0 free
    # putting cable j on a bound: x_j, side_j and rest -= G[:, j] x_j (a new list: atb stays)
    for j, upper in bounded:
        if not side[j]:
            if upper:
                value = x[j] = hi[j]
                side[j] = 1
            else:
                value = x[j] = lo[j]
                side[j] = -1
            rest = [r - g * value for r, g in zip(rest, gram[j])]
    free = [j for j in range(m) if not side[j]]
    exact = True                       # every sub-problem so far by the plain Cholesky
    # a feasible start as BVLS's: the free cables' least-squares solution, its violators put on
    # their bounds (all at once, which keeps to scipy's end point on segments of minimisers)
    for _ in range(m + 1):
        z, plain = _sub_solve(gram, rest, x, free, lo, hi)
        if z is None:
            return None
        exact = exact and plain
        keep = []
        for zj, j in zip(z, free):
            if zj < lo[j]:
                value = x[j] = lo[j]
                side[j] = -1
                rest = [r - g * value for r, g in zip(rest, gram[j])]
            elif zj > hi[j]:
                value = x[j] = hi[j]
                side[j] = 1
                rest = [r - g * value for r, g in zip(rest, gram[j])]
            else:
                x[j] = zj
                keep.append(j)
        if len(keep) == len(free):
            break
        free = keep
    else:
        return None
    for _ in range(_STEPS):
        # x minimises over the free cables; release the bound whose gradient is most wrong
        worst, release = tol, -1
        for j, s in enumerate(side):
            if s:
                g = (sum(map(mul, gram[j], x)) - atb[j]) * s
                if g >= worst:
                    worst, release = g, j
        if release < 0:
            if not exact:
                for j in free:
                    if not -tol < sum(map(mul, gram[j], x)) - atb[j] < tol:
                        return None
            return x if isfinite(sum(x)) else None     # defensive: NaN compares false above
        value = x[release]             # freed, x_j stays until the next step moves it
        side[release] = 0
        rest = [r + g * value for r, g in zip(rest, gram[release])]
        insort(free, release)
        # step from x toward the sub-problem's minimiser, stopping at the first bound it meets
        while free:
            z, plain = _sub_solve(gram, rest, x, free, lo, hi)
            if z is None:
                return None
            exact = exact and plain
            alpha, block = 1.0, -1
            for zj, j in zip(z, free):
                if zj < lo[j]:
                    a = (lo[j] - x[j]) / (zj - x[j])
                    if a < alpha:
                        alpha, block, block_side = a, j, -1
                elif zj > hi[j]:
                    a = (hi[j] - x[j]) / (zj - x[j])
                    if a < alpha:
                        alpha, block, block_side = a, j, 1
            if block < 0:
                for zj, j in zip(z, free):
                    x[j] = zj
                break
            if block == release and alpha <= 0.0:
                return None                    # no progress off the released bound: cycling
            for zj, j in zip(z, free):
                x[j] += alpha * (zj - x[j])
            value = x[block] = lo[block] if block_side < 0 else hi[block]
            side[block] = block_side
            rest = [r - g * value for r, g in zip(rest, gram[block])]
            free.remove(block)
    return None


def _sub_solve(gram: list, rest: list, x: list, free: list, lo: list, hi: list) -> tuple:
    """The free cables' T minimising ||A T - tau|| with the others fixed: G_FF T_F = rest_F,
    and whether the plain Cholesky solved it (else the minimum-norm solution of a singular
    G_FF, `_chol_skipping`: lstsq's when it is admissible, as BVLS's last step, else the
    minimiser nearest x to step toward, so the step leaves a released bound); (None, False)
    when neither applies."""
    k = len(free)
    if k == 0:
        return [], True
    if k > 4:
        return None, False
    if k == 1:
        sub, rhs = [[gram[free[0]][free[0]]]], [rest[free[0]]]
    else:
        pick = itemgetter(*free)
        sub, rhs = [pick(gram[i]) for i in free], pick(rest)
    z = _CHOL_UNROLLED[k](sub, rhs)
    if z is not None:
        return z, True
    found = (_chol4_last_dependent(sub, rhs) if k == 4 else None) or _chol_skipping(sub, rhs)
    if found is None:
        return None, False
    z, null = found
    if all(lo[j] <= zj <= hi[j] for zj, j in zip(z, free)):
        return z, False
    # the minimiser nearest x: x's offset from z projected onto the nullspace, added to z
    e = [x[j] - zj for zj, j in zip(z, free)]
    if len(null) == 1:
        v, = null
        c = sum(map(mul, v, e)) / sum(map(mul, v, v))
        return [zi + c * vi for zi, vi in zip(z, v)], False
    v, w = null
    vv, vw, ww = sum(map(mul, v, v)), sum(map(mul, v, w)), sum(map(mul, w, w))
    ve, we = sum(map(mul, v, e)), sum(map(mul, w, e))
    det = vv * ww - vw * vw
    if not det > 0.0:
        return None, False
    cv, cw = (ww * ve - vw * we) / det, (vv * we - vw * ve) / det
    return [zi + cv * vi + cw * wi for zi, vi, wi in zip(z, v, w)], False


def _chol_skipping(g: list, r: list) -> Optional[tuple]:
    """(z, null) for g z = r with a singular Gram matrix g = A_F^T A_F: z the minimum-norm
    solution (lstsq's), null a basis of the nullspace of A_F (one vector per dependent
    column: the column minus its combination of the kept ones). Cholesky in order, leaving out
    every column whose pivot is below _GRAM_RTOL of its diagonal entry (dependent on the
    earlier ones); the kept columns' solution with the others at 0, its nullspace component
    projected out. Exact when the left-out columns are exactly dependent (cables that move the
    same joints); else its point is not optimal and the KKT test fails. None when nothing is
    left or more than two columns are."""
    k = len(r)
    kept, low = [], []                  # the kept columns and their factor rows
    for i in range(k):
        row = _factor_row(g[i], kept, low)
        s = g[i][i] - sum(map(mul, row, row))
        if s > _GRAM_RTOL * g[i][i]:
            row.append(s ** 0.5)
            kept.append(i)
            low.append(row)
    dropped = [i for i in range(k) if i not in kept]
    if not kept or len(dropped) > 2:
        return None
    z = [0.0] * k
    for i, zi in zip(kept, _factor_solve(low, [r[i] for i in kept])):
        z[i] = zi
    null = []
    for d in dropped:
        v = [0.0] * k
        v[d] = 1.0
        for i, ci in zip(kept, _factor_solve(low, [g[i][d] for i in kept])):
            v[i] = -ci
        null.append(v)
    if len(null) == 1:
        v, = null
        c = sum(map(mul, v, z)) / sum(map(mul, v, v))
        return [zi - c * vi for zi, vi in zip(z, v)], null
    v, w = null
    vv, vw, ww = sum(map(mul, v, v)), sum(map(mul, v, w)), sum(map(mul, w, w))
    vz, wz = sum(map(mul, v, z)), sum(map(mul, w, z))
    det = vv * ww - vw * vw
    if not det > 0.0:
        return None
    cv, cw = (ww * vz - vw * wz) / det, (vv * wz - vw * vz) / det
    return [zi - cv * vi - cw * wi for zi, vi, wi in zip(z, v, w)], null


def _chol4_last_dependent(g: list, r: list) -> Optional[tuple]:
    """`_chol_skipping` unrolled for k = 4 with only the last column dependent (on cable4:
    the four shoulder cables, which do not move the elbow); None otherwise."""
    (g00, _, _, _), (g10, g11, _, _), (g20, g21, g22, _), (g30, g31, g32, g33) = g
    if not g00 > 0.0:
        return None
    l00 = g00 ** 0.5
    l10 = g10 / l00
    s = g11 - l10 * l10
    if s <= _GRAM_RTOL * g11:
        return None
    l11 = s ** 0.5
    l20 = g20 / l00
    l21 = (g21 - l20 * l10) / l11
    s = g22 - l20 * l20 - l21 * l21
    if s <= _GRAM_RTOL * g22:
        return None
    l22 = s ** 0.5
    l30 = g30 / l00
    l31 = (g31 - l30 * l10) / l11
    l32 = (g32 - l30 * l20 - l31 * l21) / l22
    if g33 - l30 * l30 - l31 * l31 - l32 * l32 > _GRAM_RTOL * g33:
        return None
    # z with z_3 = 0 from the leading 3 x 3 block, and c = G_KK^-1 g_K3 (L^T c = l3)
    y0 = r[0] / l00
    y1 = (r[1] - l10 * y0) / l11
    y2 = (r[2] - l20 * y0 - l21 * y1) / l22
    z2 = y2 / l22
    z1 = (y1 - l21 * z2) / l11
    z0 = (y0 - l10 * z1 - l20 * z2) / l00
    c2 = l32 / l22
    c1 = (l31 - l21 * c2) / l11
    c0 = (l30 - l10 * c1 - l20 * c2) / l00
    v = [-c0, -c1, -c2, 1.0]
    t = (-c0 * z0 - c1 * z1 - c2 * z2) / (c0 * c0 + c1 * c1 + c2 * c2 + 1.0)
    return [z0 + t * c0, z1 + t * c1, z2 + t * c2, -t], [v]


def _factor_row(gi: list, kept: list, low: list) -> list:
    """Row i of the Cholesky factor over the kept columns, without its diagonal entry."""
    row = []
    for p, (c, lc) in enumerate(zip(kept, low)):
        row.append((gi[c] - sum(map(mul, row, lc[:p]))) / lc[p])
    return row


def _factor_solve(low: list, rhs: list) -> list:
    """y with L L^T y = rhs, L lower triangular given by its rows."""
    n = len(rhs)
    y = [0.0] * n
    for i in range(n):
        li = low[i]
        y[i] = (rhs[i] - sum(map(mul, li[:i], y[:i]))) / li[i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, n):
            s -= low[p][i] * y[p]
        y[i] = s / low[i][i]
    return y


def _chol_solve(gram: list, rhs: list) -> Optional[list]:
    """z with gram z = rhs (k x k nested lists, symmetric positive definite; only the lower
    triangle is read) by Cholesky; None when a pivot is below _GRAM_RTOL of its diagonal entry
    (singular or ill conditioned). k <= 4 runs unrolled code (`_chol1`..`_chol4`, the same
    operations in the same order, so the same bits), about 4x faster than the loops."""
    k = len(rhs)
    if 0 < k <= 4:
        return _CHOL_UNROLLED[k](gram, rhs)
    return _chol_loops(gram, rhs)


def _chol_loops(gram: list, rhs: list) -> Optional[list]:
    """`_chol_solve` for any k by loops."""
    k = len(rhs)
    low = [[0.0] * k for _ in range(k)]
    for i in range(k):
        gi, li = gram[i], low[i]
        for j in range(i + 1):
            lj = low[j]
            s = gi[j]
            for p in range(j):
                s -= li[p] * lj[p]
            if i == j:
                if s <= _GRAM_RTOL * gi[i]:
                    return None
                li[i] = s ** 0.5
            else:
                li[j] = s / lj[j]
    y = [0.0] * k
    for i in range(k):
        s = rhs[i]
        li = low[i]
        for p in range(i):
            s -= li[p] * y[p]
        y[i] = s / li[i]
    for i in range(k - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, k):
            s -= low[p][i] * y[p]
        y[i] = s / low[i][i]
    return y


def _chol1(g: list, r: list) -> Optional[list]:
    """`_chol_solve` for k = 1, unrolled (the same operations in the same order)."""
    g0, = g
    s = g0[0]
    if s <= _GRAM_RTOL * g0[0]:
        return None
    l00 = s ** 0.5
    y0 = r[0] / l00
    y0 = y0 / l00
    return [y0]


def _chol2(g: list, r: list) -> Optional[list]:
    """`_chol_solve` for k = 2, unrolled (the same operations in the same order)."""
    g0, g1 = g
    s = g0[0]
    if s <= _GRAM_RTOL * g0[0]:
        return None
    l00 = s ** 0.5
    l10 = g1[0] / l00
    s = g1[1] - l10 * l10
    if s <= _GRAM_RTOL * g1[1]:
        return None
    l11 = s ** 0.5
    y0 = r[0] / l00
    y1 = (r[1] - l10 * y0) / l11
    y1 = y1 / l11
    y0 = (y0 - l10 * y1) / l00
    return [y0, y1]


def _chol3(g: list, r: list) -> Optional[list]:
    """`_chol_solve` for k = 3, unrolled (the same operations in the same order)."""
    g0, g1, g2 = g
    s = g0[0]
    if s <= _GRAM_RTOL * g0[0]:
        return None
    l00 = s ** 0.5
    l10 = g1[0] / l00
    s = g1[1] - l10 * l10
    if s <= _GRAM_RTOL * g1[1]:
        return None
    l11 = s ** 0.5
    l20 = g2[0] / l00
    l21 = (g2[1] - l20 * l10) / l11
    s = g2[2] - l20 * l20 - l21 * l21
    if s <= _GRAM_RTOL * g2[2]:
        return None
    l22 = s ** 0.5
    y0 = r[0] / l00
    y1 = (r[1] - l10 * y0) / l11
    y2 = (r[2] - l20 * y0 - l21 * y1) / l22
    y2 = y2 / l22
    y1 = (y1 - l21 * y2) / l11
    y0 = (y0 - l10 * y1 - l20 * y2) / l00
    return [y0, y1, y2]


def _chol4(g: list, r: list) -> Optional[list]:
    """`_chol_solve` for k = 4, unrolled (the same operations in the same order)."""
    g0, g1, g2, g3 = g
    s = g0[0]
    if s <= _GRAM_RTOL * g0[0]:
        return None
    l00 = s ** 0.5
    l10 = g1[0] / l00
    s = g1[1] - l10 * l10
    if s <= _GRAM_RTOL * g1[1]:
        return None
    l11 = s ** 0.5
    l20 = g2[0] / l00
    l21 = (g2[1] - l20 * l10) / l11
    s = g2[2] - l20 * l20 - l21 * l21
    if s <= _GRAM_RTOL * g2[2]:
        return None
    l22 = s ** 0.5
    l30 = g3[0] / l00
    l31 = (g3[1] - l30 * l10) / l11
    l32 = (g3[2] - l30 * l20 - l31 * l21) / l22
    s = g3[3] - l30 * l30 - l31 * l31 - l32 * l32
    if s <= _GRAM_RTOL * g3[3]:
        return None
    l33 = s ** 0.5
    y0 = r[0] / l00
    y1 = (r[1] - l10 * y0) / l11
    y2 = (r[2] - l20 * y0 - l21 * y1) / l22
    y3 = (r[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33
    y3 = y3 / l33
    y2 = (y2 - l32 * y3) / l22
    y1 = (y1 - l21 * y2 - l31 * y3) / l11
    y0 = (y0 - l10 * y1 - l20 * y2 - l30 * y3) / l00
    return [y0, y1, y2, y3]


_CHOL_UNROLLED = (None, _chol1, _chol2, _chol3, _chol4)
