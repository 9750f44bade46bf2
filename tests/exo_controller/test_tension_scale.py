"""TensionSolver.max_scale (Clarabel workspace kept and updated) against a HiGHS LP per state."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from exo_controller.errors import ControllerInputError
from exo_controller.tension import TensionAllocator, TensionSolver


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def highs_scale(jac, base, extra, lo, hi):
    """max s over (T, s): A T - s extra = base, lo <= T <= hi, 0 <= s <= 1; None if infeasible."""
    m = jac.shape[1]
    cost = np.zeros(m + 1)
    cost[m] = -1.0
    res = linprog(cost, A_eq=np.hstack([jac, -extra[:, None]]), b_eq=base,
                  bounds=list(zip(lo, hi)) + [(0.0, 1.0)], method='highs')
    assert res.status in (0, 2), res.message
    return float(res.x[m]) if res.status == 0 else None


def test_max_scale_matches_highs_on_400_states_in_one_workspace(robot):
    rng = np.random.default_rng(30)
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(robot.nq, len(robot.cable_names), lo, hi)
    kinds = {'none': 0, 'partial': 0, 'full': 0}
    for _ in range(400):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        got, ref = solver.max_scale(jac, g, extra), highs_scale(jac, g, extra, lo, hi)
        assert (got is None) == (ref is None), (got, ref)
        if got is None:
            kinds['none'] += 1
            continue
        assert got == pytest.approx(ref, abs=1e-7)
        kinds['full' if ref > 1.0 - 1e-9 else 'partial'] += 1
    assert min(kinds.values()) >= 20, kinds


def test_max_scale_rejects_nan_naming_the_field():
    solver = TensionSolver(4, 6, 5.0, 100.0)
    jac = np.full((4, 6), 0.05)
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, [np.nan, 0.0, 0.0, 0.0], np.zeros(4))
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, np.zeros(4), [0.0, np.inf, 0.0, 0.0])


@pytest.mark.parametrize('method', ['min_norm', 'min_sum'])
def test_allocate_skipping_bvls_gives_the_same_results_as_computing_it_first(robot, method):
    """allocate() runs BVLS only where its tensions are the answer; with the duality
    certificate switched off (BVLS first, as before) every result is the same."""
    rng = np.random.default_rng(31)
    lazy, eager = TensionAllocator(robot, method), TensionAllocator(robot, method)
    eager.solver.surely_infeasible = lambda jac, tau: False
    certified = [0]
    original = lazy.solver.surely_infeasible

    def counting(jac, tau):
        out = original(jac, tau)
        certified[0] += out
        return out

    lazy.solver.surely_infeasible = counting
    kinds = set()
    for _ in range(600):
        q = rng.uniform(robot.lower, robot.upper)
        tau = robot.gravity_torque(q) + rng.normal(scale=2.0, size=robot.nq)
        a, b = lazy.allocate(q, tau), eager.allocate(q, tau)
        np.testing.assert_array_equal(a.tensions_n, b.tensions_n)
        assert (a.feasible, a.status, a.scale, a.residual_nm) == (
            b.feasible, b.status, b.scale, b.residual_nm)
        kinds.add(a.status.split(';')[0][:9])
    assert certified[0] >= 50 and len(kinds) >= 3, (certified, kinds)


def test_duality_certificate_never_claims_a_feasible_or_nearly_feasible_torque(robot):
    """Torques on the boundary of the admissible set and a hair outside it: BVLS reaches them
    within the residual tolerance, and the certificate must not say otherwise."""
    from exo_controller.tension import bounded_least_squares
    rng = np.random.default_rng(32)
    lo, hi = robot.tension_min, robot.tension_max
    solver = TensionSolver(robot.nq, len(robot.cable_names), lo, hi)
    claimed = 0
    for _ in range(300):
        q = rng.uniform(robot.lower, robot.upper)
        jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
        extra = rng.normal(scale=3.0, size=robot.nq)
        s = solver.max_scale(jac, g, extra)
        if s is None or s >= 1.0:
            continue
        for beyond in (0.0, 1e-9, 1e-7, 1e-3):
            tau = g + (s + beyond) * extra
            t = bounded_least_squares(jac, tau, lo, hi)
            reachable = np.max(np.abs(jac @ np.clip(t, lo, hi) - tau)) <= solver.residual_tol_nm
            solver.max_scale(jac, g, extra)
            if solver.surely_infeasible(jac, tau):
                claimed += 1
                assert not reachable
    assert claimed >= 20


def test_max_scale_checks_arrays_as_it_checks_lists():
    """Float arrays take max_scale's own finiteness test on sums; anything it does not pass
    (NaN, inf, wrong shapes) gets `_check_scale`'s errors, and values whose sum overflows are
    still accepted like any finite values."""
    solver = TensionSolver(4, 6, 5.0, 100.0)
    rng = np.random.default_rng(3)
    jac = rng.normal(size=(4, 6)) * 0.05
    for bad in (np.nan, np.inf, -np.inf):
        for k in range(2):
            pair = [np.zeros(4), np.ones(4)]
            pair[k][2] = bad
            with pytest.raises(ControllerInputError, match='tau'):
                solver.max_scale(jac, *pair)
        bad_jac = jac.copy()
        bad_jac[1, 3] = bad
        with pytest.raises(ControllerInputError, match='jacobian'):
            solver.max_scale(bad_jac, np.zeros(4), np.ones(4))
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, np.zeros(3), np.zeros(3))
    with pytest.raises(ControllerInputError, match='tau'):
        solver.max_scale(jac, np.zeros(4), np.zeros(3))
    with pytest.raises(ControllerInputError, match='jacobian'):
        solver.max_scale(jac[:, :5], np.zeros(4), np.zeros(4))
    huge = np.array([1e308, 1e308, 0.0, 0.0])
    with np.errstate(invalid='ignore', over='ignore'):
        assert solver.max_scale(jac, huge, np.zeros(4)) == solver.max_scale(jac, list(huge),
                                                                             [0.0] * 4)
    for _ in range(200):
        base, extra = rng.normal(size=4), rng.normal(size=4) * 10.0
        assert solver.max_scale(jac, base, extra) == solver.max_scale(jac, list(base),
                                                                      list(extra))
