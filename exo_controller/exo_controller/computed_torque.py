"""Computed-torque control, paper 002 Eq. 11 (second line).

``u = D(q) (q_d_ddot - K_d e_dot - K_p e) + C(q, q_dot) q_dot + g(q)``, ``e = q - q_d``

evaluated as one recursive Newton-Euler pass, ``u = RNEA(q, q_dot, a_cmd)`` with the
commanded acceleration ``a_cmd = q_d_ddot - K_d e_dot - K_p e`` (the same expression, without
forming D or C). With an exact model the error obeys e_ddot + K_d e_dot + K_p e = 0 per joint:
choose K_p = w^2, K_d = 2 zeta w (1/s^2, 1/s).
"""
from __future__ import annotations

import numpy as np

from .pd_gravity import joint_gains

__all__ = ['ComputedTorque']


class ComputedTorque:
    """u = D(q)(a_d - kd (v - v_d) - kp (q - q_d)) + C(q, v) v + g(q)."""

    def __init__(self, robot, kp, kd) -> None:
        self.robot = robot
        self.kp = joint_gains(kp, robot.nq, 'kp')
        self.kd = joint_gains(kd, robot.nq, 'kd')
        self._zero = np.zeros(robot.nq)

    def commanded_acceleration(self, q, v, q_d, v_d=None, a_d=None) -> np.ndarray:
        v_d = self._zero if v_d is None else np.asarray(v_d, dtype=float)
        a_d = self._zero if a_d is None else np.asarray(a_d, dtype=float)
        return a_d - self.kd * (np.asarray(v, dtype=float) - v_d) \
            - self.kp * (np.asarray(q, dtype=float) - np.asarray(q_d, dtype=float))

    def step(self, t: float, q, v, q_d, v_d=None, a_d=None) -> np.ndarray:
        """Joint torque (n,) [N m] (paper 002, Eq. 11)."""
        a_cmd = self.commanded_acceleration(q, v, q_d, v_d, a_d)
        return self.robot.inverse_dynamics(np.asarray(q, dtype=float),
                                           np.asarray(v, dtype=float), a_cmd)
