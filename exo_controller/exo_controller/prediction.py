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

The substeps and the bias update run compiled (`compiled.njit`: `_segment` and `_bias_update`
are compiled, or loaded from numba's cache, at import, never inside a cycle): in plain Python
the predictor alone cost about 1.7 times a computed-torque law. The compiled
code is the same arithmetic in the same order as the vector form the tests hold it to, bit
for bit, and its own source run by the interpreter gives the same bits.
"""
from __future__ import annotations

import math
from typing import Optional, Tuple

import numba
import numpy as np
import pinocchio as pin

from .compiled import njit
from .errors import ControllerInputError

__all__ = ['StatePredictor']

_F8_1D = numba.float64[::1]
_F8_2D = numba.float64[:, ::1]
_BIAS_ARGS = (_F8_1D, _F8_1D, _F8_2D, numba.int64, numba.float64, numba.float64,
              numba.float64, numba.float64)


@njit(numba.void(*_BIAS_ARGS))
def _bias_update(bias, v, trajectory, k, frac, alpha, dt, limit):  # pragma: no cover (compiled)
    """bias = clip(bias + alpha (v - v_pred) / dt, +-limit) per joint, in place (a NaN stays
    NaN), v_pred linear between trajectory's columns k and k + 1 (k < 0: column 0 is v_pred)."""
    for r in range(bias.shape[0]):
        if k < 0:
            p_r = trajectory[r, 0]
        else:
            p_r = trajectory[r, k] + frac * (trajectory[r, k + 1] - trajectory[r, k])
        b = bias[r] + alpha * ((v[r] - p_r) / dt)
        bias[r] = limit if b > limit else (-limit if b < -limit else b)


@njit(numba.int64(_F8_1D, _F8_1D, numba.float64, numba.int64, numba.float64, _F8_1D, _F8_2D,
                  numba.int64, numba.int64, numba.int64, _F8_2D, _F8_1D, _F8_1D, _F8_2D,
                  numba.boolean, _F8_2D, numba.int64, numba.boolean, *_BIAS_ARGS[1:]))
def _segment(q, v, h, n_sub, t_act, sent, taus, count, history, i, minv, nle, bias, limits,
             friction, trajectory, column, pending, v_meas, previous, k_prev, frac, alpha, dt,
             limit):  # pragma: no cover (compiled)
    """`n_sub` substeps of one model segment from (q, v), both changed in place, the first
    substep number `column` of the prediction: per substep k the command acting at its middle
    t_act + k h (the last of the kept commands sent[max(count - history, 0):count] sent by
    then, searched from index i, or from the first if i < 0), its velocity step
    h (M^-1 tau + (-M^-1 nle + bias)), the friction and the hard stops (`limits`' rows: lower,
    upper, viscous, Coulomb); the substep velocities go to trajectory[:, column + 1 ...]
    (and v to its column 0 when column is 0). With `pending`, the bias is first updated in
    place by `_bias_update` with the rest of the arguments. Returns the last command index."""
    if pending:
        _bias_update(bias, v_meas, previous, k_prev, frac, alpha, dt, limit)
    n = q.shape[0]
    last = count - 1
    if i < 0:
        first = max(count - history, 0)
        i = first + max(np.searchsorted(sent[first:count], t_act, side='right') - 1, 0)
    f = -np.dot(minv, nle)
    for r in range(n):
        f[r] = f[r] + bias[r]
    dv = np.empty(n)
    if column == 0:
        for r in range(n):
            trajectory[r, 0] = v[r]
    current = -1
    for k in range(n_sub):
        t_k = t_act + (column + k) * h
        while i < last and sent[i + 1] <= t_k:
            i += 1
        if i != current:
            a = np.dot(minv, taus[i])
            for r in range(n):
                dv[r] = h * (a[r] + f[r])
            current = i
        for r in range(n):
            v_r = v[r] + dv[r]
            if friction:    # viscous (implicit) and sticking Coulomb friction, as the arm has
                v_r = v_r * (1.0 / (1.0 + h * limits[2, r] * minv[r, r]))
                stick = h * limits[3, r] * minv[r, r]
                if v_r > stick:
                    v_r = v_r - stick
                elif v_r < -stick:
                    v_r = v_r + stick
                else:       # sticks (a NaN stays NaN)
                    v_r = v_r - v_r
            q_r = q[r] + h * v_r
            if q_r < limits[0, r]:      # the hard stops, as the arm has them
                q_r = limits[0, r]
                v_r = v_r if v_r > 0.0 else 0.0
            elif q_r > limits[1, r]:
                q_r = limits[1, r]
                v_r = v_r if v_r < 0.0 else 0.0
            q[r] = q_r
            v[r] = v_r
            trajectory[r, column + 1 + k] = v_r
    return i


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
        if int(history) < 1:
            raise ControllerInputError(f'prediction history={history} must be >= 1')
        self.model = robot.model
        self.data = robot.model.createData()
        self.step_s = float(step_s)
        self.max_horizon_s = float(max_horizon_s)
        self.lower = np.array(robot.lower, dtype=float)
        self.upper = np.array(robot.upper, dtype=float)
        self._history = int(history)
        # the commands: send times [s], increasing, and torques, in buffers twice the history
        # long, compacted when full; the kept ones are the last `history` of the _count rows
        self._sent_buf = np.empty(2 * self._history)
        self._tau_buf = np.empty((2 * self._history, robot.nq))
        self._count = 0
        self._last_sent_s = -math.inf
        self.bias_time_constant_s = float(bias_time_constant_s)
        self.max_bias_rad_s2 = float(max_bias_rad_s2)
        self._bias = np.zeros(robot.nq)
        # an update of the bias `observe` leaves to the next prediction (one compiled call):
        # (v measured, the trajectory v_pred is read off, column, fraction, alpha, dt)
        self._pending: Optional[tuple] = None
        self._no_pending = (np.zeros(robot.nq), np.zeros((1, 2)), 0, 0.0, 0.0, 1.0)
        self.viscous = np.array(np.broadcast_to(np.asarray(viscous_friction, dtype=float),
                                                (robot.nq,)))
        self.coulomb = np.array(np.broadcast_to(np.asarray(coulomb_friction, dtype=float),
                                                (robot.nq,)))
        for name, arr in (('viscous_friction', self.viscous), ('coulomb_friction', self.coulomb)):
            if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
                raise ControllerInputError(f'prediction {name}={arr.tolist()} must be >= 0')
        self._friction = bool(np.any(self.viscous > 0) or np.any(self.coulomb > 0))
        self._limits = np.array([self.lower, self.upper, self.viscous, self.coulomb])
        self._last: Optional[tuple] = None     # the previous measurement (q, v, stamp)
        self._terms_key: Optional[tuple] = None
        self._terms: Optional[tuple] = None
        # the last prediction: (stamp, horizon, q, v it started from, substep h, the
        # velocities per joint at the substep ends (n, substeps + 1), the first the start's)
        self._prediction: Optional[tuple] = None
        # `update`'s substep velocities, two arrays per substep count (one may hold the
        # previous prediction, which its bias update reads)
        self._trajectories = {k: (np.empty((robot.nq, k + 1)), np.empty((robot.nq, k + 1)))
                              for k in range(1, self.MODEL_SUBSTEPS + 1)}

    @property
    def bias(self) -> np.ndarray:
        """The acceleration bias per joint [rad/s^2] (see `observe`), a copy."""
        if self._pending is not None:
            self._apply_pending()
        return self._bias.copy()

    @bias.setter
    def bias(self, value) -> None:
        self._pending = None
        self._bias = np.array(value, dtype=float).reshape(self._bias.shape)

    @property
    def _sent(self) -> np.ndarray:
        """The kept commands' send times [s] (a view)."""
        return self._sent_buf[max(self._count - self._history, 0):self._count]

    @property
    def _tau(self) -> np.ndarray:
        """The kept commands' torques [N m], one row each (a view)."""
        return self._tau_buf[max(self._count - self._history, 0):self._count]

    def reset(self) -> None:
        """Forget the command history and the bias (e.g. after a state fault)."""
        self._count = 0
        self._bias = np.zeros(self._bias.shape[0])
        self._pending = None
        self._last = None
        self._prediction = None

    def retune(self, other: 'StatePredictor') -> None:
        """Take `other`'s friction and horizon, keeping this one's history and bias."""
        self.max_horizon_s = other.max_horizon_s
        self.viscous, self.coulomb, self._friction = other.viscous, other.coulomb, other._friction
        self._limits = np.array([self.lower, self.upper, self.viscous, self.coulomb])
        self._terms_key = None
        self._prediction = None

    def observe(self, q, v, stamp_s: float, command_delay_s: float) -> None:
        """A new measurement: update the acceleration bias from the previous one's prediction.

        The bias follows the residual acceleration r = b + (v - v_pred) / dt, v_pred being the
        prediction with the bias b (where the friction and the stops are not engaged, the
        prediction without it plus b dt): b += alpha (r - b), alpha = dt / (dt + tau). v_pred is
        read off the last `predict`'s substeps when it started from the previous measurement
        and reached this one (linear between the two substep ends around it), else integrated.
        The update itself runs in the next `predict`'s compiled call (or when `bias` is read).
        q, v: arrays, or lists of floats (the joint controller's form: kept, not copied, so
        they must not change afterwards).
        """
        if self._pending is not None:
            self._apply_pending()
        v_list = v if type(v) is list else np.asarray(v, dtype=float).tolist()
        last, self._last = self._last, (q if type(q) is list else
                                        np.asarray(q, dtype=float).tolist(), v_list,
                                        float(stamp_s))
        if last is None or not self._count:
            return
        dt = stamp_s - last[2]
        if not 0.0 < dt <= self.max_horizon_s:
            return
        read = self._read_off(last, dt)
        if read is not None:
            self._pending = (v_list, self._prediction[5], *read,
                             dt / (dt + self.bias_time_constant_s), dt)
        else:
            v_pred = self._euler(last[0], last[1], last[2], dt, command_delay_s, self._bias)[1]
            self._pending = (v_list, v_pred.reshape(-1, 1), -1, 0.0,
                             dt / (dt + self.bias_time_constant_s), dt)

    def _read_off(self, last: tuple, dt: float) -> Optional[tuple]:
        """Where v_pred for a measurement `dt` after `last` lies in the last prediction's
        substep velocities, (column k, fraction to column k + 1), if that prediction started
        from `last` and reaches that far; else None (`observe` integrates)."""
        pred = self._prediction
        if (pred is not None and pred[0] == last[2] and dt <= pred[1] and pred[2] == last[0]
                and pred[3] == last[1]):
            x = dt / pred[4]
            k = int(x)
            if k > pred[6]:
                k = pred[6]
            return k, x - k
        return None

    def _apply_pending(self) -> None:
        v_meas, trajectory, k, frac, alpha, dt = self._pending
        self._pending = None
        _bias_update(self._bias, np.array(v_meas, dtype=float), trajectory, k, frac, alpha, dt,
                     self.max_bias_rad_s2)

    def record(self, sent_s: float, tau: np.ndarray) -> None:
        """A torque command sent at `sent_s` (loop time base)."""
        count = self._count
        if count and sent_s < self._last_sent_s:
            self.reset()
            count = 0
        elif count == 2 * self._history:
            keep = self._history - 1
            self._sent_buf[:keep] = self._sent_buf[count - keep:count]
            self._tau_buf[:keep] = self._tau_buf[count - keep:count]
            count = keep
        self._sent_buf[count] = sent_s
        self._tau_buf[count] = tau
        self._count = count + 1
        self._last_sent_s = sent_s

    def update(self, q: list, v: list, stamp_s: float, until_s: float, command_delay_s: float,
               observe: bool = True) -> Tuple[np.ndarray, np.ndarray, float]:
        """`observe` (if `observe`) then `predict`, the same results in one call: the joint
        controller's per-cycle path. In the usual cycle (the previous prediction started from
        the previous measurement and covers this one, the horizon is one model segment) the
        bias update and the substeps are one compiled call; otherwise the two are called.
        q, v: lists of floats, kept as `observe` keeps them.
        """
        last = self._last
        if (observe and last is not None and self._pending is None and self._count
                and type(q) is list and type(v) is list):
            dt = stamp_s - last[2]
            horizon = until_s - stamp_s
            if horizon > self.max_horizon_s:
                horizon = self.max_horizon_s
            n_steps = math.ceil(horizon / self.step_s - 1e-9)
            if n_steps < 1:
                n_steps = 1
            read = (self._read_off(last, dt) if 0.0 < dt <= self.max_horizon_s
                    and horizon > 0.0 and n_steps <= self.MODEL_SUBSTEPS else None)
            if read is not None:
                previous = self._prediction[5]
                self._last = (q, v, float(stamp_s))
                h = horizon / n_steps
                q_arr, v_arr = np.array(q, dtype=float), np.array(v, dtype=float)
                if self._terms_key != (q, v):
                    self._terms_key, self._terms = (q, v), self._evaluate(q_arr, v_arr)
                minv, nle = self._terms
                # the pair for this many substeps that does not hold the previous prediction
                pair = self._trajectories[n_steps]
                trajectory = pair[1] if pair[0] is previous else pair[0]
                # observe's bias update, then predict's substeps (as `_euler` makes them)
                _segment(q_arr, v_arr, h, n_steps, stamp_s + 0.5 * h - command_delay_s,
                         self._sent_buf, self._tau_buf, self._count, self._history, -1, minv,
                         nle, self._bias, self._limits, self._friction, trajectory, 0, True,
                         v_arr, previous, *read, dt / (dt + self.bias_time_constant_s), dt,
                         self.max_bias_rad_s2)
                self._prediction = (stamp_s, horizon, q, v, h, trajectory, n_steps - 1)
                return q_arr, v_arr, horizon
        if observe:
            self.observe(q, v, stamp_s, command_delay_s)
        return self.predict(q, v, stamp_s, until_s, command_delay_s)

    def predict(self, q, v, stamp_s: float, until_s: float,
                command_delay_s: float) -> Tuple[np.ndarray, np.ndarray, float]:
        """(q, v) at `until_s` from the state measured at `stamp_s`, and the horizon used [s].

        Without any command recorded, or for a horizon <= 0, the measured state is returned.
        """
        horizon = until_s - stamp_s
        if horizon > self.max_horizon_s:
            horizon = self.max_horizon_s
        if horizon <= 0.0 or not self._count:
            return np.array(q, dtype=float), np.array(v, dtype=float), 0.0
        if type(q) is not list:
            q = np.asarray(q, dtype=float).tolist()
        if type(v) is not list:
            v = np.asarray(v, dtype=float).tolist()
        q_end, v_end, h, trajectory = self._euler(q, v, stamp_s, horizon, command_delay_s,
                                                  self._bias, self._pending)
        self._pending = None
        self._prediction = (stamp_s, horizon, q, v, h, trajectory, len(trajectory[0]) - 2)
        return q_end, v_end, horizon

    def _evaluate(self, q: np.ndarray, v: np.ndarray) -> tuple:
        """(M(q)^-1, h(q, v) = C(q, v) v + g(q)) at one state (arrays)."""
        return (pin.computeMinverse(self.model, self.data, q),
                pin.nonLinearEffects(self.model, self.data, q, v))

    def _integrate(self, q, v, t: float, horizon: float, command_delay_s: float, bias=None,
                   lists: bool = False):
        """`_euler` from (q, v) at `t`: fresh arrays (q, v), or lists if `lists`."""
        q_list = list(q) if type(q) is list else np.asarray(q, dtype=float).tolist()
        v_list = list(v) if type(v) is list else np.asarray(v, dtype=float).tolist()
        bias = np.zeros(len(q_list)) if bias is None else np.array(bias, dtype=float)
        q_end, v_end = self._euler(q_list, v_list, t, horizon, command_delay_s, bias)[:2]
        return (q_end.tolist(), v_end.tolist()) if lists else (q_end, v_end)

    def _euler(self, q: list, v: list, t: float, horizon: float, command_delay_s: float,
               bias: np.ndarray, pending: Optional[tuple] = None) -> tuple:
        """Semi-implicit Euler over `horizon` from (q, v) at `t` (lists, not changed):
        (q, v) at the end as fresh arrays, the substep h and the velocities per joint at the
        substep ends, (n, substeps + 1), the first column the start's. A `pending` bias update
        is made (in place on `bias`) before the first substep.

        The model terms M^-1 and h = C v + g are evaluated once per `MODEL_SUBSTEPS` substeps
        (at the start of each such segment, the first at the given state) instead of one ABA
        per substep: over 10 ms the arm moves too little for them to change much
        (tests/exo_controller/test_prediction.py bounds the difference to the ABA integrator
        it replaced, the arm's own fine-step motion being the reference). Within a segment
        the substep accelerations ``qdd_k = M^-1 tau(t_k) + (-M^-1 h + bias)`` are then known
        beforehand and the joints decouple; the segment runs compiled (`_segment`: in plain
        Python the substeps and the bookkeeping around them cost more than a computed-torque
        law), the operations in the same order as the vector form ``v += h qdd; v *= visc;
        v -= clip(v, -dv, dv); q += h v`` and the hard stops. The newest start state's model
        terms are kept: `observe`, when it has to integrate, starts from the state the
        previous `predict` started from.
        """
        n_steps = max(1, int(math.ceil(horizon / self.step_s - 1e-9)))
        h = horizon / n_steps
        q_arr, v_arr = np.array(q, dtype=float), np.array(v, dtype=float)
        if self._terms_key != (q, v):
            self._terms_key, self._terms = (q, v), self._evaluate(q_arr, v_arr)
        minv, nle = self._terms
        trajectory = np.empty((len(q), n_steps + 1))
        apply = pending is not None
        if not apply:
            pending = self._no_pending
        else:   # the measured v, read before the substeps change v_arr (usually the same list)
            pending = (v_arr if pending[0] is v else np.array(pending[0], dtype=float),
                       *pending[1:])
        # torque acting at each substep's middle: the last one sent command_delay_s before it
        t_act = t + 0.5 * h - command_delay_s
        segment = self.MODEL_SUBSTEPS
        i = _segment(q_arr, v_arr, h, segment if n_steps > segment else n_steps, t_act,
                     self._sent_buf, self._tau_buf, self._count, self._history, -1, minv, nle,
                     bias, self._limits, self._friction, trajectory, 0, apply, *pending,
                     self.max_bias_rad_s2)
        if n_steps <= segment:
            return q_arr, v_arr, h, trajectory
        for k0 in range(segment, n_steps, segment):
            minv, nle = self._evaluate(q_arr, v_arr)
            i = _segment(q_arr, v_arr, h, min(segment, n_steps - k0), t_act, self._sent_buf,
                         self._tau_buf, self._count, self._history, i, minv, nle, bias,
                         self._limits, self._friction, trajectory, k0, False, *pending,
                         self.max_bias_rad_s2)
        return q_arr, v_arr, h, trajectory
