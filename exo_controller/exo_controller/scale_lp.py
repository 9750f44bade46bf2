"""Largest feasible fraction of a torque demand when the cable Jacobian has a 2-D nullspace.

The allocator's saturation LP (`TensionSolver.max_scale`): the largest s in [0, 1] with

    A T = tau_base + s tau_extra,   t_min <= T <= t_max,

for A (n, n + 2) of full rank. With T = T_b + s T_e + N a (T_b = A^+ tau_base, T_e = A^+
tau_extra, N = [n0 n1] orthonormal, paper 002, Eqs. 3-4) the bounds are m slabs in the
a-plane whose offsets move linearly with s. By Helly's theorem convex sets of the plane meet
exactly when every three of them do, and three slabs p, q, r meet exactly when the box of
their bounds meets the plane {x : nu . x = 0} of their linear dependency nu = n0_pqr x n1_pqr
(the cross product of the two basis columns restricted to those rows, so nu . N_pqr = 0), i.e.

    nu . (T_b + s T_e)  in  [sum min(nu_l lo_l, nu_l hi_l), sum max(nu_l lo_l, nu_l hi_l)].

Each of the C(m, 3) triples (20 for cable4) gives an interval of s; their intersection is the
feasible set of s, exactly (no iteration; only a bound whose nu . T_e is at rounding level
counts as parallel to the ray). The triple that bounds s is the
LP's active set: nu = A^T w, and w = (A A^T)^-1 A nu is the separating direction in torque
space (the equality multipliers of the LP) that `TensionSolver.surely_infeasible` needs.

Hand-written because a conic / LP solver spends more in its set-up and iterations on this
3-variable problem than one small SVD and 20 ratios take (on the saturated ticks of the cable4
bench bag, interleaved: Clarabel's `max_scale` median 116 us, this one 76 us, and the
certificate that follows 47 -> 17 us); Clarabel stays the solver for other shapes and the
cross-check in the tests.
"""
from __future__ import annotations

from functools import lru_cache
from itertools import combinations
from typing import Optional

import numpy as np

from .feasibility import Svd2D, svd_2d
from .polygon_qp import feasible_tol

__all__ = ['ScaleLP2D', 'ScaleSolution', 'max_scale_2d']

_PARALLEL_RTOL = 1e-12    # |nu . T_e| <= this * ||nu||_1 * max |T_e|: nu . T_e = 0 up to rounding


class ScaleSolution:
    """The answer of `max_scale_2d`: scale in [0, 1], or None when tau_base itself is not
    admissible; multipliers_nm (n,) the separating direction w in torque space (None when no
    triple bounds s: tau_extra moves no bound); binding: the triple's cables."""

    __slots__ = ('scale', 'multipliers_nm', 'binding')

    def __init__(self, scale: Optional[float], multipliers_nm: Optional[np.ndarray],
                 binding: Optional[tuple]) -> None:
        self.scale = scale
        self.multipliers_nm = multipliers_nm
        self.binding = binding


@lru_cache(maxsize=8)
def _triples(m: int):
    """The C(m, 3) cable triples and the flat indices into an antisymmetric (m, m) D (D_qr =
    n0_q n1_r - n1_q n0_r) that lay out each triple's nu as a row of m (zeros from D's
    diagonal off the triple)."""
    triples = tuple(combinations(range(m), 3))
    index = np.empty((len(triples), m), dtype=np.intp)
    for t, (p, q, r) in enumerate(triples):
        index[t] = np.arange(m) * (m + 1)
        index[t, p], index[t, q], index[t, r] = q * m + r, r * m + p, p * m + q
    return triples, index


class ScaleLP2D:
    """`max_scale_2d` for fixed bounds t_min, t_max (m,) [N] and tolerance `tol` [N]: the box's
    centre and half-widths kept, so a call is the SVD and the triples' ratios. Not reentrant
    (one work buffer), like the solver workspaces of `TensionSolver`."""

    def __init__(self, t_min: np.ndarray, t_max: np.ndarray, tol: float) -> None:
        self.t_min, self.t_max, self.tol = t_min, t_max, float(tol)
        self._mid = 0.5 * (t_max + t_min)
        self._rad = 0.5 * (t_max - t_min)
        self._half = np.stack([self._rad, self._rad + self.tol, np.ones_like(self._rad)], axis=1)
        self._box = np.empty((3, t_min.shape[0]))            # rows mid, T_b, T_e of a call
        self._box[0] = self._mid

    def solve(self, jacobian: np.ndarray, tau_pair: np.ndarray,
              svd: Optional[Svd2D] = None) -> Optional[ScaleSolution]:
        """max s in [0, 1] with tau_pair[0] + s tau_pair[1] admissible through `jacobian` (n,
        n + 2), finite float arrays; None unless A has that shape and full rank (the caller's
        general LP then decides). tau_base counts as admissible when every bound widened by
        `tol` admits it; s itself is exact (no widening), clipped to [0, 1]. `svd`: the
        `feasibility.svd_2d` of this `jacobian` (the same SVD), used instead of a new one."""
        n, m = jacobian.shape
        if m != n + 2 or n == 0 or m != self._mid.shape[0]:
            return None
        if svd is None or svd.jacobian is not jacobian:
            svd = svd_2d(jacobian)
            if svd is None:
                return None
        u, sv, vt = svd.u, svd.sv, svd.vt
        head = vt[:n]
        np.matmul((tau_pair @ u) / sv, head, out=self._box[1:])   # T_b, T_e; paper 002, Eq. 3
        d_mat = vt[n][:, None] * vt[n + 1]                   # n0_q n1_r (np.multiply.outer is
        d_mat = d_mat - d_mat.T                               # slower, the same products)
        triples, index = _triples(m)
        nu = d_mat.take(index)                                # (C, m), one triple a row
        along = (nu @ self._box.T).tolist()                   # nu . (mid, T_b, T_e)
        half = (np.abs(nu) @ self._half).tolist()             # |nu| . (rad, rad + tol, 1)
        # nu . T_e below this times ||nu||_1 is rounding: that bound is parallel to the ray
        flat = _PARALLEL_RTOL * max(map(abs, self._box[2].tolist()))
        low, high, best, binding = 0.0, 1.0, float('inf'), -1
        for t, ((c, b, d), (ar, slack, size)) in enumerate(zip(along, half)):
            # nu . T = nu . (T_b + s T_e) within nu . mid -+ |nu| . rad: s d in [e - ar, e + ar]
            e = c - b
            if d > flat * size:
                upper, wide_low, wide_high = (e + ar) / d, (e - slack) / d, (e + slack) / d
            elif d < -flat * size:
                upper, wide_low, wide_high = (e - ar) / d, (e + slack) / d, (e - slack) / d
            elif -slack <= e <= slack:
                continue
            else:
                return ScaleSolution(None, None, None)    # no s moves this bound inside
            if upper < best:
                best, binding = upper, t
            if wide_low > low:
                low = wide_low
            if wide_high < high:
                high = wide_high
        if not low <= high:                                   # also NaN
            return ScaleSolution(None, None, None)
        if binding < 0:
            return ScaleSolution(1.0, None, None)
        w = u @ ((head @ nu[binding]) / sv)                   # A^T w = nu
        scale = low if best < low else (1.0 if best > 1.0 else best)
        return ScaleSolution(scale, w, triples[binding])


def max_scale_2d(jacobian: np.ndarray, tau_base: np.ndarray, tau_extra: np.ndarray,
                 t_min: np.ndarray, t_max: np.ndarray,
                 tol: Optional[float] = None) -> Optional[ScaleSolution]:
    """`ScaleLP2D(t_min, t_max, tol).solve(jacobian, [tau_base, tau_extra])`; tol defaults to
    the polygon solvers' bound tolerance `polygon_qp.feasible_tol(t_max)`."""
    t_min, t_max = np.asarray(t_min, dtype=float), np.asarray(t_max, dtype=float)
    return ScaleLP2D(t_min, t_max, feasible_tol(t_max) if tol is None else tol).solve(
        np.asarray(jacobian, dtype=float), np.array([tau_base, tau_extra], dtype=float))
