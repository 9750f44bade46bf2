"""Plan quality figures: PEVI (paper 000, Eq. 4), tracking error, PE range, joint-limit margin."""
from __future__ import annotations

import numpy as np

__all__ = ['pevi', 'pe_range', 'tracking_errors', 'max_tracking_error', 'joint_limit_margin']


def pevi(times_s, energy_j) -> float:
    """PEVI = | integral_0^T (U - max U) dt | [J s] by the trapezoid rule (paper 000, Eq. 4)."""
    t = np.asarray(times_s, dtype=float)
    u = np.asarray(energy_j, dtype=float)
    if t.shape != u.shape or t.ndim != 1 or t.size < 2:
        raise ValueError(f'{t.shape=} and {u.shape=} must be equal 1-D with >= 2 samples')
    d = u - u.max()
    return float(abs(np.sum(0.5 * (d[1:] + d[:-1]) * np.diff(t))))


def pe_range(energy_j) -> float:
    """max U - min U [J] over the samples."""
    u = np.asarray(energy_j, dtype=float)
    return float(u.max() - u.min())


def tracking_errors(end_points, desired_points) -> np.ndarray:
    """|| r(t_k) - r_d(t_k) || [m] per sample; both (N, 3)."""
    a = np.asarray(end_points, dtype=float)
    b = np.asarray(desired_points, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f'{a.shape=} and {b.shape=} must both be (N, 3)')
    return np.linalg.norm(a - b, axis=1)


def max_tracking_error(times_s, end_points, desired_points, after_s: float = 0.0) -> float:
    """Largest tracking error [m] over the samples with t >= after_s."""
    err = tracking_errors(end_points, desired_points)
    keep = np.asarray(times_s) >= after_s
    return float(err[keep].max()) if np.any(keep) else 0.0


def joint_limit_margin(positions, lower, upper) -> float:
    """Smallest distance [rad] of any sample and joint to its nearer limit (negative = outside)."""
    q = np.atleast_2d(np.asarray(positions, dtype=float))
    return float(np.min(np.minimum(q - np.asarray(lower), np.asarray(upper) - q)))
