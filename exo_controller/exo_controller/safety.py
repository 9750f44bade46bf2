"""The safe law and the output guards of the joint controller.

- `HoldLaw`: hold a latched joint position with gravity compensation,
  ``tau = g(q) + K_p (q_hold - q) - K_d q_dot``; with a stale state (no fresh q_dot) it is
  called with the last measured q and zero velocity, i.e. pure gravity compensation there.
- `clamp_effort`: efforts into [-effort_limit, effort_limit] (URDF limits), with the mask of
  the joints that were clamped so the caller can warn.
- `clamp_position` / `clamp_velocity`: the same for position-interface commands.
- `check_state`: a measured state is finite and of the robot's size, else ControllerInputError.
- `mass_modes`: the modes of a diagonal gain about M(q), computed once per cycle and shared by
  `sampled_damping` and `capped_stiffness` (one symmetric eigendecomposition per gain, and one
  for gains proportional to each other).
"""
from __future__ import annotations

from math import isfinite
from typing import Optional

import numpy as np
from scipy.linalg import lapack

from .errors import ControllerInputError

__all__ = ['HoldLaw', 'clamp_effort', 'clamp_position', 'clamp_velocity', 'check_vector',
           'sampled_damping', 'capped_stiffness', 'mass_factor', 'mass_modes', 'gain_ratio',
           'ModalTerms', 'modal_terms']


def check_vector(values, n: int, field: str) -> np.ndarray:
    """A finite float copy of shape (n,), or ControllerInputError naming `field`."""
    arr = np.array(values, dtype=float, copy=True)
    if arr.shape != (n,):
        raise ControllerInputError(f'{field}.shape={arr.shape} but ({n},) is required')
    # a finite sum means finite entries (the per-entry test runs only when it is not: a NaN,
    # an inf or an overflowing sum); it costs a fifth of np.isfinite(arr).all() on 4-6 values
    if not isfinite(sum(arr.tolist())) and not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr))
        raise ControllerInputError(f'{field}[{bad[0]}]={arr[bad[0]]} is not finite')
    return arr


def _gains(values, n: int, field: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(values, dtype=float), (n,)).copy()
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0):
        raise ControllerInputError(f'{field}={arr} must be finite and >= 0')
    return arr


class HoldLaw:
    """Hold `q_hold` with gravity compensation: tau = g(q) + kp (q_hold - q) - kd v.

    With `sample_period_s` the damping term is `sampled_damping` (stable at any rate); with
    `max_frequency_rad_s` the stiffness is `capped_stiffness` (no mode stiffer than the loop's
    delay allows).
    """

    def __init__(self, robot, kp, kd, sample_period_s=None, max_frequency_rad_s=None) -> None:
        self.robot = robot
        self.kp = _gains(kp, robot.nq, 'hold.kp')
        self.kd = _gains(kd, robot.nq, 'hold.kd')
        self.sample_period_s = sample_period_s
        self.max_frequency_rad_s = max_frequency_rad_s
        self._kp_per_kd = gain_ratio(self.kp, self.kd)
        self._terms = ModalTerms(self.kd, self.kp, sample_period_s, max_frequency_rad_s,
                                 self._kp_per_kd)

    def step(self, t: float, q, v, q_hold) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        e = np.asarray(q_hold, dtype=float) - q
        damping, spring = self._terms(self.robot.mass_matrix, q, v, e)
        return self.robot.gravity_torque(q) + spring + damping


def clamp_effort(tau, effort_limit) -> tuple:
    """(tau clamped to +-effort_limit, (n,) bool mask of clamped joints)."""
    tau = np.asarray(tau, dtype=float)
    limit = np.asarray(effort_limit, dtype=float)
    out = np.minimum(np.maximum(tau, -limit), limit)
    return out, out != tau


def clamp_position(q, lower, upper) -> tuple:
    """(q clamped into [lower, upper], mask of clamped joints)."""
    q = np.asarray(q, dtype=float)
    out = np.clip(q, lower, upper)
    return out, out != q


def clamp_velocity(v, velocity_limit) -> tuple:
    """(v clamped to +-velocity_limit, mask of clamped joints)."""
    v = np.asarray(v, dtype=float)
    limit = np.asarray(velocity_limit, dtype=float)
    out = np.clip(v, -limit, limit)
    return out, out != v


def gain_ratio(gains, reference) -> Optional[float]:
    """s with gains == s * reference exactly (reference > 0), else None: their modes about M are
    the same, so one eigendecomposition serves both."""
    gains = np.asarray(gains, dtype=float)
    reference = np.asarray(reference, dtype=float)
    if gains.shape != reference.shape or not np.all(reference > 0.0):
        return None
    s = float(gains[0] / reference[0])
    return s if np.array_equal(gains, s * reference) else None


def mass_factor(mass) -> tuple:
    """(L, L^-1) with M = L L^T: the part of the modes of every gain about M that depends on M only.

    np.linalg.LinAlgError if M is not finite (Cholesky passes an infinite diagonal entry on as
    NaN) or not positive definite.
    """
    if not np.isfinite(mass).all():
        raise np.linalg.LinAlgError('Matrix is not finite')
    factor = np.linalg.cholesky(mass)
    return factor, np.linalg.inv(factor)


def mass_modes(mass, gains, factor=None) -> tuple:
    """(mu, M Phi) of the generalised eigenproblem diag(gains) phi = mu M phi, Phi^T M Phi = I.

    With every gain > 0 and no `factor` it is one LAPACK symmetric eigensolver call: with
    G = diag(gains), S = G^-1/2 M G^-1/2 = Z diag(lam) Z^T gives mu = 1 / lam and
    M Phi = G^1/2 Z diag(lam)^1/2 (no Cholesky factor, and no inverse of one). Otherwise
    `factor` is `mass_factor(mass)` (computed here if None) and it is the symmetric problem
    (L^-1 G L^-T) y = mu y with M = L L^T, phi = L^-T y, so M phi = L y. mu is ascending on
    both paths; a mass matrix that is not finite and positive definite raises
    np.linalg.LinAlgError on either.
    """
    gains = np.asarray(gains, dtype=float)
    if factor is None and gains.min() > 0.0:
        lam, m_phi = _scaled_modes(mass, gains)
        return 1.0 / lam[::-1], (m_phi * np.sqrt(lam))[:, ::-1]
    lower, lower_inv = mass_factor(mass) if factor is None else factor
    mu, y = np.linalg.eigh((lower_inv * gains) @ lower_inv.T)
    return mu, lower @ y


def _scaled_modes(mass, gains) -> tuple:
    """(lam, G^1/2 Z) with G^-1/2 M G^-1/2 = Z diag(lam) Z^T, for gains > 0 (see `mass_modes`)."""
    return _scaled_eigh(mass, *_gain_scaling(gains))


def _gain_scaling(gains) -> tuple:
    """(G^1/2 as n equal columns, 1 / (g_i g_j)^1/2): the gains' part of the scaled modes. The
    columns in Fortran order, as dsyev returns Z: G^1/2 Z is then a same-layout product (a
    third of the time of broadcasting a column) with Z's layout, as before."""
    root = np.sqrt(gains)
    return (np.asfortranarray(np.repeat(root[:, None], root.shape[0], axis=1)),
            1.0 / np.multiply.outer(root, root))


def _scaled_eigh(mass, root_cols, inv_scale) -> tuple:
    """(lam, G^1/2 Z) from the eigendecomposition of M * inv_scale = G^-1/2 M G^-1/2."""
    scaled = mass * inv_scale
    # a finite sum has finite terms (the per-entry test only when it is not, as in check_vector)
    if not isfinite(sum(scaled.ravel().tolist())) and not np.isfinite(scaled).all():
        raise np.linalg.LinAlgError('Matrix is not finite')
    lam, z, info = lapack.dsyev(scaled, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f'Eigenvalues did not converge (dsyev info={info})')
    if not lam[0] > 0.0:
        raise np.linalg.LinAlgError('Matrix is not positive definite')
    return lam, root_cols * z


class ModalTerms:
    """`modal_terms` for fixed gains, period and frequency cap: what depends on the gains only
    (positivity, G^1/2, the scaling of M, the shared modes of K = s C) is computed once."""

    def __init__(self, damping, stiffness, period_s=None, max_frequency_rad_s=None,
                 stiffness_per_damping=None) -> None:
        self.damping = np.asarray(damping, dtype=float)
        self.stiffness = np.asarray(stiffness, dtype=float)
        self.period_s = period_s
        self.max_frequency_rad_s = max_frequency_rad_s
        self.stiffness_per_damping = stiffness_per_damping
        self._shared = period_s is not None and stiffness_per_damping is not None
        self._scaled = bool(self.damping.size and self.damping.min() > 0.0
                            and self.stiffness.min() > 0.0)
        if self._scaled:
            self._d_col, self._d_inv = _gain_scaling(self.damping)
            self._k_col, self._k_inv = _gain_scaling(self.stiffness)
        if max_frequency_rad_s is not None:
            self._w2_max = max_frequency_rad_s ** 2

    def __call__(self, mass_of, q, v, e) -> tuple:
        """(damping torque, spring torque) at q for the damped velocity v and the error e."""
        period_s = self.period_s
        if period_s is None and self.max_frequency_rad_s is None:
            return -self.damping * v, self.stiffness * e
        mass = mass_of(q)
        if not self._scaled:
            return _factored_terms(mass, self.damping, v, self.stiffness, e, period_s,
                                   self.max_frequency_rad_s, self.stiffness_per_damping)
        if period_s is None:
            damping_torque = -self.damping * v
        else:
            lam, p = _scaled_eigh(mass, self._d_col, self._d_inv)
            damping_torque = p @ (np.expm1(-period_s / lam) * (lam / period_s) * (p.T @ v))
        if self.max_frequency_rad_s is None:
            return damping_torque, self.stiffness * e
        if self._shared:
            return damping_torque, p @ (np.minimum(lam * self._w2_max, self.stiffness_per_damping)
                                        * (p.T @ e))
        lam, p = _scaled_eigh(mass, self._k_col, self._k_inv)
        return damping_torque, p @ (np.minimum(lam * self._w2_max, 1.0) * (p.T @ e))


def modal_terms(mass_of, q, damping, v, stiffness, e, period_s=None,
                max_frequency_rad_s=None, stiffness_per_damping=None) -> tuple:
    """(damping torque, spring torque) of a joint PD law, sampled (`sampled_damping`) and capped
    (`capped_stiffness`) when `period_s` / `max_frequency_rad_s` are given (`ModalTerms` keeps
    the gains' part between calls).

    `mass_of(q)` is evaluated at most once; with `stiffness_per_damping` (`gain_ratio`) both terms
    share one eigendecomposition. With every gain > 0 the terms are evaluated in the scaled
    modes of `mass_modes` (lam = 1 / mu, P = G^1/2 Z = M Phi diag(lam)^-1/2), where they read
    -P diag(lam (1 - exp(-T / lam)) / T) P^T v and P diag(min(1, lam w_max^2)) P^T e; with a
    zero gain both terms share the Cholesky factor of M.
    """
    return ModalTerms(damping, stiffness, period_s, max_frequency_rad_s,
                      stiffness_per_damping)(mass_of, q, v, e)


def _factored_terms(mass, damping, v, stiffness, e, period_s, max_frequency_rad_s,
                    stiffness_per_damping) -> tuple:
    """`modal_terms` through the Cholesky factor of M, for gains with a zero."""
    factor = mass_factor(mass)
    d_modes = mass_modes(mass, damping, factor) if period_s is not None else None
    if period_s is None:
        damping_torque = -damping * v
    else:
        damping_torque = sampled_damping(mass, damping, v, period_s, d_modes)
    if max_frequency_rad_s is None:
        return damping_torque, stiffness * e
    if d_modes is not None and stiffness_per_damping is not None:
        k_modes = (d_modes[0] * stiffness_per_damping, d_modes[1])
    else:
        k_modes = mass_modes(mass, stiffness, factor)
    return damping_torque, capped_stiffness(mass, stiffness, max_frequency_rad_s, k_modes) @ e


def sampled_damping(mass, damping, v, period_s: float, modes=None) -> np.ndarray:
    """Joint damping torque for a sampled-data controller that holds it over `period_s`.

    The continuous law is tau = -C v. Held constant over a period it destabilises any mode
    whose inertia h satisfies c T / h > 2 (e.g. near a shoulder gimbal lock, where two joint
    axes align and the relative mode has almost no inertia). This returns the torque that,
    held over T, makes each mode of M q_ddot = -C v decay exactly as the continuous law would
    over T: tau = -(1/T) M (I - expm(-M^-1 C T)) v, via the generalised eigenproblem
    C phi = mu M phi (Phi^T M Phi = I). It tends to -C v as c T / h -> 0 and to the dead-beat
    -M v / T for a massless mode, so it is stable at every rate. `modes` is
    `mass_modes(mass, damping)` when the caller already has it.
    """
    mu, m_phi = mass_modes(mass, damping) if modes is None else modes
    gain = -np.expm1(-np.maximum(mu, 0.0) * period_s) / period_s
    return -(m_phi * gain) @ (m_phi.T @ v)


def capped_stiffness(mass, stiffness, max_frequency_rad_s: float, modes=None) -> np.ndarray:
    """The joint stiffness matrix diag(k) with no mode faster than `max_frequency_rad_s`.

    A joint spring on a mode of almost no inertia (a light wrist, two aligned shoulder axes)
    rings at sqrt(k / h), far above what a loop with tens of ms of delay can hold. With the
    generalised eigenproblem K phi = w^2 M phi (Phi^T M Phi = I), K = M Phi W^2 Phi^T M; this
    returns M Phi min(W^2, w_max^2) Phi^T M: the same spring on every mode slower than w_max,
    and on faster ones the spring that makes them ring at w_max. `modes` is
    `mass_modes(mass, stiffness)` when the caller already has it.
    """
    w2, m_phi = mass_modes(mass, stiffness) if modes is None else modes
    return (m_phi * np.clip(w2, 0.0, max_frequency_rad_s ** 2)) @ m_phi.T
