"""Hyperbolic-tangent (HTF) torque smoothing, paper 001 Sec. 2.3, Eqs. 7-9 and Table 1.

A torque step from tau_m0 to tau_md is replaced by an S-shaped ramp
``tau_q = tau_m0 + 0.5 (tau_md - tau_m0) [1 + tanh(f)]`` whose argument f runs over [-5, 5]:

- Method 1 (interval mapping, Eqs. 7-8): ``f = 10 (tau_m - tau_m0) / (tau_md - tau_m0) - 5``;
- Method 2 (step by step, Eq. 9): ``f(k, alpha) = 5 k / alpha - 5`` with ``alpha = N / 2`` and
  k = 0..N, so the new value is reached in N sampling periods (Table 1 lists f for N = 2..10).

As printed, 0.5 [1 + tanh(-5)] = 4.5e-5 and 0.5 [1 + tanh(5)] = 1 - 4.5e-5, so the ramp would
start and end 4.5e-5 of the step away from tau_m0 and tau_md. `htf_fraction` rescales the
tanh by those two values (``exact_ends=True``, the default) so that k = 0 gives tau_m0 and
k = N gives exactly tau_md: the joint never jumps at either end of a ramp. The arguments f are
those of Table 1 either way.

`HtfSmoother` applies Method 2 online, per joint: a step is a demand that departs from the
linear extrapolation of the two previous demands by more than `step_threshold_nm` (a
discontinuity, not the smooth evolution of a feedback law, however fast, which passes
through). A step starts a ramp from the torque currently output, over N cycles; while
ramping, the end value follows the demand, so a moving demand is never held back more than N
cycles, and a ramp runs to its end before another can start.
`ramp_from(tau)` starts a ramp explicitly, e.g. from zero after enable or fault recovery, or
when the controller switches law.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from .errors import ControllerInputError

__all__ = ['HTF_STEPS', 'htf_argument', 'htf_arguments', 'htf_fraction', 'htf_interval',
           'htf_ramp', 'HtfSmoother']

HTF_STEPS = (2, 4, 6, 8, 10)
_T5 = float(np.tanh(5.0))


def _check_steps(steps: int) -> int:
    if int(steps) != steps or steps < 1:
        raise ControllerInputError(f'htf_steps={steps} must be a positive integer '
                                   f'(paper 001 uses {HTF_STEPS})')
    return int(steps)


def htf_argument(k, steps: int) -> np.ndarray:
    """f(k, alpha) = 5 k / alpha - 5 with alpha = N / 2 (paper 001, Eq. 9)."""
    steps = _check_steps(steps)
    alpha = steps / 2.0
    return 5.0 * np.asarray(k, dtype=float) / alpha - 5.0


def htf_arguments(steps: int) -> np.ndarray:
    """The row of Table 1 for N = `steps`: f(k, N/2) for k = 0..N, shape (N + 1,)."""
    steps = _check_steps(steps)
    return htf_argument(np.arange(steps + 1), steps)


def htf_fraction(f, exact_ends: bool = True) -> np.ndarray:
    """0.5 [1 + tanh(f)] for f in [-5, 5]; rescaled to exactly 0 at -5 and 1 at 5 by default."""
    f = np.clip(np.asarray(f, dtype=float), -5.0, 5.0)
    if exact_ends:
        return 0.5 * (1.0 + np.tanh(f) / _T5)
    return 0.5 * (1.0 + np.tanh(f))


def htf_interval(tau_m, tau_m0, tau_md, exact_ends: bool = True) -> np.ndarray:
    """Method 1 (paper 001, Eqs. 7-8): map tau_m in [tau_m0, tau_md] to the smoothed tau_q.

    Where tau_md == tau_m0 there is no step and tau_q = tau_md.
    """
    tau_m, tau_m0, tau_md = np.broadcast_arrays(*(np.asarray(a, dtype=float)
                                                  for a in (tau_m, tau_m0, tau_md)))
    span = tau_md - tau_m0
    safe = np.where(span == 0.0, 1.0, span)
    f = 10.0 * (tau_m - tau_m0) / safe - 5.0          # Eq. 7
    out = tau_m0 + span * htf_fraction(f, exact_ends)  # Eq. 8
    return np.where(span == 0.0, tau_md, out)


def htf_ramp(tau_m0, tau_md, steps: int, exact_ends: bool = True) -> np.ndarray:
    """Method 2 (paper 001, Eq. 9): tau_q(k) for k = 0..N, shape (N + 1,) + shape of the torques."""
    f = htf_arguments(steps)
    tau_m0 = np.asarray(tau_m0, dtype=float)
    tau_md = np.asarray(tau_md, dtype=float)
    frac = htf_fraction(f, exact_ends).reshape((-1,) + (1,) * tau_m0.ndim)
    return tau_m0 + (tau_md - tau_m0) * frac


class HtfSmoother:
    """Per-joint online HTF ramp (Method 2) applied to every torque step.

    `steps` N: ramp length in cycles (0 or 1 disables smoothing). `step_threshold_nm`: a change
    of the demand between consecutive cycles larger than this (per joint, N m) is a step.
    """

    def __init__(self, n: int, steps: int, step_threshold_nm=0.5, exact_ends: bool = True) -> None:
        if steps < 0 or int(steps) != steps:
            raise ControllerInputError(f'htf_steps={steps} must be an integer >= 0')
        self.n = int(n)
        self.steps = int(steps)
        self.threshold = np.broadcast_to(np.asarray(step_threshold_nm, dtype=float),
                                         (self.n,)).copy()
        if np.any(~np.isfinite(self.threshold)) or np.any(self.threshold < 0.0):
            raise ControllerInputError(f'step_threshold_nm={step_threshold_nm} must be >= 0')
        self._threshold = self.threshold.tolist()
        self._fractions = (htf_fraction(htf_arguments(self.steps), exact_ends)
                           if self.steps >= 2 else np.array([0.0, 1.0]))
        self._start = np.zeros(self.n)
        self._k = np.full(self.n, len(self._fractions) - 1)
        self._settled = True          # every joint at the end of its ramp
        # the demand history as lists of floats: the last demand (None before the first) and
        # the one before it (None if none); the output array, None while it is the last demand
        # (a settled cycle passes the demand through in plain floats, no arrays kept)
        self._last_list: Optional[list] = None
        self._prev_list: Optional[list] = None
        self._out: Optional[np.ndarray] = None

    @property
    def enabled(self) -> bool:
        return self.steps >= 2

    @property
    def ramping(self) -> np.ndarray:
        """(n,) bool: joints whose ramp has not reached its end value yet."""
        return self._k < len(self._fractions) - 1

    @property
    def output(self) -> Optional[np.ndarray]:
        """The last torque output (a copy), None before the first."""
        if self._out is not None:
            return self._out.copy()
        return None if self._last_list is None else np.array(self._last_list)

    def reset(self) -> None:
        """Forget the history: the next demand passes through unsmoothed."""
        self._k[:] = len(self._fractions) - 1
        self._settled = True
        self._last_list = self._prev_list = None
        self._out = None

    def ramp_from(self, tau_from, joints=None) -> None:
        """Treat `tau_from` (N m, (n,)) as the torque output now (k = 0) and ramp from it.

        The next N calls of `step` move from `tau_from` to the demand along Eq. 9.
        """
        tau_from = np.broadcast_to(np.asarray(tau_from, dtype=float), (self.n,))
        mask = np.ones(self.n, bool) if joints is None else np.asarray(joints, bool)
        if not self.enabled:
            return
        self._start = np.where(mask, tau_from, self._start)
        self._k = np.where(mask, 0, self._k)
        self._settled = bool((self._k >= len(self._fractions) - 1).all())
        last = None if self._last_list is None else np.array(self._last_list)
        output = self._out if self._out is not None else last
        self._out = tau_from.copy() if output is None else np.where(mask, tau_from, output)
        last = tau_from.copy() if last is None else np.where(mask, tau_from, last)
        self._last_list = self._prev_list = last.tolist()

    def step(self, demand, demand_list: Optional[list] = None) -> np.ndarray:
        """The torque to output this cycle for the demanded `demand` (n,) [N m]; `demand_list`:
        the same values as a list of floats, if the caller has them."""
        demand = np.asarray(demand, dtype=float)
        if not self.steps >= 2:
            self._out = demand.copy()
            return demand.copy()
        last = self._last_list
        if last is None:
            self._last_list, self._prev_list, self._out = demand.tolist(), None, None
            return demand.copy()
        if demand_list is None:
            demand_list = demand.tolist()
        if self._settled:   # no ramp running: does one start? (the vector form's test, in floats)
            prev = self._prev_list
            if prev is None:
                for d, a, th in zip(demand_list, last, self._threshold):
                    if abs(d - a) > th:
                        break
                else:
                    self._prev_list, self._last_list, self._out = last, demand_list, None
                    return demand.copy()
            else:
                for d, a, b, th in zip(demand_list, last, prev, self._threshold):
                    if abs(d - (2.0 * a - b)) > th:
                        break
                else:
                    self._prev_list, self._last_list, self._out = last, demand_list, None
                    return demand.copy()
        return self._ramp_step(demand, demand_list)

    def _ramp_step(self, demand: np.ndarray, demand_list: list) -> np.ndarray:
        """`step` in the vector form: a step (a departure from the trend of the last two
        demands beyond the threshold) starts a ramp from the output; ramps advance one k."""
        last = len(self._fractions) - 1
        last_demand = np.array(self._last_list)
        trend = last_demand if self._prev_list is None else \
            2.0 * last_demand - np.array(self._prev_list)
        output = self._out if self._out is not None else last_demand
        steps = np.abs(demand - trend) > self.threshold
        jump = steps & (self._k >= last)
        if np.any(jump):
            self._start = np.where(jump, output, self._start)
            self._k = np.where(jump, 0, self._k)
        self._k = np.minimum(self._k + 1, last)
        frac = self._fractions[self._k]
        out = np.where(self._k >= last, demand, self._start + frac * (demand - self._start))
        self._prev_list, self._last_list = self._last_list, demand_list
        self._out = out
        self._settled = bool((self._k >= last).all())
        return out.copy()
        last = len(self._fractions) - 1
        trend = self._last_demand if self._prev_demand is None else \
            2.0 * self._last_demand - self._prev_demand
        steps = np.abs(demand - trend) > self.threshold
        jump = steps & (self._k >= last)
        if np.any(jump):
            self._start = np.where(jump, self._output, self._start)
            self._k = np.where(jump, 0, self._k)
        self._k = np.minimum(self._k + 1, last)
        frac = self._fractions[self._k]
        out = np.where(self._k >= last, demand, self._start + frac * (demand - self._start))
        self._prev_demand, self._prev_list = self._last_demand, self._last_list
        self._last_demand = demand.copy()
        self._last_list = demand_list
        self._output = out
        self._settled = bool((self._k >= last).all())
        return out.copy()
