"""Compiled kernels for the hot paths: `njit`, numba's nopython compilation with an explicit
signature, so a kernel is compiled (or loaded from numba's on-disk cache) when its module is
imported and never on a first call inside a control cycle.

numba caches next to the module, else in the user's cache directory; where neither is
writable (a read-only install run by a user without a home) it refuses to cache at all, and
the kernel is then compiled at every import instead of failing the import.
"""
from __future__ import annotations

from typing import Callable

import numba
import numpy as np

__all__ = ['njit', 'f8_array']

_FLOAT64 = np.dtype(np.float64)


def njit(signature=None, **options) -> Callable:
    """numba.njit(signature, cache=True, nogil=True, **options), without the cache where none
    is writable. Floating point stays IEEE (no fastmath), so a kernel gives the bits of its
    Python source (`kernel.py_func`) for the same operations in the same order. Without a
    signature the function compiles with the first kernel that calls it."""
    args = () if signature is None else (signature,)

    def decorate(function: Callable) -> Callable:
        try:
            return numba.njit(*args, cache=True, nogil=True, **options)(function)
        except RuntimeError:        # numba: "cannot cache function ...: no locator available"
            return numba.njit(*args, nogil=True, **options)(function)
    return decorate


def f8_array(values) -> np.ndarray:
    """values (a vector or matrix) as a C-contiguous float64 array, the form the kernels'
    signatures take (itself when it is one already)."""
    if type(values) is np.ndarray and values.dtype == _FLOAT64 and values.flags.c_contiguous:
        return values
    return np.ascontiguousarray(values, dtype=np.float64)
