"""PD control with gravity compensation, paper 002 Eq. 11 (first line), tracking a reference.

``tau = K_p (q_d - q) + K_d (q_d_dot - q_dot) + g(q)``

Paper 002 prints the derivative term as ``-K_d q_dot`` (regulation form); for tracking a moving
q_d(t) the damping acts on the velocity error, which is the same law when q_d_dot = 0 and
removes the lag of ``-K_d q_dot`` along a trajectory. `velocity_error=False` gives the printed
form. Gains are per joint, (n,), in N m/rad and N m s/rad. With `sample_period_s` the
damping term is `safety.sampled_damping` (the same law for slow modes, stable for modes of
almost no inertia, e.g. rehab4 near its shoulder gimbal lock, when held over a period).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from .errors import ControllerInputError
from .safety import ModalTerms, gain_ratio

__all__ = ['PdGravity', 'joint_gains']


def joint_gains(values, n: int, field: str) -> np.ndarray:
    """Per-joint gains from a scalar or an (n,) sequence: finite, >= 0, shape (n,)."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ControllerInputError(f'{field} has {arr.size} values but the robot has {n} joints')
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
        raise ControllerInputError(f'{field}={arr.tolist()} must be finite and >= 0')
    return arr.copy()


class PdGravity:
    """tau = kp (q_d - q) + kd (v_d - v) + g(q) for a robot of the Robot model API."""

    def __init__(self, robot, kp, kd, velocity_error: bool = True,
                 sample_period_s: Optional[float] = None,
                 max_frequency_rad_s: Optional[float] = None) -> None:
        self.robot = robot
        self.sample_period_s = sample_period_s
        self.max_frequency_rad_s = max_frequency_rad_s
        self.kp = joint_gains(kp, robot.nq, 'kp')
        self.kd = joint_gains(kd, robot.nq, 'kd')
        self.velocity_error = bool(velocity_error)
        self._kp_per_kd = gain_ratio(self.kp, self.kd)
        self._terms = ModalTerms(self.kd, self.kp, sample_period_s, max_frequency_rad_s,
                                 self._kp_per_kd)

    def step(self, t: float, q, v, q_d, v_d=None, a_d: Optional[np.ndarray] = None) -> np.ndarray:
        """Joint torque (n,) [N m]; `a_d` is accepted for a common signature and unused."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        e_dot = v - np.asarray(v_d, dtype=float) if (self.velocity_error and v_d is not None) else v
        e = np.asarray(q_d, dtype=float) - q
        damping, spring = self._terms(self.robot.mass_matrix, q, e_dot, e)
        return spring + damping + self.robot.gravity_torque(q)
