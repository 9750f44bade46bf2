"""Metrics against closed-form values."""
import numpy as np
import pytest

from exo_planner.metrics import (joint_limit_margin, max_tracking_error, pe_range, pevi,
                                 tracking_errors)


def test_pevi_of_a_sine_is_two_pi():
    t = np.linspace(0.0, 2 * np.pi, 200001)
    assert pevi(t, np.sin(t)) == pytest.approx(2 * np.pi, rel=1e-9)   # |int (sin t - 1) dt|


def test_pevi_is_zero_for_constant_energy_and_shift_invariant():
    t = np.linspace(0.0, 10.0, 101)
    assert pevi(t, np.full(101, 3.0)) == 0.0
    u = np.cos(t) ** 2
    assert pevi(t, u + 17.0) == pytest.approx(pevi(t, u), abs=1e-12)
    assert pe_range(u) == pytest.approx(1.0, abs=1e-3)


def test_tracking_errors_and_margin():
    a = np.zeros((3, 3))
    b = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1e-3], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(tracking_errors(a, b), [5.0, 1e-3, 0.0])
    assert max_tracking_error([0.0, 1.0, 2.0], a, b, after_s=1.0) == pytest.approx(1e-3)
    q = np.array([[0.0, 0.5], [0.9, -0.2]])
    assert joint_limit_margin(q, [-1, -1], [1, 1]) == pytest.approx(0.1)
    assert joint_limit_margin(q, [0.1, -1], [1, 1]) == pytest.approx(-0.1)
    with pytest.raises(ValueError):
        pevi([0.0, 1.0], [1.0])
