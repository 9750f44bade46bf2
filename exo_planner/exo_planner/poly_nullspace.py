"""4th-order polynomial point-to-point with a nullspace parameter per joint (paper 002, Eqs. 6-10).

Per joint, q(t) = a0 + a1 t + a2 t^2 + a3 t^3 + a4 t^4 (Eq. 6) must meet q and qdot at t_i and
t_f: M a = b (Eq. 7), four equations in five unknowns, so a = a_bar + N(M) k (Eq. 8) with the
minimum-norm a_bar = M^T (M M^T)^{-1} b (Eq. 9; computed by SVD least squares) and N(M) the unit
nullspace vector (sign chosen so its t^4 coefficient is positive; for t_i = 0 it is proportional
to t^2 (t - T)^2). One k per joint, chosen in [k_min, k_max] = [-400, 400] to minimise the number
of infeasible samples among `samples` (200) evenly spaced times (Eq. 10).

Feasibility is a callable `feasible(q, qd, qdd) -> (bool, margin)` (for cable4, the tension test
`exo_controller.feasibility.TensionFeasibility`); a sample outside the joint limits also counts
as infeasible when limits are given. The count is piecewise constant in k, so candidates are
ranked by the key (count, total violation, -worst margin): the violation sum of negative
margins and the worst margin are continuous surrogates that steer the search where the count is
flat. Search, within an evaluation budget: k = 0; one coordinate sweep over a grid that is
dense near 0 and spans the whole box; while samples stay infeasible, scrambled Sobol points over
the whole box; then a compass pattern search with halving steps. An evaluation stops early once
the candidate can no longer beat the best count (samples are tried in the order of how far the
nullspace term moves them).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Tuple

import numpy as np
from scipy.stats import qmc

from .errors import PlannerInputError

__all__ = ['PolyNullspaceResult', 'poly_constraint_matrix', 'poly_coefficients',
           'poly_evaluate', 'plan_poly_nullspace', 'Feasibility']

Feasibility = Callable[[np.ndarray, np.ndarray, np.ndarray], Tuple[bool, float]]


def poly_constraint_matrix(t_i: float, t_f: float) -> np.ndarray:
    """M of paper 002, Eq. 7 (4 x 5): rows q(t_i), q(t_f), qdot(t_i), qdot(t_f)."""
    def row(t):
        return [1.0, t, t ** 2, t ** 3, t ** 4]

    def drow(t):
        return [0.0, 1.0, 2.0 * t, 3.0 * t ** 2, 4.0 * t ** 3]

    return np.array([row(t_i), row(t_f), drow(t_i), drow(t_f)], dtype=float)


def poly_coefficients(q_i, q_f, qd_i, qd_f, t_i: float, t_f: float, k) -> tuple:
    """Coefficients a (n, 5) of every joint for nullspace parameters k (n,), Eqs. 7-9.

    Returns (a, a_bar, null) with a = a_bar + null * k[:, None].
    """
    M = poly_constraint_matrix(t_i, t_f)
    b = np.vstack([q_i, q_f, qd_i, qd_f])             # (4, n)
    a_bar = np.linalg.lstsq(M, b, rcond=None)[0].T    # (n, 5), minimum norm, Eq. 9
    null = np.linalg.svd(M)[2][-1]
    null = null * np.sign(null[-1])
    a = a_bar + np.asarray(k, dtype=float)[:, None] * null
    return a, a_bar, null


def poly_evaluate(a: np.ndarray, times) -> tuple:
    """q, qd, qdd (N, n) of coefficient rows a (n, 5) at times (N,)."""
    t = np.asarray(times, dtype=float)[:, None]
    p = t ** np.arange(5)                                           # (N, 5)
    dp = np.hstack([np.zeros_like(t), p[:, :4] * np.arange(1, 5)])
    ddp = np.hstack([np.zeros((t.shape[0], 2)), p[:, :3] * np.array([2.0, 6.0, 12.0])])
    return p @ a.T, dp @ a.T, ddp @ a.T


@dataclass(frozen=True)
class PolyNullspaceResult:
    """The chosen plan and the figures of its search.

    times_s (N,), positions/velocities/accelerations (N, n): the plan at `samples` times.
    infeasible_count: infeasible samples of the chosen k; margin: worst feasibility margin over
    the samples (negative when some are infeasible); count_at_zero/margin_at_zero: the same for
    k = 0; evaluations: candidate k vectors evaluated (some stopped early).
    """

    k: np.ndarray
    coefficients: np.ndarray
    times_s: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    infeasible_count: int
    margin: float
    count_at_zero: int
    margin_at_zero: float
    evaluations: int


def _k_grid(k_min: float, k_max: float, n_log: int = 10) -> np.ndarray:
    span = max(abs(k_min), abs(k_max))
    mags = np.geomspace(min(0.05, span), span, n_log) if span > 0 else np.array([])
    grid = np.concatenate([[0.0], mags, -mags, np.linspace(k_min, k_max, 9)])
    return np.unique(np.clip(grid, k_min, k_max))


def plan_poly_nullspace(q_i, q_f, duration_s: float, feasible: Feasibility,
                        qd_i=None, qd_f=None, samples: int = 200, k_min: float = -400.0,
                        k_max: float = 400.0, lower=None, upper=None,
                        max_evaluations: int = 300, refine: bool = True,
                        n_global: int = 32, t_i: float = 0.0,
                        margin_target: float = np.inf) -> PolyNullspaceResult:
    """Choose k (n,) in [k_min, k_max] minimising infeasible samples (paper 002, Eq. 10).

    q_i, q_f, qd_i, qd_f (n,) [rad, rad/s] at t_i and t_i + duration_s. `n_global` Sobol
    points over the whole box are tried while samples stay infeasible after the sweep; `refine`
    runs the pattern search last (it raises the margin once the count is already 0).
    Candidates rank by infeasible count, then violation, then how far the worst margin falls
    short of `margin_target` (the feasibility's unit, N for cables), then by |k|: once the
    target is met the plan stays the plain polynomial (k = 0), or as close to it as the target
    allows, rather than detouring the arm for margin it does not need. inf: maximise the margin.
    """
    q_i = np.asarray(q_i, dtype=float)
    q_f = np.asarray(q_f, dtype=float)
    n = q_i.size
    qd_i = np.zeros(n) if qd_i is None else np.asarray(qd_i, dtype=float)
    qd_f = np.zeros(n) if qd_f is None else np.asarray(qd_f, dtype=float)
    for name, v in (('q_i', q_i), ('q_f', q_f), ('qd_i', qd_i), ('qd_f', qd_f)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise PlannerInputError(f'{name} must be {n} finite values, got {v!r}')
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise PlannerInputError(f'duration_s={duration_s} must be finite and > 0')
    if int(samples) < 2:
        raise PlannerInputError(f'samples={samples} must be >= 2')
    if not (np.isfinite(k_min) and np.isfinite(k_max) and k_min <= 0.0 <= k_max):
        raise PlannerInputError(f'k range [{k_min}, {k_max}] must be finite and contain 0')
    if np.isnan(margin_target):
        raise PlannerInputError('margin_target must be a number (inf: maximise the margin)')
    if lower is not None:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        for name, v in (('q_i', q_i), ('q_f', q_f)):
            bad = np.flatnonzero((v < lower - 1e-9) | (v > upper + 1e-9))
            if bad.size:
                j = int(bad[0])
                raise PlannerInputError(f'{name}[{j}]={v[j]:.6g} rad outside the joint limits '
                                        f'[{lower[j]:.6g}, {upper[j]:.6g}]')
    t_f = t_i + float(duration_s)
    times = np.linspace(t_i, t_f, int(samples))
    _, a_bar, null = poly_coefficients(q_i, q_f, qd_i, qd_f, t_i, t_f, np.zeros(n))
    P, dP, ddP = poly_evaluate(np.vstack([a_bar, null]), times)   # columns: joints..., null
    base = (P[:, :n], dP[:, :n], ddP[:, :n])
    basis = (P[:, n], dP[:, n], ddP[:, n])
    # try the samples the nullspace term moves most first, so bad candidates stop early
    order = np.argsort(-(np.abs(basis[0]) + np.abs(basis[2]) * 1e-3), kind='stable')

    evaluations = 0

    def evaluate(k: np.ndarray, stop_above: float = np.inf) -> tuple:
        nonlocal evaluations
        evaluations += 1
        q = base[0] + basis[0][:, None] * k
        qd = base[1] + basis[1][:, None] * k
        qdd = base[2] + basis[2][:, None] * k
        if batch is not None:
            return _evaluate_batch(q, qd, qdd)
        count, violation, worst = 0, 0.0, np.inf
        for s in order:
            if lower is not None:
                lim = float(np.min(np.minimum(q[s] - lower, upper - q[s])))
                if lim < 0.0:
                    count += 1
                    violation += 1e3 * -lim + 1.0
                    worst = min(worst, lim)
                    if count > stop_above:
                        return (count, np.inf, np.inf)
                    continue
            ok, margin = feasible(q[s], qd[s], qdd[s])
            margin = float(margin) if np.isfinite(margin) else (1e9 if ok else -1e9)
            worst = min(worst, margin)
            if not ok:
                count += 1
                violation += max(-margin, 0.0) + 1e-9
                if count > stop_above:
                    return (count, np.inf, np.inf)
        return (count, violation, -worst)

    batch = getattr(feasible, 'batch', None)

    def _evaluate_batch(q, qd, qdd) -> tuple:
        # one vectorised feasibility call for all samples (same key as the loop above)
        count, violation, worst = 0, 0.0, np.inf
        inside = np.ones(q.shape[0], dtype=bool)
        if lower is not None:
            lim = np.min(np.minimum(q - lower, upper - q), axis=1)
            outside = lim < 0.0
            inside = ~outside
            count += int(outside.sum())
            violation += float(np.sum(1e3 * -lim[outside] + 1.0))
            if outside.any():
                worst = min(worst, float(lim[outside].min()))
        if inside.any():
            ok, margins = batch(q[inside], qd[inside], qdd[inside])
            ok = np.asarray(ok, dtype=bool)
            margins = np.asarray(margins, dtype=float)
            margins = np.where(np.isfinite(margins), margins, np.where(ok, 1e9, -1e9))
            worst = min(worst, float(margins.min()))
            count += int((~ok).sum())
            violation += float(np.sum(np.maximum(-margins[~ok], 0.0) + 1e-9))
        return (count, violation, -worst)

    k_best = np.zeros(n)
    key_best = evaluate(k_best)
    key_zero = key_best
    budget = int(max_evaluations)

    def rank(key: tuple, k: np.ndarray) -> tuple:
        count, violation, neg_worst = key
        if np.isinf(margin_target):
            return key
        return (count, violation, max(margin_target + neg_worst, 0.0), float(np.linalg.norm(k)))

    def better(key, k) -> bool:
        return rank(key, k) < rank(key_best, k_best)

    grid = _k_grid(k_min, k_max)
    if rank(key_best, k_best)[:3] == (0, 0.0, 0.0):
        grid, n_global, refine = [], 0, False      # k = 0 already meets the target
    for j in range(n):
        for value in grid:
            if evaluations >= budget:
                break
            if value == k_best[j]:
                continue
            k = k_best.copy()
            k[j] = value
            key = evaluate(k, key_best[0])
            if better(key, k):
                k_best, key_best = k, key
    if key_best[0] > 0 and n_global > 0:
        # global stage over the whole box: scrambled Sobol points, cubed so they crowd near 0
        # (where useful k lie for durations of seconds) yet still reach the bounds
        u = qmc.Sobol(d=n, scramble=True, seed=0).random(int(n_global)) * 2.0 - 1.0
        for row in u ** 3:
            if evaluations >= budget or key_best[0] == 0:
                break
            k = np.clip(np.where(row >= 0, row * k_max, -row * k_min), k_min, k_max)
            key = evaluate(k, key_best[0])
            if better(key, k):
                k_best, key_best = k, key
    if refine:
        step = 1.0
        span = k_max - k_min
        step = min(step, span / 4) if span > 0 else 0.0
        while step > 1e-3 and evaluations < budget:
            improved = False
            for j in range(n):
                for sgn in (1.0, -1.0):
                    if evaluations >= budget:
                        break
                    k = k_best.copy()
                    k[j] = float(np.clip(k[j] + sgn * step, k_min, k_max))
                    if k[j] == k_best[j]:
                        continue
                    key = evaluate(k, key_best[0])
                    if better(key, k):
                        k_best, key_best, improved = k, key, True
                        break
            if not improved:
                step *= 0.5
    a = a_bar + null * k_best[:, None]
    q, qd, qdd = poly_evaluate(a, times)
    return PolyNullspaceResult(k=k_best, coefficients=a, times_s=times - t_i, positions=q,
                               velocities=qd, accelerations=qdd,
                               infeasible_count=int(key_best[0]), margin=float(-key_best[2]),
                               count_at_zero=int(key_zero[0]), margin_at_zero=float(-key_zero[2]),
                               evaluations=evaluations)
