"""Activation functions Phi of zeroing dynamics (paper 000, Eq. 6 and Theorem 3).

Every function is odd and monotonically increasing, applied element-wise to the error e.

Paper 000 prints the power-sigmoid branch for |e| < 1 as (1 - exp(xi e)) / (1 + exp(xi e)),
which is *decreasing* (it equals -tanh(xi e / 2)) and so breaks Theorem 1. We use the standard
form of the ZNN literature (Zhang and Ge 2005, ref. [23] of paper 000):

    phi(e) = e**p                                                  |e| >= 1, p >= 3 odd
    phi(e) = (1 + exp(-xi)) / (1 - exp(-xi)) * (1 - exp(-xi e)) / (1 + exp(-xi e))   |e| < 1

whose two branches meet at |e| = 1 (phi(+-1) = +-1). The hyperbolic sine is
phi(e) = (exp(xi e) - exp(-xi e)) / 2 = sinh(xi e) as printed. For p that is not an odd integer
the power branch is sign(e) |e|**p, so the function stays odd.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .errors import PlannerInputError

__all__ = ['linear', 'power_sigmoid', 'sinh', 'make_activation', 'ACTIVATIONS']

Activation = Callable[[np.ndarray], np.ndarray]


def linear(e: np.ndarray) -> np.ndarray:
    """phi(e) = e (Theorem 2: exponential convergence at rate gamma)."""
    return np.asarray(e, dtype=float)


def power_sigmoid(e: np.ndarray, p: float = 3.0, xi: float = 4.0) -> np.ndarray:
    """Standard ZNN power-sigmoid (odd, increasing; see the module docstring for the typo)."""
    e = np.asarray(e, dtype=float)
    scale = (1.0 + np.exp(-xi)) / (1.0 - np.exp(-xi))
    small = scale * np.tanh(0.5 * xi * e)  # (1 - exp(-xi e)) / (1 + exp(-xi e)) = tanh(xi e / 2)
    big = np.sign(e) * np.abs(e) ** p
    return np.where(np.abs(e) >= 1.0, big, small)


def sinh(e: np.ndarray, xi: float = 4.0) -> np.ndarray:
    """Hyperbolic-sine activation (exp(xi e) - exp(-xi e)) / 2 of paper 000, Theorem 3."""
    return np.sinh(xi * np.asarray(e, dtype=float))


ACTIVATIONS = ('linear', 'power_sigmoid', 'sinh')


def make_activation(name: str, p: float = 3.0, xi: float = 4.0) -> Activation:
    """The activation called `name` (one of ACTIVATIONS) with its parameters bound."""
    if name == 'linear':
        return linear
    if name == 'power_sigmoid':
        if not (p >= 1.0 and xi > 0.0):
            raise PlannerInputError(f'power_sigmoid needs p >= 1 and xi > 0, got {p=} {xi=}')
        return lambda e: power_sigmoid(e, p, xi)
    if name == 'sinh':
        if not xi > 0.0:
            raise PlannerInputError(f'sinh needs xi > 0, got {xi=}')
        return lambda e: sinh(e, xi)
    raise PlannerInputError(f'activation {name!r} is not one of {ACTIVATIONS}')
