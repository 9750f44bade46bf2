"""The nearest admissible tensions (bounded least squares) against scipy's BVLS, step for step."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from exo_controller.tension import TensionSolver, bounded_least_squares

SAME_N = 1e-9     # [N] the port takes scipy's steps: the same T up to rounding
RESIDUAL_NM = 1e-9   # [N m] another minimiser of a segment: scipy's residual up to this


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def scipy_bvls(jac, tau, lo, hi):
    return np.clip(lsq_linear(jac, tau, bounds=(lo, hi), method='bvls').x, lo, hi)


def assert_nearest(got, jac, tau, lo, hi) -> bool:
    """got is a minimiser of ||A T - tau||_2 over the box: scipy's T, or (where the minimisers
    form a segment) another admissible T of scipy's residual within RESIDUAL_NM; True when it is
    scipy's T."""
    ref = scipy_bvls(jac, tau, lo, hi)
    if np.max(np.abs(got - ref)) <= SAME_N:
        return True
    assert np.all(got >= lo) and np.all(got <= hi)
    assert np.linalg.norm(jac @ got - tau) <= np.linalg.norm(jac @ ref - tau) + RESIDUAL_NM
    return False


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_cable4_infeasible_states_give_scipys_bvls_tensions(robot, method):
    """4000 random cable4 states, about 15 % infeasible. The solver starts BVLS from the bounds
    that proved the polygon empty, so it reaches scipy's T wherever the minimiser is unique;
    cable4's Jacobian has structural zeros (the shoulder cables do not reach the elbow), so
    some nearest sets are segments, where it may end at another point of scipy's residual (a
    few per cent). The port started as scipy (`bounded_least_squares`, the oracle) gives
    scipy's point everywhere."""
    rng = np.random.default_rng(4)
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(robot.nq, len(robot.cable_names), lo, hi, method)
    checked = same = 0
    for _ in range(4000):
        q = rng.uniform(robot.lower, robot.upper)
        jac = robot.cable_jacobian(q)
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=0.55, size=robot.nq)
        res = solver.solve(jac, tau)
        if res.feasible:
            continue
        checked += 1
        same += assert_nearest(res.tensions_n, jac, tau, lo, hi)
        np.testing.assert_allclose(res.tensions_n, np.clip(res.tensions_n, lo, hi), atol=0.0)
        assert res.status == 'infeasible: bvls'
        assert res.residual_nm == pytest.approx(float(np.max(np.abs(jac @ res.tensions_n - tau))),
                                                abs=1e-12)
        oracle = np.clip(bounded_least_squares(jac, tau, lo, hi), lo, hi)
        np.testing.assert_allclose(oracle, scipy_bvls(jac, tau, lo, hi), rtol=0.0, atol=SAME_N)
    assert 400 <= checked <= 900
    assert same >= 0.93 * checked


@pytest.mark.parametrize('shape', [(4, 6), (3, 6), (2, 5), (4, 8), (6, 6), (4, 4)])
def test_random_problems_of_other_shapes_match_scipy(shape):
    rng = np.random.default_rng(sum(shape))
    n, m = shape
    for _ in range(200):
        jac = rng.normal(scale=0.05, size=shape)
        lo = rng.uniform(0.0, 10.0, size=m)
        hi = lo + rng.uniform(1.0, 150.0, size=m)
        tau = jac @ rng.uniform(lo - 50.0, hi + 50.0)
        got = np.clip(bounded_least_squares(jac, tau, lo, hi), lo, hi)
        np.testing.assert_allclose(got, scipy_bvls(jac, tau, lo, hi), rtol=0.0, atol=SAME_N)


def test_degenerate_jacobians_match_scipy():
    """Repeated columns, a zero column, rank 1 and rank 2: ill-conditioned sub-problems go to
    numpy's lstsq as in scipy, and the result is scipy's."""
    rng = np.random.default_rng(9)
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    base = rng.normal(scale=0.05, size=(4, 6))
    repeated = base.copy()
    repeated[:, 3] = repeated[:, 1]
    zero_col = base.copy()
    zero_col[:, 2] = 0.0
    rank1 = np.outer(rng.normal(size=4), rng.normal(size=6)) * 0.05
    rank2 = base[:, :2] @ rng.normal(size=(2, 6))
    for jac in (repeated, zero_col, rank1, rank2, np.zeros((4, 6))):
        for _ in range(40):
            tau = rng.normal(scale=20.0, size=4)
            got = np.clip(bounded_least_squares(jac, tau, lo, hi), lo, hi)
            np.testing.assert_allclose(got, scipy_bvls(jac, tau, lo, hi), rtol=0.0, atol=SAME_N)


def test_inside_the_box_the_unconstrained_minimum_norm_solution_is_returned():
    rng = np.random.default_rng(2)
    jac = rng.normal(scale=0.05, size=(4, 6))
    t = rng.uniform(40.0, 60.0, size=6)
    got = bounded_least_squares(jac, jac @ t, np.full(6, 5.0), np.full(6, 100.0))
    np.testing.assert_allclose(got, np.linalg.pinv(jac) @ (jac @ t), atol=1e-9)


def test_nan_torque_is_rejected_naming_the_field():
    from exo_controller.errors import ControllerInputError
    solver = TensionSolver(4, 6, 5.0, 100.0)
    with pytest.raises(ControllerInputError, match='tau'):
        solver.nearest(np.full((4, 6), 0.05), [np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ControllerInputError, match='jacobian'):
        solver.nearest(np.full((4, 6), np.nan), [0.0, 0.0, 0.0, 0.0])


def test_unrolled_cholesky_gives_the_loops_bits():
    """_chol_solve's unrolled k <= 4 code against the loops: the same bits, the same None on
    singular or ill-conditioned matrices (the pivot rule decides scipy's lstsq steps)."""
    from exo_controller.tension import _chol_loops, _chol_solve
    rng = np.random.default_rng(21)
    nones = 0
    for k in (1, 2, 3, 4):
        for trial in range(500):
            a = rng.normal(size=(k + 2, k))
            if trial % 4 == 0:
                a[:, -1] = a[:, 0] * rng.uniform(0.5, 2.0) + rng.normal(scale=1e-5, size=k + 2)
            gram = (a.T @ a).tolist()
            rhs = rng.normal(size=k).tolist()
            got, ref = _chol_solve(gram, rhs), _chol_loops(gram, rhs)
            assert got == ref
            nones += got is None
    assert nones >= 100


@pytest.mark.parametrize('method', ['min_norm', 'min_sum', 'safety'])
def test_nearest_of_an_empty_polygon_gives_scipys_minimiser(robot, method):
    """TensionSolver.nearest on cable4 (2-D nullspace): started from the bounds that prove the
    polygon empty, a minimiser of scipy's residual everywhere and scipy's T on all but the
    segments of minimisers; feasible torques keep BVLS from the clipped T_bar (residual 0)."""
    rng = np.random.default_rng(8)
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(robot.nq, len(robot.cable_names), lo, hi, method)
    checked = same = feasible = 0
    for _ in range(1500):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=0.55, size=robot.nq)
        res = solver.nearest(jac, tau)
        assert np.all(res.tensions_n >= lo) and np.all(res.tensions_n <= hi)
        if res.feasible:
            feasible += 1
            assert res.residual_nm <= 1e-7 and res.status == 'feasible: bvls'
            continue
        checked += 1
        same += assert_nearest(res.tensions_n, jac, tau, lo, hi)
        assert res.status == 'infeasible: bvls'
    assert checked >= 150 and feasible >= 1000
    assert same >= 0.93 * checked
