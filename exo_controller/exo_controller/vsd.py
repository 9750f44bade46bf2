"""Virtual spring-damper (VSD) softening of a rigid joint, paper 001 Sec. 2.1-2.2, Eqs. 1-5.

A virtual motor (inertia J_m, viscous damping B_m, angle theta_m) is assumed between the
joint's real motor and its output shaft, joined to the shaft by a virtual torsional spring k_s
and damper B_s. The control law's torque drives the virtual motor; the torque sent to the real
joint is the spring-damper torque (Eq. 1, with the printed typo theta_m -> theta_m_dot in
the damper term corrected)::

    tau_q = k_s (theta_m - q) + B_s (theta_m_dot - q_dot)                       # Eq. 1
    J_m theta_m_ddot + B_m theta_m_dot + tau_q = tau_m                          # Eq. 2, line 1
    J_q q_ddot + B_q q_dot = tau_q - tau_out                                    # Eq. 2, line 2

`VirtualSpringDamper` is the online stage: it integrates the virtual motor (Eq. 2, line 1)
against the *measured* q, q_dot of the real joint and outputs tau_q; at rest tau_q = tau_m, so
gravity compensation passes through unchanged. The motor state is advanced by backward
Euler (a 2x2 linear solve per joint), which is stable for any period. Joints with the stage
switched off pass tau_m through.

`simulate_vsd_joint` integrates the full two-body model of Eq. 2 (RK4), the set-up of Sec. 2.2
(J_m = J_q = 0.05, B_m = B_q = 0.3, k_s = 10, B_s = 1.012) used to check that a rectangular
torque wave gives a response without oscillation; `vsd_transfer_function` gives Eq. 4.
Eq. 5 (the armature-voltage DC motor model) is the drive's current loop and stays in the
drive: the suite commands torque.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .errors import ControllerInputError

__all__ = ['VsdParams', 'VirtualSpringDamper', 'simulate_vsd_joint', 'vsd_transfer_function']


@dataclass(frozen=True)
class VsdParams:
    """Per-joint VSD parameters (scalars or (n,) arrays), SI units. Defaults: paper 001 Sec. 2.2."""

    j_m: float = 0.05      # virtual motor inertia [kg m^2]
    b_m: float = 0.3       # virtual motor viscous damping [N m s/rad]
    k_s: float = 10.0      # virtual spring stiffness [N m/rad]
    b_s: float = 1.012     # virtual damper [N m s/rad]
    j_q: float = 0.05      # load inertia, for the model of Eq. 2 only [kg m^2]
    b_q: float = 0.3       # load damping, for the model of Eq. 2 only [N m s/rad]

    def arrays(self, n: int) -> dict:
        out = {}
        for name in ('j_m', 'b_m', 'k_s', 'b_s', 'j_q', 'b_q'):
            v = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,)).copy()
            if np.any(~np.isfinite(v)) or np.any(v < 0.0):
                raise ControllerInputError(f'vsd.{name}={v} must be finite and >= 0')
            out[name] = v
        if np.any(out['j_m'] <= 0.0) or np.any(out['k_s'] <= 0.0):
            raise ControllerInputError(f'vsd.j_m={out["j_m"]} and vsd.k_s={out["k_s"]} must be > 0')
        return out


class VirtualSpringDamper:
    """Online VSD stage for n joints; `enabled` (n,) bool switches it per joint."""

    def __init__(self, n: int, params: VsdParams = VsdParams(), enabled=True) -> None:
        self.n = int(n)
        self.params = params
        p = params.arrays(self.n)
        self.j_m, self.b_m, self.k_s, self.b_s = p['j_m'], p['b_m'], p['k_s'], p['b_s']
        self.enabled = np.broadcast_to(np.asarray(enabled, dtype=bool), (self.n,)).copy()
        self.theta_m: Optional[np.ndarray] = None
        self.theta_m_dot: Optional[np.ndarray] = None

    def reset(self, q, v, tau_now=None) -> None:
        """Place the virtual motor so that the output equals `tau_now` (default 0) right away."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        tau_now = np.zeros(self.n) if tau_now is None else np.asarray(tau_now, dtype=float)
        self.theta_m = q + tau_now / self.k_s
        self.theta_m_dot = v.copy()

    def output(self, q, v) -> np.ndarray:
        """tau_q of Eq. 1 for the current virtual motor state and measured (q, v)."""
        return self.k_s * (self.theta_m - q) + self.b_s * (self.theta_m_dot - v)

    def step(self, tau_m, q, v, dt_s: float) -> np.ndarray:
        """Advance the virtual motor by `dt_s` under `tau_m` and return the joint torque (n,).

        Backward Euler on Eq. 2 (line 1) with q, v held over the step.
        """
        tau_m = np.asarray(tau_m, dtype=float)
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if not np.any(self.enabled):
            return tau_m.copy()
        if self.theta_m is None:
            self.reset(q, v, tau_m)
        if not (np.isfinite(dt_s) and dt_s > 0.0):
            raise ControllerInputError(f'dt_s={dt_s} must be finite and > 0')
        h = dt_s
        # unknowns (th1, w1): th1 = th0 + h w1 ;  J (w1 - w0)/h = tau_m - B_m w1 - k(th1 - q) - B_s(w1 - v)
        a = self.j_m / h + self.b_m + self.b_s + self.k_s * h
        rhs = self.j_m / h * self.theta_m_dot + tau_m - self.k_s * (self.theta_m - q) + self.b_s * v
        w1 = rhs / a
        th1 = self.theta_m + h * w1
        self.theta_m = np.where(self.enabled, th1, q + tau_m / self.k_s)
        self.theta_m_dot = np.where(self.enabled, w1, v)
        return np.where(self.enabled, self.output(q, v), tau_m)


def vsd_transfer_function(params: VsdParams = VsdParams()):
    """Eq. 4: Q(s)/T_m(s) as (numerator, denominator) polynomial coefficients, highest power first."""
    p = {k: float(np.asarray(getattr(params, k))) for k in ('j_m', 'b_m', 'k_s', 'b_s', 'j_q', 'b_q')}
    num = np.array([p['b_s'], p['k_s']])
    a = np.array([p['j_m'], p['b_m'] + p['b_s'], p['k_s']])
    b = np.array([p['j_q'], p['b_q'] + p['b_s'], p['k_s']])
    den = np.polysub(np.polymul(a, b), np.polymul(num, num))
    return num, den


def simulate_vsd_joint(tau_m, dt_s: float, params: VsdParams = VsdParams(), tau_out=None) -> dict:
    """RK4 integration of the full VSD joint model, Eq. 2, for a sampled input torque.

    `tau_m` (K,) [N m] is held over each period `dt_s`; returns arrays of length K + 1 for
    ``theta_m, theta_m_dot, q, q_dot`` and ``tau_q`` (Eq. 1) from rest at zero.
    """
    p = {k: float(np.asarray(getattr(params, k))) for k in ('j_m', 'b_m', 'k_s', 'b_s', 'j_q', 'b_q')}
    tau_m = np.asarray(tau_m, dtype=float)
    tau_out = np.zeros_like(tau_m) if tau_out is None else np.asarray(tau_out, dtype=float)

    def f(x, u, w):
        th, thd, q, qd = x
        tq = p['k_s'] * (th - q) + p['b_s'] * (thd - qd)
        return np.array([thd, (u - p['b_m'] * thd - tq) / p['j_m'],
                         qd, (tq - w - p['b_q'] * qd) / p['j_q']])

    x = np.zeros(4)
    out = np.zeros((tau_m.size + 1, 4))
    for k, (u, w) in enumerate(zip(tau_m, tau_out)):
        k1 = f(x, u, w)
        k2 = f(x + 0.5 * dt_s * k1, u, w)
        k3 = f(x + 0.5 * dt_s * k2, u, w)
        k4 = f(x + dt_s * k3, u, w)
        x = x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    th, thd, q, qd = out.T
    return {'theta_m': th, 'theta_m_dot': thd, 'q': q, 'q_dot': qd,
            'tau_q': p['k_s'] * (th - q) + p['b_s'] * (thd - qd)}
