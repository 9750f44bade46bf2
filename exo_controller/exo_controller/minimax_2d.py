"""Eq. 13 of paper 002 on a 2-D nullspace, solved in plain floats with an optimality certificate.

With T = T_bar + N m (m in R^2, N orthonormal) the safety allocation is

    min over m of F(m) = max_k ||b_k + S_k m||   s.t.  t_min <= T_bar + N m <= t_max   # Eq. 13

(b_k (3,), S_k (3, 2): the k-th reaction vector scaled by its critical value), the min-max of
the convex quadratics q_k = ||b_k + S_k m||^2 over a convex polygon. On cable4 the S_k are
degenerate: the shoulder moment does not depend on m (S = 0), the elbow force and moment
depend on one and the same combination z = v . m (rank 1, parallel), only the shoulder force
has rank 2; so the optimum is often not unique, and a solver for the general case must not
assume a unique minimiser of any q_k.

An optimum lies on a line where one of the following holds, or at a point:
- a bound of one cable is active (the 2 m bound lines);
- in the interior, only rank-1 quadratics of one direction v and at most one rank-2 one are
  active: on the minimum line v . m = z_k of a rank-1 q_k, on a line z = const where two
  parallel rank-1 ones cross, or on the line where grad q_i of a rank-2 q_i is parallel to v
  (through q_i's minimiser u_i, direction H_i^-1 v);
- the minimiser u_i of a rank-2 q_i, or the point where two rank-2 ones balance
  (lambda q_i + (1 - lambda) q_j minimised with q_i = q_j: a monotone 1-D root in lambda).
On a line, restricted to its segment in the polygon, max_k q_k is the max of 1-D convex
quadratics; its minimum is at a segment end, at one quadratic's vertex or where two cross,
all enumerated. A candidate is accepted by the first-order condition, sufficient for a convex
problem: no feasible direction d (a_e . d <= 0 for the bounds within `tol` of active)
decreases every active q_k (within `_ACTIVE_REL` of the max) faster than `_CERT_REL` times
F^2 over the diameter of the box (convexity then bounds the gap to the optimum of F^2 by
about 1e-9 relative).

Order, cheapest first: the unconstrained candidate u (with one rank-2 q_i and rank-1 ones of
one direction, as on cable4, u is on the parallel-gradient line: moving along v's normal
changes q_i only); if u is inside, it is checked; else the bound lines u violates, the most
violated first (one of them is active at the optimum when F(u) is below it, and one meets
the polygon unless it is empty); then every candidate in the polygon. Anything not
certified (for instance three quadratics active in the interior with two directions, which
cable4 cannot have) returns None, and the caller's general conic solver (Clarabel) decides;
it stays the cross-check in the tests.

The answer depends only on the state, not on earlier calls. Written by hand because the
general solvers spend about 100-200 us per call on interior-point iterations and Python-side
set-up for these 3 unknowns, several times the whole enumeration.
"""
from __future__ import annotations

from typing import Optional

__all__ = ['min_max_norm_2d']

_ACTIVE_REL = 1e-9     # q_k within this (relative) of max_k q_k: active in the certificate
_CERT_REL = 1e-10      # certified when the first-order decrease over the box is below this
_CONSTANT_REL = 1e-12  # ||S_k|| below this times the largest: q_k does not depend on m
_RANK1_REL = 1e-14     # det(H_k) below this times trace(H_k)^2: rank 1
_PARALLEL = 1e-9       # 1 - |v_i . v_j| below this: two rank-1 quadratics of one direction
_INF = float('inf')
_PRUNED = (_INF, 0.0, 0.0)


class _Quad:
    """q(m) = ||b + s0 m0 + s1 m1||^2 and what the candidates need of it."""

    __slots__ = ('b', 's0', 's1', 'flat', 'h', 'g', 'rank', 'point', 'v', 'za', 'zb', 'zc')

    def __init__(self, b, s0, s1) -> None:
        self.b, self.s0, self.s1 = b, s0, s1
        self.flat = (b[0], b[1], b[2], s0[0], s0[1], s0[2], s1[0], s1[1], s1[2])
        h00 = s0[0] * s0[0] + s0[1] * s0[1] + s0[2] * s0[2]
        h01 = s0[0] * s1[0] + s0[1] * s1[1] + s0[2] * s1[2]
        h11 = s1[0] * s1[0] + s1[1] * s1[1] + s1[2] * s1[2]
        g0 = s0[0] * b[0] + s0[1] * b[1] + s0[2] * b[2]
        g1 = s1[0] * b[0] + s1[1] * b[1] + s1[2] * b[2]
        self.h, self.g = (h00, h01, h11), (g0, g1)
        trace = h00 + h11
        det = h00 * h11 - h01 * h01
        if not trace > 0.0:
            self.rank = 0
        elif det > _RANK1_REL * trace * trace:
            self.rank = 2
            self.point = (-(h11 * g0 - h01 * g1) / det, -(h00 * g1 - h01 * g0) / det)
        else:
            # rank 1: q = za z^2 + zb z + zc in z = v . m, v the eigenvector of trace(H)
            self.rank = 1
            half = 0.5 * (h00 - h11)
            root = (half * half + h01 * h01) ** 0.5
            v0, v1 = (h01, root - half) if half < 0.0 else (root + half, h01)
            norm = (v0 * v0 + v1 * v1) ** 0.5
            self.v = (v0 / norm, v1 / norm)
            self.za = trace
            self.zb = 2.0 * (g0 * self.v[0] + g1 * self.v[1])
            self.zc = b[0] * b[0] + b[1] * b[1] + b[2] * b[2]

    def at(self, m0: float, m1: float) -> float:
        b, s0, s1 = self.b, self.s0, self.s1
        r0 = b[0] + s0[0] * m0 + s1[0] * m1
        r1 = b[1] + s0[1] * m0 + s1[1] * m1
        r2 = b[2] + s0[2] * m0 + s1[2] * m1
        return r0 * r0 + r1 * r1 + r2 * r2


def _roots(a: float, b: float, c: float) -> list:
    """Real roots of a s^2 + b s + c, numerically stable; [] when a = b = 0."""
    if a == 0.0:
        return [] if b == 0.0 else [-c / b]
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return []
    q = -0.5 * (b + disc ** 0.5 if b >= 0.0 else b - disc ** 0.5)
    return [0.0] if q == 0.0 else [q / a, c / q]


def _pair(qi: _Quad, qj: _Quad) -> Optional[tuple]:
    """Unconstrained minimiser of max(q_i, q_j) (both rank 2) where both are active: the root
    of phi'(lambda) = q_i - q_j at argmin lambda q_i + (1 - lambda) q_j (decreasing, as phi is
    concave), by Newton kept inside its bracket; None when one of them dominates."""
    (i00, i01, i11), (gi0, gi1) = qi.h, qi.g
    (j00, j01, j11), (gj0, gj1) = qj.h, qj.g
    if qj.at(*qi.point) <= qi.at(*qi.point) or qi.at(*qj.point) <= qj.at(*qj.point):
        return None
    low, high, lam = 0.0, 1.0, 0.5
    m0 = m1 = 0.0
    for _ in range(100):
        mu = 1.0 - lam
        a, b, c = lam * i00 + mu * j00, lam * i01 + mu * j01, lam * i11 + mu * j11
        det = a * c - b * b
        if not det > 0.0:
            return None
        g0, g1 = lam * gi0 + mu * gj0, lam * gi1 + mu * gj1
        m0, m1 = -(c * g0 - b * g1) / det, -(a * g1 - b * g0) / det
        vi, vj = qi.at(m0, m1), qj.at(m0, m1)
        h = vi - vj
        if h > 0.0:
            low = lam
        else:
            high = lam
        if abs(h) <= 1e-15 * (vi + vj) or high - low <= 1e-16:
            break
        w0 = (i00 - j00) * m0 + (i01 - j01) * m1 + gi0 - gj0
        w1 = (i01 - j01) * m0 + (i11 - j11) * m1 + gi1 - gj1
        slope = -2.0 * (c * w0 * w0 - 2.0 * b * w0 * w1 + a * w1 * w1) / det
        step = lam - h / slope if slope < 0.0 else 0.5 * (low + high)
        lam = step if low < step < high else 0.5 * (low + high)
    return m0, m1


class _Problem:
    """The polygon and the quadratics of one call."""

    def __init__(self, quads, t_bar, n0, n1, lo, hi, tol) -> None:
        self.quads, self.t_bar, self.n0, self.n1 = quads, t_bar, n0, n1
        self.lo, self.hi, self.tol = lo, hi, tol
        self.rows = list(zip(t_bar, n0, n1, lo, hi))
        self.slack_rows = [(tb, x0, x1, low - tol, high + tol)
                           for tb, x0, x1, low, high in self.rows]
        self.flat = [q.flat for q in quads]

    def inside(self, m0: float, m1: float) -> bool:
        tol = self.tol
        for tb, x0, x1, low, high in self.rows:
            t = tb + x0 * m0 + x1 * m1
            if not low - tol <= t <= high + tol:
                return False
        return True

    def value(self, m0: float, m1: float) -> float:
        return max([(b0 + x0 * m0 + y0 * m1) ** 2 + (b1 + x1 * m0 + y1 * m1) ** 2
                    + (b2 + x2 * m0 + y2 * m1) ** 2
                    for b0, b1, b2, x0, x1, x2, y0, y1, y2 in self.flat])

    def on_line(self, p0: float, p1: float, d0: float, d1: float, bound: float,
                clip: bool = True):
        """min of max_k q_k on the line p + s d (d a unit vector) inside the polygon (on the
        whole line without `clip`): (value, m0, m1); None when the line misses the polygon or
        its lower bound is above `bound` (then `_PRUNED`)."""
        s_lo, s_hi = -_INF, _INF
        if clip:
            for tb, x0, x1, low, high in self.slack_rows:
                e = tb + x0 * p0 + x1 * p1
                f = x0 * d0 + x1 * d1
                if f > 1e-15:
                    u, w = (low - e) / f, (high - e) / f
                elif f < -1e-15:
                    u, w = (high - e) / f, (low - e) / f
                elif low <= e <= high:
                    continue
                else:
                    return None
                if u > s_lo:
                    s_lo = u
                if w < s_hi:
                    s_hi = w
            if not (s_lo <= s_hi and s_lo > -_INF and s_hi < _INF):
                return None
        coeffs = []
        floor, s_floor = -1.0, 0.0
        for b0, b1, b2, x0, x1, x2, y0, y1, y2 in self.flat:
            e0 = b0 + x0 * p0 + y0 * p1
            e1 = b1 + x1 * p0 + y1 * p1
            e2 = b2 + x2 * p0 + y2 * p1
            f0 = x0 * d0 + y0 * d1
            f1 = x1 * d0 + y1 * d1
            f2 = x2 * d0 + y2 * d1
            a = f0 * f0 + f1 * f1 + f2 * f2
            b1 = 2.0 * (e0 * f0 + e1 * f1 + e2 * f2)
            c = e0 * e0 + e1 * e1 + e2 * e2
            coeffs.append((a, b1, c))
            s = -0.5 * b1 / a if a > 0.0 else 0.0 if s_lo < 0.0 < s_hi else s_lo
            s = s_lo if s < s_lo else s_hi if s > s_hi else s
            least = (a * s + b1) * s + c
            if least > floor:
                floor, s_floor = least, s
        if floor >= bound:
            return _PRUNED
        # the largest clamped minimum is a lower bound on the line; reached: the optimum
        top = max([(a * s_floor + b1) * s_floor + c for a, b1, c in coeffs])
        if top <= floor:
            return top, p0 + s_floor * d0, p1 + s_floor * d1
        points = [s_lo, s_hi, s_floor] if clip else [s_floor]
        count = len(coeffs)
        for k in range(count):
            a, b1, c = coeffs[k]
            if a > 0.0:
                s = -0.5 * b1 / a
                if s_lo < s < s_hi:
                    points.append(s)
            for a2, b2, c2 in coeffs[k + 1:]:
                da, db, dc = a - a2, b1 - b2, c - c2      # crossings: roots of the difference
                if da == 0.0:
                    if db != 0.0:
                        s = -dc / db
                        if s_lo < s < s_hi:
                            points.append(s)
                    continue
                disc = db * db - 4.0 * da * dc
                if disc < 0.0:
                    continue
                half = -0.5 * (db + disc ** 0.5 if db >= 0.0 else db - disc ** 0.5)
                if half == 0.0:
                    continue                                # then s = 0 twice: dc = db = 0
                s = half / da
                if s_lo < s < s_hi:
                    points.append(s)
                s = dc / half
                if s_lo < s < s_hi:
                    points.append(s)
        value, s_best = _INF, 0.0
        for s in points:
            top = -1.0
            for a, b1, c in coeffs:
                q = (a * s + b1) * s + c
                if q > top:
                    top = q
                    if top >= value:
                        break
            if top < value:
                value, s_best = top, s
        return value, p0 + s_best * d0, p1 + s_best * d1

    def certified(self, m0: float, m1: float, value: float, scale_m: float,
                  bounds: bool = True) -> bool:
        """No feasible direction decreases every active q_k (first-order, convex: optimal);
        without `bounds` in the whole plane."""
        if value <= 0.0:
            return True
        cut = value * (1.0 - _ACTIVE_REL)
        grads = []
        for b0, b1, b2, x0, x1, x2, y0, y1, y2 in self.flat:
            r0 = b0 + x0 * m0 + y0 * m1
            r1 = b1 + x1 * m0 + y1 * m1
            r2 = b2 + x2 * m0 + y2 * m1
            if r0 * r0 + r1 * r1 + r2 * r2 >= cut:
                grads.append((2.0 * (x0 * r0 + x1 * r1 + x2 * r2),
                              2.0 * (y0 * r0 + y1 * r1 + y2 * r2)))
        normals = []
        tol = self.tol
        for tb, x0, x1, low, high in (self.rows if bounds else ()):
            t = tb + x0 * m0 + x1 * m1
            if t >= high - tol:
                normals.append((x0, x1))
            if t <= low + tol:
                normals.append((-x0, -x1))
        directions = []
        for a0, a1 in normals:
            directions += [(-a1, a0), (a1, -a0)]
        for k, (g0, g1) in enumerate(grads):
            directions.append((-g0, -g1))
            for h0, h1 in grads[k + 1:]:
                directions += [(h1 - g1, g0 - h0), (g1 - h1, h0 - g0)]
        worst = -_INF
        for d0, d1 in directions:
            norm = (d0 * d0 + d1 * d1) ** 0.5
            if not norm > 0.0:
                continue
            d0, d1 = d0 / norm, d1 / norm
            feasible = True
            for a0, a1 in normals:
                if a0 * d0 + a1 * d1 > 1e-12 * (abs(a0) + abs(a1)):
                    feasible = False
                    break
            if feasible:
                rate = _INF
                for g0, g1 in grads:
                    r = -(g0 * d0 + g1 * d1)
                    if r < rate:
                        rate = r
                if rate > worst:
                    worst = rate
        return worst * scale_m <= _CERT_REL * value


def min_max_norm_2d(vectors: list, t_bar: list, n0: list, n1: list, lo: list, hi: list,
                    tol: float, box_diameter: Optional[float] = None) -> Optional[tuple]:
    """(m0, m1) minimising max_k ||b_k + S_k m|| over lo <= T_bar + m0 n0 + m1 n1 <= hi (within
    `tol` [N]), certified (see the module docstring); None when not certified.

    vectors: per k, (b_k, S_k's first column, its second), 3 floats each; the rest plain-float
    lists of the m cables; box_diameter ||hi - lo|| (computed when not given), the length
    scale of the certificate.
    """
    quads = [_Quad(b, s0, s1) for b, s0, s1 in vectors]
    sizes = [q.h[0] + q.h[2] for q in quads]
    largest = max(sizes, default=0.0)
    if not largest > 0.0:
        return None
    cut = _CONSTANT_REL * _CONSTANT_REL * largest
    quads = [q for q, size in zip(quads, sizes) if size > cut]
    problem = _Problem(quads, t_bar, n0, n1, lo, hi, tol)
    scale_m = (sum([(h - l) ** 2 for l, h in zip(lo, hi)]) ** 0.5 if box_diameter is None
               else box_diameter)
    rank2 = [q for q in quads if q.rank == 2]
    rank1 = [q for q in quads if q.rank == 1]
    points = [q.point for q in rank2]
    for k, qi in enumerate(rank2):
        for qj in rank2[k + 1:]:
            found = _pair(qi, qj)
            if found is not None:
                points.append(found)
    directions = []
    for q in rank1:
        if all(1.0 - abs(q.v[0] * w0 + q.v[1] * w1) > _PARALLEL for w0, w1 in directions):
            directions.append(q.v)
    polar = []
    for qi in rank2:
        h00, h01, h11 = qi.h
        det = h00 * h11 - h01 * h01
        for v0, v1 in directions:
            d0, d1 = (h11 * v0 - h01 * v1) / det, (h00 * v1 - h01 * v0) / det
            norm = (d0 * d0 + d1 * d1) ** 0.5
            polar.append((qi.point[0], qi.point[1], d0 / norm, d1 / norm))
    # a candidate u for the unconstrained minimiser first. With one rank-2 q_i and rank-1 ones
    # of a single direction v (cable4), moving along v's normal changes only q_i, so u is on
    # the line where grad q_i is parallel to v. When u is outside the polygon, a bound that u
    # violates is active at the constrained optimum if F(u) is below it (KKT: an active bound
    # with a positive multiplier separates u), and some such line meets the polygon unless it
    # is empty (the segment from u to a point in it crosses one); the certificate decides.
    if len(rank2) == 1 and len(directions) == 1:
        best = _best(problem, (), polar, _INF, False)[0]
    else:
        best = _best(problem, points, polar + _rank1_lines(rank1), _INF, False)[0]
    if best[0] < _INF:
        u0, u1 = best[1], best[2]
        if problem.inside(u0, u1):
            if problem.certified(u0, u1, best[0], scale_m):
                return u0, u1
        else:
            violated = _bound_lines(problem, u0, u1)
            best, touched = _best(problem, (), violated[:1], _INF, True)
            if best[0] < _INF and problem.certified(best[1], best[2], best[0], scale_m):
                return best[1], best[2]          # often on the most violated one
            best, touched_more = _best(problem, (), violated[1:], _INF, True, best)
            if not (touched or touched_more):
                return None     # the polygon is empty
            if len(violated) > 1 and best[0] < _INF and problem.certified(
                    best[1], best[2], best[0], scale_m):
                return best[1], best[2]
    # not certified: every candidate in the polygon
    best = _best(problem, [p for p in points if problem.inside(*p)],
                 polar + _rank1_lines(rank1), _INF, True)[0]
    best = _best(problem, (), _bound_lines(problem), best[0], True, best)[0]
    if best[0] < _INF and problem.certified(best[1], best[2], best[0], scale_m):
        return best[1], best[2]
    return None


def _rank1_lines(rank1: list) -> list:
    """The minimum line v . m = z_k of every rank-1 q_k and the lines z = const where two of
    one direction cross, as (point, unit direction)."""
    lines = []
    for k, q in enumerate(rank1):
        v0, v1 = q.v
        z = -0.5 * q.zb / q.za
        lines.append((v0 * z, v1 * z, -v1, v0))
        for other in rank1[k + 1:]:
            dot = v0 * other.v[0] + v1 * other.v[1]
            if 1.0 - abs(dot) <= _PARALLEL:
                sign = 1.0 if dot > 0.0 else -1.0
                for z in _roots(q.za - other.za, q.zb - sign * other.zb, q.zc - other.zc):
                    lines.append((v0 * z, v1 * z, -v1, v0))
    return lines


def _best(problem: _Problem, points, lines, bound: float, clip: bool, best=None) -> tuple:
    """(value, m0, m1) of the best candidate point or line below `bound` ((inf, 0, 0) if
    none), and whether any line met the polygon."""
    if best is None:
        best = (bound, 0.0, 0.0)
    touched = False
    for m0, m1 in points:
        value = problem.value(m0, m1)
        if value < best[0]:
            best = (value, m0, m1)
    for line in lines:
        found = problem.on_line(*line, best[0], clip)
        if found is not None:
            touched = True
            if found[0] < best[0]:
                best = found
    return best, touched


def _bound_lines(problem: _Problem, u0: Optional[float] = None, u1: float = 0.0) -> list:
    """The bound lines (point, unit direction) of every cable, or only those the point u
    violates, the most violated first."""
    out = []
    for tb, x0, x1, low, high in problem.rows:
        norm_sq = x0 * x0 + x1 * x1
        if not norm_sq > 1e-24:
            continue
        inv = norm_sq ** -0.5
        for level, sign in ((low, -1.0), (high, 1.0)):
            excess = 1.0 if u0 is None else sign * (tb + x0 * u0 + x1 * u1 - level)
            if excess > 0.0:
                scale = (level - tb) / norm_sq
                out.append((-excess, (x0 * scale, x1 * scale, -x1 * inv, x0 * inv)))
    out.sort(key=lambda item: item[0])
    return [line for _, line in out]
