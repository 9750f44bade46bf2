"""Activation functions: odd, increasing, power-sigmoid typo fixed, steeper than linear at 0."""
import numpy as np
import pytest

from exo_planner.activations import ACTIVATIONS, linear, make_activation, power_sigmoid, sinh
from exo_planner.errors import PlannerInputError

E = np.linspace(-3.0, 3.0, 6001)


@pytest.mark.parametrize('name', ACTIVATIONS)
def test_activation_is_odd_and_strictly_increasing(name):
    phi = make_activation(name)
    np.testing.assert_allclose(phi(-E), -phi(E), rtol=0, atol=1e-12)
    assert np.all(np.diff(phi(E)) > 0.0)


def test_power_sigmoid_branches_meet_at_one_and_follow_the_power_outside():
    for p, xi in ((3, 4.0), (5, 2.5)):
        below = power_sigmoid(np.array([1.0 - 1e-12, -1.0 + 1e-12]), p, xi)
        np.testing.assert_allclose(below, [1.0, -1.0], atol=1e-9)
        np.testing.assert_allclose(power_sigmoid(np.array([2.0, -1.5]), p, xi),
                                   [2.0 ** p, -(1.5 ** p)])


def test_printed_power_sigmoid_small_branch_is_decreasing_so_we_do_not_use_it():
    xi = 4.0
    e = np.linspace(-0.9, 0.9, 181)
    printed = (1 - np.exp(xi * e)) / (1 + np.exp(xi * e))
    assert np.all(np.diff(printed) < 0)                       # the paper's typo
    assert np.all(np.sign(power_sigmoid(e, 3, xi)) == np.sign(e))


def test_nonlinear_activations_are_steeper_than_linear_near_zero():
    e = np.array([1e-8, 1e-4, 1e-2])
    assert np.all(power_sigmoid(e) > linear(e))
    assert np.all(sinh(e) > linear(e))


def test_unknown_activation_is_rejected():
    with pytest.raises(PlannerInputError, match='not one of'):
        make_activation('relu')
