"""Computed-torque control, paper 002 Eq. 11 (second line).

``u = D(q) (q_d_ddot - K_d e_dot - K_p e) + C(q, q_dot) q_dot + g(q)``, ``e = q - q_d``

evaluated as one recursive Newton-Euler pass, ``u = RNEA(q, q_dot, a_cmd)`` with the
commanded acceleration ``a_cmd = q_d_ddot - K_d e_dot - K_p e`` (the same expression, without
forming D or C). With an exact model the error obeys e_ddot + K_d e_dot + K_p e = 0 per joint:
choose K_p = w^2, K_d = 2 zeta w (1/s^2, 1/s).
"""
from __future__ import annotations

import numpy as np

from typing import Optional

from .errors import ControllerInputError
from .pd_gravity import joint_gains

__all__ = ['ComputedTorque']


class ComputedTorque:
    """u = D(q)(a_d - kd (v - v_d) - kp (q - q_d) - ki int(q - q_d)) + C(q, v) v + g(q).

    The integral term (`ki` [1/s^3], 0 = off: the paper's law) goes beyond paper 002: the model
    knows no joint friction, and a light joint's mass-weighted stiffness D kp can be too small
    to break static friction, which leaves a steady error. The integral, clamped per joint to
    `integral_limit_rad_s` (anti-windup), removes it; with an exact model the error obeys
    e''' + kd e'' + kp e' + ki e = 0, stable for ki < kp kd. `reset()` clears it (the loop does
    so for every new reference and mode).
    """

    def __init__(self, robot, kp, kd, ki=0.0, integral_limit_rad_s: float = 0.05) -> None:
        self.robot = robot
        self.kp = joint_gains(kp, robot.nq, 'kp')
        self.kd = joint_gains(kd, robot.nq, 'kd')
        self.ki = joint_gains(ki, robot.nq, 'ki')
        if np.any(self.ki >= self.kp * self.kd):
            raise ControllerInputError(f'ki={self.ki.tolist()} must be < kp * kd = '
                                       f'{(self.kp * self.kd).tolist()} for a stable error')
        if not (np.isfinite(integral_limit_rad_s) and integral_limit_rad_s >= 0.0):
            raise ControllerInputError(f'integral_limit_rad_s={integral_limit_rad_s} must be >= 0')
        self.integral_limit_rad_s = float(integral_limit_rad_s)
        self._zero = np.zeros(robot.nq)
        self.reset()

    def reset(self) -> None:
        """Forget the integral of the error (new reference, mode change)."""
        self.integral = np.zeros(self.robot.nq)
        self._last_t: Optional[float] = None

    def commanded_acceleration(self, q, v, q_d, v_d=None, a_d=None) -> np.ndarray:
        v_d = self._zero if v_d is None else np.asarray(v_d, dtype=float)
        a_d = self._zero if a_d is None else np.asarray(a_d, dtype=float)
        return a_d - self.kd * (np.asarray(v, dtype=float) - v_d) \
            - self.kp * (np.asarray(q, dtype=float) - np.asarray(q_d, dtype=float)) \
            - self.ki * self.integral

    def step(self, t: float, q, v, q_d, v_d=None, a_d=None) -> np.ndarray:
        """Joint torque (n,) [N m] (paper 002, Eq. 11, plus the optional integral)."""
        if any(self.ki.tolist()):
            if self._last_t is not None and t > self._last_t:
                e = np.asarray(q, dtype=float) - np.asarray(q_d, dtype=float)
                lim = self.integral_limit_rad_s
                self.integral = np.minimum(np.maximum(self.integral + e * (t - self._last_t), -lim),
                                           lim)
            self._last_t = t
        a_cmd = self.commanded_acceleration(q, v, q_d, v_d, a_d)
        return self.robot.inverse_dynamics(np.asarray(q, dtype=float),
                                           np.asarray(v, dtype=float), a_cmd)
