"""The allocator's 2-D solvers against the ones they replace on its path: min_sum_2d_simplex
(dual simplex over cable pairs, warm-started) against the segment walk min_sum_2d_lists, the
enumeration and HiGHS; min_norm_2d_dual (Goldfarb-Idnani) against the enumeration and OSQP."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.feasibility import nullspace_split
from exo_controller.polygon_qp import (feasible_tol, min_norm_2d_dual, min_norm_2d_enumerated,
                                       min_sum_2d, min_sum_2d_lists, min_sum_2d_simplex)

SAME_N = 1e-9     # [N] both are exact: they agree to rounding
T_TOL = 1e-6      # [N] agreement with HiGHS


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def lists(t_bar, null_basis):
    return t_bar.tolist(), null_basis[:, 0].tolist(), null_basis[:, 1].tolist()


def assert_same(t_bar, null_basis, lo, hi, start):
    """The simplex from `start` gives the walk's answer (vertex, None or 'tie'); returns the
    simplex's (result, pair)."""
    tol = feasible_tol(hi)
    args = lists(t_bar, null_basis) + (lo.tolist(), hi.tolist(), tol)
    walk = min_sum_2d_lists(*args)
    got, pair = min_sum_2d_simplex(*args, start)
    if isinstance(walk, list):
        assert isinstance(got, list)
        np.testing.assert_allclose(got, walk, rtol=0.0, atol=SAME_N)
        assert pair is None or len(set(pair)) == 2
    else:
        assert got == walk and pair is None
    return got, pair


def random_start(rng, m=6):
    i, j = rng.choice(m, size=2, replace=False)
    return int(i), int(j)


def test_simplex_matches_the_walk_and_highs_on_4000_cable4_states(robot):
    """Random postures and torques (empty polygons among them), warm-started from the last
    optimum as in the allocator and from random pairs; HiGHS on a fifth."""
    rng = np.random.default_rng(11)
    lo, hi = robot.tension_min, robot.tension_max
    bounds = list(zip(lo, hi))
    start, empty, warm = (0, 1), 0, 0
    for index in range(4000):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        noise = rng.choice([0.05, 0.5, 1.5])
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=noise, size=4)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        got, pair = assert_same(t_bar, null_basis, lo, hi,
                                start if index % 2 else random_start(rng))
        if pair is not None:
            start, warm = pair, warm + 1
        if got is None:
            empty += 1
        if index % 5 == 0:
            lp = linprog(np.ones(6), A_eq=jac, b_eq=tau, bounds=bounds, method='highs')
            assert (lp.status == 0) == (got is not None)
            if got is not None:
                assert sum(got) == pytest.approx(lp.fun, abs=T_TOL)
    assert 300 <= empty <= 1200
    assert warm >= 2500                 # the simplex itself answers, not its fall-back


def test_simplex_along_a_motion_keeps_its_pair(robot):
    """Consecutive states of a smooth motion: the warm start is mostly optimal already."""
    q0 = robot.inverse_kinematics(np.array([-0.4731, -0.1698, 0.2536]))
    q1 = robot.inverse_kinematics(np.array([-0.4321, -0.2044, 0.3156]))
    lo, hi = robot.tension_min, robot.tension_max
    start, same = (0, 1), 0
    for s in np.linspace(0.0, 1.0, 400):
        q = q0 + s * (q1 - q0)
        jac = robot.cable_jacobian(q)
        t_bar, null_basis, _ = nullspace_split(jac, robot.gravity_torque(q))
        _, pair = assert_same(t_bar, null_basis, lo, hi, start)
        assert pair is not None
        same += set(pair) == set(start)
        start = pair
    assert same >= 390


def test_simplex_on_degenerate_problems_and_ties():
    """A cable fixed by tau (zero nullspace row), two parallel cables, two identical cables
    (whole edges optimal: the walk's tie report must come out), tight bounds, every start."""
    rng = np.random.default_rng(12)
    ties = 0
    for k in range(1500):
        jac = rng.normal(scale=0.05, size=(4, 6))
        lo = rng.uniform(0.0, 20.0, size=6)
        hi = lo + rng.uniform(5.0, 150.0, size=6)
        if k % 3 == 0:
            jac[:, 5] = 0.0
            jac[3, 5] = 0.05
            jac[:, 4] = 2.0 * jac[:, 3]
        elif k % 3 == 1:
            jac[:, 2] = jac[:, 1]
        tau = jac @ rng.uniform(lo - 10.0, hi + 10.0)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        if null_basis.shape[1] != 2:
            continue
        got, _ = assert_same(t_bar, null_basis, lo, hi, random_start(rng))
        ties += got == 'tie'
        if isinstance(got, list):
            ref = min_sum_2d(t_bar, null_basis, lo, hi, feasible_tol(hi))
            assert sum(got) == pytest.approx(float(ref.sum()), abs=SAME_N)
    assert ties >= 100


def test_simplex_reports_an_empty_polygon_and_never_nan():
    rng = np.random.default_rng(13)
    lo, hi = np.full(6, 5.0), np.full(6, 100.0)
    for _ in range(300):
        jac = rng.normal(scale=0.05, size=(4, 6))
        tau = jac @ rng.uniform(150.0, 200.0, size=6)          # every cable above t_max
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        got, pair = assert_same(t_bar, null_basis, lo, hi, random_start(rng))
        if got is not None:
            assert all(np.isfinite(got))


def assert_same_norm(t_bar, null_basis, lo, hi):
    """min_norm_2d_dual gives the enumeration's optimum (and its verdict)."""
    tol = feasible_tol(hi)
    got = min_norm_2d_dual(*lists(t_bar, null_basis), lo.tolist(), hi.tolist(), tol)
    ref = min_norm_2d_enumerated(t_bar, null_basis, lo, hi, tol)
    assert (got is None) == (ref is None)
    if got is not None:
        np.testing.assert_allclose(got, ref, rtol=0.0, atol=SAME_N)
    return got


def test_dual_min_norm_matches_the_enumeration_and_osqp_on_4000_cable4_states(robot):
    """Inside, one and two bounds active, empty polygons; OSQP (tight) on a tenth."""
    import osqp
    import scipy.sparse as sp
    rng = np.random.default_rng(14)
    lo, hi = robot.tension_min, robot.tension_max
    counts = {'inside': 0, 'bound': 0, 'empty': 0}
    for index in range(4000):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        noise = rng.choice([0.05, 0.5, 1.5])
        tau = jac @ rng.uniform(lo, hi) + rng.normal(scale=noise, size=4)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        got = assert_same_norm(t_bar, null_basis, lo, hi)
        if got is None:
            counts['empty'] += 1
            continue
        free = np.linalg.pinv(jac) @ tau
        counts['inside' if np.allclose(got, free, atol=1e-9) else 'bound'] += 1
        if index % 10 == 0:
            qp = osqp.OSQP()
            qp.setup(P=sp.csc_matrix(np.eye(6)), q=np.zeros(6),
                     A=sp.csc_matrix(np.vstack([jac, np.eye(6)])),
                     l=np.concatenate([tau, lo]), u=np.concatenate([tau, hi]), verbose=False,
                     eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, polishing=True)
            np.testing.assert_allclose(got, qp.solve(raise_error=False).x, rtol=0.0,
                                       atol=T_TOL)
    assert min(counts.values()) >= 300, counts


def test_dual_min_norm_on_degenerate_problems():
    """A zero nullspace row, parallel cables, identical cables, tight bounds, far outside."""
    rng = np.random.default_rng(15)
    checked = 0
    for k in range(1500):
        jac = rng.normal(scale=0.05, size=(4, 6))
        lo = rng.uniform(0.0, 20.0, size=6)
        hi = lo + rng.uniform(0.5, 150.0, size=6)
        if k % 3 == 0:
            jac[:, 5] = 0.0
            jac[3, 5] = 0.05
            jac[:, 4] = 2.0 * jac[:, 3]
        elif k % 3 == 1:
            jac[:, 2] = jac[:, 1]
        spread = 10.0 if k % 2 else 80.0
        tau = jac @ rng.uniform(lo - spread, hi + spread)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        if null_basis.shape[1] != 2:
            continue
        got = assert_same_norm(t_bar, null_basis, lo, hi)
        checked += got is not None
    assert checked >= 300


def test_a_polygon_emptied_by_the_elbow_cables_alone_is_proved_by_the_simplex(robot):
    """On cable4 only cables 4 and 5 move the elbow, so their rows of N are parallel; an elbow
    torque they cannot make empties the polygon through those two bounds alone. The dual
    ratio test then sees a coefficient that is 0 up to rounding: the simplex must prove the
    polygon empty itself (a certificate; the walk it hands over to leaves none) instead of
    pivoting into the parallel pair; the walk and HiGHS agree it is empty."""
    rng = np.random.default_rng(12)
    lo, hi = robot.tension_min, robot.tension_max
    bounds = list(zip(lo, hi))
    tol = feasible_tol(hi)
    proved = 0
    for index in range(300):
        jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        assert np.all(jac[3, :4] == 0.0)
        reach = np.abs(jac[3, 4:]) @ hi[4:]
        tau = jac @ rng.uniform(lo, hi)
        tau[3] = np.sign(rng.normal()) * reach * rng.uniform(1.01, 1.5)
        t_bar, null_basis, _ = nullspace_split(jac, tau)
        args = lists(t_bar, null_basis) + (lo.tolist(), hi.tolist(), tol)
        assert min_sum_2d_lists(*args) is None
        other = random_start(rng)
        while set(other) == {4, 5}:         # a parallel pair is never a start (nor optimal)
            other = random_start(rng)
        for start in ((0, 1), other, (4, 0), (1, 5)):
            certificate = []
            got, pair = min_sum_2d_simplex(*args, start, certificate)
            assert got is None and pair is None
            assert len(certificate) == 3, (start, certificate)
            proved += 1
        if index % 10 == 0:
            assert linprog(np.ones(6), A_eq=jac, b_eq=tau, bounds=bounds,
                           method='highs').status == 2
    assert proved == 1200
