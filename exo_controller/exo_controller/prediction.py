"""Delay compensation: the measured state predicted to the instant the next command will act.

A torque law computed on a state that is d_s old and applied d_c after it is sent acts on the
arm as if the loop had a delay d_s + d_c; any feedback term whose rate (gain / inertia) is well
above 1 / (d_s + d_c) then oscillates (the arm "flails" on a busy machine). Both parts are
measured: d_s from the joint state's stamp (the instant of the measurement), d_c by the bridge
(command stamp to application, reported in its diagnostics). `StatePredictor` integrates the
arm's own model, M(q) qdd + C(q, qd) qd + g(q) = tau, from the measured state over
[stamp, now + d_c] (semi-implicit Euler; M^-1 and C qd + g from pinocchio once per 10 ms
segment, the first at the measured state and shared with the next cycle's `observe`), with
the torques this controller commanded over that interval, each taken to act d_c after it was
sent. The law then acts on the state the arm will have when the command lands: a Smith
predictor with the rigid-body model as the plant. What it cannot know
(the spread of the delays) is left to the delay budget of the gains (`delay_budget`). What the
model lacks (a payload, friction beyond the configured viscous and Coulomb terms) shows as the difference between where the previous
measurement's prediction put the arm and where the next measurement found it: `observe` turns
it into a per-joint acceleration bias, low-pass filtered, that the prediction adds (a
disturbance observer); it is bounded by `max_bias_rad_s2`. The prediction read is the one the
previous cycle made from the previous measurement: it reaches that cycle's time plus the
command delay, so it covers the next measurement's stamp and `observe` integrates nothing,
unless the states stalled (then, and after a reset, the window is integrated).
"""
from __future__ import annotations

import bisect
import math
from typing import Optional, Tuple

import numpy as np
import pinocchio as pin

from .errors import ControllerInputError

__all__ = ['StatePredictor']


class StatePredictor:
    """Forward prediction of (q, v) with the commanded torque history (semi-implicit Euler,
    the model terms per `MODEL_SUBSTEPS` substeps).

    step_s: integration step [s]; max_horizon_s: longest prediction (a state older than that
    is predicted only that far: the caller treats such a state as stale); history: commands
    kept.
    """

    MODEL_SUBSTEPS = 4      # substeps per evaluation of M^-1 and h (10 ms at step_s)

    def __init__(self, robot, step_s: float = 0.0025, max_horizon_s: float = 0.25,
                 history: int = 256, bias_time_constant_s: float = 0.5,
                 max_bias_rad_s2: float = 10.0, viscous_friction=0.0,
                 coulomb_friction=0.0) -> None:
        for name, val in (('step_s', step_s), ('max_horizon_s', max_horizon_s)):
            if not (math.isfinite(val) and val > 0.0):
                raise ControllerInputError(f'prediction {name}={val} must be finite and > 0')
        self.model = robot.model
        self.data = robot.model.createData()
        self.step_s = float(step_s)
        self.max_horizon_s = float(max_horizon_s)
        self.lower = np.asarray(robot.lower, dtype=float)
        self.upper = np.asarray(robot.upper, dtype=float)
        self._lower, self._upper = self.lower.tolist(), self.upper.tolist()
        self._history = int(history)
        self._sent: list = []          # send times [s], increasing
        self._tau: list = []
        self.bias_time_constant_s = float(bias_time_constant_s)
        self.max_bias_rad_s2 = float(max_bias_rad_s2)
        self.bias = np.zeros(robot.nq)
        self.viscous = np.broadcast_to(np.asarray(viscous_friction, dtype=float), (robot.nq,))
        self.coulomb = np.broadcast_to(np.asarray(coulomb_friction, dtype=float), (robot.nq,))
        for name, arr in (('viscous_friction', self.viscous), ('coulomb_friction', self.coulomb)):
            if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
                raise ControllerInputError(f'prediction {name}={arr.tolist()} must be >= 0')
        self._friction = bool(np.any(self.viscous > 0) or np.any(self.coulomb > 0))
        self._viscous, self._coulomb = self.viscous.tolist(), self.coulomb.tolist()
        self._last: Optional[tuple] = None     # the previous measurement (q, v, stamp)
        self._terms_key: Optional[tuple] = None
        self._terms: Optional[tuple] = None
        # the last prediction: (stamp, horizon, q, v it started from, substep h, per joint the
        # velocities at the substep ends, the first the start's)
        self._prediction: Optional[tuple] = None

    def reset(self) -> None:
        """Forget the command history and the bias (e.g. after a state fault)."""
        self._sent, self._tau = [], []
        self.bias[:] = 0.0
        self._last = None
        self._prediction = None

    def retune(self, other: 'StatePredictor') -> None:
        """Take `other`'s friction and horizon, keeping this one's history and bias."""
        self.max_horizon_s = other.max_horizon_s
        self.viscous, self.coulomb, self._friction = other.viscous, other.coulomb, other._friction
        self._viscous, self._coulomb = other._viscous, other._coulomb
        self._terms_key = None
        self._prediction = None

    def observe(self, q, v, stamp_s: float, command_delay_s: float) -> None:
        """A new measurement: update the acceleration bias from the previous one's prediction.

        The bias follows the residual acceleration r = b + (v - v_pred) / dt, v_pred being the
        prediction with the bias b (where the friction and the stops are not engaged, the
        prediction without it plus b dt): b += alpha (r - b), alpha = dt / (dt + tau). v_pred is
        read off the last `predict`'s substeps when it started from the previous measurement
        and reached this one (linear between the two substep ends around it), else integrated.
        q, v: arrays, or lists of floats (taken as they are, the joint controller's form).
        """
        v_list = list(v) if type(v) is list else np.asarray(v, dtype=float).tolist()
        last, self._last = self._last, (list(q) if type(q) is list else
                                        np.asarray(q, dtype=float).tolist(), v_list,
                                        float(stamp_s))
        if last is None or not self._tau:
            return
        dt = stamp_s - last[2]
        if not 0.0 < dt <= self.max_horizon_s:
            return
        bias = self.bias.tolist()
        pred = self._prediction
        if (pred is not None and pred[0] == last[2] and dt <= pred[1] and pred[2] == last[0]
                and pred[3] == last[1]):
            h, trajectory = pred[4], pred[5]
            x = dt / h
            k = min(int(x), len(trajectory[0]) - 2)
            frac = x - k
            v_pred = [vs[k] + frac * (vs[k + 1] - vs[k]) for vs in trajectory]
        else:
            v_pred = self._euler(last[0], last[1], last[2], dt, command_delay_s, bias)[1]
        alpha = dt / (dt + self.bias_time_constant_s)
        limit = self.max_bias_rad_s2
        neg_limit = -limit
        # per joint: clip(bias + alpha (v - v_pred) / dt, +-limit) (a NaN stays NaN)
        for i, (b, v_i, p_i) in enumerate(zip(bias, v_list, v_pred)):
            b = b + alpha * ((v_i - p_i) / dt)
            bias[i] = limit if b > limit else (neg_limit if b < neg_limit else b)
        self.bias = np.array(bias)

    def record(self, sent_s: float, tau: np.ndarray) -> None:
        """A torque command sent at `sent_s` (loop time base)."""
        if self._sent and sent_s < self._sent[-1]:
            self.reset()
        self._sent.append(float(sent_s))
        self._tau.append(np.array(tau, dtype=float))
        if len(self._sent) > self._history:
            del self._sent[0], self._tau[0]

    def predict(self, q, v, stamp_s: float, until_s: float,
                command_delay_s: float) -> Tuple[np.ndarray, np.ndarray, float]:
        """(q, v) at `until_s` from the state measured at `stamp_s`, and the horizon used [s].

        Without any command recorded, or for a horizon <= 0, the measured state is returned.
        """
        horizon = min(until_s - stamp_s, self.max_horizon_s)
        if horizon <= 0.0 or not self._tau:
            return np.array(q, dtype=float), np.array(v, dtype=float), 0.0
        q = list(q) if type(q) is list else np.asarray(q, dtype=float).tolist()
        v = list(v) if type(v) is list else np.asarray(v, dtype=float).tolist()
        q_end, v_end, h, trajectory = self._euler(q, v, stamp_s, horizon, command_delay_s,
                                                  self.bias.tolist())
        self._prediction = (float(stamp_s), horizon, q, v, h, trajectory)
        return np.array(q_end), np.array(v_end), horizon

    def _model_terms(self, q: list, v: list) -> tuple:
        """(M(q)^-1, -M(q)^-1 h(q, v) with h = C(q, v) v + g(q), diag(M(q)^-1)) at one state,
        the last two as lists; the newest measured state's are kept (`observe`, when it has to
        integrate, starts from the state the previous `predict` started from)."""
        if self._terms_key != (q, v):
            self._terms_key, self._terms = (list(q), list(v)), self._evaluate(q, v)
        return self._terms

    def _evaluate(self, q: list, v: list) -> tuple:
        q_arr = np.array(q)
        minv = pin.computeMinverse(self.model, self.data, q_arr)
        nle = pin.nonLinearEffects(self.model, self.data, q_arr, np.array(v))
        return minv, (-minv.dot(nle)).tolist(), minv.diagonal().tolist()

    def _integrate(self, q, v, t: float, horizon: float, command_delay_s: float, bias=None,
                   lists: bool = False):
        """`_euler` from (q, v) at `t`: fresh arrays (q, v), or lists if `lists`."""
        q_list = list(q) if type(q) is list else np.asarray(q, dtype=float).tolist()
        v_list = list(v) if type(v) is list else np.asarray(v, dtype=float).tolist()
        bias_list = None if bias is None else np.asarray(bias, dtype=float).tolist()
        q_list, v_list = self._euler(q_list, v_list, t, horizon, command_delay_s, bias_list)[:2]
        return (q_list, v_list) if lists else (np.array(q_list), np.array(v_list))

    def _euler(self, q: list, v: list, t: float, horizon: float, command_delay_s: float,
               bias: Optional[list]) -> tuple:
        """Semi-implicit Euler over `horizon` from (q, v) at `t` (lists, not changed):
        (q, v) at the end as lists, the substep h and per joint the velocities at the substep
        ends (the first the start's).

        The model terms M^-1 and h = C v + g are evaluated once per `MODEL_SUBSTEPS` substeps
        (at the start of each such segment, the first at the given state) instead of one ABA
        per substep: over 10 ms the arm moves too little for them to change much
        (tests/exo_controller/test_prediction.py bounds the difference to the ABA integrator
        it replaced, the arm's own fine-step motion being the reference). Within a segment
        the substep accelerations ``qdd_k = M^-1 tau(t_k) + (-M^-1 h + bias)`` are then known
        beforehand and the joints decouple, so each joint runs its substeps in plain floats
        (a 4- to 6-element numpy operation costs more than its arithmetic), the operations
        in the same order as the vector form ``v += h qdd; v *= visc; v -= clip(v, -dv, dv);
        q += h v`` and the hard stops.
        """
        n_steps = max(1, int(math.ceil(horizon / self.step_s - 1e-9)))
        h = horizon / n_steps
        q_list, v_list = list(q), list(v)
        trajectory = [[v_i] for v_i in v_list]
        sent, taus = self._sent, self._tau
        # torque acting at each substep's middle: the last one sent command_delay_s before it
        t_act = t + 0.5 * h - command_delay_s
        last = len(sent) - 1
        i = max(bisect.bisect_right(sent, t_act) - 1, 0)
        index = []
        for k in range(n_steps):
            t_k = t_act + k * h
            while i < last and sent[i + 1] <= t_k:
                i += 1
            index.append(i)
        friction, lower, upper = self._friction, self._lower, self._upper
        viscous, coulomb = self._viscous, self._coulomb
        segment = self.MODEL_SUBSTEPS
        for k0 in range(0, n_steps, segment):
            steps = index[k0:k0 + segment]
            minv, free, minv_diag = (self._model_terms(q_list, v_list) if k0 == 0
                                     else self._evaluate(q_list, v_list))
            if bias is not None:
                free = [f + b for f, b in zip(free, bias)]
            # each command's velocity step h qdd, qdd = M^-1 tau + (-M^-1 h + bias) (M^-1
            # symmetric), then per substep
            dv_of = {}
            for j in steps:
                if j not in dv_of:
                    dv_of[j] = [h * (a + f) for a, f in zip(minv.dot(taus[j]).tolist(), free)]
            # per joint, its substep velocity steps
            columns = zip(*[dv_of[j] for j in steps])
            if friction:    # viscous (implicit) and sticking Coulomb friction, as the arm has
                for i, steps_i in enumerate(columns):
                    q_i, v_i, lo, hi, d = q_list[i], v_list[i], lower[i], upper[i], minv_diag[i]
                    append = trajectory[i].append
                    visc = 1.0 / (1.0 + h * viscous[i] * d)
                    dv = h * coulomb[i] * d
                    neg_dv = -dv
                    for step in steps_i:
                        v_i = (v_i + step) * visc
                        if v_i > dv:
                            v_i = v_i - dv
                        elif v_i < neg_dv:
                            v_i = v_i + dv
                        else:       # sticks (a NaN stays NaN)
                            v_i = v_i - v_i
                        q_i = q_i + h * v_i
                        if q_i < lo:        # the hard stops, as the arm has them
                            q_i, v_i = lo, (v_i if v_i > 0.0 else 0.0)
                        elif q_i > hi:
                            q_i, v_i = hi, (v_i if v_i < 0.0 else 0.0)
                        append(v_i)
                    q_list[i], v_list[i] = q_i, v_i
            else:
                for i, steps_i in enumerate(columns):
                    q_i, v_i, lo, hi = q_list[i], v_list[i], lower[i], upper[i]
                    append = trajectory[i].append
                    for step in steps_i:
                        v_i = v_i + step
                        q_i = q_i + h * v_i
                        if q_i < lo:
                            q_i, v_i = lo, (v_i if v_i > 0.0 else 0.0)
                        elif q_i > hi:
                            q_i, v_i = hi, (v_i if v_i < 0.0 else 0.0)
                        append(v_i)
                    q_list[i], v_list[i] = q_i, v_i
        return q_list, v_list, h, trajectory
