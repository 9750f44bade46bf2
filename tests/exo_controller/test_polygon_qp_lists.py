"""The plain-float 2-D path (nullspace_split_2d, min_norm_2d_lists, min_sum_2d_lists and the
solver's list checks) against the numpy path it replaces, HiGHS, and on degenerate problems."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.feasibility import nullspace_split, nullspace_split_2d
from exo_controller.polygon_qp import (feasible_tol, min_norm_2d_enumerated, min_sum_2d,
                                       min_sum_2d_lists)
from exo_controller.tension import TensionAllocator, TensionSolver

SAME_N = 1e-9     # [N] both paths are exact: they agree to rounding
T_TOL = 1e-6      # [N] agreement with HiGHS


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def cable4_states(robot, count, seed):
    """Random postures, torques from random tensions plus noise of three sizes (about 15 %
    infeasible)."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.tension_min, robot.tension_max
    out = []
    for _ in range(count):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        noise = rng.choice([0.05, 0.5, 1.5])
        out.append((jac, jac @ rng.uniform(lo, hi) + rng.normal(scale=noise, size=robot.nq)))
    return out


def degenerate_states(count, seed):
    """A cable fixed by tau (zero nullspace row), two parallel cables, tight random bounds."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        jac = rng.normal(scale=0.05, size=(4, 6))
        jac[:, 5] = 0.0
        jac[3, 5] = 0.05
        jac[:, 4] = 2.0 * jac[:, 3]
        lo = rng.uniform(0.0, 20.0, size=6)
        hi = lo + rng.uniform(5.0, 150.0, size=6)
        out.append((jac, jac @ rng.uniform(lo - 10.0, hi + 10.0), lo, hi))
    return out


def reference(method, jac, tau, lo, hi):
    """The numpy path of the tree before the list path: nullspace_split, then the enumeration."""
    t_bar, null_basis, _ = nullspace_split(jac, tau)
    tol = feasible_tol(hi)
    if method == 'min_norm':
        return min_norm_2d_enumerated(t_bar, null_basis, lo, hi, tol)
    return min_sum_2d(t_bar, null_basis, lo, hi, tol)


def test_split_2d_matches_nullspace_split(robot):
    for jac, tau in cable4_states(robot, 500, 1):
        t_bar, n0, n1 = nullspace_split_2d(jac, tau)
        ref_bar, ref_null, _ = nullspace_split(jac, tau)
        np.testing.assert_allclose(t_bar, ref_bar, rtol=0.0, atol=1e-12)
        np.testing.assert_array_equal(np.column_stack([n0, n1]), ref_null)


def test_split_2d_declines_other_shapes_and_rank_deficient_jacobians():
    rng = np.random.default_rng(2)
    jac = rng.normal(size=(3, 6))
    assert nullspace_split_2d(jac, np.ones(3)) is None                      # 3-D nullspace
    singular = np.vstack([jac, jac[0] + jac[1]])
    assert nullspace_split_2d(singular, np.ones(4)) is None                 # rank 3


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_solver_matches_the_numpy_path_and_highs_on_3000_cable4_states(robot, method):
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(4, 6, lo, hi, method)
    bounds = list(zip(lo, hi))
    infeasible = 0
    for index, (jac, tau) in enumerate(cable4_states(robot, 3000, 3)):
        res = solver.solve(jac, tau)
        ref = reference(method, jac, tau, lo, hi)
        assert res.feasible == (ref is not None)
        if ref is None:
            infeasible += 1
            assert res.status == 'infeasible: bvls'
            continue
        assert res.status == f'polygon {method}'
        np.testing.assert_allclose(res.tensions_n, ref, rtol=0.0, atol=SAME_N)
        assert res.residual_nm <= 1e-9
        assert res.margin_n == pytest.approx(float(np.min(np.minimum(
            res.tensions_n - lo, hi - res.tensions_n))), abs=1e-12)
        if method == 'min_sum' and index % 5 == 0:        # HiGHS on a fifth of the states
            lp = linprog(np.ones(6), A_eq=jac, b_eq=tau, bounds=bounds, method='highs')
            assert lp.status == 0
            assert res.tensions_n.sum() == pytest.approx(lp.fun, abs=T_TOL)
    assert 300 <= infeasible <= 700


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_solver_matches_the_numpy_path_on_degenerate_problems(method):
    checked = 0
    for jac, tau, lo, hi in degenerate_states(1000, 4):
        solver = TensionSolver(4, 6, lo, hi, method)
        res = solver.solve(jac, tau)
        if nullspace_split(jac, tau)[1].shape[1] != 2:
            continue
        ref = reference(method, jac, tau, lo, hi)
        assert res.feasible == (ref is not None)
        if ref is not None:
            np.testing.assert_allclose(res.tensions_n, ref, rtol=0.0, atol=SAME_N)
            checked += 1
    assert checked >= 500


def test_min_sum_ties_run_the_enumeration_and_send_its_vertex():
    """Two identical cables: the objective is level along the nullspace direction that moves
    only them, so whole edges are optimal; the list solver reports the tie and the solver sends
    the enumeration's vertex (bit for bit: the numpy path runs)."""
    rng = np.random.default_rng(6)
    lo, hi = np.full(6, 5.0), np.full(6, 120.0)
    solver = TensionSolver(4, 6, lo, hi, 'min_sum')
    ties = 0
    for _ in range(300):
        jac = rng.normal(scale=0.05, size=(4, 6))
        jac[:, 2] = jac[:, 1]
        tau = jac @ rng.uniform(10.0, 110.0, size=6)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        listed = min_sum_2d_lists(t_bar.tolist(), null_basis[:, 0].tolist(),
                                  null_basis[:, 1].tolist(), lo.tolist(), hi.tolist(),
                                  feasible_tol(hi))
        ref = min_sum_2d(t_bar, null_basis, lo, hi, feasible_tol(hi))
        res = solver.solve(jac, tau)
        if isinstance(listed, str):
            ties += 1
            np.testing.assert_array_equal(res.tensions_n, np.clip(ref, lo, hi))
        elif ref is not None:
            np.testing.assert_allclose(res.tensions_n, ref, rtol=0.0, atol=SAME_N)
    assert ties >= 100


@pytest.mark.filterwarnings('ignore:overflow encountered:RuntimeWarning')
def test_non_finite_input_raises_the_same_errors():
    from exo_controller.errors import ControllerInputError
    solver = TensionSolver(4, 6, 5.0, 120.0, 'min_norm')
    jac = np.random.default_rng(0).normal(scale=0.05, size=(4, 6))
    bad = jac.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ControllerInputError, match='jacobian is not finite'):
        solver.solve(bad, np.zeros(4))
    with pytest.raises(ControllerInputError, match='is not finite'):
        solver.solve(jac, np.array([0.0, np.inf, 0.0, 0.0]))
    huge = np.full((4, 6), 1e308)            # finite entries whose sum overflows: accepted
    res = solver.solve(huge, np.zeros(4))
    assert np.all(np.isfinite(res.tensions_n))


def old_socp_data(jac, tau, reaction, lo, hi):
    """Eq. 13's A (rows, d + 1) and b as the tree before the kept buffers built them."""
    t_bar, null_basis, _ = nullspace_split(jac, tau)
    offset, gain, critical = reaction.offset, reaction.gain, reaction.critical
    k, dim = offset.shape
    d, m = null_basis.shape[1], jac.shape[1]
    base = (offset + gain @ t_bar) / critical[:, None]
    slope = np.einsum('kij,jd->kid', gain, null_basis) / critical[:, None, None]
    rows = 2 * m + (dim + 1) * k
    a_mat = np.zeros((rows, d + 1))
    b_vec = np.empty(rows)
    a_mat[:m, :d] = null_basis
    b_vec[:m] = hi - t_bar
    a_mat[m:2 * m, :d] = -null_basis
    b_vec[m:2 * m] = t_bar - lo
    heads = 2 * m + (dim + 1) * np.arange(k)
    a_mat[heads, d] = -1.0
    b_vec[heads] = 0.0
    body = (heads[:, None] + 1 + np.arange(dim)).ravel()
    a_mat[body, :d] = -slope.reshape(k * dim, d)
    b_vec[body] = base.ravel()
    return a_mat, b_vec


def test_safety_buffers_hold_the_socp_data_of_every_state(robot):
    """The kept A and b buffers, updated in place, hold bit for bit the constraint data the
    former per-call construction built (the workspace then gets the same update)."""
    from exo_controller.reaction import ReactionModel
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(4, 6, lo, hi, 'safety', exact_2d=False)   # always the SOCP
    model = ReactionModel(robot)
    rng = np.random.default_rng(9)
    for _ in range(300):
        q = rng.uniform(robot.lower, robot.upper)
        qd, qdd = rng.normal(scale=0.5, size=4), rng.normal(scale=1.0, size=4)
        jac = robot.cable_jacobian(q)
        tau = robot.gravity_torque(q) + rng.normal(scale=0.3, size=4)
        reaction = model.reaction_map(q, qd, qdd)
        solver.solve(jac, tau, reaction)
        a_cols, b_vec, _, _ = solver._socp_layout[(2, 4, 3)]
        a_ref, b_ref = old_socp_data(jac, tau, reaction, lo, hi)
        np.testing.assert_array_equal(a_cols, a_ref.T)
        np.testing.assert_array_equal(b_vec, b_ref)


def test_nearest_from_the_split_gives_scipys_bvls_tensions_on_degenerate_problems():
    """BVLS started from the bounds that proved the polygon empty on the 2-D path: scipy's
    tensions where the polygon is empty, also with a fixed cable and two parallel ones; where
    the parallel cables make the minimisers a segment, another admissible point of scipy's
    residual (within 1e-9 N m)."""
    from scipy.optimize import lsq_linear
    checked = same = 0
    for jac, tau, lo, hi in degenerate_states(1500, 10):
        res = TensionSolver(4, 6, lo, hi, 'min_norm').solve(jac, tau)
        if res.status != 'infeasible: bvls':
            continue
        ref = np.clip(lsq_linear(jac, tau, bounds=(lo, hi), method='bvls').x, lo, hi)
        got = res.tensions_n
        checked += 1
        if np.max(np.abs(got - ref)) <= SAME_N:
            same += 1
            continue
        assert np.all(got >= lo) and np.all(got <= hi)
        assert np.linalg.norm(jac @ got - tau) <= np.linalg.norm(jac @ ref - tau) + 1e-9
    assert checked >= 100
    assert same >= 0.8 * checked
