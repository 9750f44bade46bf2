"""The nearest admissible tensions by a warm-started primal active-set method, KKT-certified.

min 1/2 ||A T - tau||^2 over t_min <= T <= t_max, for the few-cable allocator (A (n, m) with
m, n <= 6 or so): the convex box-constrained least squares that `tension._bvls` solves the way
scipy's BVLS does. When the polygon of admissible T is empty its solver names the bounds that
prove it (`polygon_qp.min_norm_2d_dual`'s or `min_sum_2d_simplex`'s certificate); on cable4
those are the optimal active set about half the time and one or two swaps away otherwise. From
there a textbook primal active-set method (Nocedal and Wright, Numerical Optimization, 2nd ed.,
Alg. 16.3, with bounds as the constraints) reaches the optimum in a few steps, each a k x k
Cholesky solve (k <= 4 free cables) on the Gram matrix G = A^T A.

The end point is returned only when it satisfies the KKT conditions of the convex problem,
which make it a global minimiser: every free cable inside its bounds with |g_j| < tol, every
cable on a bound with its gradient g = A^T (A T - tau) pointing out of the box (g_j >= -tol at
t_min, g_j <= tol at t_max), the test of scipy's BVLS with its tol. Anything else (an
ill-conditioned sub-problem, more than four free cables, cycling, the step limit) returns
None, and the caller runs BVLS itself. Written by hand because no library solves a 6-variable
problem in a few microseconds: scipy's lsq_linear and the QP solvers spend more time in set-up
than this needs in all.

Compiled (numba, `_active_set`) because the infeasible states set the tail of the allocator's
time on random states (issue 15: p99 < 100 us over 2000 random cable4 states): in plain Python
floats the method took 18 us per state (median) and 60 us at its p99, about 5.5 us per step;
compiled, about 2 us with the call, plus 4.5 us to form its inputs (G and A^T tau by BLAS, as
before). The kernel has one explicit signature and cache=True, so it is built or loaded from
numba's cache when this module is imported, never inside a control cycle; nogil, no fastmath,
the operations and their order of the plain-float version before it, so the same bits. A
square root is `s ** root` with root = 0.5 passed in at run time, so that it stays libm's pow
as in CPython's float ** (LLVM folds a constant exponent 0.5 into sqrt, which rounds
differently in about 0.1 % of cases). Its Python source is its reference in the tests
(py_func). It also returns the allocator's residual and margin of its end point
(`nearest_with_fit`), summed as the allocator's plain-float checks do. The unrolled
plain-float Cholesky solves (`_chol_solve`) serve `tension._bvls`, whose ill-conditioned
sub-problems go to numpy's lstsq as in scipy.
"""
from __future__ import annotations

from math import isfinite
from typing import Optional, Sequence

import numba
import numpy as np

from .compiled import f8_array, njit

__all__ = ['nearest_active_set', 'nearest_with_fit']

_GRAM_RTOL = 1e-6     # Cholesky pivot / diagonal below this: singular or ill conditioned
_STEPS = 16           # bounds released before giving up
_ROOT = 0.5           # the exponent of a square root, an argument of the kernel (see above)
_FLOAT64 = np.dtype(np.float64)

_JIT = dict(error_model='numpy')


def nearest_active_set(jacobian: np.ndarray, tau: np.ndarray, lo: Sequence[float],
                       hi: Sequence[float], bounded: list,
                       tol: float = 1e-10) -> Optional[list]:
    """argmin ||A T - tau||_2 over lo <= T <= hi [N], started from the active set `bounded`
    ((cable, at its upper bound?) pairs, e.g. the bounds that proved the polygon empty);
    None unless the end point passes the KKT test (see the module docstring). Every entry
    of the end point is a bound or a sub-problem's value within its bounds, so it needs no
    clipping. lo and hi: lists or float64 arrays (the allocator's, no conversion)."""
    found = nearest_with_fit(jacobian, tau, lo, hi, bounded, tol)
    return None if found is None else found[0].tolist()


def nearest_with_fit(jacobian: np.ndarray, tau: np.ndarray, lo: Sequence[float],
                     hi: Sequence[float], bounded: list,
                     tol: float = 1e-10) -> Optional[tuple[np.ndarray, float, float]]:
    """`nearest_active_set` for the allocator: (T (m,) [N] as an array, max |A T - tau|
    [N m], min distance of T to its bounds [N]), the last two summed in the order of the
    allocator's plain-float checks (so the same bits); None as there."""
    m = jacobian.shape[1]
    x, fit = np.empty(m), np.empty(2)
    if not _active_set(*_kernel_inputs(jacobian, tau, lo, hi, bounded, tol), x, fit):
        return None
    residual, margin = fit.tolist()
    return x, residual, margin


def _kernel_inputs(jacobian: np.ndarray, tau: np.ndarray, lo, hi, bounded: list,
                   tol: float) -> tuple:
    """`_active_set`'s arguments but its outputs: G = A^T A and A^T tau as BLAS computes
    them (the inputs of the plain-float version, so the same bits), the bounds, the start's
    codes, tol, _ROOT, and A and tau for the residual."""
    jt = jacobian.T
    # ndarray.dot makes the same BLAS calls as the @ operator, without the ufunc's overhead
    gram = jt.dot(jacobian)
    atb = jt.dot(tau)
    if gram.dtype != _FLOAT64 or atb.dtype != _FLOAT64:
        gram, atb = gram.astype(np.float64), atb.astype(np.float64)
    start = np.array([2 * j + 1 if upper else 2 * j for j, upper in bounded], dtype=np.int64)
    return (gram, atb, f8_array(lo), f8_array(hi), start, float(tol), _ROOT,
            f8_array(jacobian), f8_array(tau))


@njit(**_JIT)
def _fit(jacobian, tau, lo, hi, x, fit):
    """fit = (max_i |A_i . x - tau_i|, min_j min(x_j - lo_j, hi_j - x_j)), each dot product
    summed in order from 0.0 and the extremes taken first-wins, as Python's sum, max and min
    give them (first over x - lo, then over hi - x; tests/exo_controller/plain_checks.py)."""
    residual = -1.0
    for i in range(tau.shape[0]):
        s = 0.0
        for j in range(x.shape[0]):
            s += jacobian[i, j] * x[j]
        r = abs(s - tau[i])
        if i == 0 or r > residual:
            residual = r
    below = x[0] - lo[0]
    for j in range(1, x.shape[0]):
        d = x[j] - lo[j]
        if d < below:
            below = d
    above = hi[0] - x[0]
    for j in range(1, x.shape[0]):
        d = hi[j] - x[j]
        if d < above:
            above = d
    fit[0] = residual
    fit[1] = above if above < below else below


@njit(**_JIT)
def _row_dot(gram, j, x):
    """G[j] . x, summed in order from 0.0 (as Python's sum)."""
    s = 0.0
    for i in range(x.shape[0]):
        s += gram[j, i] * x[i]
    return s


@njit(**_JIT)
def _sub_solve(gram, rest, x, free, k, lo, hi, root, sub, rhs, low, kept, z, null):
    """The free cables' T minimising ||A T - tau|| with the others fixed, G_FF T_F = rest_F,
    into z[:k]: 1 when the plain Cholesky solved it; 2 for the minimum-norm solution of a
    singular G_FF (`_chol_skipping`): lstsq's when it is admissible, as BVLS's last step, else
    the minimiser nearest x to step toward, so the step leaves a released bound; 0 when
    neither applies (more than four free cables among them)."""
    if k == 0:
        return 1
    if k > 4:
        return 0
    for a in range(k):
        fa = free[a]
        rhs[a] = rest[fa]
        for b in range(k):
            sub[a, b] = gram[fa, free[b]]
    if _cholesky(sub, rhs, k, root, low, z):
        return 1
    count = _chol4_last_dependent(sub, rhs, root, z, null) if k == 4 else 0
    if count == 0:
        count = _chol_skipping(sub, rhs, k, root, low, kept, z, null)
        if count == 0:
            return 0
    inside = True
    for a in range(k):
        j = free[a]
        if not lo[j] <= z[a] <= hi[j]:
            inside = False
            break
    if inside:
        return 2
    # the minimiser nearest x: x's offset e from z projected onto the nullspace, added to z
    if count == 1:
        ve = vv = 0.0
        for a in range(k):
            ve += null[0, a] * (x[free[a]] - z[a])
        for a in range(k):
            vv += null[0, a] * null[0, a]
        c = ve / vv
        for a in range(k):
            z[a] = z[a] + c * null[0, a]
        return 2
    vv, vw, ww = _null_gram(null, k)
    ve = we = 0.0
    for a in range(k):
        ve += null[0, a] * (x[free[a]] - z[a])
    for a in range(k):
        we += null[1, a] * (x[free[a]] - z[a])
    det = vv * ww - vw * vw
    if not det > 0.0:
        return 0
    cv, cw = (ww * ve - vw * we) / det, (vv * we - vw * ve) / det
    for a in range(k):
        z[a] = z[a] + cv * null[0, a] + cw * null[1, a]
    return 2


@njit(**_JIT)
def _cholesky(g, r, k, root, low, z):
    """z[:k] with g[:k, :k] z = r[:k] (symmetric positive definite; only the lower triangle
    is read) by Cholesky, factor in low: `_chol_loops`' operations in its order; False when a
    pivot is below _GRAM_RTOL of its diagonal entry (singular or ill conditioned)."""
    for i in range(k):
        for j in range(i + 1):
            s = g[i, j]
            for p in range(j):
                s -= low[i, p] * low[j, p]
            if i == j:
                if s <= _GRAM_RTOL * g[i, i]:
                    return False
                low[i, i] = s ** root
            else:
                low[i, j] = s / low[j, j]
    for i in range(k):
        s = r[i]
        for p in range(i):
            s -= low[i, p] * z[p]
        z[i] = s / low[i, i]
    for i in range(k - 1, -1, -1):
        s = z[i]
        for p in range(i + 1, k):
            s -= low[p, i] * z[p]
        z[i] = s / low[i, i]
    return True


@njit(**_JIT)
def _chol_skipping(g, r, k, root, low, kept, z, null):
    """z[:k] for g z = r with a singular Gram matrix g = A_F^T A_F (k x k): the minimum-norm
    solution (lstsq's), and in null[:count] a basis of the nullspace of A_F (one vector per
    dependent column: the column minus its combination of the kept ones); returns count (1 or
    2), 0 when nothing is kept, more than two columns are dropped, or none is. Cholesky in
    order, leaving out every column whose pivot is below _GRAM_RTOL of its diagonal entry
    (dependent on the earlier ones); the kept columns' solution with the others at 0, its
    nullspace component projected out. Exact when the left-out columns are exactly dependent
    (cables that move the same joints); else its point is not optimal and the KKT test fails.
    The factor rows of the kept columns are low[:n] (row p over kept[:p + 1]), each candidate
    row built in the next free row; every sum from 0.0, then subtracted, as `sum` was."""
    n = 0
    for i in range(k):
        for p in range(n):
            s = 0.0
            for q in range(p):
                s += low[n, q] * low[p, q]
            low[n, p] = (g[i, kept[p]] - s) / low[p, p]
        s = 0.0
        for q in range(n):
            s += low[n, q] * low[n, q]
        s = g[i, i] - s
        if s > _GRAM_RTOL * g[i, i]:
            low[n, n] = s ** root
            kept[n] = i
            n += 1
    dropped = k - n
    if n == 0 or dropped == 0 or dropped > 2:
        return 0
    y = np.empty(4)
    rhs = np.empty(4)
    for p in range(n):
        rhs[p] = r[kept[p]]
    _factor_solve(low, n, rhs, y)
    for a in range(k):
        z[a] = 0.0
    for p in range(n):
        z[kept[p]] = y[p]
    count = 0
    for d in range(k):
        if _is_kept(kept, n, d):
            continue
        for p in range(n):
            rhs[p] = g[kept[p], d]
        _factor_solve(low, n, rhs, y)
        for a in range(k):
            null[count, a] = 0.0
        null[count, d] = 1.0
        for p in range(n):
            null[count, kept[p]] = -y[p]
        count += 1
    if count == 1:
        vz = vv = 0.0
        for a in range(k):
            vz += null[0, a] * z[a]
        for a in range(k):
            vv += null[0, a] * null[0, a]
        c = vz / vv
        for a in range(k):
            z[a] = z[a] - c * null[0, a]
        return 1
    vv, vw, ww = _null_gram(null, k)
    vz = wz = 0.0
    for a in range(k):
        vz += null[0, a] * z[a]
    for a in range(k):
        wz += null[1, a] * z[a]
    det = vv * ww - vw * vw
    if not det > 0.0:
        return 0
    cv, cw = (ww * vz - vw * wz) / det, (vv * wz - vw * vz) / det
    for a in range(k):
        z[a] = z[a] - cv * null[0, a] - cw * null[1, a]
    return 2


@njit(**_JIT)
def _null_gram(null, k):
    """(v.v, v.w, w.w) of the two nullspace rows v, w = null[0, :k], null[1, :k], each summed
    in order from 0.0."""
    vv = vw = ww = 0.0
    for a in range(k):
        vv += null[0, a] * null[0, a]
    for a in range(k):
        vw += null[0, a] * null[1, a]
    for a in range(k):
        ww += null[1, a] * null[1, a]
    return vv, vw, ww


@njit(**_JIT)
def _is_kept(kept, n, d):
    """Whether column d is among kept[:n]."""
    for p in range(n):
        if kept[p] == d:
            return True
    return False


@njit(**_JIT)
def _factor_solve(low, n, rhs, y):
    """y[:n] with L L^T y = rhs[:n], L lower triangular in low[:n, :n]."""
    for i in range(n):
        s = 0.0
        for p in range(i):
            s += low[i, p] * y[p]
        y[i] = (rhs[i] - s) / low[i, i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, n):
            s -= low[p, i] * y[p]
        y[i] = s / low[i, i]


@njit(**_JIT)
def _chol4_last_dependent(g, r, root, z, null):
    """`_chol_skipping` unrolled for k = 4 with only the last column dependent (on cable4:
    the four shoulder cables, which do not move the elbow): 1 with z and null[0], else 0."""
    g00, g10, g11 = g[0, 0], g[1, 0], g[1, 1]
    g20, g21, g22 = g[2, 0], g[2, 1], g[2, 2]
    g30, g31, g32, g33 = g[3, 0], g[3, 1], g[3, 2], g[3, 3]
    if not g00 > 0.0:
        return 0
    l00 = g00 ** root
    l10 = g10 / l00
    s = g11 - l10 * l10
    if s <= _GRAM_RTOL * g11:
        return 0
    l11 = s ** root
    l20 = g20 / l00
    l21 = (g21 - l20 * l10) / l11
    s = g22 - l20 * l20 - l21 * l21
    if s <= _GRAM_RTOL * g22:
        return 0
    l22 = s ** root
    l30 = g30 / l00
    l31 = (g31 - l30 * l10) / l11
    l32 = (g32 - l30 * l20 - l31 * l21) / l22
    if g33 - l30 * l30 - l31 * l31 - l32 * l32 > _GRAM_RTOL * g33:
        return 0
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
    null[0, 0], null[0, 1], null[0, 2], null[0, 3] = -c0, -c1, -c2, 1.0
    t = (-c0 * z0 - c1 * z1 - c2 * z2) / (c0 * c0 + c1 * c1 + c2 * c2 + 1.0)
    z[0], z[1], z[2], z[3] = z0 + t * c0, z1 + t * c1, z2 + t * c2, -t
    return 1


_IN_MATRIX = numba.types.Array(numba.float64, 2, 'C', readonly=True)   # takes writable ones too
_IN_VECTOR = numba.types.Array(numba.float64, 1, 'C', readonly=True)
_IN_CODES = numba.types.Array(numba.int64, 1, 'C', readonly=True)


@njit(numba.boolean(_IN_MATRIX, _IN_VECTOR, _IN_VECTOR, _IN_VECTOR, _IN_CODES,
                          numba.float64, numba.float64, _IN_MATRIX, _IN_VECTOR,
                          numba.float64[::1], numba.float64[::1]), **_JIT)
def _active_set(gram, atb, lo, hi, start, tol, root, jacobian, tau, x, fit):
    """`nearest_active_set` on G = A^T A (m, m) and A^T tau (m,): True with the end point in
    x (m,) and in fit (2,) its max |A T - tau| and margin (`_fit`), False for None. start:
    the active set as 2 cable + (1 at its upper bound, else 0); root: _ROOT."""
    m = atb.shape[0]
    rest = atb.copy()                  # A^T tau - G x_B: the free cables' right-hand side
    side = np.zeros(m, dtype=np.int64)     # -1 on t_min, +1 on t_max, 0 free
    free = np.empty(m, dtype=np.int64)     # the free cables, ascending, in free[:k]
    sub = np.empty((4, 4))
    rhs = np.empty(4)
    low = np.empty((4, 4))
    kept = np.empty(4, dtype=np.int64)
    z = np.empty(4)
    null = np.empty((2, 4))
    for j in range(m):
        x[j] = 0.0
    for code in start:
        j = code >> 1
        if side[j] == 0:
            if code & 1:
                value = hi[j]
                side[j] = 1
            else:
                value = lo[j]
                side[j] = -1
            x[j] = value
            for i in range(m):
                rest[i] = rest[i] - gram[j, i] * value
    k = 0
    for j in range(m):
        if side[j] == 0:
            free[k] = j
            k += 1
    exact = True                       # every sub-problem so far by the plain Cholesky
    # a feasible start as BVLS's: the free cables' least-squares solution, its violators put on
    # their bounds (all at once, which keeps to scipy's end point on segments of minimisers)
    started = False
    for _ in range(m + 1):
        found = _sub_solve(gram, rest, x, free, k, lo, hi, root, sub, rhs, low, kept, z, null)
        if found == 0:
            return False
        exact = exact and found == 1
        kept_free = 0
        for a in range(k):
            j = free[a]
            zj = z[a]
            if zj < lo[j]:
                value = x[j] = lo[j]
                side[j] = -1
                for i in range(m):
                    rest[i] = rest[i] - gram[j, i] * value
            elif zj > hi[j]:
                value = x[j] = hi[j]
                side[j] = 1
                for i in range(m):
                    rest[i] = rest[i] - gram[j, i] * value
            else:
                x[j] = zj
                free[kept_free] = j
                kept_free += 1
        if kept_free == k:
            started = True
            break
        k = kept_free
    if not started:
        return False
    for _ in range(_STEPS):
        # x minimises over the free cables; release the bound whose gradient is most wrong
        worst, release = tol, -1
        for j in range(m):
            if side[j] != 0:
                g = (_row_dot(gram, j, x) - atb[j]) * side[j]
                if g >= worst:
                    worst, release = g, j
        if release < 0:
            if not exact:
                for a in range(k):
                    j = free[a]
                    if not -tol < _row_dot(gram, j, x) - atb[j] < tol:
                        return False
            total = 0.0                # defensive: NaN compares false above
            for j in range(m):
                total += x[j]
            if not isfinite(total):
                return False
            _fit(jacobian, tau, lo, hi, x, fit)
            return True
        value = x[release]             # freed, x_j stays until the next step moves it
        side[release] = 0
        for i in range(m):
            rest[i] = rest[i] + gram[release, i] * value
        a = k
        while a > 0 and free[a - 1] > release:
            free[a] = free[a - 1]
            a -= 1
        free[a] = release
        k += 1
        # step from x toward the sub-problem's minimiser, stopping at the first bound it meets
        while k > 0:
            found = _sub_solve(gram, rest, x, free, k, lo, hi, root, sub, rhs, low, kept, z,
                               null)
            if found == 0:
                return False
            exact = exact and found == 1
            alpha, block, block_side = 1.0, -1, 0
            for a in range(k):
                j = free[a]
                zj = z[a]
                if zj < lo[j]:
                    step = (lo[j] - x[j]) / (zj - x[j])
                    if step < alpha:
                        alpha, block, block_side = step, j, -1
                elif zj > hi[j]:
                    step = (hi[j] - x[j]) / (zj - x[j])
                    if step < alpha:
                        alpha, block, block_side = step, j, 1
            if block < 0:
                for a in range(k):
                    x[free[a]] = z[a]
                break
            if block == release and alpha <= 0.0:
                return False                   # no progress off the released bound: cycling
            for a in range(k):
                j = free[a]
                x[j] = x[j] + alpha * (z[a] - x[j])
            value = x[block] = lo[block] if block_side < 0 else hi[block]
            side[block] = block_side
            for i in range(m):
                rest[i] = rest[i] - gram[block, i] * value
            a = 0
            while free[a] != block:
                a += 1
            for b in range(a, k - 1):
                free[b] = free[b + 1]
            k -= 1
    return False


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
