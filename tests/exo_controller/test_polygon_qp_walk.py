"""min_norm_2d's walk along the violated bounds against the full candidate enumeration."""
from __future__ import annotations

import numpy as np
import pytest

from exo_controller.feasibility import nullspace_split
from exo_controller.polygon_qp import feasible_tol, min_norm_2d, min_norm_2d_enumerated

SAME_N = 1e-9     # [N] both are exact: they agree to rounding


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def assert_same(t_bar, null_basis, lo, hi):
    tol = feasible_tol(hi)
    walk = min_norm_2d(t_bar, null_basis, lo, hi, tol)
    enum = min_norm_2d_enumerated(t_bar, null_basis, lo, hi, tol)
    assert (walk is None) == (enum is None)
    if walk is not None:
        np.testing.assert_allclose(walk, enum, rtol=0.0, atol=SAME_N)
    return walk


def test_walk_matches_enumeration_on_3000_cable4_states(robot):
    """Inside, one bound active, a vertex, and empty polygons (about 15 % each way at least)."""
    rng = np.random.default_rng(8)
    lo, hi = robot.tension_min, robot.tension_max
    kinds = {'inside': 0, 'boundary': 0, 'empty': 0}
    for _ in range(3000):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=0.55, size=robot.nq)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        t = assert_same(t_bar, null_basis, lo, hi)
        t_u = t_bar - null_basis @ (null_basis.T @ t_bar)
        if t is None:
            kinds['empty'] += 1
        elif np.allclose(t, t_u):
            kinds['inside'] += 1
        else:
            kinds['boundary'] += 1
    assert min(kinds.values()) >= 300, kinds


def test_walk_matches_enumeration_with_degenerate_nullspace_rows():
    """A cable the nullspace does not move (zero row of N), two parallel rows, tight bounds."""
    rng = np.random.default_rng(12)
    for _ in range(500):
        jac = rng.normal(scale=0.05, size=(4, 6))
        jac[:, 5] = 0.0
        jac[3, 5] = 0.05                       # cable 5 alone on joint 3: fixed by tau
        jac[:, 4] = 2.0 * jac[:, 3]            # cables 3 and 4 parallel
        lo = rng.uniform(0.0, 20.0, size=6)
        hi = lo + rng.uniform(5.0, 150.0, size=6)
        tau = jac @ rng.uniform(lo - 10.0, hi + 10.0)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        if null_basis.shape[1] == 2:
            assert_same(t_bar, null_basis, lo, hi)
