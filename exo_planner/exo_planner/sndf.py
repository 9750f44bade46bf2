"""Bell-shaped point-to-point motion from the standard normal density (paper 001, Eqs. 47-50).

Paper 001 writes Eq. 47 in terms of q(t), but it is meant as a mapping of *time* onto the SNDF
variable: s(t) = 8 t / T - 4 in [-4, 4]. The joint speed is the density phi(s) scaled by
Delta q (Eq. 49, Omega = Delta q * qdot). Because the integral of phi over [-4, 4] is only
0.99994 (Eq. 48, "approximately 1"), we divide by that integral so the end point is exact:

    sigma(t) = (Phi(s) - Phi(-4)) / (Phi(4) - Phi(-4))    (position fraction, 0 -> 1)
    q(t)     = q0 + (qf - q0) sigma(t)
    qdot(t)  = (qf - q0) phi(s) (8 / T) / Z,  Z = Phi(4) - Phi(-4)
    qddot(t) = -(qf - q0) s phi(s) (8 / T)**2 / Z

The speed peaks at t = T / 2 and is symmetric about it. Its end values phi(4)/Z = 1.3e-4 (per
unit Delta q and 8 / T) are the paper's; `zero_end_velocity=True` subtracts phi(4) from the
density (and renormalises) so the speed starts and ends at exactly zero.
qddot is what a computed-torque feed-forward (Eq. 50: tau = H dOmega/dt + S Omega + g) needs.

Joint variant: `sndf_joint`. Cartesian variant: `exo_planner.zd.sndf_cartesian`, a straight line
in task space with the same bell-shaped speed, turned into joints by zeroing dynamics.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
from scipy.special import ndtr

from .errors import PlannerInputError

__all__ = ['sndf_profile', 'sndf_joint', 'sndf_duration_for_limits', 'SNDF_PEAK_FACTOR']

_S_MAX = 4.0
_INV_SQRT_2PI = 1.0 / np.sqrt(2.0 * np.pi)


def _density(s):
    return _INV_SQRT_2PI * np.exp(-0.5 * s * s)


def sndf_profile(t, duration_s: float, zero_end_velocity: bool = False) -> tuple:
    """Position fraction sigma(t) in [0, 1] and its first two time derivatives.

    t [s] scalar or array; clamped to [0, duration_s] (sigma = 0 before, 1 after, speed 0).
    """
    T = float(duration_s)
    if not (np.isfinite(T) and T > 0.0):
        raise PlannerInputError(f'duration_s={duration_s} must be finite and > 0')
    t = np.asarray(t, dtype=float)
    inside = (t >= 0.0) & (t <= T)
    s = 2.0 * _S_MAX * np.clip(t, 0.0, T) / T - _S_MAX  # paper 001, Eq. 47 (time mapping)
    ds_dt = 2.0 * _S_MAX / T
    phi_end = _density(_S_MAX)
    if zero_end_velocity:
        z = (ndtr(_S_MAX) - ndtr(-_S_MAX)) - 2.0 * _S_MAX * phi_end
        sigma = (ndtr(s) - ndtr(-_S_MAX) - phi_end * (s + _S_MAX)) / z
        dens = _density(s) - phi_end
    else:
        z = ndtr(_S_MAX) - ndtr(-_S_MAX)
        sigma = (ndtr(s) - ndtr(-_S_MAX)) / z
        dens = _density(s)
    rate = np.where(inside, dens * ds_dt / z, 0.0)
    acc = np.where(inside, -s * _density(s) * ds_dt ** 2 / z, 0.0)
    return sigma, rate, acc


SNDF_PEAK_FACTOR = float(2.0 * _S_MAX * _INV_SQRT_2PI / (ndtr(_S_MAX) - ndtr(-_S_MAX)))
"""Peak speed of the profile is SNDF_PEAK_FACTOR * |Delta q| / T (about 3.19)."""


def sndf_duration_for_limits(delta_q, velocity_limit, velocity_scale: float = 0.5,
                             min_duration_s: float = 1.0) -> float:
    """Shortest duration [s] whose SNDF peak speed stays within velocity_scale * the limits."""
    dq = np.abs(np.asarray(delta_q, dtype=float))
    vmax = np.asarray(velocity_limit, dtype=float) * velocity_scale
    need = np.max(SNDF_PEAK_FACTOR * dq / np.where(vmax > 0, vmax, np.inf)) if dq.size else 0.0
    return float(max(min_duration_s, need))


def sndf_joint(q0, qf, duration_s: float, rate_hz: float = 100.0,
               zero_end_velocity: bool = False, lower: Optional[np.ndarray] = None,
               upper: Optional[np.ndarray] = None) -> tuple:
    """Per-joint SNDF trajectory from q0 to qf (n,) [rad] over duration_s [s].

    Returns (times_s (N,), q (N, n), qdot (N, n), qddot (N, n)) sampled at rate_hz including both
    end points; q[-1] == qf exactly. If lower/upper are given, q0 and qf must lie within them (the
    motion is monotone per joint, so the whole trajectory then does).
    """
    q0 = np.asarray(q0, dtype=float)
    qf = np.asarray(qf, dtype=float)
    if q0.ndim != 1 or q0.shape != qf.shape:
        raise PlannerInputError(f'{q0.shape=} and {qf.shape=} must be equal 1-D shapes')
    for name, v in (('q0', q0), ('qf', qf)):
        if not np.all(np.isfinite(v)):
            raise PlannerInputError(f'{name} has non-finite values: {v}')
        if lower is not None and upper is not None:
            bad = np.flatnonzero((v < lower - 1e-12) | (v > upper + 1e-12))
            if bad.size:
                j = int(bad[0])
                raise PlannerInputError(f'{name}[{j}]={v[j]:.6g} rad outside the joint limits '
                                        f'[{lower[j]:.6g}, {upper[j]:.6g}]')
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise PlannerInputError(f'rate_hz={rate_hz} must be > 0')
    n_samples = max(2, int(round(duration_s * rate_hz)) + 1)
    times = np.linspace(0.0, duration_s, n_samples)
    sigma, rate, acc = sndf_profile(times, duration_s, zero_end_velocity)
    dq = qf - q0
    q = q0 + sigma[:, None] * dq
    q[-1] = qf
    return times, q, rate[:, None] * dq, acc[:, None] * dq
