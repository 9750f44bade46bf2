"""Joint trajectory interpolation in time (quintic / cubic Hermite)."""
import numpy as np
import pytest

from exo_controller.errors import ControllerInputError
from exo_controller.reference import JointTrajectoryReference


def poly4(t):
    """A 4th-order polynomial per joint (paper 002, Eq. 6) and its derivatives."""
    a = np.array([[0.1, -0.2], [0.5, 0.3], [-0.4, 0.2], [0.1, -0.05], [-0.01, 0.004]])
    p = sum(a[i] * t[:, None] ** i for i in range(5))
    v = sum(i * a[i] * t[:, None] ** (i - 1) for i in range(1, 5))
    acc = sum(i * (i - 1) * a[i] * t[:, None] ** (i - 2) for i in range(2, 5))
    return p, v, acc


def test_quintic_hermite_is_exact_at_knots_and_accurate_between():
    knots = np.linspace(0.0, 3.0, 31)
    p, v, a = poly4(knots)
    ref = JointTrajectoryReference(knots, p, v, a)
    assert ref.order == 'quintic'
    t = np.linspace(0.0, 2.999, 997)
    q_i, v_i, a_i = ref.sample_many(t)
    p_t, v_t, a_t = poly4(t)
    assert np.max(np.abs(q_i - p_t)) < 1e-9      # a quintic reproduces a quartic exactly
    assert np.max(np.abs(v_i - v_t)) < 1e-8
    assert np.max(np.abs(a_i - a_t)) < 1e-7


def test_cubic_hermite_derivatives_are_consistent_with_positions():
    knots = np.linspace(0.0, 3.0, 61)
    p, v, _ = poly4(knots)
    ref = JointTrajectoryReference(knots, p, v)
    assert ref.order == 'cubic'
    t = np.linspace(0.1, 2.9, 200)
    h = 1e-6
    qp, _, _ = ref.sample_many(t + h)
    qm, _, _ = ref.sample_many(t - h)
    _, v_i, _ = ref.sample_many(t)
    np.testing.assert_allclose(v_i, (qp - qm) / (2 * h), atol=1e-6)
    p_t, _, _ = poly4(t)
    assert np.max(np.abs(ref.sample_many(t)[0] - p_t)) < 1e-5


def test_positions_only_and_holding_the_ends():
    knots = np.array([0.0, 1.0, 2.0])
    pos = np.array([[0.0], [1.0], [1.0]])
    ref = JointTrajectoryReference(knots, pos)
    assert ref.order == 'estimated'
    before = ref.sample(-1.0)
    assert before.q[0] == 0.0 and before.v[0] == 0.0 and not before.done
    after = ref.sample(5.0)
    assert after.q[0] == 1.0 and after.v[0] == 0.0 and after.a[0] == 0.0 and after.done
    mid = ref.sample(1.0)
    assert mid.q[0] == pytest.approx(1.0)
    single = JointTrajectoryReference([0.5], [[0.3, 0.4]])
    assert single.sample(1.0).done and np.all(single.sample(1.0).q == [0.3, 0.4])


def test_bad_trajectories_are_rejected():
    with pytest.raises(ControllerInputError, match='increase'):
        JointTrajectoryReference([0.0, 0.0], [[0.0], [1.0]])
    with pytest.raises(ControllerInputError, match='non-finite'):
        JointTrajectoryReference([0.0, 1.0], [[0.0], [np.nan]])
    with pytest.raises(ControllerInputError, match='velocities.shape'):
        JointTrajectoryReference([0.0, 1.0], [[0.0], [1.0]], velocities=[[0.0]])
