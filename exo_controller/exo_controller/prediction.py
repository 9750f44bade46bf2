"""Delay compensation: the measured state predicted to the instant the next command will act.

A torque law computed on a state that is d_s old and applied d_c after it is sent acts on the
arm as if the loop had a delay d_s + d_c; any feedback term whose rate (gain / inertia) is well
above 1 / (d_s + d_c) then oscillates (the arm "flails" on a busy machine). Both parts are
measured: d_s from the joint state's stamp (the instant of the measurement), d_c by the bridge
(command stamp to application, reported in its diagnostics). `StatePredictor` integrates the
arm's own model, M(q) qdd + C(q, qd) qd + g(q) = tau (pinocchio ABA), from the measured state
over [stamp, now + d_c], with the torques this controller commanded over that interval, each
taken to act d_c after it was sent. The law then acts on the state the arm will have when the
command lands: a Smith predictor with the rigid-body model as the plant. What it cannot know
(the spread of the delays) is left to the delay budget of the gains (`delay_budget`). What the
model lacks (a payload, friction beyond the configured viscous and Coulomb terms) shows as the difference between where the previous
measurement predicted the arm and where the next one found it: `observe` turns it into a
per-joint acceleration bias, low-pass filtered, that the prediction adds (a disturbance
observer); it is bounded by `max_bias_rad_s2`.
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
    """Forward prediction of (q, v) with the commanded torque history (semi-implicit Euler).

    step_s: integration step [s]; max_horizon_s: longest prediction (a state older than that
    is predicted only that far: the caller treats such a state as stale); history: commands
    kept.
    """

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
        self._m_eff_key: Optional[bytes] = None
        self._m_eff: Optional[list] = None

    def reset(self) -> None:
        """Forget the command history and the bias (e.g. after a state fault)."""
        self._sent, self._tau = [], []
        self.bias[:] = 0.0
        self._last = None

    def retune(self, other: 'StatePredictor') -> None:
        """Take `other`'s friction and horizon, keeping this one's history and bias."""
        self.max_horizon_s = other.max_horizon_s
        self.viscous, self.coulomb, self._friction = other.viscous, other.coulomb, other._friction
        self._viscous, self._coulomb = other._viscous, other._coulomb
        self._m_eff_key = None

    def observe(self, q, v, stamp_s: float, command_delay_s: float) -> None:
        """A new measurement: update the acceleration bias from the previous one's prediction."""
        last, self._last = self._last, (np.array(q, dtype=float), np.array(v, dtype=float),
                                        float(stamp_s))
        if last is None or not self._tau:
            return
        dt = stamp_s - last[2]
        if not 0.0 < dt <= self.max_horizon_s:
            return
        _, v_pred = self._integrate(last[0], last[1], last[2], dt, command_delay_s)
        alpha = dt / (dt + self.bias_time_constant_s)
        limit = self.max_bias_rad_s2
        # per joint: clip(bias + alpha (residual - bias), +-limit), residual = (v - v_pred) / dt
        self.bias = np.array([min(max(b + alpha * ((v_i - p_i) / dt - b), -limit), limit)
                              for b, v_i, p_i in zip(self.bias.tolist(), self._last[1].tolist(),
                                                     v_pred.tolist())])

    def record(self, sent_s: float, tau: np.ndarray) -> None:
        """A torque command sent at `sent_s` (loop time base)."""
        if self._sent and sent_s < self._sent[-1]:
            self.reset()
        self._sent.append(float(sent_s))
        self._tau.append(np.array(tau, dtype=float))
        if len(self._sent) > self._history:
            del self._sent[0], self._tau[0]

    def _torque_at(self, t_s: float, command_delay_s: float) -> Optional[np.ndarray]:
        i = bisect.bisect_right(self._sent, t_s - command_delay_s) - 1
        return self._tau[max(i, 0)] if self._tau else None

    def predict(self, q, v, stamp_s: float, until_s: float,
                command_delay_s: float) -> Tuple[np.ndarray, np.ndarray, float]:
        """(q, v) at `until_s` from the state measured at `stamp_s`, and the horizon used [s].

        Without any command recorded, or for a horizon <= 0, the measured state is returned.
        """
        horizon = min(until_s - stamp_s, self.max_horizon_s)
        if horizon <= 0.0 or not self._tau:
            return np.array(q, dtype=float), np.array(v, dtype=float), 0.0
        q, v = self._integrate(q, v, stamp_s, horizon, command_delay_s, self.bias)
        return q, v, horizon

    def _effective_inertia(self, q: np.ndarray) -> list:
        """1 / diag(M(q)^-1) per joint [kg m^2]; the newest one is kept, since the next cycle's
        `observe` starts from the state this cycle's `predict` started from."""
        key = q.tobytes()
        if self._m_eff_key != key:
            self._m_eff = (1.0 / np.diag(pin.computeMinverse(self.model, self.data, q))).tolist()
            self._m_eff_key = key
        return self._m_eff

    def _integrate(self, q, v, t: float, horizon: float, command_delay_s: float, bias=None):
        """Semi-implicit Euler over `horizon` from (q, v) at `t`; fresh arrays (q, v).

        Per joint in plain floats (a 4- to 6-element numpy operation costs more than its
        arithmetic): the same operations in the same order as the vector form
        ``v += h (a + bias); v *= visc; v -= clip(v, -dv, dv); q += h v`` and the hard stops.
        """
        n_steps = max(1, int(math.ceil(horizon / self.step_s - 1e-9)))
        h = horizon / n_steps
        q_arr = np.asarray(q, dtype=float)      # only read: every step makes new arrays
        v_arr = np.asarray(v, dtype=float)
        friction = self._friction
        if friction:    # viscous (implicit) and sticking Coulomb friction, as the arm has
            visc, dv_coulomb = [], []
            for b, c, m in zip(self._viscous, self._coulomb, self._effective_inertia(q_arr)):
                visc.append(1.0 / (1.0 + h * b / m))
                dv_coulomb.append(h * c / m)
        bias_list = None if bias is None else bias.tolist()
        q_list, v_list = q_arr.tolist(), v_arr.tolist()
        model, data, lower, upper = self.model, self.data, self._lower, self._upper
        joints = range(len(q_list))
        for _ in range(n_steps):
            tau = self._torque_at(t + 0.5 * h, command_delay_s)
            a = pin.aba(model, data, q_arr, v_arr, tau).tolist()
            for i in joints:
                a_i = a[i] if bias_list is None else a[i] + bias_list[i]
                v_i = v_list[i] + h * a_i
                if friction:
                    v_i = v_i * visc[i]
                    dv = dv_coulomb[i]
                    if v_i > dv:
                        v_i = v_i - dv
                    elif v_i < -dv:
                        v_i = v_i + dv
                    else:       # sticks (a NaN stays NaN)
                        v_i = v_i - v_i
                q_i = q_list[i] + h * v_i
                if q_i < lower[i]:       # the hard stops, as the arm has them
                    q_i, v_i = lower[i], (v_i if v_i > 0.0 else 0.0)
                elif q_i > upper[i]:
                    q_i, v_i = upper[i], (v_i if v_i < 0.0 else 0.0)
                q_list[i], v_list[i] = q_i, v_i
            q_arr, v_arr = np.array(q_list), np.array(v_list)
            t += h
        return q_arr, v_arr
