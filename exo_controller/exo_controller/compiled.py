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

__all__ = ['njit']


def njit(signature) -> Callable:
    """numba.njit(signature, cache=True, nogil=True), without the cache where none is
    writable. Floating point stays IEEE (no fastmath), so a kernel gives the bits of its
    Python source (`kernel.py_func`) for the same operations in the same order."""
    def decorate(function: Callable) -> Callable:
        try:
            return numba.njit(signature, cache=True, nogil=True)(function)
        except RuntimeError:        # numba: "cannot cache function ...: no locator available"
            return numba.njit(signature, nogil=True)(function)
    return decorate
