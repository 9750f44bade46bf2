"""compiled.njit: compiled at decoration, IEEE arithmetic, and a kernel even where numba
cannot cache."""
import numba
import numpy as np

from exo_controller import compiled


def _kernel(x):
    total = 0.0
    for value in x:
        total = total * 0.5 + value / 3.0
    return total


def test_a_kernel_is_compiled_when_decorated_and_gives_its_sources_bits():
    kernel = compiled.njit(numba.float64(numba.float64[::1]))(_kernel)
    assert kernel.signatures, 'not compiled at decoration'
    x = np.random.default_rng(3).uniform(-1e3, 1e3, 1000)
    assert np.float64(kernel(x)).tobytes() == np.float64(_kernel(x)).tobytes()


def test_without_a_writable_cache_the_kernel_is_compiled_uncached(monkeypatch):
    real = numba.njit
    calls = []

    def njit(*args, cache=False, **kwargs):
        calls.append(cache)
        if cache:
            raise RuntimeError('cannot cache function _kernel: no locator available for file')
        return real(*args, **kwargs)

    monkeypatch.setattr(compiled.numba, 'njit', njit)
    kernel = compiled.njit(numba.float64(numba.float64[::1]))(_kernel)
    assert calls == [True, False]
    assert kernel(np.array([3.0, 6.0])) == _kernel(np.array([3.0, 6.0]))
