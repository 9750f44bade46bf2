"""The 2-D nullspace solver (polygon_qp) against OSQP and HiGHS on cable4 states; its
compiled kernels against the same source run by the interpreter."""
from __future__ import annotations

import clarabel
import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from exo_controller.feasibility import nullspace_split, nullspace_split_2d
from exo_controller.polygon_qp import (_ROOT, _dual_steps, _simplex_steps, feasible_tol,
                                       min_norm_2d, min_norm_2d_dual, min_sum_2d, vertices_2d)
from exo_controller.tension import TensionSolver
from test_nearest_active_set import interpreted

T_TOL = 1e-6      # [N] agreement with the reference optimum


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


@pytest.fixture(scope='module')
def states(robot):
    """2000 (A, tau) pairs over random postures, about 20 % of them infeasible."""
    rng = np.random.default_rng(15)
    out = []
    for _ in range(2000):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        t = rng.uniform(robot.tension_min, robot.tension_max)
        out.append((jac, jac @ t + rng.normal(scale=0.95, size=robot.nq)))
    return out


def reference_qp(jac, tau, lo, hi):
    """min ||T||^2 s.t. A T = tau, lo <= T <= hi: OSQP at tight tolerances, and Clarabel (an
    interior-point method) where OSQP's ADMM stops at its iteration limit (thin polygons)."""
    n, m = jac.shape
    qp = osqp.OSQP()
    qp.setup(P=sp.eye(m, format='csc'), q=np.zeros(m),
             A=sp.csc_matrix(np.vstack([jac, np.eye(m)])), l=np.concatenate([tau, lo]),
             u=np.concatenate([tau, hi]), verbose=False, eps_abs=1e-10, eps_rel=1e-10,
             max_iter=20000, polishing=True, polish_refine_iter=10)
    res = qp.solve(raise_error=False)
    if res.info.status_val == osqp.SolverStatus.OSQP_SOLVED:
        return res.x
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    eye = np.eye(m)
    sol = clarabel.DefaultSolver(sp.eye(m, format='csc'), np.zeros(m),
                                 sp.csc_matrix(np.vstack([jac, eye, -eye])),
                                 np.concatenate([tau, hi, -lo]),
                                 [clarabel.ZeroConeT(n), clarabel.NonnegativeConeT(2 * m)],
                                 settings).solve()
    assert str(sol.status) in ('Solved', 'AlmostSolved'), sol.status
    return np.asarray(sol.x)


def highs_feasible(jac, tau, lo, hi) -> bool:
    res = linprog(np.zeros(jac.shape[1]), A_eq=jac, b_eq=tau, bounds=list(zip(lo, hi)),
                  method='highs')
    assert res.status in (0, 2), res.message
    return res.status == 0


def test_min_norm_matches_osqp_and_highs_verdicts_on_2000_states(robot, states):
    lo, hi = robot.tension_min, robot.tension_max
    tol = feasible_tol(hi)
    infeasible = 0
    for jac, tau in states:
        t_bar, null_basis, residual = nullspace_split(jac, tau)
        assert residual < 1e-9 and null_basis.shape == (6, 2)
        t = min_norm_2d(t_bar, null_basis, lo, hi, tol)
        assert (t is not None) == highs_feasible(jac, tau, lo, hi)
        if t is None:
            infeasible += 1
            continue
        np.testing.assert_allclose(jac @ t, tau, atol=1e-9)
        assert np.all(t >= lo - tol) and np.all(t <= hi + tol)
        ref = reference_qp(jac, tau, lo, hi)
        np.testing.assert_allclose(t, ref, atol=T_TOL)
    assert 200 <= infeasible <= 700


def test_min_sum_matches_highs_total_tension_on_2000_states(robot, states):
    lo, hi = robot.tension_min, robot.tension_max
    tol = feasible_tol(hi)
    for jac, tau in states[:2000]:
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        t = min_sum_2d(t_bar, null_basis, lo, hi, tol)
        ref = linprog(np.ones(6), A_eq=jac, b_eq=tau, bounds=list(zip(lo, hi)), method='highs')
        assert (t is not None) == (ref.status == 0)
        if t is not None:
            assert t.sum() == pytest.approx(ref.fun, abs=T_TOL)
            np.testing.assert_allclose(jac @ t, tau, atol=1e-9)


def test_min_norm_beats_every_admissible_neighbour_and_every_vertex():
    """Optimality without a reference solver: no admissible vertex and no admissible point on
    a random line through the optimum has a smaller norm."""
    rng = np.random.default_rng(3)
    lo, hi = np.full(6, 5.0), np.full(6, 200.0)
    checked = 0
    for _ in range(300):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = jac @ rng.uniform(5.0, 200.0, size=6)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        t = min_norm_2d(t_bar, null_basis, lo, hi, feasible_tol(hi))
        assert t is not None
        best = np.linalg.norm(t)
        verts = vertices_2d(t_bar, null_basis, lo, hi, feasible_tol(hi))
        assert verts.shape[0] >= 3
        assert np.all(np.linalg.norm(verts, axis=1) >= best - 1e-9)
        for _ in range(10):
            other = t + null_basis @ rng.normal(scale=2.0, size=2)
            if np.all(other >= lo) and np.all(other <= hi):
                assert np.linalg.norm(other) >= best - 1e-9
                checked += 1
    assert checked > 200


def test_empty_polygon_gives_none():
    rng = np.random.default_rng(5)
    jac = rng.normal(scale=0.05, size=(4, 6))
    tau = jac @ np.full(6, 500.0)          # needs tensions far above the bounds
    t_bar, null_basis, _ = nullspace_split(jac, tau)
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    assert min_norm_2d(t_bar, null_basis, lo, hi, feasible_tol(hi)) is None
    assert min_sum_2d(t_bar, null_basis, lo, hi, feasible_tol(hi)) is None
    assert vertices_2d(t_bar, null_basis, lo, hi, feasible_tol(hi)).shape == (0, 6)


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_solver_uses_the_polygon_and_agrees_with_the_general_solvers(robot, states, method):
    lo, hi = robot.tension_min, robot.tension_max
    fast = TensionSolver(4, 6, lo, hi, method)
    general = TensionSolver(4, 6, lo, hi, method, exact_2d=False)
    for jac, tau in states[:500]:
        a, b = fast.solve(jac, tau), general.solve(jac, tau)
        assert a.feasible == b.feasible
        if a.feasible:
            assert a.status == f'polygon {method}'
            if method == 'min_norm':
                np.testing.assert_allclose(a.tensions_n, b.tensions_n, atol=1e-6)
            else:
                assert a.tensions_n.sum() == pytest.approx(b.tensions_n.sum(), abs=1e-6)
        else:
            assert a.status == b.status == 'infeasible: bvls'


def test_other_nullspace_dimensions_fall_back_to_the_general_solvers():
    rng = np.random.default_rng(7)
    three = TensionSolver(3, 6, 5.0, 200.0, 'min_norm')          # 3-D nullspace
    jac = rng.normal(scale=0.05, size=(3, 6))
    res = three.solve(jac, jac @ rng.uniform(5.0, 200.0, size=6))
    assert res.feasible and res.status.startswith('osqp')
    singular = TensionSolver(4, 6, 5.0, 200.0, 'min_sum')        # rank 3: 3-D nullspace
    jac4 = np.vstack([jac, jac[0] + jac[1]])
    res = singular.solve(jac4, jac4 @ rng.uniform(5.0, 200.0, size=6))
    assert res.feasible and res.status == 'highs optimal'


def kernel_cases(robot, states):
    """(split (3, m), t_min, t_max, tol) of the cable4 states, of the same split with the
    bounds of a thin box (many pivots), and of planes with parallel and zero rows of N."""
    lo, hi = robot.tension_min, robot.tension_max
    tol = feasible_tol(hi)
    cases = []
    for jac, tau in states[:600]:
        split = np.array(nullspace_split_2d(jac, tau))
        cases.append((split, lo, hi, tol))
        middle = 0.5 * (lo + hi)
        cases.append((split, middle - 2.0, middle + 2.0, tol))
    rng = np.random.default_rng(16)
    for _ in range(200):
        split = rng.normal(size=(3, 6))
        split[0] *= 40.0
        split[1:, 4] = split[1:, 5]                    # parallel rows
        if rng.random() < 0.3:
            split[1:, 2] = 0.0                         # a cable the plane does not move
        cases.append((split, lo, hi, tol))
    return cases


def test_compiled_dual_and_simplex_give_the_bits_of_their_python_source(robot, states):
    """_dual_steps and _simplex_steps (from every start pair) against their own source
    interpreted (numpy float64 scalars, libm's pow as CPython's float **): the same status,
    the same optimum and certificate bits; every outcome occurs (solved, at t_u or with bounds
    active, empty polygon, the simplex's hand-over to the walk; the dual's step limit is not
    reached on these)."""
    dual, simplex = interpreted(_dual_steps), interpreted(_simplex_steps)
    seen = set()
    for split, lo, hi, tol in kernel_cases(robot, states):
        outputs = []
        for kernel in (_dual_steps, dual):
            out, codes = np.zeros(6), np.zeros(3, dtype=np.int64)
            with np.errstate(all='ignore'):
                outputs.append((kernel(split, lo, hi, tol, out, codes), out.tolist(),
                                codes.tolist()))
        assert outputs[0] == outputs[1]
        seen.add(('dual', outputs[0][0]))
        for start in ((0, 1), (2, 5), (4, 5)):
            outputs = []
            for kernel in (_simplex_steps, simplex):
                out, codes = np.zeros(6), np.zeros(3, dtype=np.int64)
                with np.errstate(all='ignore'):
                    outputs.append((kernel(split, lo, hi, tol, *start, _ROOT, out, codes),
                                    out.tolist(), codes.tolist()))
            assert outputs[0] == outputs[1]
            seen.add(('simplex', int(np.sign(outputs[0][0]))))
    assert seen >= {('dual', 0), ('dual', -2), ('dual', 2), ('dual', 3), ('simplex', -1),
                    ('simplex', 0), ('simplex', 1)}, seen


def test_the_dual_gives_the_same_answer_with_and_without_the_last_hint(robot, states):
    """min_norm_2d_dual's `last` hint (t_u tested first in plain floats) changes no bit of
    the answer or the certificate, whichever way it points, and tells whether it was t_u."""
    lo, hi = robot.tension_min, robot.tension_max
    tol = feasible_tol(hi)
    inside = 0
    for jac, tau in states[:800]:
        split = nullspace_split_2d(jac, tau)
        answers = []
        for last in (None, [False], [True]):
            certificate = []
            answers.append((min_norm_2d_dual(*split, lo, hi, tol, certificate, last),
                            certificate))
            if last is not None:
                answers[-1] += (last[0],)
        assert answers[0] == answers[1][:2] == answers[2][:2]
        assert answers[1][2] == answers[2][2]
        inside += answers[1][2]
    assert 50 <= inside <= 700
